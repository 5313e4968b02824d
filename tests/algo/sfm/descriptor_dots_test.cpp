// Tests for fovea/algo/sfm/descriptor_dots.hpp and descriptor_dots_vnni.hpp: the AVX2 and VNNI kernels give cv::gemm's bits for SIFT-like (0..255)
// descriptors, for every row remainder (1-5 rows past a multiple of 6) and a padded last panel; the AVX2
// nearest-neighbour scan gives the scalar scan's nearest, second nearest and column nearest, ties included.
#include <catch2/catch.hpp>
#include <initializer_list>
#include <limits>
#include <vector>
#include <opencv2/core.hpp>

#include "fovea/algo/sfm/descriptor_dots.hpp"
#include "fovea/algo/sfm/descriptor_dots_vnni.hpp"

using fovea::sfm::DescriptorPanels;

namespace {

using ScanRow = fovea::sfm::RowNearest (*)(const float*, int, float, const float*, float*, int*, int);

// A vector scan against the scalar scan matchFeatures uses without it, over every column: 40 rows of small
// integer distances (so that equal values, ties, are common) for each column count. (Unused on ARM, where
// neither vector scan exists.)
[[maybe_unused]] void checkScanAgainstScalar(ScanRow scan, unsigned seed, std::initializer_list<int> column_counts) {
  cv::RNG rng(seed);
  for (const int cols : column_counts) {
    std::vector<float> col_best(static_cast<std::size_t>(cols), std::numeric_limits<float>::max()), ref_best = col_best;
    std::vector<int> col_arg(static_cast<std::size_t>(cols), -1), ref_arg = col_arg;
    std::vector<float> norms_b(static_cast<std::size_t>(cols));
    for (float& n : norms_b) n = static_cast<float>(rng.uniform(0, 20));
    int differ = 0;
    for (int row = 0; row < 40; ++row) {
      std::vector<float> dots(static_cast<std::size_t>(cols));
      for (float& d : dots) d = -2.0f * static_cast<float>(rng.uniform(0, 12));
      const float norm_a = static_cast<float>(rng.uniform(0, 20));
      const auto got = scan(dots.data(), cols, norm_a, norms_b.data(), col_best.data(), col_arg.data(), row);
      auto ref = fovea::sfm::rowNearestStart();
      fovea::sfm::scanRowScalar(dots.data(), 0, cols, norm_a, norms_b.data(), ref_best.data(), ref_arg.data(), row, ref);
      differ += (got.best != ref.best || got.second != ref.second || got.arg != ref.arg) ? 1 : 0;
    }
    INFO(cols << " columns");
    CHECK(differ == 0);
    CHECK(col_best == ref_best);
    CHECK(col_arg == ref_arg);
  }
}

}  // namespace

TEST_CASE("the descriptor-product kernel equals cv::gemm bit for bit", "[algo][sfm]") {
  if (!fovea::sfm::descriptorDotsAvx2Available()) {
    WARN("SKIPPED: this CPU has no AVX2 + FMA (or is not x86-64): matching uses cv::gemm, nothing to compare");
    return;
  }
  cv::RNG rng(11);
  for (const int a_rows : {1, 5, 6, 13, 256}) {
    for (const int b_rows : {1, 16, 45}) {
      cv::Mat a8(a_rows, 128, CV_8U), b8(b_rows, 128, CV_8U);
      rng.fill(a8, cv::RNG::UNIFORM, 0, 256);
      rng.fill(b8, cv::RNG::UNIFORM, 0, 256);
      cv::Mat A, B, expected;
      a8.convertTo(A, CV_32F);
      b8.convertTo(B, CV_32F);
      cv::gemm(A, B, -2.0, cv::noArray(), 0.0, expected, cv::GEMM_2_T);
      DescriptorPanels panels;
      fovea::sfm::packDescriptorPanels(B, panels);
      REQUIRE(panels.paddedRows() >= b_rows);
      REQUIRE(panels.paddedRows() % 16 == 0);
      std::vector<float> out(static_cast<std::size_t>(a_rows) * static_cast<std::size_t>(panels.paddedRows()), 1e30f);
      fovea::sfm::descriptorDotsAvx2(A, panels, -2.0f, out.data(), static_cast<std::size_t>(panels.paddedRows()));
      int differ = 0;
      for (int r = 0; r < a_rows; ++r) {
        for (int c = 0; c < b_rows; ++c) {
          differ += out[static_cast<std::size_t>(r * panels.paddedRows() + c)] != expected.at<float>(r, c) ? 1 : 0;
        }
        for (int c = b_rows; c < panels.paddedRows(); ++c) {  // the padding's products are zero
          differ += out[static_cast<std::size_t>(r * panels.paddedRows() + c)] != 0.0f ? 1 : 0;
        }
      }
      INFO(a_rows << " x " << b_rows);
      CHECK(differ == 0);
    }
  }
}

TEST_CASE("the AVX2 nearest-neighbour scan equals the scalar scan, ties included", "[algo][sfm]") {
  if (!fovea::sfm::descriptorDotsAvx2Available()) {
    WARN("SKIPPED: this CPU has no AVX2 + FMA (or is not x86-64): matching scans in scalar code");
    return;
  }
#if FOVEA_DESCRIPTOR_DOTS_AVX2  // (the scan exists only in x86-64 builds)
  checkScanAgainstScalar(fovea::sfm::scanRowAvx2, 5, {1, 7, 8, 29, 300});
#endif
}

TEST_CASE("the VNNI descriptor-product kernel equals cv::gemm bit for bit", "[algo][sfm]") {
  if (!fovea::sfm::descriptorDotsVnniAvailable()) {
    WARN("SKIPPED: this CPU has no AVX-512 VNNI (or is not x86-64): matching uses the AVX2 kernel or cv::gemm");
    return;
  }
  cv::RNG rng(13);
  // Row counts around the kernel's eight and the 32-column panel pairs; 128 dimensions (SIFT) and 5 (a last
  // group of four padded); values spanning 0..255, the extremes included.
  for (const int dims : {128, 5}) {
    for (const int a_rows : {1, 7, 8, 9, 96}) {
      for (const int b_rows : {1, 16, 31, 32, 45}) {
        cv::Mat a8(a_rows, dims, CV_8U), b8(b_rows, dims, CV_8U);
        rng.fill(a8, cv::RNG::UNIFORM, 0, 256);
        rng.fill(b8, cv::RNG::UNIFORM, 0, 256);
        a8.row(0).setTo(255);
        b8.row(0).setTo(255);
        if (b_rows > 1) b8.row(b_rows - 1).setTo(0);
        cv::Mat A, B, expected;
        a8.convertTo(A, CV_32F);
        b8.convertTo(B, CV_32F);
        cv::gemm(A, B, -2.0, cv::noArray(), 0.0, expected, cv::GEMM_2_T);
        fovea::sfm::DescriptorPanelsU8 panels;
        fovea::sfm::packDescriptorPanelsU8(b8, panels);
        REQUIRE(panels.paddedRows() >= b_rows);
        REQUIRE(panels.paddedRows() % 32 == 0);
        fovea::sfm::ShiftedRows shifted;
        fovea::sfm::shiftDescriptorRows(a8, 0, a_rows, panels.groups, shifted);
        const auto stride = static_cast<std::size_t>(panels.paddedRows());
        std::vector<float> out(static_cast<std::size_t>(fovea::sfm::vnniPaddedRowsOf(a_rows)) * stride, 1e30f);
        fovea::sfm::descriptorDotsVnni(shifted, panels, -2.0f, out.data(), stride);
        int differ = 0;
        for (int r = 0; r < a_rows; ++r) {
          for (int c = 0; c < b_rows; ++c) differ += out[r * stride + c] != expected.at<float>(r, c) ? 1 : 0;
          for (int c = b_rows; c < panels.paddedRows(); ++c) differ += out[r * stride + c] != 0.0f ? 1 : 0;
        }
        INFO(a_rows << " x " << b_rows << " x " << dims);
        CHECK(differ == 0);
      }
    }
  }
}

TEST_CASE("the AVX-512 nearest-neighbour scan equals the scalar scan, ties included", "[algo][sfm]") {
  if (!fovea::sfm::descriptorDotsVnniAvailable()) {
    WARN("SKIPPED: this CPU has no AVX-512 VNNI (or is not x86-64): the AVX-512 scan is not used");
    return;
  }
#if FOVEA_DESCRIPTOR_DOTS_VNNI
  checkScanAgainstScalar(fovea::sfm::scanRowAvx512, 7, {1, 15, 16, 17, 31, 32, 33, 48, 63, 64, 300});
#endif
}
