// Data tests of `fovea calibrate`'s engine on PhotonVision's 640x480 LifeCam sets (chessboard and ChArUco), with
// the acceptance numbers of issue 4 (tolerances and their sources in each test).
#include <catch2/catch.hpp>
#include <cmath>

#include "../../../firmware/src/calib/calibrate_tool.hpp"
#include "support/data.hpp"

namespace {

// Runs the whole engine once on `folder` (one detection per image, one robust calibration).
fovea::fw::calib::CalibrateOutcome calibrateFolder(const std::filesystem::path& folder,
                                                   const fovea::fw::calib::BoardSpec& board) {
  auto detector = fovea::fw::calib::BoardDetector::create(board);
  REQUIRE(detector.has_value());
  auto source = fovea::fw::calib::FolderSource::open(folder.string());
  REQUIRE(source.has_value());
  fovea::fw::calib::CalibrateRequest request;
  request.board = board;
  auto outcome = fovea::fw::calib::runCalibration(**source, *detector, request);
  if (!outcome) FAIL(outcome.error().message << " | " << outcome.error().contextView());
  const auto& k = outcome->result.intrinsics;
  WARN(folder.filename().string() << ": RMS " << outcome->result.rms_px << " px, fx " << k.fx << ", fy " << k.fy
                                  << ", cx " << k.cx << ", cy " << k.cy << ", views " << outcome->result.used_views
                                  << "/" << outcome->views.size() << ", rounds " << outcome->result.rounds << "\n"
                                  << fovea::fw::calib::viewTable(*outcome));
  return std::move(*outcome);
}

}  // namespace

TEST_CASE("Chessboard calibration of the LifeCam 480 set meets the issue's numbers", "[fw][calib][data][slow]") {
  FOVEA_REQUIRE_DATA(folder, "pv-calibration/calibrationSquaresImg/lifecam/2024-01-02_lifecam_480");
  fovea::fw::calib::BoardSpec board;
  board.pattern = fovea::fw::calib::Pattern::kChessboard;
  board.cols = 10;
  board.rows = 10;
  board.square_m = 0.0254;
  const auto o = calibrateFolder(folder, board);
  const auto& k = o.result.intrinsics;
  CHECK(o.views.size() == 14);
  CHECK(o.result.used_views == 14);  // issue 4: all 14 views used
  CHECK(o.result.rms_px <= 0.5);     // issue 4: RMS <= 0.5 px
  // The reference (reference_calibrations/lifecam480p.json) has fx 699.3778 px; issue 4: within 3 %.
  CHECK(std::abs(k.fx - 699.3778103) <= 0.03 * 699.3778103);
  CHECK(std::abs(k.fx - k.fy) <= 0.03 * k.fx);   // fx and fy within 3 % of each other
  CHECK(std::abs(k.cx - 320) <= 0.1 * 640);      // PhotonVision's rule: principal point within 10 % of centre
  CHECK(std::abs(k.cy - 240) <= 0.1 * 480);
}

TEST_CASE("ChArUco calibration of the LifeCam 480 set meets the issue's numbers", "[fw][calib][data][slow]") {
  FOVEA_REQUIRE_DATA(folder, "pv-calibration/calibrationCharucoImg/lifecam/2024-05-07_lifecam_480");
  fovea::fw::calib::BoardSpec board;
  board.pattern = fovea::fw::calib::Pattern::kCharuco;
  board.cols = 8;
  board.rows = 8;
  board.square_m = 0.0254;
  board.marker_m = 0.01905;
  board.dictionary = "DICT_4X4_1000";
  const auto o = calibrateFolder(folder, board);
  const auto& k = o.result.intrinsics;
  CHECK(o.views.size() == 17);
  CHECK(o.result.used_views >= 15);  // issue 4: at least 15 of 17 views used
  CHECK(o.result.rms_px <= 0.5);     // issue 4: RMS <= 0.5 px
  CHECK(std::abs(k.fx - k.fy) <= 0.02 * k.fx);  // fx and fy within 2 % of each other
  CHECK(std::abs(k.cx - 320) <= 0.1 * 640);     // principal point within 10 % of the centre
  CHECK(std::abs(k.cy - 240) <= 0.1 * 480);
}
