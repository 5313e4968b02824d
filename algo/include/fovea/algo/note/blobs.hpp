// Connected components of a binary mask, by runs and union-find, into a fixed-capacity blob table.
#pragma once

#include <cstdint>
#include <cstring>
#include <limits>

#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/core/image_view.hpp"

namespace fovea::note {

/// A horizontal run of set mask pixels [x0, x1) on row y, a node of the union-find forest, and a link in its
/// blob's run list.
struct MaskRun {
  std::int32_t y = 0;
  std::int32_t x0 = 0;
  std::int32_t x1 = 0;
  std::int32_t parent = 0;  ///< union-find parent (a run index); a root is its own parent
  std::int32_t next = -1;   ///< the next run of the same blob, -1 at the end
};

/// One 8-connected component of the mask, in mask pixels: area, bounding box, first and second moments,
/// and its runs (a list through MaskRun::next, in row order).
struct Blob {
  std::int32_t area_px = 0;
  std::int32_t x_min = 0, y_min = 0, x_max = 0, y_max = 0;  ///< inclusive bounds
  double sum_x = 0, sum_y = 0, sum_xx = 0, sum_xy = 0, sum_yy = 0;  ///< over pixel centres
  std::int32_t first_run = -1;
  std::int32_t last_run = -1;
  bool touches_border = false;

  [[nodiscard]] int width() const { return x_max - x_min + 1; }
  [[nodiscard]] int height() const { return y_max - y_min + 1; }
  [[nodiscard]] double centroidX() const { return sum_x / area_px; }
  [[nodiscard]] double centroidY() const { return sum_y / area_px; }
};

/// Counters of one labelling pass.
struct BlobStats {
  std::int32_t runs = 0;
  std::int32_t components = 0;       ///< all components, of any size
  std::int32_t too_small = 0;        ///< components under the minimum area (never enter the table)
  std::int32_t dropped_full = 0;     ///< components large enough that did not fit in the table
  std::int32_t dropped_runs = 0;     ///< runs lost because the run buffer was full (cannot happen at its worst-case size)
};

/// Labels 8-connected components of a binary mask. Everything is sized in the constructor from the largest mask
/// and the blob capacity; label() allocates nothing.
class BlobLabeler {
 public:
  BlobLabeler() = default;
  /// `max_width` x `max_height` is the largest mask; the run buffer holds the worst case (every other pixel set:
  /// ceil(width / 2) runs per row), so no frame can overflow it.
  BlobLabeler(int max_width, int max_height, std::size_t blob_capacity)
      : runs_(static_cast<std::size_t>((max_width + 1) / 2) * static_cast<std::size_t>(max_height)),
        row_start_(static_cast<std::size_t>(max_height) + 1),
        root_area_(runs_.capacity()),
        root_blob_(runs_.capacity()),
        blobs_(blob_capacity) {
    for (std::size_t i = 0; i < row_start_.capacity(); ++i) row_start_.push_back(0);
    for (std::size_t i = 0; i < runs_.capacity(); ++i) {
      root_area_.push_back(0);
      root_blob_.push_back(-1);
    }
  }

  /// Labels `mask` (non-zero = set); components of fewer than `min_area_px` pixels are counted, not stored.
  BlobStats label(GrayView mask, std::int32_t min_area_px) {
    BlobStats stats;
    runs_.clear();
    runs_.resetDropped();
    blobs_.clear();
    blobs_.resetDropped();
    const int w = mask.width(), h = mask.height();
    FOVEA_ASSERT(static_cast<std::size_t>(h) + 1 <= row_start_.size(), "mask taller than the labeller");
    for (int y = 0; y < h; ++y) {
      row_start_[y] = static_cast<std::int32_t>(runs_.size());
      const std::uint8_t* row = mask.row(y);
      int x = 0;
      while (x < w) {
        // Skip eight clear bytes at a time: most of a frame is background.
        while (x + 8 <= w) {
          std::uint64_t word;
          std::memcpy(&word, row + x, sizeof(word));
          if (word != 0) break;
          x += 8;
        }
        while (x < w && row[x] == 0) ++x;
        if (x >= w) break;
        const int x0 = x;
        while (x < w && row[x] != 0) ++x;
        const auto index = static_cast<std::int32_t>(runs_.size());
        runs_.push_back(MaskRun{y, x0, x, index, -1});
      }
      // Union with the previous row's runs that touch (8-connectivity: overlap after widening by one pixel).
      if (y > 0) {
        std::int32_t p = row_start_[y - 1];
        const std::int32_t p_end = row_start_[y];
        for (std::int32_t c = row_start_[y]; c < static_cast<std::int32_t>(runs_.size()); ++c) {
          while (p < p_end && runs_[p].x1 < runs_[c].x0) ++p;  // previous run ends left of c's reach
          for (std::int32_t q = p; q < p_end && runs_[q].x0 <= runs_[c].x1; ++q) unite(q, c);
        }
      }
    }
    row_start_[h] = static_cast<std::int32_t>(runs_.size());
    stats.runs = static_cast<std::int32_t>(runs_.size());
    stats.dropped_runs = static_cast<std::int32_t>(runs_.dropped());

    const auto n = static_cast<std::int32_t>(runs_.size());
    for (std::int32_t i = 0; i < n; ++i) {
      root_area_[i] = 0;
      root_blob_[i] = -1;
    }
    for (std::int32_t i = 0; i < n; ++i) {
      const std::int32_t r = find(i);
      root_area_[r] += runs_[i].x1 - runs_[i].x0;
    }
    for (std::int32_t i = 0; i < n; ++i) {
      if (runs_[i].parent != i) continue;
      ++stats.components;
      if (root_area_[i] < min_area_px) ++stats.too_small;
    }
    constexpr std::int32_t kDropped = -2;
    for (std::int32_t i = 0; i < n; ++i) {
      const std::int32_t r = runs_[i].parent;  // find() above compressed every path to its root
      if (root_area_[r] < min_area_px) continue;
      std::int32_t b = root_blob_[r];
      if (b == kDropped) continue;
      if (b == -1) {
        Blob* blob = blobs_.emplace_back();
        if (blob == nullptr) {
          root_blob_[r] = kDropped;
          ++stats.dropped_full;
          continue;
        }
        b = static_cast<std::int32_t>(blobs_.size()) - 1;
        root_blob_[r] = b;
        blob->x_min = runs_[i].x0;
        blob->x_max = runs_[i].x1 - 1;
        blob->y_min = blob->y_max = runs_[i].y;
        blob->first_run = i;
      } else {
        runs_[blobs_[b].last_run].next = i;
      }
      Blob& blob = blobs_[b];
      const MaskRun& run = runs_[i];
      blob.last_run = i;
      const double len = run.x1 - run.x0;
      // Closed forms over x = x0 .. x1 - 1 on one row: sum x, sum x^2.
      const double sx = 0.5 * len * (run.x0 + run.x1 - 1);
      const double a = run.x0, e = run.x1 - 1;
      const double sxx = (e * (e + 1) * (2 * e + 1) - (a - 1) * a * (2 * a - 1)) / 6.0;
      blob.area_px += run.x1 - run.x0;
      blob.sum_x += sx;
      blob.sum_y += len * run.y;
      blob.sum_xx += sxx;
      blob.sum_xy += sx * run.y;
      blob.sum_yy += len * run.y * run.y;
      blob.x_min = std::min(blob.x_min, run.x0);
      blob.x_max = std::max(blob.x_max, run.x1 - 1);
      blob.y_max = run.y;
      if (run.x0 == 0 || run.x1 == w || run.y == 0 || run.y == h - 1) blob.touches_border = true;
    }
    return stats;
  }

  [[nodiscard]] FixedVector<Blob>& blobs() { return blobs_; }
  [[nodiscard]] const FixedVector<Blob>& blobs() const { return blobs_; }
  [[nodiscard]] const MaskRun& run(std::int32_t index) const { return runs_[index]; }
  /// Index in blobs() of the blob holding mask pixel (x, y) of the last label() call; -1 when the pixel is
  /// clear or its component is not in the table (too small, dropped).
  [[nodiscard]] std::int32_t blobAt(int x, int y) const {
    if (y < 0 || y + 1 >= static_cast<int>(row_start_.size())) return -1;
    for (std::int32_t i = row_start_[y]; i < row_start_[y + 1]; ++i) {
      if (runs_[i].x0 > x) break;
      if (x < runs_[i].x1) {
        const std::int32_t b = root_blob_[runs_[i].parent];  // label() left every run pointing at its root
        return b >= 0 ? b : -1;
      }
    }
    return -1;
  }
  [[nodiscard]] std::size_t blobCapacity() const { return blobs_.capacity(); }

 private:
  std::int32_t find(std::int32_t i) {
    std::int32_t root = i;
    while (runs_[root].parent != root) root = runs_[root].parent;
    while (runs_[i].parent != root) {  // path compression
      const std::int32_t next = runs_[i].parent;
      runs_[i].parent = root;
      i = next;
    }
    return root;
  }
  void unite(std::int32_t a, std::int32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (a < b) {
      runs_[b].parent = a;  // the older run becomes the root, so roots come first in scan order
    } else {
      runs_[a].parent = b;
    }
  }

  FixedVector<MaskRun> runs_;
  FixedVector<std::int32_t> row_start_;
  FixedVector<std::int32_t> root_area_;
  FixedVector<std::int32_t> root_blob_;
  FixedVector<Blob> blobs_;
};

}  // namespace fovea::note
