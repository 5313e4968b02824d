// Where in the image a calibration had corners: a grid of counts, the empty edges, and warnings for users.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/core/types.hpp>
#include <vector>

namespace fovea::calib {

/// The grid and the edge bands of a coverage measurement.
struct CoverageConfig {
  int cols = 8;              ///< grid cells across
  int rows = 6;              ///< grid cells down (8 x 6 keeps cells near-square at 4:3 and 16:9)
  double edge_band = 0.12;   ///< an edge band is this fraction of the width (left/right) or height (top/bottom)
  double min_covered = 0.6;  ///< warn when fewer of the cells than this have a corner

  friend bool operator==(const CoverageConfig&, const CoverageConfig&) = default;
};

/// Edges of the image, in the order of CoverageReport::edge_corners.
enum Edge { kLeft = 0, kRight = 1, kTop = 2, kBottom = 3 };

/// Corner counts per cell and per edge band, and what is wrong with them.
struct CoverageReport {
  int cols = 0, rows = 0;
  std::vector<int> counts;              ///< row-major, cols * rows
  double covered_fraction = 0;          ///< cells with at least one corner
  std::array<int, 4> edge_corners{};    ///< corners inside each edge band (left, right, top, bottom)
  int empty_corner_cells = 0;           ///< of the 4 grid cells at the image corners, how many have no corner
  std::vector<const char*> warnings;    ///< static sentences, empty when coverage is good

  [[nodiscard]] int count(int col, int row) const { return counts[static_cast<std::size_t>(row * cols + col)]; }
};

/// Counts the corners of `views` (pixels) over a `config` grid of a `width_px` x `height_px` image. Empty edge
/// bands are the usual cause of bad distortion estimates: the polynomial is then extrapolated where the
/// image has content (Zhang 2000 and OpenCV's calibration tutorial both ask for views near the edges).
inline CoverageReport measureCoverage(const std::vector<std::vector<cv::Point2f>>& views, int width_px,
                                      int height_px, const CoverageConfig& config = {}) {
  CoverageReport r;
  r.cols = std::max(1, config.cols);
  r.rows = std::max(1, config.rows);
  r.counts.assign(static_cast<std::size_t>(r.cols * r.rows), 0);
  const double band_x = config.edge_band * width_px, band_y = config.edge_band * height_px;
  for (const auto& view : views) {
    for (const cv::Point2f& p : view) {
      if (!(p.x >= 0 && p.y >= 0 && p.x < width_px && p.y < height_px)) continue;
      const int c = std::min(r.cols - 1, static_cast<int>(p.x * r.cols / width_px));
      const int row = std::min(r.rows - 1, static_cast<int>(p.y * r.rows / height_px));
      ++r.counts[static_cast<std::size_t>(row * r.cols + c)];
      if (p.x < band_x) ++r.edge_corners[kLeft];
      if (p.x >= width_px - band_x) ++r.edge_corners[kRight];
      if (p.y < band_y) ++r.edge_corners[kTop];
      if (p.y >= height_px - band_y) ++r.edge_corners[kBottom];
    }
  }
  const auto covered = std::count_if(r.counts.begin(), r.counts.end(), [](int n) { return n > 0; });
  r.covered_fraction = static_cast<double>(covered) / static_cast<double>(r.counts.size());
  for (auto [c, row] : {std::pair{0, 0}, std::pair{r.cols - 1, 0}, std::pair{0, r.rows - 1},
                        std::pair{r.cols - 1, r.rows - 1}}) {
    if (r.count(c, row) == 0) ++r.empty_corner_cells;
  }
  if (r.edge_corners[kLeft] == 0) r.warnings.push_back("no corners near the left edge: distortion there is a guess");
  if (r.edge_corners[kRight] == 0) {
    r.warnings.push_back("no corners near the right edge: distortion there is a guess");
  }
  if (r.edge_corners[kTop] == 0) r.warnings.push_back("no corners near the top edge: distortion there is a guess");
  if (r.edge_corners[kBottom] == 0) {
    r.warnings.push_back("no corners near the bottom edge: distortion there is a guess");
  }
  if (r.empty_corner_cells > 0) {
    r.warnings.push_back("some image corners have no board corners: hold the board into each corner");
  }
  if (r.covered_fraction < config.min_covered) {
    r.warnings.push_back("less than the wanted share of the image has corners: move the board around more");
  }
  return r;
}

}  // namespace fovea::calib
