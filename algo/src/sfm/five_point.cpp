// The five-point solver (see five_point.hpp for the formulation).
#include "fovea/algo/sfm/five_point.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <complex>
#include <cstdint>

namespace fovea::sfm {

namespace {

// Polynomials of degree <= 3 in x, y, z as 20 coefficients: the ten cubic monomials first (the ones the
// elimination removes), then x^2 xy xz y^2 yz z^2 x y z 1 (the quotient basis, in the action matrix's order).
constexpr int kMonomials = 20;
using Poly = std::array<double, kMonomials>;
constexpr std::array<std::array<int, 3>, kMonomials> kExponents = {{
    {3, 0, 0}, {2, 1, 0}, {2, 0, 1}, {1, 2, 0}, {1, 1, 1}, {1, 0, 2}, {0, 3, 0}, {0, 2, 1}, {0, 1, 2}, {0, 0, 3},
    {2, 0, 0}, {1, 1, 0}, {1, 0, 1}, {0, 2, 0}, {0, 1, 1}, {0, 0, 2}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, 0, 0},
}};
constexpr int kX = 16, kY = 17, kZ = 18, kOne = 19;

// kProduct[i][j]: the index of monomial i times monomial j, or -1 above degree 3.
constexpr std::array<std::array<std::int8_t, kMonomials>, kMonomials> makeProductTable() {
  std::array<std::array<std::int8_t, kMonomials>, kMonomials> table{};
  for (int i = 0; i < kMonomials; ++i) {
    for (int j = 0; j < kMonomials; ++j) {
      const int a = kExponents[i][0] + kExponents[j][0], b = kExponents[i][1] + kExponents[j][1],
                c = kExponents[i][2] + kExponents[j][2];
      table[i][j] = -1;
      for (int k = 0; k < kMonomials; ++k) {
        if (kExponents[k][0] == a && kExponents[k][1] == b && kExponents[k][2] == c) table[i][j] = static_cast<std::int8_t>(k);
      }
    }
  }
  return table;
}
constexpr auto kProduct = makeProductTable();

// Products here never exceed degree 3 (linear x linear x linear), so no term is dropped.
Poly mul(const Poly& p, const Poly& q) {
  Poly r{};
  for (int i = 0; i < kMonomials; ++i) {
    if (p[i] == 0) continue;
    for (int j = 0; j < kMonomials; ++j) {
      if (q[j] != 0) r[kProduct[i][j]] += p[i] * q[j];
    }
  }
  return r;
}

Poly add(const Poly& p, const Poly& q, double q_scale = 1) {
  Poly r;
  for (int i = 0; i < kMonomials; ++i) r[i] = p[i] + q_scale * q[i];
  return r;
}

}  // namespace

int solveFivePoint(const FivePointSample& s, std::array<Eigen::Matrix3d, 10>& out) {
  // x2^T E x1 = sum_rc x2_r E_rc x1_c: one row per pair over E's entries in row-major order.
  Eigen::Matrix<double, 9, 5> At;
  for (int i = 0; i < 5; ++i) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) At(3 * r + c, i) = s.x2[static_cast<std::size_t>(i)](r) * s.x1[static_cast<std::size_t>(i)](c);
    }
  }
  // The null space of the 5x9 system: the last four columns of Q in the QR of its transpose.
  const Eigen::HouseholderQR<Eigen::Matrix<double, 9, 5>> qr(At);
  const Eigen::Matrix<double, 9, 9> Q = qr.householderQ();
  std::array<std::array<Poly, 3>, 3> E{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      Poly& p = E[r][c];
      p[kX] = Q(3 * r + c, 5);
      p[kY] = Q(3 * r + c, 6);
      p[kZ] = Q(3 * r + c, 7);
      p[kOne] = Q(3 * r + c, 8);
    }
  }
  Eigen::Matrix<double, 10, kMonomials> M;
  const Poly det = add(add(mul(E[0][0], add(mul(E[1][1], E[2][2]), mul(E[1][2], E[2][1]), -1)),
                           mul(E[0][1], add(mul(E[1][0], E[2][2]), mul(E[1][2], E[2][0]), -1)), -1),
                       mul(E[0][2], add(mul(E[1][0], E[2][1]), mul(E[1][1], E[2][0]), -1)));
  for (int k = 0; k < kMonomials; ++k) M(0, k) = det[k];
  std::array<std::array<Poly, 3>, 3> EEt{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      EEt[i][j] = add(add(mul(E[i][0], E[j][0]), mul(E[i][1], E[j][1])), mul(E[i][2], E[j][2]));
    }
  }
  const Poly trace = add(add(EEt[0][0], EEt[1][1]), EEt[2][2]);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      Poly c = mul(trace, E[i][j]);
      for (int k = 0; k < 3; ++k) c = add(c, mul(EEt[i][k], E[k][j]), -2);
      for (int m = 0; m < kMonomials; ++m) M(1 + 3 * i + j, m) = c[m];
    }
  }
  // Eliminate the cubic monomials: cubic_k = -G.row(k) . basis.
  const Eigen::PartialPivLU<Eigen::Matrix<double, 10, 10>> lu(M.leftCols<10>());
  if (!(std::abs(lu.determinant()) > 1e-300)) return 0;
  const Eigen::Matrix<double, 10, 10> G = lu.solve(M.rightCols<10>());
  if (!G.allFinite()) return 0;
  // Multiplication by x on the basis b = (x^2 xy xz y^2 yz z^2 x y z 1): x b_0..x b_5 are the cubics x^3, x^2y,
  // x^2z, xy^2, xyz, xz^2 (rows 0-5 of G), and x b_6..x b_9 are x^2, xy, xz, x.
  Eigen::Matrix<double, 10, 10> action = Eigen::Matrix<double, 10, 10>::Zero();
  action.topRows<6>() = -G.topRows<6>();
  action(6, 0) = 1;
  action(7, 1) = 1;
  action(8, 2) = 1;
  action(9, 6) = 1;
  const Eigen::EigenSolver<Eigen::Matrix<double, 10, 10>> eig(action, true);
  if (eig.info() != Eigen::Success) return 0;
  int count = 0;
  for (int i = 0; i < 10; ++i) {
    const std::complex<double> lambda = eig.eigenvalues()(i);
    if (std::abs(lambda.imag()) > 1e-8 * (1 + std::abs(lambda.real()))) continue;
    const Eigen::Matrix<double, 10, 1> v = eig.eigenvectors().col(i).real();
    if (std::abs(v(9)) < 1e-12 * v.norm()) continue;  // a solution at infinity
    const double x = v(6) / v(9), y = v(7) / v(9), z = v(8) / v(9);
    Eigen::Matrix3d e;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) e(r, c) = x * Q(3 * r + c, 5) + y * Q(3 * r + c, 6) + z * Q(3 * r + c, 7) + Q(3 * r + c, 8);
    }
    const double norm = e.norm();
    if (!(norm > 0) || !std::isfinite(norm)) continue;
    out[static_cast<std::size_t>(count++)] = e / norm;
  }
  return count;
}

}  // namespace fovea::sfm
