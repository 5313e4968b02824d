// In-place dense Cholesky factorisation and solve on caller-owned storage: the reduced camera system of bundle
// adjustment, without the heap buffers Eigen's blocked LLT may take for large matrices.
#pragma once

#include <cmath>
#include <cstddef>

namespace fovea::sfm {

/// Factors the symmetric positive-definite n x n matrix held row-major in `a` (row stride `stride` scalars) as
/// L L^T, reading only the lower triangle and overwriting it with L (Cholesky-Banachiewicz order: every inner
/// product runs along two contiguous rows). Returns false when a pivot is not positive and finite (the matrix
/// is not positive definite to working precision); `a` is then partly overwritten.
template <class S>
[[nodiscard]] bool choleskyFactor(S* a, int n, std::size_t stride) {
  for (int i = 0; i < n; ++i) {
    S* row_i = a + static_cast<std::size_t>(i) * stride;
    for (int j = 0; j <= i; ++j) {
      const S* row_j = a + static_cast<std::size_t>(j) * stride;
      S sum = row_i[j];
      for (int k = 0; k < j; ++k) sum -= row_i[k] * row_j[k];
      if (i == j) {
        if (!(sum > S(0)) || !std::isfinite(sum)) return false;
        row_i[i] = std::sqrt(sum);
      } else {
        row_i[j] = sum / row_j[j];
      }
    }
  }
  return true;
}

/// Solves L L^T x = b in place (`b` becomes x) with the factor left in `a` by choleskyFactor. Both passes walk
/// rows of L, so the back substitution scatters instead of reading columns.
template <class S>
void choleskySolve(const S* a, int n, std::size_t stride, S* b) {
  for (int i = 0; i < n; ++i) {
    const S* row_i = a + static_cast<std::size_t>(i) * stride;
    S sum = b[i];
    for (int k = 0; k < i; ++k) sum -= row_i[k] * b[k];
    b[i] = sum / row_i[i];
  }
  for (int i = n - 1; i >= 0; --i) {
    const S* row_i = a + static_cast<std::size_t>(i) * stride;
    b[i] /= row_i[i];
    const S xi = b[i];
    for (int k = 0; k < i; ++k) b[k] -= row_i[k] * xi;
  }
}

}  // namespace fovea::sfm
