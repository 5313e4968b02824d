// fovea's SIFT: the scale space, the extrema scan and refinement, orientations and descriptors (sift.hpp says
// why it is fovea's own). The constants are Lowe's (IJCV 2004) unless a comment says otherwise.
#include "fovea/algo/sfm/sift.hpp"

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "fovea/algo/core/cpu_features.hpp"
#include "fovea/algo/sfm/gaussian_blur.hpp"

namespace fovea::sfm {
namespace {

constexpr int kBorder = 5;              // extrema closer to an octave's edge than this are not searched
constexpr int kMaxRefineSteps = 5;      // Newton steps before an extremum that keeps moving is dropped
constexpr float kInputBlur = 0.5f;      // the blur a camera image is assumed to have, in its pixels
constexpr int kOrientationBins = 36;
constexpr float kOrientationSigma = 1.5f;         // the orientation window's Gaussian, in keypoint scales
constexpr float kOrientationRadius = 3.0f * 1.5f; // its radius, in keypoint scales
constexpr float kOrientationPeak = 0.8f;          // a second peak this high makes a second keypoint
constexpr int kDescWidth = 4;                     // 4 x 4 cells ...
constexpr int kDescBins = 8;                      // ... of 8 orientation bins: 128 values
constexpr float kDescCellScales = 3.0f;           // a cell's width, in keypoint scales
constexpr float kDescClip = 0.2f;                 // normalised values are clipped here, then renormalised
constexpr float kDescByteScale = 512.0f;          // unit vector to bytes (values rarely pass 0.5)
constexpr float kTwoPi = 2.0f * std::numbers::pi_v<float>;

// atan2 in [0, 2 pi), branch-free so that loops over arrays of it vectorise: an odd minimax polynomial for
// atan on [0, 1] (Hastings' coefficients, error ~1e-5 rad, far below the 10 and 45 deg bins it feeds) and the
// octant unfolding.
inline float angle2Pi(float y, float x) {
  // Every candidate value is computed unconditionally, then selected: with -fno-trapping-math (this file's
  // flags, algo/CMakeLists.txt) the vectoriser turns the selects into blends; without it they stay branches.
  const float ax = std::fabs(x), ay = std::fabs(y);
  const bool steep = ay > ax;
  const float lo = steep ? ax : ay, hi = steep ? ay : ax;
  const float t = lo / (hi + 1e-30f), s = t * t;
  const float r0 = (((((-0.01172120f * s + 0.05265332f) * s - 0.11643287f) * s + 0.19354346f) * s - 0.33262347f) * s +
                    0.99997726f) * t;
  const float r0_flip = 0.5f * std::numbers::pi_v<float> - r0;
  const float r1 = steep ? r0_flip : r0;
  const float r1_flip = std::numbers::pi_v<float> - r1;
  const float r2 = x < 0 ? r1_flip : r1;
  const float r2_flip = kTwoPi - r2;
  return y < 0 ? r2_flip : r2;
}

// flags[x] = 1 where pixel x of the centre row `c1` of DoG layer c is above `thr` and no smaller than any of its
// 26 neighbours, or below -thr and no larger (ties count, as Lowe's >= test). p0..n2: rows y-1, y, y+1 of the
// layers below (p), at (c) and above (n). Written as selects over plain arrays so that it vectorises.
[[gnu::always_inline]] inline void scanExtremaRowBody(const float* p0, const float* p1, const float* p2,
                                                      const float* c0, const float* c1, const float* c2,
                                                      const float* n0, const float* n1, const float* n2, int x0,
                                                      int x1, float thr, std::uint32_t* flags) {
  // Lowe's pre-filter first, a block at a time: a block with no sample beyond the threshold has no extremum,
  // and on a plain background (templeSparseRing's black) most blocks are such.
  constexpr int kBlock = 32;
  for (int b0 = x0; b0 < x1; b0 += kBlock) {
    const int b1 = std::min(x1, b0 + kBlock);
    int candidates = 0;
    for (int x = b0; x < b1; ++x) candidates += (c1[x] > thr) | (c1[x] < -thr);
    if (candidates == 0) {
      for (int x = b0; x < b1; ++x) flags[x] = 0;
      continue;
    }
    for (int x = b0; x < b1; ++x) {
      float hi = c1[x - 1], lo = c1[x - 1];
      auto take = [&](float a) {
        hi = a > hi ? a : hi;
        lo = a < lo ? a : lo;
      };
      take(c1[x + 1]);
      take(c0[x - 1]), take(c0[x]), take(c0[x + 1]);
      take(c2[x - 1]), take(c2[x]), take(c2[x + 1]);
      take(p0[x - 1]), take(p0[x]), take(p0[x + 1]);
      take(p1[x - 1]), take(p1[x]), take(p1[x + 1]);
      take(p2[x - 1]), take(p2[x]), take(p2[x + 1]);
      take(n0[x - 1]), take(n0[x]), take(n0[x + 1]);
      take(n1[x - 1]), take(n1[x]), take(n1[x + 1]);
      take(n2[x - 1]), take(n2[x]), take(n2[x + 1]);
      const float v = c1[x];
      flags[x] = static_cast<std::uint32_t>(((v > thr) & (v >= hi)) | ((v < -thr) & (v <= lo)));
    }
  }
}

// The scan compiled for the baseline (SSE2 on x86-64, NEON on ARM) and, on x86-64, for AVX2 (8 lanes), chosen
// once at run time: the same comparisons, so the same flags on either.
void scanExtremaRowBaseline(const float* p0, const float* p1, const float* p2, const float* c0, const float* c1,
                            const float* c2, const float* n0, const float* n1, const float* n2, int x0, int x1, float thr,
                            std::uint32_t* flags) {
  scanExtremaRowBody(p0, p1, p2, c0, c1, c2, n0, n1, n2, x0, x1, thr, flags);
}
#if defined(__x86_64__) && defined(__GNUC__)
__attribute__((target("avx2"))) void scanExtremaRowAvx2(const float* p0, const float* p1, const float* p2,
                                                        const float* c0, const float* c1, const float* c2,
                                                        const float* n0, const float* n1, const float* n2, int x0,
                                                        int x1, float thr, std::uint32_t* flags) {
  scanExtremaRowBody(p0, p1, p2, c0, c1, c2, n0, n1, n2, x0, x1, thr, flags);
}
#endif

struct OctaveView {
  int w, h;
  const float* gauss;  // layer 0 of the Gaussian stack
  [[nodiscard]] const float* gaussLayer(int l) const { return gauss + static_cast<std::size_t>(l) * size(); }
  [[nodiscard]] std::size_t size() const { return static_cast<std::size_t>(w) * static_cast<std::size_t>(h); }
};

// Newton steps on the DoG's quadratic model around (layer, r, c) of octave `ov`, as Lowe's 3.1: moves to the
// neighbouring sample while the offset passes half a sample, then the contrast and edge tests. False: dropped.
// The DoG is not stored: its 3 x 3 x 3 samples here are differences of the Gaussian images.
bool refineExtremum(const OctaveView& ov, int& layer, int& r, int& c, const SiftOptions& options, Eigen::Vector3f& X,
                    float& contrast) {
  const int S = options.octave_layers;
  const int w = ov.w;
  for (int step = 0;; ++step) {
    if (step >= kMaxRefineSteps) return false;
    float D[3][3][3];  // [layer - 1 .. + 1][row - 1 .. + 1][column - 1 .. + 1]
    for (int dl = 0; dl < 3; ++dl) {
      const float* g0 = ov.gaussLayer(layer - 1 + dl);
      const float* g1 = ov.gaussLayer(layer + dl);
      for (int dr = 0; dr < 3; ++dr) {
        const std::size_t at = static_cast<std::size_t>(r - 1 + dr) * static_cast<std::size_t>(w) + static_cast<std::size_t>(c - 1);
        for (int dc = 0; dc < 3; ++dc) D[dl][dr][dc] = g1[at + static_cast<std::size_t>(dc)] - g0[at + static_cast<std::size_t>(dc)];
      }
    }
    const float(&m)[3][3] = D[1];
    const float v = m[1][1];
    const Eigen::Vector3f g(0.5f * (m[1][2] - m[1][0]), 0.5f * (m[2][1] - m[0][1]), 0.5f * (D[2][1][1] - D[0][1][1]));
    const float dxx = m[1][2] + m[1][0] - 2 * v, dyy = m[2][1] + m[0][1] - 2 * v, dss = D[2][1][1] + D[0][1][1] - 2 * v;
    const float dxy = 0.25f * (m[2][2] - m[2][0] - m[0][2] + m[0][0]);
    const float dxs = 0.25f * (D[2][1][2] - D[2][1][0] - D[0][1][2] + D[0][1][0]);
    const float dys = 0.25f * (D[2][2][1] - D[2][0][1] - D[0][2][1] + D[0][0][1]);
    Eigen::Matrix3f H;
    H << dxx, dxy, dxs, dxy, dyy, dys, dxs, dys, dss;
    const Eigen::FullPivLU<Eigen::Matrix3f> lu(H);
    if (!lu.isInvertible()) return false;
    X = -lu.solve(g);
    if (!X.allFinite() || X.cwiseAbs().maxCoeff() > 1e6f) return false;
    if (X.cwiseAbs().maxCoeff() < 0.5f) {
      contrast = v + 0.5f * g.dot(X);
      if (std::fabs(contrast) * static_cast<float>(S) < static_cast<float>(options.contrast)) return false;
      // Edges: the ratio of the principal curvatures, from the 2x2 spatial Hessian's trace and determinant.
      const float tr = dxx + dyy, det = dxx * dyy - dxy * dxy;
      const float ratio = static_cast<float>(options.edge_ratio);
      return det > 0 && tr * tr * ratio < (ratio + 1) * (ratio + 1) * det;
    }
    c += static_cast<int>(std::lround(X(0)));
    r += static_cast<int>(std::lround(X(1)));
    layer += static_cast<int>(std::lround(X(2)));
    if (layer < 1 || layer > S || c < kBorder || c >= ov.w - kBorder || r < kBorder || r >= ov.h - kBorder) {
      return false;
    }
  }
}

// Scratch of one worker: gradient samples of a window, then their angles and weighted magnitudes.
struct WindowSamples {
  std::vector<float> dx, dy, weight, a, b;  // a, b: the samples' positions (bins), for the descriptor
  std::vector<float> angle, magnitude;
  void resize(std::size_t n) {
    for (auto* v : {&dx, &dy, &weight, &a, &b, &angle, &magnitude}) {
      if (v->size() < n) v->resize(n);
    }
  }
  // angle = atan2(dy, dx) in [0, 2 pi), magnitude = |(dx, dy)| * weight, for the first n: vectorised loops.
  [[gnu::always_inline]] void polar(std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) angle[i] = angle2Pi(dy[i], dx[i]);
    for (std::size_t i = 0; i < n; ++i) magnitude[i] = std::sqrt(dx[i] * dx[i] + dy[i] * dy[i]) * weight[i];
  }
};

// One worker thread's scratch, kept for the thread's life: OpenCV's parallel_for_ may hand out one keypoint per
// chunk, and scratch made per chunk was allocated and zeroed per keypoint (half of describe's time: 6.7 -> 3.2
// ms on an orbit tile, two threads).
struct Scratch {
  WindowSamples samples;
  std::vector<float> axis;
  std::vector<float> dog_rows;  // a scan job's DoG: S + 2 layers x its rows and one above and below
  std::vector<std::uint32_t> flags;  // words, not bytes: byte output made the scan 32 pixels wide and spill
  std::vector<float> blur_row;       // a blur's column pass: one row and its reflected ends
};
Scratch& threadScratch() {
  thread_local Scratch scratch;
  return scratch;
}

// Gaussian weights exp(k * i^2) for i in [-radius, radius], at out[i + radius]: the window weights are products
// of two (exp of a sum of squares), so a window of (2r + 1)^2 samples needs 2 (2r + 1) exponentials.
void axisWeights(int radius, float k, std::vector<float>& out) {
  out.resize(static_cast<std::size_t>(2 * radius + 1));
  for (int i = -radius; i <= radius; ++i) out[static_cast<std::size_t>(i + radius)] = std::exp(k * static_cast<float>(i * i));
}

// One row of a window's samples, columns j0 .. j0 + len - 1 of `src` (the row at column j0): the gradients
// (central differences, y up) and the weights wi * wj. Restrict parameters: GCC 12 vectorises this loop, not
// the same loop through local restrict pointers ("no vectype for stmt").
[[gnu::always_inline]] inline void gatherGradients(const float* __restrict src, int w, const float* __restrict wj,
                                                   float wi, int len, float* __restrict dx, float* __restrict dy,
                                                   float* __restrict weight) {
  for (int q = 0; q < len; ++q) {
    dx[q] = src[q + 1] - src[q - 1];
    dy[q] = src[q - w] - src[q + w];  // y up
    weight[q] = wi * wj[q];
  }
}

// The descriptor's cell coordinates of columns j0 .. j0 + len - 1 of one window row: row bin
// (j sin + fi cos) + centre, column bin (j cos - fi sin) + centre, in that order of operations.
[[gnu::always_inline]] inline void gatherCells(int j0, int len, float sin_t, float cos_t, float fi_cos, float fi_sin,
                                               float centre, float* __restrict rb, float* __restrict cb) {
  for (int q = 0; q < len; ++q) {
    const float jf = static_cast<float>(j0 + q);
    rb[q] = (jf * sin_t + fi_cos) + centre;
    cb[q] = (jf * cos_t - fi_sin) + centre;
  }
}

// The dominant orientations of the window around (x, y) of Gaussian image `img` at scale sigma (Lowe's 5):
// a 36-bin histogram of gradient angles weighted by magnitude and a Gaussian of 1.5 sigma, smoothed, each peak
// within 80 % of the highest interpolated by a parabola. Returns how many angles it wrote.
int dominantOrientations(const float* img, int w, int h, float xf, float yf, float sigma, WindowSamples& ws,
                         std::vector<float>& axis, std::array<float, kOrientationBins>& angles) {
  const int x = static_cast<int>(std::lround(xf)), y = static_cast<int>(std::lround(yf));
  const int radius = static_cast<int>(std::lround(kOrientationRadius * sigma));
  const float ws_sigma = kOrientationSigma * sigma;
  axisWeights(radius, -1.0f / (2.0f * ws_sigma * ws_sigma), axis);
  ws.resize(static_cast<std::size_t>((2 * radius + 1) * (2 * radius + 1)));
  std::size_t n = 0;
  for (int i = -radius; i <= radius; ++i) {
    const int yy = y + i;
    if (yy <= 0 || yy >= h - 1) continue;
    const float* row = img + static_cast<std::size_t>(yy) * static_cast<std::size_t>(w);
    const float wi = axis[static_cast<std::size_t>(i + radius)];
    // The columns with both neighbours in the image.
    const int j0 = std::max(-radius, 1 - x), j1 = std::min(radius, w - 2 - x);
    if (j1 < j0) continue;
    const int len = j1 - j0 + 1;
    gatherGradients(row + x + j0, w, axis.data() + (j0 + radius), wi, len, ws.dx.data() + n, ws.dy.data() + n,
                    ws.weight.data() + n);
    n += static_cast<std::size_t>(len);
  }
  ws.polar(n);
  std::array<float, kOrientationBins + 4> raw{};  // two bins of wrap-around on each side for the smoothing
  constexpr float kBinsPerRad = kOrientationBins / kTwoPi;
  for (std::size_t k = 0; k < n; ++k) {
    int bin = static_cast<int>(ws.angle[k] * kBinsPerRad + 0.5f);  // angles >= 0: rounds
    bin = bin >= kOrientationBins ? bin - kOrientationBins : bin;
    raw[static_cast<std::size_t>(bin + 2)] += ws.magnitude[k];
  }
  raw[0] = raw[kOrientationBins];
  raw[1] = raw[kOrientationBins + 1];
  raw[kOrientationBins + 2] = raw[2];
  raw[kOrientationBins + 3] = raw[3];
  std::array<float, kOrientationBins> hist{};
  float peak = 0;
  for (int b = 0; b < kOrientationBins; ++b) {
    const float* q = raw.data() + b + 2;
    hist[static_cast<std::size_t>(b)] = (q[-2] + q[2]) * (1.0f / 16) + (q[-1] + q[1]) * (4.0f / 16) + q[0] * (6.0f / 16);
    peak = std::max(peak, hist[static_cast<std::size_t>(b)]);
  }
  int count = 0;
  for (int b = 0; b < kOrientationBins; ++b) {
    const float l = hist[static_cast<std::size_t>(b > 0 ? b - 1 : kOrientationBins - 1)];
    const float r = hist[static_cast<std::size_t>(b < kOrientationBins - 1 ? b + 1 : 0)];
    const float m = hist[static_cast<std::size_t>(b)];
    if (m > l && m > r && m >= kOrientationPeak * peak) {
      float bin = static_cast<float>(b) + 0.5f * (l - r) / (l - 2 * m + r);
      bin = bin < 0 ? bin + kOrientationBins : (bin >= kOrientationBins ? bin - kOrientationBins : bin);
      angles[static_cast<std::size_t>(count++)] = bin / kBinsPerRad;
    }
  }
  return count;
}

// Lowe's descriptor (his 6.1): gradients of the window rotated to the keypoint's angle, weighted by a Gaussian
// of half the descriptor's width, spread trilinearly over 4 x 4 cells x 8 angle bins, normalised, clipped at
// 0.2, renormalised, then scaled to bytes.
[[gnu::always_inline]] inline void describeBody(const float* img, int w, int h, const SiftKeypoint& kp,
                                               WindowSamples& ws, std::vector<float>& axis, std::uint8_t* out) {
  constexpr int d = kDescWidth, nb = kDescBins;
  const int x = static_cast<int>(std::lround(kp.x_oct)), y = static_cast<int>(std::lround(kp.y_oct));
  const float cell = kDescCellScales * kp.sigma_oct;
  const float cos_t = std::cos(kp.angle_rad) / cell, sin_t = std::sin(kp.angle_rad) / cell;
  int radius = static_cast<int>(std::lround(cell * std::numbers::sqrt2_v<float> * (d + 1) * 0.5f));
  radius = std::min(radius, static_cast<int>(std::sqrt(static_cast<double>(w) * w + static_cast<double>(h) * h)));
  // The weight's Gaussian has sigma d / 2 cells; a sample's squared distance in cells is (i^2 + j^2) / cell^2.
  axisWeights(radius, -1.0f / (2.0f * 0.25f * d * d * cell * cell), axis);
  ws.resize(static_cast<std::size_t>((2 * radius + 1) * (2 * radius + 1)));
  // Row i's samples in the rotated cells form one run of columns: the cell coordinates are linear in j, so the
  // run is where both lie in (-1, d), found in closed form and widened by a column on each side for rounding
  // (the exact test stays in the loop). The window's square has twice the samples of the rotated one.
  auto run = [&](float slope, float offset, int& lo, int& hi) {
    // j with -1 < slope * j + offset < d, intersected into [lo, hi].
    if (std::fabs(slope) < 1e-12f) {
      if (!(offset > -1 && offset < d)) hi = lo - 1;
      return;
    }
    float a = (-1 - offset) / slope, b = (d - offset) / slope;
    if (a > b) std::swap(a, b);
    lo = std::max(lo, static_cast<int>(std::floor(a)));
    hi = std::min(hi, static_cast<int>(std::ceil(b)));
  };
  std::size_t n = 0;
  for (int i = -radius; i <= radius; ++i) {
    const int yy = y + i;
    if (yy <= 0 || yy >= h - 1) continue;
    const float* row = img + static_cast<std::size_t>(yy) * static_cast<std::size_t>(w);
    const float wi = axis[static_cast<std::size_t>(i + radius)];
    const float fi = static_cast<float>(i);
    int j0 = std::max(-radius, 1 - x), j1 = std::min(radius, w - 2 - x);
    run(sin_t, fi * cos_t + 0.5f * d - 0.5f, j0, j1);
    run(cos_t, -fi * sin_t + 0.5f * d - 0.5f, j0, j1);
    // The cell coordinates come from gatherCells alone, for the trim (one column) and the loop, so that they
    // agree.
    const float fi_cos = fi * cos_t, fi_sin = fi * sin_t, centre = 0.5f * d - 0.5f;
    auto inside = [&](int j) {
      float rb, cb;
      gatherCells(j, 1, sin_t, cos_t, fi_cos, fi_sin, centre, &rb, &cb);
      return rb > -1 && rb < d && cb > -1 && cb < d;
    };
    while (j0 <= j1 && !inside(j0)) ++j0;
    while (j1 >= j0 && !inside(j1)) --j1;
    // Between two inside ends every column is inside (the run is convex): dense loops, no tests, that
    // vectorise.
    const int len = j1 - j0 + 1;
    if (len <= 0) continue;
    gatherCells(j0, len, sin_t, cos_t, fi_cos, fi_sin, centre, ws.a.data() + n, ws.b.data() + n);
    gatherGradients(row + x + j0, w, axis.data() + (j0 + radius), wi, len, ws.dx.data() + n, ws.dy.data() + n,
                    ws.weight.data() + n);
    n += static_cast<std::size_t>(len);
  }
  ws.polar(n);
  // Each cell's nb angle bins are one vector (GCC's vector extension: AVX, SSE or NEON registers as the target
  // has them). A sample adds its weighted magnitude, split between its two angle bins (a two-hot vector), into
  // its four neighbouring cells, of (d + 2) x (d + 2) so that the neighbours need no bounds tests. Two copies
  // alternate: neighbouring samples mostly hit the same cells, and one copy would chain each addition on the one
  // before through memory.
  static_assert((nb & (nb - 1)) == 0, "the angle bins wrap by a mask");
  using Bins = float __attribute__((vector_size(nb * sizeof(float))));
  constexpr int kCellsRow = d + 2, kCells = kCellsRow * kCellsRow, kCopies = 2;
  static const Bins kUnit[nb] = {{1, 0, 0, 0, 0, 0, 0, 0}, {0, 1, 0, 0, 0, 0, 0, 0}, {0, 0, 1, 0, 0, 0, 0, 0},
                                 {0, 0, 0, 1, 0, 0, 0, 0}, {0, 0, 0, 0, 1, 0, 0, 0}, {0, 0, 0, 0, 0, 1, 0, 0},
                                 {0, 0, 0, 0, 0, 0, 1, 0}, {0, 0, 0, 0, 0, 0, 0, 1}};
  Bins cells[kCopies][kCells] = {};
  constexpr float kBinsPerRad = nb / kTwoPi;
  // Blocks of samples in two loops: the first, per-sample arithmetic only (angle bin, cell, the four spatial
  // weights), vectorises; the second is the scatter into the cells, which cannot. In one loop GCC 12 kept all
  // of it scalar: 89 instructions a sample in the AVX2 build, against 39 in the scatter loop now.
  constexpr std::size_t kBlock = 32;
  alignas(32) int cell_of[kBlock], bin_of[kBlock];
  alignas(32) float bin_frac[kBlock], w00[kBlock], w01[kBlock], w10[kBlock], w11[kBlock];
  const float* __restrict angles = ws.angle.data();
  const float* __restrict rows = ws.a.data();
  const float* __restrict cols = ws.b.data();
  const float* __restrict mags = ws.magnitude.data();
  const float kp_angle = kp.angle_rad;
  for (std::size_t k0 = 0; k0 < n; k0 += kBlock) {
    const std::size_t m = std::min(kBlock, n - k0);
    for (std::size_t q = 0; q < m; ++q) {
      float ob = (angles[k0 + q] - kp_angle) * kBinsPerRad;
      ob = ob < 0 ? ob + nb : ob;
      ob = ob >= nb ? ob - nb : ob;
      const int o0 = std::min(static_cast<int>(ob), nb - 1);  // ob >= 0: truncation is the floor
      bin_of[q] = o0;
      bin_frac[q] = ob - static_cast<float>(o0);
      const float rb = rows[k0 + q], cb = cols[k0 + q];
      // rb, cb in (-1, d): floor(v) = int(v + 1) - 1; clamped for a sample the loop's rounding put a hair outside.
      const int r0 = std::clamp(static_cast<int>(rb + 1) - 1, -1, d - 1);
      const int c0 = std::clamp(static_cast<int>(cb + 1) - 1, -1, d - 1);
      const float fr = rb - static_cast<float>(r0), fc = cb - static_cast<float>(c0);
      const float mag = mags[k0 + q];
      const float v1 = mag * fr, v0 = mag - v1;
      const float v11 = v1 * fc, v01 = v0 * fc;
      w11[q] = v11;
      w10[q] = v1 - v11;
      w01[q] = v01;
      w00[q] = v0 - v01;
      cell_of[q] = (r0 + 1) * kCellsRow + (c0 + 1);
    }
    for (std::size_t q = 0; q < m; ++q) {
      const int o0 = bin_of[q];
      const float fo = bin_frac[q];
      const Bins angle_w = kUnit[o0] * (1 - fo) + kUnit[(o0 + 1) & (nb - 1)] * fo;
      Bins* cell = cells[(k0 + q) & (kCopies - 1)] + cell_of[q];
      cell[0] += angle_w * w00[q];
      cell[1] += angle_w * w01[q];
      cell[kCellsRow] += angle_w * w10[q];
      cell[kCellsRow + 1] += angle_w * w11[q];
    }
  }
  std::array<float, d * d * nb> desc{};
  for (int i = 0; i < d; ++i) {
    for (int j = 0; j < d; ++j) {
      const int c = (i + 1) * kCellsRow + (j + 1);
      const Bins sum = cells[0][c] + cells[1][c];
      for (int k = 0; k < nb; ++k) desc[static_cast<std::size_t>((i * d + j) * nb + k)] = sum[k];
    }
  }
  float norm2 = 0;
  for (float v : desc) norm2 += v * v;
  const float clip = kDescClip * std::sqrt(norm2);
  norm2 = 0;
  for (float& v : desc) {
    v = std::min(v, clip);
    norm2 += v * v;
  }
  const float scale = kDescByteScale / std::max(std::sqrt(norm2), 1e-7f);
  for (std::size_t k = 0; k < desc.size(); ++k) {
    out[k] = static_cast<std::uint8_t>(std::min(255.0f, std::nearbyint(desc[k] * scale)));
  }
}

// describe compiled for the baseline and, on x86-64, for AVX2 (the cells' 8 bins one register, the window's
// angles 8 at a time), chosen once at run time. Reached through WindowSamples::polar's inlined loops too.
void describeBaseline(const float* img, int w, int h, const SiftKeypoint& kp, WindowSamples& ws,
                      std::vector<float>& axis, std::uint8_t* out) {
  describeBody(img, w, h, kp, ws, axis, out);
}
#if defined(__x86_64__) && defined(__GNUC__)
__attribute__((target("avx2"))) void describeAvx2(const float* img, int w, int h, const SiftKeypoint& kp,
                                                  WindowSamples& ws, std::vector<float>& axis, std::uint8_t* out) {
  describeBody(img, w, h, kp, ws, axis, out);
}
#endif

// The kernels this CPU runs: the AVX2 clones where it has AVX2 (checked once), else the baseline ones.
using ScanRow = void (*)(const float*, const float*, const float*, const float*, const float*, const float*,
                         const float*, const float*, const float*, int, int, float, std::uint32_t*);
using Describe = void (*)(const float*, int, int, const SiftKeypoint&, WindowSamples&, std::vector<float>&,
                          std::uint8_t*);
#if defined(__x86_64__) && defined(__GNUC__)
ScanRow scanExtremaRow() { return cpuHasAvx2() ? scanExtremaRowAvx2 : scanExtremaRowBaseline; }
Describe describeFunction() { return cpuHasAvx2() ? describeAvx2 : describeBaseline; }
#else
ScanRow scanExtremaRow() { return scanExtremaRowBaseline; }
Describe describeFunction() { return describeBaseline; }
#endif

}  // namespace

void SiftExtractor::buildScaleSpace(const cv::Mat& gray, const SiftOptions& options) {
  const int S = options.octave_layers;
  const int base_w = options.upsample ? 2 * gray.cols : gray.cols, base_h = options.upsample ? 2 * gray.rows : gray.rows;
  // Octaves while the next still has a searchable interior.
  octaves_.clear();
  std::size_t total = 0;
  for (int w = base_w, h = base_h; std::min(w, h) >= 2 * kBorder + 8; w /= 2, h /= 2) {
    Octave oc{w, h, total};
    total += static_cast<std::size_t>(S + 3) * static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
    octaves_.push_back(oc);
  }
  if (storage_.size() < total) {
    // Nothing in it is kept across calls: free, then allocate, so that a growth (a tile a pixel taller) never
    // holds the old buffer and the new one at once, as a copying resize would (fountain-P11: 75 -> 125 MB).
    storage_ = std::vector<float>();
    storage_.resize(total);
  }
  if (octaves_.empty()) return;

  // The base, intensities in [0, 1], in the slot of octave 0's Gaussian layer 1 (free until that is blurred
  // from layer 0, which is blurred from the base). The 2x
  // upsampling is linear with pixel centres kept (output pixel u is input pixel u / 2 - 0.25, weights 3/4 and
  // 1/4), so every output pixel has the same smoothing; copying input pixels to the even outputs instead leaves
  // them sharper than the odd ones, which pulled keypoints toward the grid (templeSparseRing 1.9 -> 2.5 mm).
  float* base = gauss(0, 1);
  cv::Mat base_mat(base_h, base_w, CV_32F, base);
  if (options.upsample) {
    gray.convertTo(input_, CV_32F, 1.0 / 255.0);
    cv::resize(input_, base_mat, base_mat.size(), 0, 0, cv::INTER_LINEAR);
  } else {
    gray.convertTo(base_mat, CV_32F, 1.0 / 255.0);
  }
  // The blur each Gaussian image adds to the one before: layer i has total blur sigma * k^i, k = 2^(1/S).
  const double have = kInputBlur * (options.upsample ? 2.0 : 1.0);
  std::vector<double> step(static_cast<std::size_t>(S + 3));
  step[0] = std::sqrt(std::max(options.sigma * options.sigma - have * have, 0.01));
  const double k = std::pow(2.0, 1.0 / S);
  for (int i = 1; i < S + 3; ++i) {
    const double prev = options.sigma * std::pow(k, i - 1), total_i = prev * k;
    step[static_cast<std::size_t>(i)] = std::sqrt(total_i * total_i - prev * prev);
  }
  // Each blur in row stripes on the workers (gaussian_blur.hpp: a stripe reads the rows beyond it from the
  // whole image, so the stripes give the whole-image blur to the bit).
  const int workers = std::max(1, cv::getNumThreads());
  std::array<float, kGaussianMaxRadius + 1> taps{};
  auto blur = [&](const cv::Mat& src, const cv::Mat& dst, double sigma) {
    const int r = gaussianHalfKernel(sigma, taps);
    const int stripes = std::min(src.rows / 16 + 1, 4 * workers);
    cv::parallel_for_(cv::Range(0, stripes), [&](const cv::Range& range) {
      std::vector<float>& row = threadScratch().blur_row;
      if (row.size() < static_cast<std::size_t>(src.cols + 2 * r))
        row.resize(static_cast<std::size_t>(src.cols + 2 * r));
      for (int k = range.start; k < range.end; ++k) {
        const int y0 = src.rows * k / stripes, y1 = src.rows * (k + 1) / stripes;
        gaussianBlurRows(src.ptr<float>(), const_cast<float*>(dst.ptr<float>()), src.cols, src.rows, y0, y1,
                         taps.data(), r, row.data());
      }
    });
  };
  for (int o = 0; o < static_cast<int>(octaves_.size()); ++o) {
    const Octave& oc = octaves_[static_cast<std::size_t>(o)];
    auto mat = [&](float* p) { return cv::Mat(oc.h, oc.w, CV_32F, p); };
    if (o == 0) {
      blur(base_mat, mat(gauss(0, 0)), step[0]);
    } else {
      // Layer S of the octave before has twice this octave's base blur: every second pixel of it.
      const Octave& prev = octaves_[static_cast<std::size_t>(o - 1)];
      const float* src = gauss(o - 1, S);
      float* dst = gauss(o, 0);
      for (int y = 0; y < oc.h; ++y) {
        const float* srow = src + static_cast<std::size_t>(2 * y) * static_cast<std::size_t>(prev.w);
        float* drow = dst + static_cast<std::size_t>(y) * static_cast<std::size_t>(oc.w);
        for (int x = 0; x < oc.w; ++x) drow[x] = srow[2 * x];
      }
    }
    for (int i = 1; i < S + 3; ++i) blur(mat(gauss(o, i - 1)), mat(gauss(o, i)), step[static_cast<std::size_t>(i)]);
  }
}

void SiftExtractor::findExtrema(const cv::Rect& keep, const SiftOptions& options) {
  const int S = options.octave_layers;
  const float thr = static_cast<float>(0.5 * options.contrast / S);
  // Octave o's pixel u is octave 0's u * 2^o (each octave takes every second pixel); octave 0's is the input's
  // u / 2 - 0.25 when upsampled (above), u itself when not.
  const float to_input = options.upsample ? 0.5f : 1.0f, shift = options.upsample ? -0.25f : 0.0f;
  // Only samples near the keep rectangle are searched: keypoints outside it are dropped, and the tile's margin
  // is there for the blur's and the descriptors' support, not for the search (it was a third of the scan's
  // work at a 640x480 image's 2 x 2 tiles). A sample can end its refinement a few samples away from where it
  // started (one per Newton step), so the search reaches kMaxRefineSteps + 1 samples beyond the rectangle.
  struct OctaveSearch {
    int x0, x1, y0, y1;  // the samples searched
    int first_list;      // the index of its (layer 1, stripe 0) list of keypoints
    int stripes;
  };
  std::vector<OctaveSearch> searches;
  // Jobs: stripes of rows of each octave, each searching layers 1..S; each (layer, stripe) has its own list of
  // keypoints, merged in (octave, layer, stripe) order. Stripes stay on the grid kBorder + k * kStripeRows
  // whatever the rectangle, so each list holds the same keypoints as a search of the whole octave would.
  struct Job {
    int octave, y0, y1, stripe;
  };
  std::vector<Job> jobs;
  int lists = 0;
  constexpr int kStripeRows = 32;
  constexpr int kReach = kMaxRefineSteps + 1;
  for (int o = 0; o < static_cast<int>(octaves_.size()); ++o) {
    const Octave& oc = octaves_[static_cast<std::size_t>(o)];
    const float scale = to_input * static_cast<float>(1 << o);
    auto lo = [&](int px, int limit) {
      return std::max(limit, static_cast<int>(std::floor((static_cast<float>(px) - shift) / scale)) - kReach);
    };
    auto hi = [&](int px, int limit) {
      return std::min(limit, static_cast<int>(std::ceil((static_cast<float>(px) - shift) / scale)) + kReach);
    };
    const int stripes = std::max(0, (oc.h - 2 * kBorder + kStripeRows - 1) / kStripeRows);
    const OctaveSearch sp{lo(keep.x, kBorder), hi(keep.x + keep.width, oc.w - kBorder), lo(keep.y, kBorder),
                          hi(keep.y + keep.height, oc.h - kBorder), lists, stripes};
    searches.push_back(sp);
    lists += S * stripes;
    if (sp.x0 >= sp.x1) continue;
    for (int k = 0; k < stripes; ++k) {
      const int y0 = std::max(sp.y0, kBorder + k * kStripeRows), y1 = std::min(sp.y1, kBorder + (k + 1) * kStripeRows);
      if (y0 < y1) jobs.push_back({o, y0, y1, k});
    }
  }
  if (found_.size() < static_cast<std::size_t>(lists)) found_.resize(static_cast<std::size_t>(lists));
  for (int k = 0; k < lists; ++k) found_[static_cast<std::size_t>(k)].clear();
  const ScanRow scan = scanExtremaRow();
  cv::parallel_for_(cv::Range(0, static_cast<int>(jobs.size())), [&](const cv::Range& range) {
    Scratch& scratch = threadScratch();
    std::vector<std::uint32_t>& flags = scratch.flags;
    std::array<float, kOrientationBins> angles{};
    for (int jn = range.start; jn < range.end; ++jn) {
      const Job& job = jobs[static_cast<std::size_t>(jn)];
      const Octave& oc = octaves_[static_cast<std::size_t>(job.octave)];
      const OctaveSearch& sp = searches[static_cast<std::size_t>(job.octave)];
      const OctaveView ov{oc.w, oc.h, storage_.data() + oc.gauss};
      const float octave_to_input = to_input * static_cast<float>(1 << job.octave);
      flags.assign(static_cast<std::size_t>(oc.w), 0);
      const std::size_t w = static_cast<std::size_t>(oc.w);
      // The job's DoG rows, y0 - 1 .. y1, of layers 0 .. S + 1, columns x0 - 1 .. x1: differences of the
      // Gaussian images (stored, the DoG would be 5 more layers per octave: 27 -> 15 MB for a 640x480 image's
      // tile).
      const std::size_t rows = static_cast<std::size_t>(job.y1 - job.y0 + 2), layer_floats = rows * w;
      scratch.dog_rows.resize(static_cast<std::size_t>(S + 2) * layer_floats);
      const std::size_t cx0 = static_cast<std::size_t>(sp.x0 - 1), cx1 = static_cast<std::size_t>(sp.x1 + 1);
      for (int k = 0; k < S + 2; ++k) {
        for (std::size_t rr = 0; rr < rows; ++rr) {
          const std::size_t at = (static_cast<std::size_t>(job.y0 - 1) + rr) * w;
          const float* __restrict g0 = ov.gaussLayer(k) + at;
          const float* __restrict g1 = ov.gaussLayer(k + 1) + at;
          float* __restrict d = scratch.dog_rows.data() + static_cast<std::size_t>(k) * layer_floats + rr * w;
          for (std::size_t i = cx0; i < cx1; ++i) d[i] = g1[i] - g0[i];
        }
      }
      for (int job_layer = 1; job_layer <= S; ++job_layer) {
        std::vector<SiftKeypoint>& out =
            found_[static_cast<std::size_t>(sp.first_list + (job_layer - 1) * sp.stripes + job.stripe)];
        const float* dog_below = scratch.dog_rows.data() + static_cast<std::size_t>(job_layer - 1) * layer_floats;
        for (int y = job.y0; y < job.y1; ++y) {
          const std::size_t row = static_cast<std::size_t>(y - job.y0 + 1) * w;
          const float* p = dog_below + row;
          const float* c = p + layer_floats;
          const float* n = c + layer_floats;
          scan(p - w, p, p + w, c - w, c, c + w, n - w, n, n + w, sp.x0, sp.x1, thr, flags.data());
          for (int x = sp.x0; x < sp.x1; ++x) {
            // Extrema are a few per thousand pixels: skip runs of eight empty words with one test.
            if (x + 8 <= sp.x1) {
              const std::uint32_t* f = flags.data() + x;
              if ((f[0] | f[1] | f[2] | f[3] | f[4] | f[5] | f[6] | f[7]) == 0) {
                x += 7;
                continue;
              }
            }
            if (!flags[static_cast<std::size_t>(x)]) continue;
            int layer = job_layer, r = y, cc = x;
            Eigen::Vector3f X;
            float contrast = 0;
            if (!refineExtremum(ov, layer, r, cc, options, X, contrast)) continue;
            SiftKeypoint kp;
            kp.octave = static_cast<std::int16_t>(job.octave);
            kp.layer = static_cast<std::int16_t>(layer);
            kp.x_oct = static_cast<float>(cc) + X(0);
            kp.y_oct = static_cast<float>(r) + X(1);
            kp.sigma_oct = static_cast<float>(options.sigma * std::pow(2.0, (layer + X(2)) / S));
            kp.x_px = kp.x_oct * octave_to_input + shift;
            kp.y_px = kp.y_oct * octave_to_input + shift;
            kp.sigma_px = kp.sigma_oct * octave_to_input;
            kp.response = std::fabs(contrast);
            if (!keep.contains(
                    cv::Point(static_cast<int>(std::floor(kp.x_px)), static_cast<int>(std::floor(kp.y_px))))) {
              continue;
            }
            // Steps from two neighbouring samples can end on the same one: keep it once (its sample decides).
            if (!out.empty() && (r != y || cc != x)) {
              bool seen = false;
              for (const SiftKeypoint& q : out) {
                seen = seen || (q.layer == kp.layer && q.x_oct == kp.x_oct && q.y_oct == kp.y_oct);
              }
              if (seen) continue;
            }
            const int count = dominantOrientations(ov.gaussLayer(layer), oc.w, oc.h, kp.x_oct, kp.y_oct, kp.sigma_oct,
                                                   scratch.samples, scratch.axis, angles);
            for (int a = 0; a < count; ++a) {
              kp.angle_rad = angles[static_cast<std::size_t>(a)];
              out.push_back(kp);
            }
          }
        }
      }
    }
  });
  all_.clear();
  for (int k = 0; k < lists; ++k)
    all_.insert(all_.end(), found_[static_cast<std::size_t>(k)].begin(), found_[static_cast<std::size_t>(k)].end());
}

Status SiftExtractor::extract(const cv::Mat& gray, const cv::Rect& keep, const SiftOptions& options,
                              std::vector<SiftKeypoint>& keypoints, cv::Mat& descriptors) {
  keypoints.clear();
  if (gray.empty() || gray.type() != CV_8UC1) return fail(Errc::kInvalidArgument, "SIFT needs an 8-bit grey image");
  // (sigma up to 4: the widest blur step, 6.9 sigma at one layer an octave, stays within the blur's kernels)
  if (options.octave_layers < 1 || options.octave_layers > 8 || !(options.sigma > 0 && options.sigma <= 4) ||
      !(options.contrast >= 0) || !(options.edge_ratio > 1) || options.max_keypoints < 0) {
    return fail(Errc::kInvalidConfig,
                "SIFT options out of range (layers 1-8, sigma 0-4, contrast >= 0, edge ratio > 1)");
  }
  buildScaleSpace(gray, options);
  findExtrema(keep, options);
  // The strongest first; equal responses keep the scan's order, so the result does not depend on the sort.
  std::stable_sort(all_.begin(), all_.end(), [](const SiftKeypoint& a, const SiftKeypoint& b) { return a.response > b.response; });
  const std::size_t kept = options.max_keypoints > 0 ? std::min(all_.size(), static_cast<std::size_t>(options.max_keypoints))
                                                     : all_.size();
  keypoints.assign(all_.begin(), all_.begin() + static_cast<std::ptrdiff_t>(kept));
  descriptors.create(static_cast<int>(kept), kDescriptorBytes, CV_8U);
  if (kept == 0) return {};
  const Describe describe = describeFunction();
  cv::parallel_for_(cv::Range(0, static_cast<int>(kept)), [&](const cv::Range& range) {
    Scratch& scratch = threadScratch();
    for (int i = range.start; i < range.end; ++i) {
      const SiftKeypoint& kp = keypoints[static_cast<std::size_t>(i)];
      const Octave& oc = octaves_[static_cast<std::size_t>(kp.octave)];
      describe(gauss(kp.octave, kp.layer), oc.w, oc.h, kp, scratch.samples, scratch.axis, descriptors.ptr<std::uint8_t>(i));
    }
  });
  return {};
}

}  // namespace fovea::sfm
