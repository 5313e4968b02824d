// Tests of the "note" FramePipeline: real 2024 field photos with one fixed configuration, options, frames, JSON.
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <numbers>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/fw/pipeline.hpp"
#include "support/data.hpp"
#include "support/frames.hpp"

using namespace fovea;

namespace {

hal::Frame bgrFrame(const cv::Mat& m) { return test::bgrFrame(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)); }

// The LifeCam 1280x720 reference calibration (pv-calibration), mounted as pv-2024-field states: 0.756 m up,
// pitched 20 deg above horizontal.
bool lifecamSetup(fw::PipelineSetup& setup) {
  const auto path = test::dataPath("pv-calibration/reference_calibrations/lifecam_1280_intrinsics_excerpt.json");
  if (path.empty()) return false;
  std::ifstream in(path);
  const auto j = nlohmann::json::parse(in);
  const auto& k = j["cameraIntrinsics"]["data"];
  const auto& d = j["distCoeffs"]["data"];
  setup.intrinsics.width_px = 1280;
  setup.intrinsics.height_px = 720;
  setup.intrinsics.fx = k[0];
  setup.intrinsics.cx = k[2];
  setup.intrinsics.fy = k[4];
  setup.intrinsics.cy = k[5];
  setup.intrinsics.model = geo::DistortionModel::kRational8;
  for (int i = 0; i < 8; ++i) setup.intrinsics.dist[i] = d[i];
  setup.T_robot_camera =
      geo::T_robot_cameraFromMount<double>(0, 0, 0.756, 0, -20.0 * std::numbers::pi / 180.0, 0);
  setup.camera_name = "lifecam";
  return true;
}

}  // namespace

TEST_CASE("Real field photos give Notes where they show and none where they do not", "[fw][note][data]") {
  // One fixed configuration for every photo: the pipeline's defaults (docs/NOTES.md), nothing tuned per image.
  FOVEA_REQUIRE_DATA(dir, "pv-2024-field/Loading_83in.jpg");
  fw::PipelineSetup setup;
  REQUIRE(lifecamSetup(setup));
  auto pipeline = fw::makePipeline("note", setup);
  REQUIRE(pipeline.has_value());
  const auto folder = dir.parent_path();
  struct Case {
    const char* file;
    bool has_note;
  };
  for (const Case c : {Case{"Loading_83in.jpg", true}, Case{"GeneralField1.jpg", true}, Case{"GeneralField3.jpg", true},
                       Case{"SpeakerCenter_19in.jpg", false}, Case{"SpeakerCenter_63in.jpg", false},
                       Case{"StageLeft_51in.jpg", false}}) {
    const cv::Mat img = cv::imread((folder / c.file).string(), cv::IMREAD_COLOR);
    REQUIRE_FALSE(img.empty());
    REQUIRE((*pipeline)->process(bgrFrame(img)).has_value());
    nlohmann::json out;
    (*pipeline)->resultJson(out);
    INFO(c.file << ": " << out.dump());
    if (c.has_note) {
      CHECK(out["notes"].size() >= 1);
      CHECK(out["best"] == 0);
    } else {
      CHECK(out["notes"].empty());
      CHECK(out["best"].is_null());
    }
  }
  // Amp_42in shows only a sliver of a Note behind the amp: reported, not asserted (docs/NOTES.md).
  const cv::Mat amp = cv::imread((folder / "Amp_42in.jpg").string(), cv::IMREAD_COLOR);
  REQUIRE_FALSE(amp.empty());
  REQUIRE((*pipeline)->process(bgrFrame(amp)).has_value());
  nlohmann::json out;
  (*pipeline)->resultJson(out);
  WARN("Amp_42in.jpg (sliver of a Note behind the amp): " << out["notes"].size() << " note(s), rejected "
                                                            << out["rejected"].dump());
}

TEST_CASE("Loading station Notes are placed at the rack's distance from their size", "[fw][note][data]") {
  // The rack is ~83 in (2.1 m) from the camera (file name, approximate); the notes sit above the horizon, so the
  // placement is the size method. Tolerance 25 %: the distance in the name is to the rack's face.
  FOVEA_REQUIRE_DATA(path, "pv-2024-field/Loading_83in.jpg");
  fw::PipelineSetup setup;
  REQUIRE(lifecamSetup(setup));
  auto pipeline = fw::makePipeline("note", setup);
  REQUIRE(pipeline.has_value());
  const cv::Mat img = cv::imread(path.string(), cv::IMREAD_COLOR);
  REQUIRE((*pipeline)->process(bgrFrame(img)).has_value());
  nlohmann::json out;
  (*pipeline)->resultJson(out);
  REQUIRE(out["notes"].size() >= 1);
  const auto& best = out["notes"][0];
  CHECK(best["method"] == "size");
  CHECK(best["ray"].is_null());
  CHECK(best["distance_m"].get<double>() == Approx(83 * 0.0254).epsilon(0.25));
}

TEST_CASE("Note options parse with clear errors for bad values", "[fw][note]") {
  fw::PipelineSetup setup;
  setup.options = {{"hsv_low", "170,80,60"}, {"hsv_high", "8,255,255"}, {"blur", "none"},
                   {"exclude_rect", "0,600,1280,120"}, {"max_notes", "3"}, {"ring_correction", "true"}};
  auto ok = fw::makePipeline("note", setup);
  REQUIRE(ok.has_value());
  nlohmann::json cfg;
  (*ok)->configJson(cfg);
  CHECK(cfg["hsv_low"] == nlohmann::json({170, 80, 60}));
  CHECK(cfg["hsv_high"] == nlohmann::json({8, 255, 255}));
  CHECK(cfg["blur"] == "none");
  CHECK(cfg["exclusions"].size() == 1);
  CHECK(cfg["max_notes"] == 3);
  CHECK(cfg["ring_correction"] == true);

  const auto message = [](const char* key, const char* value) {
    fw::PipelineSetup s;
    s.options = {{key, value}};
    const auto p = fw::makePipeline("note", s);
    if (p.has_value()) return std::string("accepted");
    return std::string(p.error().message) + " | " + std::string(p.error().contextView());
  };
  CHECK(message("hsv_low", "3,90").find("three integers") != std::string::npos);
  CHECK(message("hsv_low", "3,90,x").find("note.hsv_low=3,90,x") != std::string::npos);
  CHECK(message("min_area_px", "12.5").find("an integer") != std::string::npos);
  CHECK(message("blur", "gauss").find("none, majority or clean") != std::string::npos);
  CHECK(message("exclude_rect", "0,0,-5,10").find("width and height") != std::string::npos);
  CHECK(message("exclude_poly", "0,0,1,1").find("vertices") != std::string::npos);
  CHECK(message("no_such_key", "1").find("unknown note option") != std::string::npos);
  // Out-of-domain numbers parse, and the detector's validation names the problem.
  CHECK(message("hsv_high", "180,255,255").find("0-179") != std::string::npos);
  CHECK(message("hsv_low", "3,90,300").find("0-255") != std::string::npos);
  CHECK(message("min_area_px", "-1").find("negative") != std::string::npos);
  CHECK(message("max_notes", "-2").find("negative") != std::string::npos);
}

TEST_CASE("The note pipeline refuses gray and malformed frames and reports an empty result", "[fw][note]") {
  fw::PipelineSetup setup;
  setup.options = {{"width_px", "64"}, {"height_px", "48"}};
  auto p = fw::makePipeline("note", setup);
  REQUIRE(p.has_value());
  CHECK((*p)->name() == "note");
  std::vector<std::uint8_t> gray(64 * 48, 128);
  const auto g = (*p)->process(hal::Frame{grayPlanes(GrayView(gray.data(), 64, 48)), {}});
  REQUIRE_FALSE(g.has_value());
  CHECK(g.error().code == Errc::kUnsupported);
  cv::Mat small(24, 32, CV_8UC3, cv::Scalar(40, 40, 40));
  const auto s = (*p)->process(bgrFrame(small));
  REQUIRE_FALSE(s.has_value());
  CHECK(s.error().code == Errc::kBadInput);
  cv::Mat blank(48, 64, CV_8UC3, cv::Scalar(40, 40, 40));
  REQUIRE((*p)->process(bgrFrame(blank)).has_value());
  nlohmann::json out;
  (*p)->resultJson(out);
  CHECK(out["notes"].is_array());
  CHECK(out["notes"].empty());
  CHECK(out["best"].is_null());
  nlohmann::json cfg;
  (*p)->configJson(cfg);
  CHECK(cfg["hsv_low"] == nlohmann::json({3, 90, 111}));
  CHECK(cfg["calibrated"] == false);
}
