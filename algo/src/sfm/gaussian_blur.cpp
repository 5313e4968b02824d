// fovea's separable Gaussian blur (gaussian_blur.hpp): each output row is blurred down the columns into one
// row (with its reflected ends filled after), then along it, both passes on the kernel's symmetry
// (c[0] x[0] + sum_k c[k] (x[-k] + x[k])).
#include "fovea/algo/sfm/gaussian_blur.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>

#include "fovea/algo/core/assert.hpp"
#include "fovea/algo/core/cpu_features.hpp"

namespace fovea::sfm {
namespace {

// Reflection without repeating the edge: -1 -> 1, n -> n - 2 (repeated for kernels wider than the image).
[[gnu::always_inline]] inline int reflect101(int i, int n) {
  if (n == 1) return 0;
  while (i < 0 || i >= n) i = i < 0 ? -i : 2 * n - 2 - i;
  return i;
}

// Down the columns four pairs of rows a pass, into the row; along the row, R > 0: the radius at compile time,
// every tap in registers (one store per output vector); R == 0: any radius, a tap a pass.
template <int R>
[[gnu::always_inline]] inline void blurRowsRadius(const float* src, float* dst, int w, int h, int y0, int y1,
                                                  const float* c, int r, float* col) {
  float* mid = col + r;  // mid[-r .. w + r)
  // The taps as locals: read through `c` inside the loops, they might alias the rows written (no vectorising).
  std::array<float, R + 1> tap{};
  for (int k = 0; k <= R; ++k) tap[static_cast<std::size_t>(k)] = c[k];
  for (int y = y0; y < y1; ++y) {
    // Down the columns: four pairs of rows a pass (a pass per pair made the accumulator's loads and stores
    // the limit; named pointers, because an array of them is reloaded in the loop and does not vectorise).
    auto row = [&](int i) { return src + static_cast<std::size_t>(reflect101(i, h)) * static_cast<std::size_t>(w); };
    {
      const float* __restrict s0 = row(y);
      float* __restrict m = mid;
      const float c0 = c[0];
      for (int x = 0; x < w; ++x) m[x] = c0 * s0[x];
    }
    int t = 1;
    for (; t + 3 <= r; t += 4) {
      const float* __restrict a0 = row(y - t), * __restrict b0 = row(y + t);
      const float* __restrict a1 = row(y - t - 1), * __restrict b1 = row(y + t + 1);
      const float* __restrict a2 = row(y - t - 2), * __restrict b2 = row(y + t + 2);
      const float* __restrict a3 = row(y - t - 3), * __restrict b3 = row(y + t + 3);
      const float c0 = c[t], c1 = c[t + 1], c2 = c[t + 2], c3 = c[t + 3];
      float* __restrict m = mid;
      for (int x = 0; x < w; ++x) {
        m[x] += c0 * (a0[x] + b0[x]) + c1 * (a1[x] + b1[x]) + c2 * (a2[x] + b2[x]) + c3 * (a3[x] + b3[x]);
      }
    }
    for (; t <= r; ++t) {
      const float* __restrict a0 = row(y - t), * __restrict b0 = row(y + t);
      const float c0 = c[t];
      float* __restrict m = mid;
      for (int x = 0; x < w; ++x) m[x] += c0 * (a0[x] + b0[x]);
    }
    for (int j = 1; j <= r; ++j) {
      mid[-j] = mid[reflect101(-j, w)];
      mid[w - 1 + j] = mid[reflect101(w - 1 + j, w)];
    }
    float* __restrict out = dst + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
    const float* m = mid;
    if constexpr (R > 0) {
      for (int x = 0; x < w; ++x) {
        float acc = tap[0] * m[x];
        for (int k = 1; k <= R; ++k) acc += tap[static_cast<std::size_t>(k)] * (m[x - k] + m[x + k]);
        out[x] = acc;
      }
    } else {
      for (int x = 0; x < w; ++x) out[x] = c[0] * m[x];
      for (int k = 1; k <= r; ++k) {
        const float ck = c[k];
        for (int x = 0; x < w; ++x) out[x] += ck * (m[x - k] + m[x + k]);
      }
    }
  }
}

// The radii the default scale space uses at compile time (sigma 1.6, 3 layers: the base blur 1.25 or 1.52 and
// the steps 1.23, 1.55, 1.95, 2.45, 3.09 make radii 5, 6, 5, 6, 8, 10, 13 at 4 sigma), any other through the
// general loop.
[[gnu::always_inline]] inline void blurRowsBody(const float* src, float* dst, int w, int h, int y0, int y1,
                                                const float* c, int r, float* col) {
  // clang-format off
  switch (r) {
    case 5: return blurRowsRadius<5>(src, dst, w, h, y0, y1, c, r, col);
    case 6: return blurRowsRadius<6>(src, dst, w, h, y0, y1, c, r, col);
    case 8: return blurRowsRadius<8>(src, dst, w, h, y0, y1, c, r, col);
    case 10: return blurRowsRadius<10>(src, dst, w, h, y0, y1, c, r, col);
    case 13: return blurRowsRadius<13>(src, dst, w, h, y0, y1, c, r, col);
    default: return blurRowsRadius<0>(src, dst, w, h, y0, y1, c, r, col);
  }
  // clang-format on
}

void blurRowsBaseline(const float* src, float* dst, int w, int h, int y0, int y1, const float* c, int r, float* col) {
  blurRowsBody(src, dst, w, h, y0, y1, c, r, col);
}
#if defined(__x86_64__) && defined(__GNUC__)
// AVX2 without FMA: the same multiplies and adds as the baseline, so the same bits on any x86-64.
__attribute__((target("avx2"))) void blurRowsAvx2(const float* src, float* dst, int w, int h, int y0, int y1,
                                                  const float* c, int r, float* col) {
  blurRowsBody(src, dst, w, h, y0, y1, c, r, col);
}
#endif

}  // namespace

int gaussianHalfKernel(double sigma, std::array<float, kGaussianMaxRadius + 1>& taps) {
  FOVEA_ASSERT(sigma > 0 && sigma <= 32, "a Gaussian's sigma in (0, 32]: its kernel fits the taps");
  // (clamped all the same: with the assertions compiled out, a wider kernel is cut, not written past the taps)
  const int r = std::clamp((static_cast<int>(std::lround(sigma * 4 * 2 + 1)) | 1) / 2, 0, kGaussianMaxRadius);
  // In double, normalised over the whole kernel (both halves), then rounded to float once.
  std::array<double, kGaussianMaxRadius + 1> g{};
  double sum = 0;
  for (int k = 0; k <= r; ++k) {
    g[static_cast<std::size_t>(k)] = std::exp(-0.5 * k * k / (sigma * sigma));
    sum += (k == 0 ? 1.0 : 2.0) * g[static_cast<std::size_t>(k)];
  }
  for (int k = 0; k <= r; ++k)
    taps[static_cast<std::size_t>(k)] = static_cast<float>(g[static_cast<std::size_t>(k)] / sum);
  return r;
}

void gaussianBlurRows(const float* src, float* dst, int w, int h, int y0, int y1, const float* taps, int r,
                      float* row) {
#if defined(__x86_64__) && defined(__GNUC__)
  if (cpuHasAvx2()) return blurRowsAvx2(src, dst, w, h, y0, y1, taps, r, row);
#endif
  blurRowsBaseline(src, dst, w, h, y0, y1, taps, r, row);
}

}  // namespace fovea::sfm
