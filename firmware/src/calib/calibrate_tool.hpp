// The `fovea calibrate` engine: images from a folder or a live hal::Camera, board detection, robust calibration,
// the calibration record, and the report (per-view table, coverage and residual PNG).
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "board_detector.hpp"
#include "fovea/algo/calib/calibrate.hpp"
#include "fovea/algo/calib/capture_policy.hpp"
#include "fovea/algo/calib/coverage.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/camera.hpp"

namespace fovea::fw::calib {

/// One image handed to the calibration: its name, the 8-bit gray pixels (owned), and, when the source already
/// ran the detector (live mode does, to decide when to capture), its detection. `error` is set instead of
/// `gray` for an image that could not be read; the run goes on and reports it.
struct SourceImage {
  std::string name;
  cv::Mat gray;
  std::optional<Detection> detection;
  std::string error;
};

/// Where calibration images come from. next() returns the next image, std::nullopt at the end, or an error
/// that ends the run (a missing folder, a lost camera).
class ViewSource {
 public:
  virtual ~ViewSource() = default;
  [[nodiscard]] virtual Expected<std::optional<SourceImage>> next() = 0;
};

/// The images of a folder (.png .jpg .jpeg .bmp .pgm .ppm .tif .tiff, any case), in natural name order
/// (img2 before img10).
class FolderSource final : public ViewSource {
 public:
  /// kNotFound when `folder` is not a directory or holds no images.
  [[nodiscard]] static Expected<std::unique_ptr<FolderSource>> open(const std::string& folder);
  [[nodiscard]] Expected<std::optional<SourceImage>> next() override;
  [[nodiscard]] std::size_t size() const { return files_.size(); }

 private:
  std::vector<std::string> files_;
  std::size_t next_ = 0;
};

/// Live capture from any hal::Camera: every frame is converted to gray (gray, NV12, I420 luma; YUYV, BGR and
/// MJPEG converted), the board detected, and a CapturePolicy decides when the board is steady and somewhere
/// new; `trigger` (e.g. a key press poller), when set and returning true, captures the current frame if its
/// detection is usable, steady or not. Ends after `target_views` captures; fails on kDeviceLost or after
/// `max_timeouts` acquire timeouts in a row. The camera must be open and started.
class CameraSource final : public ViewSource {
 public:
  CameraSource(hal::Camera& camera, const BoardDetector& detector, fovea::calib::CapturePolicyConfig policy,
               int width_px, int height_px, int target_views, std::function<bool()> trigger = {},
               int timeout_ms = 1000, int max_timeouts = 10);
  [[nodiscard]] Expected<std::optional<SourceImage>> next() override;
  /// Frames looked at so far (for progress messages and tests).
  [[nodiscard]] int framesSeen() const { return frames_seen_; }

 private:
  hal::Camera& camera_;
  const BoardDetector& detector_;
  fovea::calib::CapturePolicy policy_;
  int target_views_;
  std::function<bool()> trigger_;
  int timeout_ms_;
  int max_timeouts_;
  int frames_seen_ = 0;
};

/// Converts a camera frame to 8-bit gray (a copy). kUnsupported for a format without luma we can decode.
[[nodiscard]] Expected<cv::Mat> frameToGray(const hal::Frame& frame);

/// What to calibrate and how.
struct CalibrateRequest {
  BoardSpec board;
  DetectorOptions detector;
  fovea::calib::CalibrationOptions calibration;
  fovea::calib::CoverageConfig coverage;
  std::string camera;  ///< camera identity written to the calibration ("" unknown)
};

/// One image of the run and its fate.
struct ViewRecord {
  std::string name;
  Detection detection;
  int result_index = -1;  ///< index into CalibrationResult::views, -1 when the view was not calibrated on
  std::string reason;     ///< why the view is not in the final calibration ("" when it is)
};

/// Everything a run produced.
struct CalibrateOutcome {
  hal::Calibration calibration;              ///< what goes into the JSON
  fovea::calib::CalibrationResult result;    ///< the fit, per view residuals and poses
  fovea::calib::CoverageReport coverage;     ///< over the used views' corners
  std::vector<ViewRecord> views;             ///< every image, in source order
  cv::Mat background;                        ///< gray image for the report (the first usable view)
  int width_px = 0, height_px = 0;
};

/// Reads every image of `source`, detects the board, calibrates robustly and measures coverage. Errors (each
/// naming the file or the cause): kBadInput when an image's size differs from the first one's; kNotFound when
/// the board was never found; kDegenerate when fewer than `calibration.min_views` views are usable; the errors
/// of calibrateViews; and the source's own errors.
[[nodiscard]] Expected<CalibrateOutcome> runCalibration(ViewSource& source, const BoardDetector& detector,
                                                       const CalibrateRequest& request);

/// Writes `dir`/views.csv (name, corners, used, rms_px, reason), `dir`/report.json (calibration, coverage grid
/// and warnings) and `dir`/coverage.png (the coverage grid, every used corner and its residual drawn 50x
/// enlarged, coloured by size). Creates `dir`; kIo naming the file on failure.
[[nodiscard]] Status writeReport(const std::string& dir, const CalibrateOutcome& outcome);

/// Renders the coverage and residual picture of writeReport (BGR, the size of the images).
[[nodiscard]] cv::Mat renderCoverage(const CalibrateOutcome& outcome);

/// The per-view table as text (one line per image), for the terminal.
[[nodiscard]] std::string viewTable(const CalibrateOutcome& outcome);

}  // namespace fovea::fw::calib
