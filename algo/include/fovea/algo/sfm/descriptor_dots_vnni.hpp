// -2 a.b for uint8 descriptor rows in integer arithmetic: AVX-512 VNNI's vpdpbusd multiplies 64 byte pairs
// and sums them four by four into 16 int32 lanes in one instruction, four times the products per instruction of
// descriptor_dots.hpp's AVX2 float FMA kernel, on a quarter of the panel bytes. Used by matchFeatures when
// the CPU has AVX512F + AVX512BW + AVX512VNNI (checked at run time) and both descriptor sets are uint8.
//
// vpdpbusd takes one operand unsigned and the other signed, and SIFT's bytes run to 255 on both sides, so A's
// rows go in shifted, a - 128 (exactly a ^ 0x80 read as int8), and the shift comes back per column:
//   a.b = (a - 128).b + 128 * sum(b).
// Every value is an exact integer (|a.b| <= 128 * 255^2 < 2^24), so the float out is the AVX2 kernel's and
// cv::gemm's bits (tested), and matching gives the same matches whichever kernel runs. The scan of the
// products for the nearest neighbours runs in AVX-512 too (scanRowAvx512).
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <limits>
#include <opencv2/core.hpp>
#include <vector>

#include "fovea/algo/core/assert.hpp"
#include "fovea/algo/core/cpu_features.hpp"
#include "fovea/algo/sfm/descriptor_dots.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#define FOVEA_DESCRIPTOR_DOTS_VNNI 1
#endif

namespace fovea::sfm {

/// The second matrix's uint8 rows packed for the kernel: panels of 16 rows (an even number of panels, the
/// last ones zero-padded); panel p holds, for each group g of four dimensions, 64 bytes: row 16p + j's values
/// 4g..4g+3 at bytes 4j..4j+3. `shift` is 128 * each packed row's sum (a.b's correction).
struct DescriptorPanelsU8 {
  std::vector<std::uint8_t> values;
  std::vector<std::int32_t> shift;
  int rows = 0, dims = 0, groups = 0, panels = 0;
  [[nodiscard]] int paddedRows() const { return panels * 16; }
  [[nodiscard]] std::size_t panelBytes() const { return static_cast<std::size_t>(groups) * 64; }
};

/// Packs B's CV_8U rows into panels; dimensions past B.cols up to a multiple of four are zero.
inline void packDescriptorPanelsU8(const cv::Mat& B, DescriptorPanelsU8& out) {
  FOVEA_ASSERT(B.type() == CV_8U, "the VNNI panels hold uint8 descriptors");
  out.rows = B.rows;
  out.dims = B.cols;
  out.groups = (B.cols + 3) / 4;
  out.panels = ((B.rows + 31) / 32) * 2;
  out.values.assign(static_cast<std::size_t>(out.panels) * out.panelBytes(), 0);
  out.shift.assign(static_cast<std::size_t>(out.paddedRows()), 0);
  for (int r = 0; r < B.rows; ++r) {
    const std::uint8_t* src = B.ptr<std::uint8_t>(r);
    std::uint8_t* panel = out.values.data() + static_cast<std::size_t>(r / 16) * out.panelBytes();
    std::int32_t sum = 0;
    for (int k = 0; k < B.cols; ++k) {
      panel[static_cast<std::size_t>(k / 4) * 64 + static_cast<std::size_t>(r % 16) * 4 + static_cast<std::size_t>(k % 4)] = src[k];
      sum += src[k];
    }
    out.shift[static_cast<std::size_t>(r)] = 128 * sum;
  }
}

/// The rows the kernel writes for `rows` rows of A: a multiple of eight.
[[nodiscard]] inline int vnniPaddedRowsOf(int rows) { return (rows + 7) / 8 * 8; }

/// A's rows as the kernel reads them: a - 128 as int8, each row padded to the panels' dimension groups, the
/// row count padded to the kernel's eight. Reused across blocks (resized, not freed).
struct ShiftedRows {
  std::vector<std::int8_t> values;
  int rows = 0, stride = 0;
};

inline void shiftDescriptorRows(const cv::Mat& A, int r0, int r1, int groups, ShiftedRows& out) {
  FOVEA_ASSERT(A.type() == CV_8U && (A.cols + 3) / 4 == groups, "uint8 rows of the panels' dimensions");
  out.rows = r1 - r0;
  out.stride = groups * 4;
  const int padded_rows = vnniPaddedRowsOf(out.rows);
  // Padding bytes are -128 paired with B's zero padding, or rows whose products are never read.
  out.values.assign(static_cast<std::size_t>(padded_rows) * static_cast<std::size_t>(out.stride), std::int8_t{-128});
  for (int r = r0; r < r1; ++r) {
    const std::uint8_t* src = A.ptr<std::uint8_t>(r);
    std::int8_t* dst = out.values.data() + static_cast<std::size_t>(r - r0) * static_cast<std::size_t>(out.stride);
    for (int k = 0; k < A.cols; ++k) dst[k] = static_cast<std::int8_t>(src[k] ^ 0x80u);
  }
}

#if FOVEA_DESCRIPTOR_DOTS_VNNI
/// True when this CPU runs the AVX-512 VNNI kernel.
inline bool descriptorDotsVnniAvailable() {
  static const bool available = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                                __builtin_cpu_supports("avx512vnni") && !cpuBaselineForced();
  return available;
}

namespace detail {

#define FOVEA_VNNI_TARGET __attribute__((target("avx512f,avx512bw,avx512vnni")))

FOVEA_VNNI_TARGET inline __m512i broadcastGroup(const std::int8_t* row, int g) {
  std::int32_t four;
  std::memcpy(&four, row + 4 * g, 4);  // (no aliasing through an int32 pointer; compiles to a broadcast load)
  return _mm512_set1_epi32(four);
}

FOVEA_VNNI_TARGET inline void storeDots(__m512i acc, __m512i shift, __m512 scale, float* out) {
  // (The masked form: GCC 12's _mm512_cvtepi32_ps reads _mm512_undefined_ps(), which -Wuninitialized flags.)
  const __m512 value = _mm512_mask_cvtepi32_ps(_mm512_setzero_ps(), 0xFFFF, _mm512_add_epi32(acc, shift));
  _mm512_storeu_ps(out, _mm512_mul_ps(value, scale));
}

// Eight shifted rows of A against two panels (32 columns): 16 accumulators, two panel registers and one
// broadcast of 32 zmm registers. The accumulators are named, not an array, so that GCC keeps them in registers.
FOVEA_VNNI_TARGET inline void dotsEightRowsVnni(const std::int8_t* a, std::size_t a_stride, const std::uint8_t* p0,
                                                const std::uint8_t* p1, const std::int32_t* shift, int groups,
                                                float scale, float* out, std::size_t out_stride) {
  __m512i c00 = _mm512_setzero_si512(), c01 = c00, c10 = c00, c11 = c00, c20 = c00, c21 = c00, c30 = c00, c31 = c00;
  __m512i c40 = c00, c41 = c00, c50 = c00, c51 = c00, c60 = c00, c61 = c00, c70 = c00, c71 = c00;
  const std::int8_t *a0 = a, *a1 = a + a_stride, *a2 = a + 2 * a_stride, *a3 = a + 3 * a_stride,
                    *a4 = a + 4 * a_stride, *a5 = a + 5 * a_stride, *a6 = a + 6 * a_stride, *a7 = a + 7 * a_stride;
  for (int g = 0; g < groups; ++g) {
    const __m512i b0 = _mm512_loadu_si512(p0 + 64 * g), b1 = _mm512_loadu_si512(p1 + 64 * g);
    __m512i x = broadcastGroup(a0, g);
    c00 = _mm512_dpbusd_epi32(c00, b0, x);
    c01 = _mm512_dpbusd_epi32(c01, b1, x);
    x = broadcastGroup(a1, g);
    c10 = _mm512_dpbusd_epi32(c10, b0, x);
    c11 = _mm512_dpbusd_epi32(c11, b1, x);
    x = broadcastGroup(a2, g);
    c20 = _mm512_dpbusd_epi32(c20, b0, x);
    c21 = _mm512_dpbusd_epi32(c21, b1, x);
    x = broadcastGroup(a3, g);
    c30 = _mm512_dpbusd_epi32(c30, b0, x);
    c31 = _mm512_dpbusd_epi32(c31, b1, x);
    x = broadcastGroup(a4, g);
    c40 = _mm512_dpbusd_epi32(c40, b0, x);
    c41 = _mm512_dpbusd_epi32(c41, b1, x);
    x = broadcastGroup(a5, g);
    c50 = _mm512_dpbusd_epi32(c50, b0, x);
    c51 = _mm512_dpbusd_epi32(c51, b1, x);
    x = broadcastGroup(a6, g);
    c60 = _mm512_dpbusd_epi32(c60, b0, x);
    c61 = _mm512_dpbusd_epi32(c61, b1, x);
    x = broadcastGroup(a7, g);
    c70 = _mm512_dpbusd_epi32(c70, b0, x);
    c71 = _mm512_dpbusd_epi32(c71, b1, x);
  }
  const __m512 s = _mm512_set1_ps(scale);
  const __m512i sh0 = _mm512_loadu_si512(shift), sh1 = _mm512_loadu_si512(shift + 16);
  const __m512i lo[8] = {c00, c10, c20, c30, c40, c50, c60, c70}, hi[8] = {c01, c11, c21, c31, c41, c51, c61, c71};
  for (int row = 0; row < 8; ++row) {
    storeDots(lo[row], sh0, s, out + static_cast<std::size_t>(row) * out_stride);
    storeDots(hi[row], sh1, s, out + static_cast<std::size_t>(row) * out_stride + 16);
  }
}

}  // namespace detail

/// out (A.rows x B.paddedRows(), row stride out_stride, which must hold eight rows past every multiple of
/// eight: the caller's block is sized for vnniPaddedRowsOf(rows)) = scale * A.B^T for shifted rows A. Call only when
/// descriptorDotsVnniAvailable().
inline void descriptorDotsVnni(const ShiftedRows& A, const DescriptorPanelsU8& B, float scale, float* out,
                               std::size_t out_stride) {
  const auto a_stride = static_cast<std::size_t>(A.stride);
  for (int r = 0; r < A.rows; r += 8) {
    const std::int8_t* a = A.values.data() + static_cast<std::size_t>(r) * a_stride;
    for (int p = 0; p < B.panels; p += 2) {
      detail::dotsEightRowsVnni(a, a_stride, B.values.data() + static_cast<std::size_t>(p) * B.panelBytes(),
                                B.values.data() + static_cast<std::size_t>(p + 1) * B.panelBytes(),
                                B.shift.data() + static_cast<std::size_t>(p) * 16, B.groups, scale,
                                out + static_cast<std::size_t>(r) * out_stride + static_cast<std::size_t>(p) * 16,
                                out_stride);
    }
  }
}

/// scanRowAvx2 in 2 x 16 lanes, for the VNNI kernel's products (that CPU has AVX-512F): the same nearest,
/// second nearest and column nearest as scanRowScalar, ties included (each lane keeps its own first best; lanes
/// merge by value, then column). With the VNNI products the scan had become half of a pair's matching time.
/// Two sets of lanes, over alternate blocks of 16 columns, halve the chain a lane's best and second best form
/// from one block to the next (a compare's latency each), which bound the loop at one set; best and second
/// best are a min and a max of the same values the selects chose before, so the bits are the same.
namespace detail {

// One set of 16 lanes of scanRowAvx512: each lane's best, second best and the best's column.
struct ScanLanes16 {
  __m512 b1, b2;
  __m512i a1;
};

// One block of 16 columns from c into a set of lanes: its best (strictly lower: the first column of a tie
// stays), second best (min(second, max(best, d)): the old best where d beat it, else d where d beat the
// second), and the columns' nearest rows.
FOVEA_VNNI_TARGET __attribute__((always_inline)) inline void scanBlockAvx512(ScanLanes16& l, const float* dots,
                                                                             const float* norms_b, __m512 na,
                                                                             float* col_best, int* col_arg,
                                                                             __m512i row_v, int c) {
  const __m512 dist = _mm512_add_ps(_mm512_loadu_ps(dots + c), _mm512_add_ps(na, _mm512_loadu_ps(norms_b + c)));
  const __mmask16 lt1 = _mm512_cmp_ps_mask(dist, l.b1, _CMP_LT_OQ);
  // (the masked forms with every lane set: GCC 12's _mm512_min_ps passes an undefined vector through, which
  // -Wuninitialized reports)
  constexpr __mmask16 kAll = 0xFFFF;
  l.b2 = _mm512_mask_min_ps(l.b2, kAll, l.b2, _mm512_mask_max_ps(dist, kAll, l.b1, dist));
  l.b1 = _mm512_mask_min_ps(l.b1, kAll, l.b1, dist);
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  l.a1 = _mm512_mask_mov_epi32(l.a1, lt1, _mm512_add_epi32(lane, _mm512_set1_epi32(c)));
  const __mmask16 ltc = _mm512_cmp_ps_mask(dist, _mm512_loadu_ps(col_best + c), _CMP_LT_OQ);
  _mm512_mask_storeu_ps(col_best + c, ltc, dist);
  _mm512_mask_storeu_epi32(col_arg + c, ltc, row_v);
}

}  // namespace detail

FOVEA_VNNI_TARGET inline RowNearest scanRowAvx512(const float* dots, int cols, float norm_a, const float* norms_b,
                                                  float* col_best, int* col_arg, int row) {
  const float kMax = std::numeric_limits<float>::max();
  detail::ScanLanes16 even{_mm512_set1_ps(kMax), _mm512_set1_ps(kMax), _mm512_set1_epi32(-1)}, odd = even;
  const __m512i row_v = _mm512_set1_epi32(row);
  const __m512 na = _mm512_set1_ps(norm_a);
  const int pair_cols = cols & ~31, vec_cols = cols & ~15;
  int c = 0;
  for (; c < pair_cols; c += 32) {
    detail::scanBlockAvx512(even, dots, norms_b, na, col_best, col_arg, row_v, c);
    detail::scanBlockAvx512(odd, dots, norms_b, na, col_best, col_arg, row_v, c + 16);
  }
  if (c < vec_cols) detail::scanBlockAvx512(even, dots, norms_b, na, col_best, col_arg, row_v, c);
  alignas(64) float lane_b1[32], lane_b2[32];
  alignas(64) int lane_a1[32];
  _mm512_store_ps(lane_b1, even.b1);
  _mm512_store_ps(lane_b1 + 16, odd.b1);
  _mm512_store_ps(lane_b2, even.b2);
  _mm512_store_ps(lane_b2 + 16, odd.b2);
  _mm512_store_si512(lane_a1, even.a1);
  _mm512_store_si512(lane_a1 + 16, odd.a1);
  RowNearest out = mergeScanLanes(lane_b1, lane_b2, lane_a1, 32);
  scanRowScalar(dots, vec_cols, cols, norm_a, norms_b, col_best, col_arg, row, out);
  return out;
}

#undef FOVEA_VNNI_TARGET
#else
inline bool descriptorDotsVnniAvailable() { return false; }
inline void descriptorDotsVnni(const ShiftedRows&, const DescriptorPanelsU8&, float, float*, std::size_t) {}
#endif


}  // namespace fovea::sfm
