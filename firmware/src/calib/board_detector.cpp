// Chessboard and ChArUco detection with sub-pixel corners and view rejection (blur, partial board).
#include "calib/board_detector.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace fovea::fw::calib {
namespace {

struct NamedDictionary {
  const char* name;
  int id;
};
constexpr NamedDictionary kDictionaries[] = {
    {"DICT_4X4_50", cv::aruco::DICT_4X4_50},       {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
    {"DICT_4X4_250", cv::aruco::DICT_4X4_250},     {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
    {"DICT_5X5_50", cv::aruco::DICT_5X5_50},       {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
    {"DICT_5X5_250", cv::aruco::DICT_5X5_250},     {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
    {"DICT_6X6_50", cv::aruco::DICT_6X6_50},       {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
    {"DICT_6X6_250", cv::aruco::DICT_6X6_250},     {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
    {"DICT_7X7_50", cv::aruco::DICT_7X7_50},       {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
    {"DICT_7X7_250", cv::aruco::DICT_7X7_250},     {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
    {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL},
    {"DICT_APRILTAG_16h5", cv::aruco::DICT_APRILTAG_16h5},
    {"DICT_APRILTAG_25h9", cv::aruco::DICT_APRILTAG_25h9},
    {"DICT_APRILTAG_36h10", cv::aruco::DICT_APRILTAG_36h10},
    {"DICT_APRILTAG_36h11", cv::aruco::DICT_APRILTAG_36h11},
};

// The p-quantile (0..1) of an 8-bit histogram.
int histogramQuantile(const std::array<int, 256>& hist, int total, double p) {
  const int target = static_cast<int>(p * total);
  int acc = 0;
  for (int v = 0; v < 256; ++v) {
    acc += hist[static_cast<std::size_t>(v)];
    if (acc > target) return v;
  }
  return 255;
}

// Half-size of the cornerSubPix window: a bit under half the smallest spacing of neighbouring corners (the
// window must not reach the next corner), between 2 and 11 px.
int subPixelHalfWindow(const std::vector<cv::Point2f>& corners, int cols) {
  double min_d = 1e9;
  for (std::size_t i = 0; i + 1 < corners.size(); ++i) {
    if (static_cast<int>((i + 1) % static_cast<std::size_t>(cols)) == 0) continue;  // row ends
    min_d = std::min(min_d, static_cast<double>(cv::norm(corners[i + 1] - corners[i])));
  }
  return std::clamp(static_cast<int>(0.4 * min_d), 2, 11);
}

}  // namespace

std::string BoardSpec::describe() const {
  char text[160];
  if (pattern == Pattern::kChessboard) {
    std::snprintf(text, sizeof(text), "chessboard %dx%d inner corners, square %.4g m", cols, rows, square_m);
  } else {
    std::snprintf(text, sizeof(text), "charuco %dx%d squares, square %.4g m, marker %.4g m, %s", cols, rows,
                  square_m, marker_m, dictionary.c_str());
  }
  return text;
}

Expected<int> dictionaryId(std::string_view name) {
  for (const auto& d : kDictionaries) {
    if (name == d.name) return d.id;
  }
  return std::unexpected(makeError(Errc::kInvalidArgument, "unknown ArUco dictionary",
                                   "%.*s (e.g. DICT_4X4_1000, DICT_5X5_100, DICT_APRILTAG_36h11)",
                                   static_cast<int>(name.size()), name.data()));
}

Expected<BoardDetector> BoardDetector::create(const BoardSpec& spec, const DetectorOptions& options) {
  const int min_size = spec.pattern == Pattern::kChessboard ? 2 : 3;
  if (spec.cols < min_size || spec.rows < min_size) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "board too small",
                                     "%dx%d (at least %dx%d)", spec.cols, spec.rows, min_size, min_size));
  }
  if (!(spec.square_m > 0) || !std::isfinite(spec.square_m)) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "square size must be positive", "%g m", spec.square_m));
  }
  BoardDetector detector(spec, options);
  if (spec.pattern == Pattern::kCharuco) {
    if (!(spec.marker_m > 0) || !(spec.marker_m < spec.square_m)) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "marker size must be positive and below the square",
                                       "marker %g m, square %g m", spec.marker_m, spec.square_m));
    }
    auto id = dictionaryId(spec.dictionary);
    if (!id) return std::unexpected(id.error());
    detector.dictionary_ = cv::aruco::getPredefinedDictionary(*id);
    const int markers = (spec.cols * spec.rows) / 2;
    if (markers > detector.dictionary_->bytesList.rows) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "dictionary too small for the board",
                                       "%d markers needed, %s has %d", markers, spec.dictionary.c_str(),
                                       detector.dictionary_->bytesList.rows));
    }
    detector.charuco_ = cv::aruco::CharucoBoard::create(spec.cols, spec.rows, static_cast<float>(spec.square_m),
                                                        static_cast<float>(spec.marker_m), detector.dictionary_);
    detector.parameters_ = cv::aruco::DetectorParameters::create();
    detector.parameters_->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;  // ChArUco refines corners
  }
  return detector;
}

double estimateEdgeWidthPx(const cv::Mat& gray, const cv::Rect& roi_in) {
  const cv::Rect roi = roi_in & cv::Rect(0, 0, gray.cols, gray.rows);
  if (roi.width < 8 || roi.height < 8) return 0;
  const cv::Mat patch = gray(roi);
  std::array<int, 256> hist{};
  for (int y = 0; y < patch.rows; ++y) {
    const auto* row = patch.ptr<std::uint8_t>(y);
    for (int x = 0; x < patch.cols; ++x) ++hist[row[x]];
  }
  const int total = patch.rows * patch.cols;
  const double contrast = histogramQuantile(hist, total, 0.95) - histogramQuantile(hist, total, 0.05);
  cv::Mat gx, gy, mag;
  // Scharr's kernel gives 32x the per-pixel slope of a linear ramp.
  cv::Scharr(patch, gx, CV_32F, 1, 0, 1.0 / 32);
  cv::Scharr(patch, gy, CV_32F, 0, 1, 1.0 / 32);
  cv::magnitude(gx, gy, mag);
  std::vector<float> values(mag.begin<float>(), mag.end<float>());
  const auto k = static_cast<std::ptrdiff_t>(0.99 * static_cast<double>(values.size()));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  const double g = values[static_cast<std::size_t>(k)];
  if (!(g > 1e-3)) return 1e9;  // no edges at all: as blurred as it gets
  // A ramp of slope contrast / w spans the 10-90 % rise in 0.8 w.
  return 0.8 * contrast / g;
}

Detection BoardDetector::detect(const cv::Mat& gray) const {
  Detection d;
  const int expected = spec_.cornerCount();
  if (spec_.pattern == Pattern::kChessboard) {
    std::vector<cv::Point2f> corners;
    const bool found = cv::findChessboardCorners(gray, cv::Size(spec_.cols, spec_.rows), corners,
                                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
    if (!found || static_cast<int>(corners.size()) != expected) {
      d.reason = "board not found (or only partly in view)";
      return d;
    }
    const int half = subPixelHalfWindow(corners, spec_.cols);
    cv::cornerSubPix(gray, corners, cv::Size(half, half), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 50, 0.001));
    d.image = std::move(corners);
    for (int r = 0; r < spec_.rows; ++r) {
      for (int c = 0; c < spec_.cols; ++c) {
        d.object.emplace_back(static_cast<float>(c * spec_.square_m), static_cast<float>(r * spec_.square_m), 0.0F);
      }
    }
  } else {
    std::vector<std::vector<cv::Point2f>> marker_corners, rejected;
    std::vector<int> marker_ids;
    cv::aruco::detectMarkers(gray, dictionary_, marker_corners, marker_ids, parameters_, rejected);
    if (marker_ids.empty()) {
      d.reason = "board not found (no markers)";
      return d;
    }
    cv::aruco::refineDetectedMarkers(gray, charuco_, marker_corners, marker_ids, rejected);
    std::vector<cv::Point2f> corners;
    std::vector<int> ids;
    cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray, charuco_, corners, ids);
    const int n = static_cast<int>(ids.size());
    if (n < std::max(4, static_cast<int>(std::ceil(options_.min_corner_fraction * expected)))) {
      char text[96];
      std::snprintf(text, sizeof(text), "partial board (%d of %d corners)", n, expected);
      d.reason = text;
      d.image = std::move(corners);
      d.ids = std::move(ids);
      return d;
    }
    for (int id : ids) {
      const cv::Point3f& p = charuco_->chessboardCorners[static_cast<std::size_t>(id)];
      d.object.push_back(p);
    }
    d.image = std::move(corners);
    d.ids = std::move(ids);
  }
  d.edge_width_px = estimateEdgeWidthPx(gray, cv::boundingRect(d.image));
  if (d.edge_width_px > options_.max_edge_width_px) {
    char text[96];
    std::snprintf(text, sizeof(text), "blurred (edge width %.1f px > %.1f)", d.edge_width_px,
                  options_.max_edge_width_px);
    d.reason = text;
    return d;
  }
  d.usable = true;
  return d;
}

}  // namespace fovea::fw::calib
