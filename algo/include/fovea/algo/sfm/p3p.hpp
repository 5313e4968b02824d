// Camera poses from three world points and their viewing rays (P3P), in fixed-size Eigen (no allocation):
// Grunert's formulation. With the distances s_i along the unit rays f_i, the law of cosines for each side of
// the triangle gives three quadratics; in the ratios u = s2/s1, v = s3/s1 two of them are quadratics in u whose
// sum is linear in u, and substituting that u into one of them leaves a quartic in v. Each real root gives the
// three camera-frame points, and the pose is the rigid fit of the world triangle onto them.
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <complex>

#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::sfm {

namespace p3p_detail {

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

/// The real roots of sum c_k v^k (degree D = N - 1, leading coefficients that vanish against the others drop
/// the degree): the companion matrix's real eigenvalues, each polished by Newton steps on the polynomial.
template <int N>
int realRoots(const PolyV<N>& c, std::array<double, N - 1>& roots) {
  constexpr int D = N - 1;
  if constexpr (D == 0) {
    return 0;
  } else {
    double scale = 0;
    for (double x : c) scale = std::max(scale, std::abs(x));
    if (!(scale > 0)) return 0;
    if (std::abs(c[D]) <= 1e-12 * scale) {
      PolyV<D> lower;
      std::copy(c.begin(), c.begin() + D, lower.begin());
      std::array<double, (D > 1 ? D - 1 : 1)> r{};
      int m = 0;
      if constexpr (D > 1) m = realRoots<D>(lower, r);
      for (int i = 0; i < m; ++i) roots[static_cast<std::size_t>(i)] = r[static_cast<std::size_t>(i)];
      return m;
    } else {
      Eigen::Matrix<double, D, D> companion = Eigen::Matrix<double, D, D>::Zero();
      for (int i = 0; i < D; ++i) companion(0, i) = -c[static_cast<std::size_t>(D - 1 - i)] / c[D];
      for (int i = 1; i < D; ++i) companion(i, i - 1) = 1;
      const Eigen::EigenSolver<Eigen::Matrix<double, D, D>> eig(companion, false);
      if (eig.info() != Eigen::Success) return 0;
      int m = 0;
      for (int i = 0; i < D; ++i) {
        const std::complex<double> z = eig.eigenvalues()(i);
        if (std::abs(z.imag()) > 1e-6 * (1 + std::abs(z.real()))) continue;
        double v = z.real();
        for (int step = 0; step < 3; ++step) {
          double p = 0, dp = 0;  // Horner for the value and the derivative together
          for (int k = D; k >= 0; --k) {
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
  }
}

}  // namespace p3p_detail

/// Writes the poses T_camera_world that put world point p_world[i] on the unit ray bearing[i] (camera frame)
/// for all three, and returns how many (up to four). Collinear or repeated points give 0 or meaningless poses,
/// which a RANSAC's scoring rejects.
inline int solveP3p(const std::array<Eigen::Vector3d, 3>& p_world, const std::array<Eigen::Vector3d, 3>& bearing,
                    std::array<geo::Pose3d, 4>& out) {
  using p3p_detail::PolyV;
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
  const PolyV<5> NN = p3p_detail::mul<3, 3>(N, N);
  const PolyV<5> q1ND = p3p_detail::mul<4, 2>(p3p_detail::mul<2, 3>(q1, N), D);
  const PolyV<5> q0DD = p3p_detail::mul<3, 3>(q0, p3p_detail::mul<2, 2>(D, D));
  PolyV<5> quartic;
  for (int k = 0; k < 5; ++k) quartic[static_cast<std::size_t>(k)] = b2 * NN[static_cast<std::size_t>(k)] + q1ND[static_cast<std::size_t>(k)] + q0DD[static_cast<std::size_t>(k)];
  std::array<double, 4> roots{};
  const int m = p3p_detail::realRoots<5>(quartic, roots);
  const Eigen::Vector3d world_mean = (p_world[0] + p_world[1] + p_world[2]) / 3;
  int count = 0;
  for (int r = 0; r < m; ++r) {
    const double v = roots[static_cast<std::size_t>(r)];
    const double d = p3p_detail::eval<2>(D, v);
    if (!(v > 0) || !(std::abs(d) > 1e-12 * b2)) continue;
    const double u = p3p_detail::eval<3>(N, v) / d;
    const double den = 1 + v * v - 2 * v * cos_b;
    if (!(u > 0) || !(den > 0)) continue;
    const double s1 = std::sqrt(b2 / den);
    const std::array<Eigen::Vector3d, 3> p_cam = {s1 * bearing[0], u * s1 * bearing[1], v * s1 * bearing[2]};
    // The rigid fit world -> camera of the two triangles (Kabsch): exact for an exact solution.
    const Eigen::Vector3d cam_mean = (p_cam[0] + p_cam[1] + p_cam[2]) / 3;
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    for (int i = 0; i < 3; ++i) H += (p_world[static_cast<std::size_t>(i)] - world_mean) * (p_cam[static_cast<std::size_t>(i)] - cam_mean).transpose();
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
    if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) S(2, 2) = -1;
    const Eigen::Matrix3d R = svd.matrixV() * S * svd.matrixU().transpose();
    if (!R.allFinite()) continue;
    out[static_cast<std::size_t>(count++)] = geo::Pose3d(R, cam_mean - R * world_mean);
  }
  return count;
}

}  // namespace fovea::sfm
