// The streaming SfM front-end: an image pyramid in buffers taken once, grid-spread Shi-Tomasi corners and
// pyramidal Lucas-Kanade (KLT) tracking between consecutive frames. Everything is bounded per frame (cells,
// window size, levels, iterations) and allocates nothing after Pyramid::create().
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"

namespace fovea::sfm::stream {

inline constexpr int kMaxPyramidLevels = 5;
inline constexpr int kMaxKltRadius = 7;  ///< window (2r+1)^2 <= 15x15, held on the stack

/// A gray pyramid: level 0 is a copy of the frame, level l+1 the 2x2 mean of level l. Pixel i of level l+1 covers
/// pixels 2i and 2i+1 of level l, so its centre is at 2i + 0.5 in level-l coordinates.
class Pyramid {
 public:
  Pyramid() = default;

  [[nodiscard]] static Expected<Pyramid> create(int width_px, int height_px, int levels) {
    if (width_px < 16 || height_px < 16 || levels < 1 || levels > kMaxPyramidLevels) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "pyramid size out of range", "%dx%d, %d levels",
                                       width_px, height_px, levels));
    }
    Pyramid p;
    p.levels_ = levels;
    std::size_t total = 0;
    int w = width_px, h = height_px;
    for (int l = 0; l < levels; ++l) {
      p.width_[static_cast<std::size_t>(l)] = w;
      p.height_[static_cast<std::size_t>(l)] = h;
      p.offset_[static_cast<std::size_t>(l)] = total;
      total += static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
      w /= 2;
      h /= 2;
      if (w < 8 || h < 8) {
        return std::unexpected(makeError(Errc::kInvalidArgument, "too many pyramid levels for the image",
                                         "%dx%d, %d levels", width_px, height_px, levels));
      }
    }
    p.pixels_.assign(total, 0);
    return p;
  }

  /// Copies `image` (its size must be the pyramid's) and builds the coarser levels.
  [[nodiscard]] Status build(GrayView image) {
    if (image.width() != width_[0] || image.height() != height_[0]) {
      return std::unexpected(makeError(Errc::kBadInput, "frame size differs from the pyramid's", "%dx%d, expected %dx%d",
                                       image.width(), image.height(), width_[0], height_[0]));
    }
    for (int y = 0; y < height_[0]; ++y) {
      std::memcpy(levelData(0) + static_cast<std::ptrdiff_t>(y) * width_[0], image.row(y),
                  static_cast<std::size_t>(width_[0]));
    }
    for (int l = 1; l < levels_; ++l) {
      const std::uint8_t* src = levelData(l - 1);
      std::uint8_t* dst = levelData(l);
      const int sw = width(l - 1), w = width(l), h = height(l);
      for (int y = 0; y < h; ++y) {
        const std::uint8_t* r0 = src + static_cast<std::ptrdiff_t>(2 * y) * sw;
        const std::uint8_t* r1 = r0 + sw;
        std::uint8_t* d = dst + static_cast<std::ptrdiff_t>(y) * w;
        for (int x = 0; x < w; ++x) {
          d[x] = static_cast<std::uint8_t>((r0[2 * x] + r0[2 * x + 1] + r1[2 * x] + r1[2 * x + 1] + 2) >> 2);
        }
      }
    }
    return {};
  }

  /// Copies `other`, a pyramid of the same size and levels, into this one's buffer (no allocation).
  [[nodiscard]] Status copyFrom(const Pyramid& other) {
    if (other.levels_ != levels_ || other.width_ != width_ || other.height_ != height_) {
      return fail(Errc::kInvalidArgument, "pyramid copy between different sizes");
    }
    std::copy(other.pixels_.begin(), other.pixels_.end(), pixels_.begin());
    return {};
  }

  [[nodiscard]] int levels() const { return levels_; }
  [[nodiscard]] int width(int l) const { return width_[static_cast<std::size_t>(l)]; }
  [[nodiscard]] int height(int l) const { return height_[static_cast<std::size_t>(l)]; }
  [[nodiscard]] const std::uint8_t* levelData(int l) const { return pixels_.data() + offset_[static_cast<std::size_t>(l)]; }
  [[nodiscard]] std::uint8_t at(int l, int x, int y) const {
    return levelData(l)[static_cast<std::ptrdiff_t>(y) * width(l) + x];
  }
  [[nodiscard]] std::size_t bytes() const { return pixels_.size(); }
  /// What create(width_px, height_px, levels) takes (0 when it would refuse).
  [[nodiscard]] static std::size_t bytesFor(int width_px, int height_px, int levels) {
    std::size_t total = 0;
    for (int l = 0, w = width_px, h = height_px; l < levels; ++l, w /= 2, h /= 2) {
      total += static_cast<std::size_t>(std::max(0, w)) * static_cast<std::size_t>(std::max(0, h));
    }
    return total;
  }

  /// Bilinear sample of level l at (x, y); the caller keeps (x, y) inside [0, w-1) x [0, h-1).
  [[nodiscard]] float sample(int l, float x, float y) const {
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const float ax = x - static_cast<float>(x0), ay = y - static_cast<float>(y0);
    const int w = width(l);
    const std::uint8_t* p = levelData(l) + static_cast<std::ptrdiff_t>(y0) * w + x0;
    const float top = static_cast<float>(p[0]) + ax * (static_cast<float>(p[1]) - static_cast<float>(p[0]));
    const float bottom = static_cast<float>(p[w]) + ax * (static_cast<float>(p[w + 1]) - static_cast<float>(p[w]));
    return top + ay * (bottom - top);
  }

 private:
  std::uint8_t* levelData(int l) { return pixels_.data() + offset_[static_cast<std::size_t>(l)]; }

  std::vector<std::uint8_t> pixels_;
  std::array<int, kMaxPyramidLevels> width_{}, height_{};
  std::array<std::size_t, kMaxPyramidLevels> offset_{};
  int levels_ = 0;
};

struct CornerOptions {
  int grid_cols = 20;             ///< cells across; at most one new corner per free cell and frame
  int grid_rows = 15;
  int border_px = 12;             ///< no corners nearer the image edge (the KLT window must fit)
  float min_eigen = 200.0f;       ///< smallest eigenvalue of the 5x5 structure tensor, (gray levels/px)^2 summed
  int step_px = 2;                ///< candidate lattice inside a cell
};

/// Smallest eigenvalue of the structure tensor over a 5x5 window at (x, y) of level 0 (central differences).
inline float shiTomasiScore(const Pyramid& pyr, int x, int y) {
  float gxx = 0, gxy = 0, gyy = 0;
  const int w = pyr.width(0);
  const std::uint8_t* base = pyr.levelData(0);
  for (int dy = -2; dy <= 2; ++dy) {
    const std::uint8_t* r = base + static_cast<std::ptrdiff_t>(y + dy) * w + x;
    for (int dx = -2; dx <= 2; ++dx) {
      const float ix = 0.5f * (static_cast<float>(r[dx + 1]) - static_cast<float>(r[dx - 1]));
      const float iy = 0.5f * (static_cast<float>(r[dx + w]) - static_cast<float>(r[dx - w]));
      gxx += ix * ix;
      gxy += ix * iy;
      gyy += iy * iy;
    }
  }
  const float tr = 0.5f * (gxx + gyy);
  const float d = std::sqrt(std::max(0.0f, 0.25f * (gxx - gyy) * (gxx - gyy) + gxy * gxy));
  return tr - d;
}

/// One corner per cell that `occupied` (grid_cols x grid_rows, row-major) marks free, the best-scoring above
/// min_eigen, written to `out` up to its size. Returns how many were written. Bounded: cells x (cell/step)^2
/// candidates x 25 pixels.
inline int detectCorners(const Pyramid& pyr, const CornerOptions& o, std::span<const std::uint8_t> occupied,
                         std::span<Eigen::Vector2f> out) {
  const int w = pyr.width(0), h = pyr.height(0);
  const int cell_w = (w + o.grid_cols - 1) / o.grid_cols;
  const int cell_h = (h + o.grid_rows - 1) / o.grid_rows;
  const int border = std::max(o.border_px, 3);
  int n = 0;
  for (int cy = 0; cy < o.grid_rows; ++cy) {
    for (int cx = 0; cx < o.grid_cols; ++cx) {
      if (n >= static_cast<int>(out.size())) return n;
      if (occupied[static_cast<std::size_t>(cy * o.grid_cols + cx)]) continue;
      const int x0 = std::max(border, cx * cell_w), x1 = std::min(w - border, (cx + 1) * cell_w);
      const int y0 = std::max(border, cy * cell_h), y1 = std::min(h - border, (cy + 1) * cell_h);
      float best = o.min_eigen;
      int bx = -1, by = -1;
      for (int y = y0; y < y1; y += o.step_px) {
        for (int x = x0; x < x1; x += o.step_px) {
          const float s = shiTomasiScore(pyr, x, y);
          if (s > best) {
            best = s;
            bx = x;
            by = y;
          }
        }
      }
      if (bx >= 0) out[static_cast<std::size_t>(n++)] = Eigen::Vector2f(static_cast<float>(bx), static_cast<float>(by));
    }
  }
  return n;
}

struct KltOptions {
  int window_radius = 5;           ///< window (2r+1)^2
  int max_iterations = 12;         ///< per level
  float epsilon_px = 0.02f;        ///< stop when the update is shorter
  float min_eigen = 1e-4f;         ///< of the window's gradient matrix / window pixels (a flat patch fails)
  float max_mean_residual = 14.0f; ///< mean |template - image| after convergence, gray levels (occlusion, blank)
  /// A coarse level whose patch is flat (under min_eigen) passes its estimate down instead of failing the
  /// point, as Bouguet's pyramidal LK does: blurred floor texture averages out at the coarse levels. Only
  /// level 0 decides. More points survive fast motion, some of them wrong: the streaming mapper pairs it with a
  /// forward-backward check (StreamOptions::klt_fb_px).
  bool skip_flat_coarse_levels = false;
};

/// Tracks one point from `prev` to `cur` (Bouguet's pyramidal Lucas-Kanade, inverse compositional: the template's
/// gradients are fixed per level). `pos` holds the initial guess in level-0 pixels and receives the result.
/// False when the point leaves the image, the patch is flat (at any level, or at level 0 alone with
/// skip_flat_coarse_levels) or the final residual is too large.
inline bool trackPoint(const Pyramid& prev, const Pyramid& cur, const Eigen::Vector2f& p_prev, Eigen::Vector2f& pos,
                       const KltOptions& o) {
  const int r = std::clamp(o.window_radius, 1, kMaxKltRadius);
  const int side = 2 * r + 1;
  std::array<float, (2 * kMaxKltRadius + 1) * (2 * kMaxKltRadius + 1)> tpl{}, gx{}, gy{};
  const int top = prev.levels() - 1;
  // Level coordinates: x_l = (x_{l-1} - 0.5) / 2.
  auto toLevel = [](float v, int l) {
    for (int i = 0; i < l; ++i) v = (v - 0.5f) * 0.5f;
    return v;
  };
  float qx = toLevel(pos.x(), top), qy = toLevel(pos.y(), top);
  float mean_residual = 0;
  for (int l = top; l >= 0; --l) {
    const float px = toLevel(p_prev.x(), l), py = toLevel(p_prev.y(), l);
    const float lw = static_cast<float>(prev.width(l)), lh = static_cast<float>(prev.height(l));
    const float lim = static_cast<float>(r + 2);
    if (px < lim || py < lim || px > lw - lim || py > lh - lim) {
      // The template does not fit at this level: skip to a finer one (only the coarsest levels, near the edge).
      if (l == 0) return false;
      qx = 2 * qx + 0.5f;
      qy = 2 * qy + 0.5f;
      continue;
    }
    float gxx = 0, gxy = 0, gyy = 0;
    for (int j = 0; j < side; ++j) {
      for (int i = 0; i < side; ++i) {
        const float x = px + static_cast<float>(i - r), y = py + static_cast<float>(j - r);
        const std::size_t k = static_cast<std::size_t>(j * side + i);
        tpl[k] = prev.sample(l, x, y);
        gx[k] = 0.5f * (prev.sample(l, x + 1, y) - prev.sample(l, x - 1, y));
        gy[k] = 0.5f * (prev.sample(l, x, y + 1) - prev.sample(l, x, y - 1));
        gxx += gx[k] * gx[k];
        gxy += gx[k] * gy[k];
        gyy += gy[k] * gy[k];
      }
    }
    const float det = gxx * gyy - gxy * gxy;
    const float area = static_cast<float>(side * side);
    const float min_eig = 0.5f * (gxx + gyy) - std::sqrt(std::max(0.0f, 0.25f * (gxx - gyy) * (gxx - gyy) + gxy * gxy));
    if (!(min_eig / area > o.min_eigen * 255.0f * 255.0f) || det <= 0) {
      if (l == 0 || !o.skip_flat_coarse_levels) return false;
      qx = 2 * qx + 0.5f;
      qy = 2 * qy + 0.5f;
      continue;
    }
    for (int it = 0; it < o.max_iterations; ++it) {
      // Written so that a NaN position fails too (it would otherwise pass and be cast to int).
      if (!(qx >= lim && qy >= lim && qx <= lw - lim && qy <= lh - lim)) return false;
      float bx = 0, by = 0, abs_sum = 0;
      for (int j = 0; j < side; ++j) {
        for (int i = 0; i < side; ++i) {
          const std::size_t k = static_cast<std::size_t>(j * side + i);
          const float e = tpl[k] - cur.sample(l, qx + static_cast<float>(i - r), qy + static_cast<float>(j - r));
          bx += e * gx[k];
          by += e * gy[k];
          abs_sum += std::abs(e);
        }
      }
      mean_residual = abs_sum / area;
      const float dx = (gyy * bx - gxy * by) / det;
      const float dy = (gxx * by - gxy * bx) / det;
      qx += dx;
      qy += dy;
      if (dx * dx + dy * dy < o.epsilon_px * o.epsilon_px) break;
    }
    if (l > 0) {
      qx = 2 * qx + 0.5f;
      qy = 2 * qy + 0.5f;
    }
  }
  if (!std::isfinite(qx) || !std::isfinite(qy) || !(mean_residual <= o.max_mean_residual)) return false;
  pos = Eigen::Vector2f(qx, qy);
  return true;
}

}  // namespace fovea::sfm::stream
