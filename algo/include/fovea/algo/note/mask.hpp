// The binary colour mask of the Note pipeline: threshold (optionally at half resolution), majority filter, morphology, exclusion regions.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/core/image_view.hpp"
#include "fovea/algo/note/hsv_threshold.hpp"

namespace fovea::note {

/// A region of the frame the pipeline ignores (the robot's own bumper at the bottom of the frame, the seed's
/// black rectangle): a convex or concave polygon of up to kMaxVertices vertices in full-resolution pixel
/// coordinates (pixel centres at integers). A rectangle is a polygon of four vertices (see rectangleRegion).
struct ExclusionRegion {
  static constexpr int kMaxVertices = 16;  // a bumper outline with rounded corners needs about a dozen
  std::array<float, 2 * kMaxVertices> xy{};  ///< x0, y0, x1, y1, ...
  int vertex_count = 0;

  friend bool operator==(const ExclusionRegion&, const ExclusionRegion&) = default;
};

/// The rectangle x in [x, x + width), y in [y, y + height) in pixels, as an exclusion polygon.
inline ExclusionRegion rectangleRegion(float x, float y, float width, float height) {
  ExclusionRegion r;
  // Edges half a pixel outside the covered pixel centres, so exactly the pixels of the rectangle are inside.
  const float x0 = x - 0.5F, y0 = y - 0.5F, x1 = x + width - 0.5F, y1 = y + height - 0.5F;
  r.xy = {x0, y0, x1, y0, x1, y1, x0, y1};
  r.vertex_count = 4;
  return r;
}

/// True when the point lies inside the polygon (even-odd rule: crossings of a ray toward +x).
inline bool insidePolygon(const ExclusionRegion& poly, float px, float py) {
  bool inside = false;
  for (int i = 0, j = poly.vertex_count - 1; i < poly.vertex_count; j = i++) {
    const float xi = poly.xy[2 * i], yi = poly.xy[2 * i + 1];
    const float xj = poly.xy[2 * j], yj = poly.xy[2 * j + 1];
    if ((yi > py) != (yj > py)) {
      const float x_cross = xj + (py - yj) * (xi - xj) / (yi - yj);
      if (px < x_cross) inside = !inside;
    }
  }
  return inside;
}

/// kInvalidConfig for a region with fewer than three or more than kMaxVertices vertices or non-finite ones.
[[nodiscard]] inline Status validate(const ExclusionRegion& r) {
  if (r.vertex_count < 3 || r.vertex_count > ExclusionRegion::kMaxVertices) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "an exclusion polygon needs 3 to 16 vertices",
                                     "%d vertices", r.vertex_count));
  }
  for (int i = 0; i < 2 * r.vertex_count; ++i) {
    if (!(r.xy[i] > -1e6F && r.xy[i] < 1e6F)) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "exclusion polygon vertex is not finite",
                                       "coordinate %d", i));
    }
  }
  return {};
}

/// Fills `keep` (mask resolution: one byte per mask pixel, 0xFF = used, 0 = excluded) from exclusion regions
/// in full-resolution coordinates. A mask pixel at scale `downsample` covers full-resolution pixels
/// [downsample * x, downsample * x + downsample); it is excluded when the centre of that block is inside a region.
inline void rasterizeKeep(std::span<const ExclusionRegion> regions, int downsample, MutableGrayView keep) {
  for (int y = 0; y < keep.height(); ++y) {
    std::uint8_t* row = keep.row(y);
    const float cy = static_cast<float>(downsample * y) + 0.5F * static_cast<float>(downsample - 1);
    for (int x = 0; x < keep.width(); ++x) {
      const float cx = static_cast<float>(downsample * x) + 0.5F * static_cast<float>(downsample - 1);
      bool excluded = false;
      for (const auto& r : regions) {
        if (insidePolygon(r, cx, cy)) {
          excluded = true;
          break;
        }
      }
      row[x] = excluded ? 0 : 0xFF;
    }
  }
}

/// Thresholds `bgr` into `mask` (0 or 0xFF), at full resolution (downsample 1) or at half resolution
/// (downsample 2: each mask pixel classifies the rounded mean of a 2x2 block, which is both four times less
/// work and the first stage of the blur the seed did with a 21-pixel median). `keep` (same size as the mask,
/// may be empty) clears excluded pixels. The caller checks sizes: mask = floor(bgr / downsample).
inline void thresholdBgr(BgrView bgr, const HsvClassifier& classifier, int downsample, GrayView keep,
                         MutableGrayView mask) {
  FOVEA_ASSERT(downsample == 1 || downsample == 2, "downsample is 1 or 2");
  FOVEA_ASSERT(mask.width() == bgr.width() / downsample && mask.height() == bgr.height() / downsample,
               "mask size must be the image size over downsample");
  const bool use_keep = !keep.empty();
  for (int y = 0; y < mask.height(); ++y) {
    std::uint8_t* out = mask.row(y);
    const std::uint8_t* k = use_keep ? keep.row(y) : nullptr;
    if (downsample == 1) {
      const Bgr8* in = bgr.row(y);
      for (int x = 0; x < mask.width(); ++x) {
        out[x] = classifier.contains(in[x].b, in[x].g, in[x].r) ? 0xFF : 0;
      }
    } else {
      const Bgr8* a = bgr.row(2 * y);
      const Bgr8* b = bgr.row(2 * y + 1);
      for (int x = 0; x < mask.width(); ++x) {
        const Bgr8& p0 = a[2 * x];
        const Bgr8& p1 = a[2 * x + 1];
        const Bgr8& p2 = b[2 * x];
        const Bgr8& p3 = b[2 * x + 1];
        const int bb = (p0.b + p1.b + p2.b + p3.b + 2) >> 2;
        const int gg = (p0.g + p1.g + p2.g + p3.g + 2) >> 2;
        const int rr = (p0.r + p1.r + p2.r + p3.r + 2) >> 2;
        out[x] = classifier.contains(bb, gg, rr) ? 0xFF : 0;
      }
    }
    if (use_keep) {
      for (int x = 0; x < mask.width(); ++x) out[x] &= k[x];
    }
  }
}

/// Binary majority filter: out(x, y) is set when more than half of the in-image pixels of the
/// (2 radius + 1)^2 window around (x, y) are set. It is the median filter of a binary image, computed with
/// running column counts in O(1) per pixel whatever the radius (a median of the colour image followed by a
/// threshold is what the seed did; thresholding first and taking the binary median is the cheap equivalent,
/// measured against it in docs/NOTES.md). `column_counts` holds one entry per column (mask width). With
/// `clear_only` the filter only removes pixels (out = in AND majority): specks and ragged edges go, but a gap
/// narrower than the radius between two blobs stays open, so neighbouring Notes are not welded together.
inline void majorityFilter(GrayView in, int radius, std::span<std::uint16_t> column_counts, MutableGrayView out,
                           bool clear_only = false) {
  const int w = in.width(), h = in.height();
  FOVEA_ASSERT(static_cast<int>(column_counts.size()) >= w, "column count buffer too small");
  FOVEA_ASSERT(out.width() == w && out.height() == h, "majority filter sizes differ");
  FOVEA_ASSERT(in.data() != out.data(), "majority filter cannot run in place");
  std::fill(column_counts.begin(), column_counts.begin() + w, std::uint16_t{0});
  // Prime the column counts with rows [0, radius - 1]; each output row adds row y + radius, drops y - radius - 1.
  for (int y = 0; y < std::min(radius, h); ++y) {
    const std::uint8_t* r = in.row(y);
    for (int x = 0; x < w; ++x) column_counts[x] = static_cast<std::uint16_t>(column_counts[x] + (r[x] & 1));
  }
  for (int y = 0; y < h; ++y) {
    if (y + radius < h) {
      const std::uint8_t* r = in.row(y + radius);
      for (int x = 0; x < w; ++x) column_counts[x] = static_cast<std::uint16_t>(column_counts[x] + (r[x] & 1));
    }
    if (y - radius - 1 >= 0) {
      const std::uint8_t* r = in.row(y - radius - 1);
      for (int x = 0; x < w; ++x) column_counts[x] = static_cast<std::uint16_t>(column_counts[x] - (r[x] & 1));
    }
    const int rows_in = std::min(h - 1, y + radius) - std::max(0, y - radius) + 1;
    std::uint8_t* o = out.row(y);
    const std::uint8_t* self = in.row(y);
    int sum = 0;
    for (int x = 0; x < std::min(radius, w); ++x) sum += column_counts[x];
    for (int x = 0; x < w; ++x) {
      if (x + radius < w) sum += column_counts[x + radius];
      if (x - radius - 1 >= 0) sum -= column_counts[x - radius - 1];
      const int cols_in = std::min(w - 1, x + radius) - std::max(0, x - radius) + 1;
      const bool may_set = !clear_only || (self[x] & 1) != 0;  // clear_only: never sets a pixel that was clear
      o[x] = may_set && 2 * sum > rows_in * cols_in ? 0xFF : 0;
    }
  }
}

/// 3x3 erosion (dilate = false) or dilation (dilate = true) of a binary mask; the border rows and columns are
/// replicated (OpenCV's BORDER_REPLICATE), so blobs touching the frame edge neither grow nor shrink there.
/// `out` differs from `in`.
inline void morph3x3(GrayView in, bool dilate, MutableGrayView out) {
  const int w = in.width(), h = in.height();
  FOVEA_ASSERT(in.data() != out.data(), "morphology cannot run in place");
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* rows[3] = {in.row(y > 0 ? y - 1 : y), in.row(y), in.row(y + 1 < h ? y + 1 : y)};
    std::uint8_t* o = out.row(y);
    for (int x = 0; x < w; ++x) {
      const int x0 = x > 0 ? x - 1 : x, x2 = x + 1 < w ? x + 1 : x;
      std::uint8_t acc = dilate ? 0 : 0xFF;
      for (const std::uint8_t* r : rows) {
        if (dilate) {
          acc = static_cast<std::uint8_t>(acc | r[x0] | r[x] | r[x2]);
        } else {
          acc = static_cast<std::uint8_t>(acc & r[x0] & r[x] & r[x2]);
        }
      }
      o[x] = acc;
    }
  }
}

}  // namespace fovea::note
