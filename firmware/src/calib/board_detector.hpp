// Finding a calibration board in an image: chessboard (inner-corner grid) or ChArUco (OpenCV 4.6 aruco, the
// board layout OpenCV >= 4.6 prints), sub-pixel corners, and the reasons a view is not usable.
#pragma once

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::fw::calib {

enum class Pattern { kChessboard, kCharuco };

/// The physical board. For a chessboard, cols x rows count inner corners; for ChArUco they count squares.
struct BoardSpec {
  Pattern pattern = Pattern::kChessboard;
  int cols = 0;
  int rows = 0;
  double square_m = 0;
  double marker_m = 0;               ///< ChArUco only
  std::string dictionary = "DICT_4X4_1000";  ///< ChArUco only: an OpenCV predefined dictionary name

  /// Corners a full detection yields: cols x rows (chessboard) or (cols - 1) x (rows - 1) (ChArUco).
  [[nodiscard]] int cornerCount() const {
    return pattern == Pattern::kChessboard ? cols * rows : (cols - 1) * (rows - 1);
  }
  /// "chessboard 10x10 inner corners, 0.0254 m" for reports.
  [[nodiscard]] std::string describe() const;
};

/// The OpenCV predefined dictionary called `name` ("DICT_4X4_1000", "DICT_APRILTAG_36h11", ...).
[[nodiscard]] Expected<int> dictionaryId(std::string_view name);

/// When a detection is not good enough for calibration.
struct DetectorOptions {
  /// Blur limit: the estimated edge width (10-90 % rise, pixels) of the board's black/white edges. Measured on
  /// PhotonVision's LifeCam 640x480 sets: 1.5-2.2 px for sharp views, 3.1-4.3 px for the softest ones (which
  /// still calibrate to 0.2-0.6 px RMS); a Gaussian blur of sigma s adds about 2.6 s.
  double max_edge_width_px = 6.0;
  /// ChArUco views with fewer of the board's corners than this fraction are "partial" and rejected: few
  /// corners in a corner of the image pull the fit without constraining it.
  double min_corner_fraction = 0.5;

  friend bool operator==(const DetectorOptions&, const DetectorOptions&) = default;
};

/// One image's corners, or why there are none worth using.
struct Detection {
  bool usable = false;
  std::string reason;                 ///< empty when usable: "board not found", "blurred (edge 5.1 px)", ...
  std::vector<cv::Point2f> image;     ///< sub-pixel corners, pixels
  std::vector<cv::Point3f> object;    ///< the same corners on the board, metres, z = 0
  std::vector<int> ids;               ///< ChArUco corner ids (empty for a chessboard)
  double edge_width_px = 0;           ///< blur estimate (0 when no board)
};

/// Detects one board. Built once (the dictionary and board are made in create()); detect() is const and
/// can run on any 8-bit gray image.
class BoardDetector {
 public:
  /// kInvalidArgument for sizes < 2 (chessboard) / < 3 (ChArUco), a square or marker size <= 0, a marker not
  /// smaller than the square, or an unknown dictionary.
  [[nodiscard]] static Expected<BoardDetector> create(const BoardSpec& spec, const DetectorOptions& options = {});

  [[nodiscard]] Detection detect(const cv::Mat& gray) const;
  [[nodiscard]] const BoardSpec& spec() const { return spec_; }

 private:
  BoardDetector(BoardSpec spec, DetectorOptions options) : spec_(std::move(spec)), options_(options) {}

  BoardSpec spec_;
  DetectorOptions options_;
  cv::Ptr<cv::aruco::Dictionary> dictionary_;
  cv::Ptr<cv::aruco::CharucoBoard> charuco_;
  cv::Ptr<cv::aruco::DetectorParameters> parameters_;
};

/// Edge width estimate (pixels) of the board region `roi` of `gray`: intensity contrast (5th to 95th
/// percentile) over the strongest gradients (99th percentile of the Scharr magnitude). A step blurred to a
/// ramp w pixels wide has slope contrast / w, so this is w for the board's sharpest edges.
[[nodiscard]] double estimateEdgeWidthPx(const cv::Mat& gray, const cv::Rect& roi);

}  // namespace fovea::fw::calib
