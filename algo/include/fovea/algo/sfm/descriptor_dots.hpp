// -2 a.b for every row a of one descriptor matrix and every row b of another: the products in matchFeatures'
// squared distances |a|^2 + |b|^2 - 2 a.b. On x86 CPUs with AVX2 and FMA (checked at run time) fovea's own
// kernel computes them; elsewhere cv::gemm does (on ARM through OpenCV's NEON paths).
//
// Why a kernel of its own: Debian's OpenCV hands gemm to the reference BLAS / ATLAS built for the baseline
// x86-64 (SSE2), which reached 34 GFLOP/s on this machine's 3000 x 128 x 3000 products where a 6 x 16
// register-blocked FMA kernel reaches ~90 (docs/SFM.md "Matching kernel"). Matching is most of `fovea sfm`'s
// time on sets of 20-40 images.
//
// Exactness: SIFT descriptors are integers 0..255, so every product is an integer below 2^16 and every sum of
// 128 of them below 2^23.1 < 2^24, which float holds exactly whatever the order of the additions: this kernel
// and cv::gemm give the same bits (tested), and so the same matches.
#pragma once

#include <algorithm>
#include <cstddef>
#include <limits>
#include <opencv2/core.hpp>
#include <vector>

#include "fovea/algo/core/cpu_features.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#define FOVEA_DESCRIPTOR_DOTS_AVX2 1
#endif

namespace fovea::sfm {

/// The second matrix's rows packed for the kernel: panels of 16 rows, each stored dims x 16 (the 16 rows'
/// k-th values side by side), the last panel zero-padded.
struct DescriptorPanels {
  std::vector<float> values;
  int rows = 0, dims = 0, panels = 0;
  [[nodiscard]] int paddedRows() const { return panels * 16; }
};

/// Packs the rows (rows x dims, element type T) of B into float panels.
template <class T>
void packDescriptorPanelsOf(const cv::Mat& B, DescriptorPanels& out) {
  out.rows = B.rows;
  out.dims = B.cols;
  out.panels = (B.rows + 15) / 16;
  out.values.assign(static_cast<std::size_t>(out.panels) * 16 * static_cast<std::size_t>(B.cols), 0.0f);
  for (int r = 0; r < B.rows; ++r) {
    const T* src = B.ptr<T>(r);
    float* panel = out.values.data() + static_cast<std::size_t>(r / 16) * 16 * static_cast<std::size_t>(B.cols);
    for (int k = 0; k < B.cols; ++k) panel[static_cast<std::size_t>(k) * 16 + static_cast<std::size_t>(r % 16)] = static_cast<float>(src[k]);
  }
}

/// Packs B's rows (CV_32F, or CV_8U read as their float values: no float copy of B needed) into panels.
inline void packDescriptorPanels(const cv::Mat& B, DescriptorPanels& out) {
  if (B.type() == CV_8U) {
    packDescriptorPanelsOf<std::uint8_t>(B, out);
  } else {
    packDescriptorPanelsOf<float>(B, out);
  }
}

/// The two nearest of one row, and that row's share of every column's nearest.
struct RowNearest {
  float best = 0, second = 0;
  int arg = -1;
};

/// Continues the scan of row `row` over columns [from, cols) of the products (`dots`, -2 a.b): distances
/// dots[c] + norm_a + norms_b[c] lower `near` (the row's two smallest and the first column of the smallest) and
/// col_best[c] / col_arg[c] where this row is strictly nearer. From 0 with near = {max, max, -1} it is the
/// whole scan (matchFeatures without AVX2); scanRowAvx2 ends with it on the columns past its last eight.
inline void scanRowScalar(const float* dots, int from, int cols, float norm_a, const float* norms_b, float* col_best,
                          int* col_arg, int row, RowNearest& near) {
  for (int c = from; c < cols; ++c) {
    const float dist = dots[c] + (norm_a + norms_b[c]);
    if (dist < near.second) {
      if (dist < near.best) {
        near.second = near.best;
        near.best = dist;
        near.arg = c;
      } else {
        near.second = dist;
      }
    }
    if (dist < col_best[c]) {
      col_best[c] = dist;
      col_arg[c] = row;
    }
  }
}

/// A row's scan before its first column.
inline RowNearest rowNearestStart() {
  return {std::numeric_limits<float>::max(), std::numeric_limits<float>::max(), -1};
}

/// The end of a vector scan (scanRowAvx2's 8 lanes, scanRowAvx512's 16): each lane kept its own nearest
/// (`best`, first column `arg`, -1 when it saw none) and second nearest; the row's nearest is the smallest
/// best, the lowest column on ties (the scalar scan's first occurrence), and its second nearest the smallest of
/// every second and of the other lanes' bests.
inline RowNearest mergeScanLanes(const float* best, const float* second, const int* arg, int lanes) {
  RowNearest out = rowNearestStart();
  int chosen = -1;
  for (int l = 0; l < lanes; ++l) {
    if (arg[l] < 0) continue;
    if (best[l] < out.best || (best[l] == out.best && arg[l] < out.arg)) {
      out.best = best[l];
      out.arg = arg[l];
      chosen = l;
    }
  }
  for (int l = 0; l < lanes; ++l) {
    out.second = std::min(out.second, second[l]);
    if (l != chosen && arg[l] >= 0) out.second = std::min(out.second, best[l]);
  }
  return out;
}

#if FOVEA_DESCRIPTOR_DOTS_AVX2
/// True when this CPU runs the AVX2 + FMA kernel.
inline bool descriptorDotsAvx2Available() {
  static const bool available = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && !cpuBaselineForced();
  return available;
}

namespace detail {

// Six rows of A (row stride a_stride floats) against one panel: out[i][0..16) = scale * a_i . b_j. The twelve
// accumulators are named, not an array: GCC kept an array of them on the stack, storing every one after each
// FMA (half the kernel's speed).
__attribute__((target("avx2,fma"))) inline void dotsSixRowsAvx2(const float* a, std::size_t a_stride, const float* panel,
                                                                 int dims, float scale, float* out, std::size_t out_stride) {
  __m256 c00 = _mm256_setzero_ps(), c01 = c00, c10 = c00, c11 = c00, c20 = c00, c21 = c00;
  __m256 c30 = c00, c31 = c00, c40 = c00, c41 = c00, c50 = c00, c51 = c00;
  const float *a0 = a, *a1 = a + a_stride, *a2 = a + 2 * a_stride, *a3 = a + 3 * a_stride, *a4 = a + 4 * a_stride,
              *a5 = a + 5 * a_stride;
  for (int k = 0; k < dims; ++k, panel += 16) {
    const __m256 b0 = _mm256_loadu_ps(panel), b1 = _mm256_loadu_ps(panel + 8);
    __m256 x = _mm256_broadcast_ss(a0 + k);
    c00 = _mm256_fmadd_ps(x, b0, c00);
    c01 = _mm256_fmadd_ps(x, b1, c01);
    x = _mm256_broadcast_ss(a1 + k);
    c10 = _mm256_fmadd_ps(x, b0, c10);
    c11 = _mm256_fmadd_ps(x, b1, c11);
    x = _mm256_broadcast_ss(a2 + k);
    c20 = _mm256_fmadd_ps(x, b0, c20);
    c21 = _mm256_fmadd_ps(x, b1, c21);
    x = _mm256_broadcast_ss(a3 + k);
    c30 = _mm256_fmadd_ps(x, b0, c30);
    c31 = _mm256_fmadd_ps(x, b1, c31);
    x = _mm256_broadcast_ss(a4 + k);
    c40 = _mm256_fmadd_ps(x, b0, c40);
    c41 = _mm256_fmadd_ps(x, b1, c41);
    x = _mm256_broadcast_ss(a5 + k);
    c50 = _mm256_fmadd_ps(x, b0, c50);
    c51 = _mm256_fmadd_ps(x, b1, c51);
  }
  const __m256 s = _mm256_set1_ps(scale);
  // (A lambda would not inherit the target attribute; the intrinsics need it.)
  const __m256 lo[6] = {c00, c10, c20, c30, c40, c50}, hi[6] = {c01, c11, c21, c31, c41, c51};
  for (int row = 0; row < 6; ++row) {
    _mm256_storeu_ps(out + static_cast<std::size_t>(row) * out_stride, _mm256_mul_ps(lo[row], s));
    _mm256_storeu_ps(out + static_cast<std::size_t>(row) * out_stride + 8, _mm256_mul_ps(hi[row], s));
  }
}

__attribute__((target("avx2,fma"))) inline void dotsRowsAvx2(const float* a, std::size_t a_stride, const DescriptorPanels& B,
                                                              float scale, float* out, std::size_t out_stride) {
  for (int p = 0; p < B.panels; ++p) {
    dotsSixRowsAvx2(a, a_stride, B.values.data() + static_cast<std::size_t>(p) * 16 * static_cast<std::size_t>(B.dims),
                    B.dims, scale, out + static_cast<std::size_t>(p) * 16, out_stride);
  }
}

}  // namespace detail

/// out (rows x B.paddedRows(), row stride out_stride) = scale * A_rows . B^T, for the CV_32F rows of `A_rows`
/// (the same dims as B). Call only when descriptorDotsAvx2Available().
inline void descriptorDotsAvx2(const cv::Mat& A_rows, const DescriptorPanels& B, float scale, float* out,
                               std::size_t out_stride) {
  const auto a_stride = static_cast<std::size_t>(A_rows.step1());
  const float* a = A_rows.ptr<float>(0);
  int r = 0;
  // Six rows at a time: 12 accumulators + 2 panel vectors + 1 broadcast fill 15 of the 16 ymm registers.
  for (; r + 6 <= A_rows.rows; r += 6) {
    detail::dotsRowsAvx2(a + static_cast<std::size_t>(r) * a_stride, a_stride, B, scale,
                         out + static_cast<std::size_t>(r) * out_stride, out_stride);
  }
  const int left = A_rows.rows - r;
  if (left == 0) return;
  // The last 1-5 rows: zero-padded to six in a scratch block, their products copied out.
  std::vector<float> rows_in(6 * a_stride, 0.0f), rows_out(6 * out_stride);
  std::copy(a + static_cast<std::size_t>(r) * a_stride, a + static_cast<std::size_t>(r + left) * a_stride, rows_in.begin());
  detail::dotsRowsAvx2(rows_in.data(), a_stride, B, scale, rows_out.data(), out_stride);
  std::copy(rows_out.begin(), rows_out.begin() + static_cast<std::ptrdiff_t>(left * out_stride),
            out + static_cast<std::size_t>(r) * out_stride);
}
/// Scans row `row` of the products (`dots`, -2 a.b for the first `cols` columns): distances dots[c] + norm_a +
/// norms_b[c]; returns the row's two smallest and the first column holding the smallest, and lowers
/// col_best[c] / sets col_arg[c] = row where this row is strictly nearer. The same results as matchFeatures'
/// scalar scan, ties included (first occurrence wins): eight lanes each keep their own first-best, merged by
/// value then index, and the columns past the last multiple of eight go through scanRowScalar.
__attribute__((target("avx2,fma"))) inline RowNearest scanRowAvx2(const float* dots, int cols, float norm_a,
                                                                   const float* norms_b, float* col_best, int* col_arg,
                                                                   int row) {
  const float kMax = std::numeric_limits<float>::max();
  __m256 b1 = _mm256_set1_ps(kMax), b2 = b1;
  __m256i a1 = _mm256_set1_epi32(-1), idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i eight = _mm256_set1_epi32(8), row_v = _mm256_set1_epi32(row);
  const __m256 na = _mm256_set1_ps(norm_a);
  const int vec_cols = cols & ~7;
  for (int c = 0; c < vec_cols; c += 8) {
    const __m256 dist = _mm256_add_ps(_mm256_loadu_ps(dots + c), _mm256_add_ps(na, _mm256_loadu_ps(norms_b + c)));
    const __m256 lt1 = _mm256_cmp_ps(dist, b1, _CMP_LT_OQ), lt2 = _mm256_cmp_ps(dist, b2, _CMP_LT_OQ);
    b2 = _mm256_blendv_ps(_mm256_blendv_ps(b2, dist, lt2), b1, lt1);  // second = lt1 ? old best : lt2 ? dist : second
    b1 = _mm256_blendv_ps(b1, dist, lt1);
    a1 = _mm256_blendv_epi8(a1, idx, _mm256_castps_si256(lt1));
    const __m256 cb = _mm256_loadu_ps(col_best + c);
    const __m256 ltc = _mm256_cmp_ps(dist, cb, _CMP_LT_OQ);
    _mm256_storeu_ps(col_best + c, _mm256_blendv_ps(cb, dist, ltc));
    auto* ca_ptr = reinterpret_cast<__m256i*>(col_arg + c);
    _mm256_storeu_si256(ca_ptr, _mm256_blendv_epi8(_mm256_loadu_si256(ca_ptr), row_v, _mm256_castps_si256(ltc)));
    idx = _mm256_add_epi32(idx, eight);
  }
  alignas(32) float lane_b1[8], lane_b2[8];
  alignas(32) int lane_a1[8];
  _mm256_store_ps(lane_b1, b1);
  _mm256_store_ps(lane_b2, b2);
  _mm256_store_si256(reinterpret_cast<__m256i*>(lane_a1), a1);
  RowNearest out = mergeScanLanes(lane_b1, lane_b2, lane_a1, 8);
  scanRowScalar(dots, vec_cols, cols, norm_a, norms_b, col_best, col_arg, row, out);
  return out;
}
#else
inline bool descriptorDotsAvx2Available() { return false; }
inline void descriptorDotsAvx2(const cv::Mat&, const DescriptorPanels&, float, float*, std::size_t) {}
#endif

}  // namespace fovea::sfm
