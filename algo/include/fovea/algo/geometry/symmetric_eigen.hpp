// Eigenvectors of a small fixed-size symmetric matrix by cyclic Jacobi rotations (Golub & Van Loan, "Matrix
// Computations", 4th ed., sec. 8.5). For the 4x4 normal matrices of triangulation: as accurate as
// Eigen::SelfAdjointEigenSolver there (Jacobi has high relative accuracy), allocation-free, and a fraction of
// that template's compile time (it cost each SfM translation unit ~4 s).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>

namespace fovea::geo {

/// Diagonalises symmetric `a` in place (V^T a V = diag) and returns V's column of the smallest eigenvalue.
/// Stops when the off-diagonal part is below machine precision relative to the matrix, or after 16 sweeps
/// (4x4 converges in 4-6).
template <class S, int N>
[[nodiscard]] Eigen::Matrix<S, N, 1> smallestEigenvectorSymmetric(Eigen::Matrix<S, N, N> a) {
  Eigen::Matrix<S, N, N> v = Eigen::Matrix<S, N, N>::Identity();
  const S eps = std::numeric_limits<S>::epsilon();
  const S scale2 = a.squaredNorm();
  for (int sweep = 0; sweep < 16; ++sweep) {
    S off2 = S(0);
    for (int p = 0; p < N; ++p)
      for (int q = p + 1; q < N; ++q) off2 += a(p, q) * a(p, q);
    if (!(off2 > eps * eps * scale2)) break;
    for (int p = 0; p < N; ++p) {
      for (int q = p + 1; q < N; ++q) {
        const S apq = a(p, q);
        if (apq == S(0)) continue;
        // The rotation J(p, q, theta) that zeroes a(p, q): t = tan(theta), the smaller root, for stability.
        const S tau = (a(q, q) - a(p, p)) / (S(2) * apq);
        const S t = (tau >= S(0) ? S(1) : S(-1)) / (std::abs(tau) + std::sqrt(S(1) + tau * tau));
        const S c = S(1) / std::sqrt(S(1) + t * t);
        const S s = t * c;
        for (int k = 0; k < N; ++k) {  // a <- a J
          const S akp = a(k, p), akq = a(k, q);
          a(k, p) = c * akp - s * akq;
          a(k, q) = s * akp + c * akq;
        }
        for (int k = 0; k < N; ++k) {  // a <- J^T a
          const S apk = a(p, k), aqk = a(q, k);
          a(p, k) = c * apk - s * aqk;
          a(q, k) = s * apk + c * aqk;
        }
        for (int k = 0; k < N; ++k) {  // v <- v J
          const S vkp = v(k, p), vkq = v(k, q);
          v(k, p) = c * vkp - s * vkq;
          v(k, q) = s * vkp + c * vkq;
        }
      }
    }
  }
  int smallest = 0;
  for (int i = 1; i < N; ++i)
    if (a(i, i) < a(smallest, smallest)) smallest = i;
  return v.col(smallest);
}

}  // namespace fovea::geo
