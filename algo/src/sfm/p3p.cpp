// Grunert's P3P (see p3p.hpp for the formulation).
#include "fovea/algo/sfm/p3p.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>

#include "fovea/algo/sfm/evaluation.hpp"

namespace fovea::sfm {

namespace {

// Polynomials in v as coefficients by power, degree below N.
template <int N>
using PolyV = std::array<double, N>;

template <int A, int B>
PolyV<A + B - 1> mul(const PolyV<A>& p, const PolyV<B>& q) {
  PolyV<A + B - 1> r{};
  for (int i = 0; i < A; ++i) {
    for (int j = 0; j < B; ++j) r[static_cast<std::size_t>(i + j)] += p[static_cast<std::size_t>(i)] * q[static_cast<std::size_t>(j)];
  }
  return r;
}

template <int N>
double eval(const PolyV<N>& p, double v) {
  double r = 0;
  for (int i = N - 1; i >= 0; --i) r = r * v + p[static_cast<std::size_t>(i)];
  return r;
}

/// The real roots of the quartic sum c_k v^k: the companion matrix's real eigenvalues, each polished by Newton
/// steps on the polynomial. Leading coefficients that vanish against the others drop the degree. The companion
/// matrix has a fixed maximum size (no allocation) and one eigen-solver type serves every degree.
int realRoots(const PolyV<5>& c, std::array<double, 4>& roots) {
  double scale = 0;
  for (double x : c) scale = std::max(scale, std::abs(x));
  if (!(scale > 0)) return 0;
  int degree = 4;
  while (degree > 0 && std::abs(c[static_cast<std::size_t>(degree)]) <= 1e-12 * scale) --degree;
  if (degree == 0) return 0;
  using Companion = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;
  Companion companion = Companion::Zero(degree, degree);
  const double lead = c[static_cast<std::size_t>(degree)];
  for (int i = 0; i < degree; ++i) companion(0, i) = -c[static_cast<std::size_t>(degree - 1 - i)] / lead;
  for (int i = 1; i < degree; ++i) companion(i, i - 1) = 1;
  const Eigen::EigenSolver<Companion> eig(companion, false);
  if (eig.info() != Eigen::Success) return 0;
  int m = 0;
  for (int i = 0; i < degree; ++i) {
    const std::complex<double> z = eig.eigenvalues()(i);
    if (std::abs(z.imag()) > 1e-6 * (1 + std::abs(z.real()))) continue;
    double v = z.real();
    for (int step = 0; step < 3; ++step) {
      double p = 0, dp = 0;  // Horner for the value and the derivative together
      for (int k = degree; k >= 0; --k) {
        dp = dp * v + p;
        p = p * v + c[static_cast<std::size_t>(k)];
      }
      if (!(std::abs(dp) > 0)) break;
      v -= p / dp;
    }
    roots[static_cast<std::size_t>(m++)] = v;
  }
  return m;
}

}  // namespace

int solveP3p(const std::array<Eigen::Vector3d, 3>& p_world, const std::array<Eigen::Vector3d, 3>& bearing,
                    std::array<geo::Pose3d, 4>& out) {
  const double cos_a = bearing[1].dot(bearing[2]), cos_b = bearing[0].dot(bearing[2]), cos_g = bearing[0].dot(bearing[1]);
  const double a2 = (p_world[1] - p_world[2]).squaredNorm(), b2 = (p_world[0] - p_world[2]).squaredNorm(),
               c2 = (p_world[0] - p_world[1]).squaredNorm();
  if (!(a2 > 0 && b2 > 0 && c2 > 0)) return 0;
  // (1) s1^2 (u^2 + v^2 - 2 u v cos_a) = a2, (2) s1^2 (1 + v^2 - 2 v cos_b) = b2, (3) s1^2 (1 + u^2 - 2 u cos_g) = c2.
  // (2)-(3): p(u) = -b2 u^2 + 2 b2 cos_g u + p0(v); (1)-(2): q(u) = b2 u^2 - 2 b2 cos_a v u + q0(v);
  // p + q = 0 is linear in u: u = N(v) / D(v).
  const PolyV<3> p0{c2 - b2, -2 * c2 * cos_b, c2};
  const PolyV<3> q0{-a2, 2 * a2 * cos_b, b2 - a2};
  const PolyV<3> N{-(p0[0] + q0[0]), -(p0[1] + q0[1]), -(p0[2] + q0[2])};
  const PolyV<2> D{2 * b2 * cos_g, -2 * b2 * cos_a};
  const PolyV<2> q1{0, -2 * b2 * cos_a};
  // q(N / D) D^2 = b2 N^2 + q1 N D + q0 D^2 = 0.
  const PolyV<5> NN = mul<3, 3>(N, N);
  const PolyV<5> q1ND = mul<4, 2>(mul<2, 3>(q1, N), D);
  const PolyV<5> q0DD = mul<3, 3>(q0, mul<2, 2>(D, D));
  PolyV<5> quartic;
  for (int k = 0; k < 5; ++k) quartic[static_cast<std::size_t>(k)] = b2 * NN[static_cast<std::size_t>(k)] + q1ND[static_cast<std::size_t>(k)] + q0DD[static_cast<std::size_t>(k)];
  std::array<double, 4> roots{};
  const int m = realRoots(quartic, roots);
  int count = 0;
  for (int r = 0; r < m; ++r) {
    const double v = roots[static_cast<std::size_t>(r)];
    const double d = eval<2>(D, v);
    if (!(v > 0) || !(std::abs(d) > 1e-12 * b2)) continue;
    const double u = eval<3>(N, v) / d;
    const double den = 1 + v * v - 2 * v * cos_b;
    if (!(u > 0) || !(den > 0)) continue;
    const double s1 = std::sqrt(b2 / den);
    const std::array<Eigen::Vector3d, 3> p_cam = {s1 * bearing[0], u * s1 * bearing[1], v * s1 * bearing[2]};
    // The rigid fit world -> camera of the two triangles (Umeyama without scale): exact for an exact solution.
    const auto fit = umeyama(p_world, p_cam, {}, false);
    if (!fit || !fit->R.allFinite()) continue;
    out[static_cast<std::size_t>(count++)] = geo::Pose3d(fit->R, fit->t);
  }
  return count;
}

}  // namespace fovea::sfm
