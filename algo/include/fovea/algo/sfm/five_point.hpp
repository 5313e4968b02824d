// The essential matrices of five correspondences, in fixed-size Eigen (no allocation), and the four poses of an
// essential matrix. E lies in the four-dimensional null space of the five epipolar constraints, E = x X + y Y +
// z Z + W; det(E) = 0 and 2 E E^T E - tr(E E^T) E = 0 give ten cubics in x, y, z. The solver is Nister's (2004):
// Gauss-Jordan elimination of ten of their twenty monomials leaves three equations linear in (x, y, 1) with
// coefficients polynomial in z, B(z) (x, y, 1)^T = 0; det B(z) is a degree-10 polynomial whose real roots Sturm
// sequences isolate, and (x, y) is B(z)'s null vector, refined with z by Newton steps on the three equations
// (at most eight); a solution that is not essential is dropped. Cost: ~6 us a sample (-O3, x86-64 baseline),
// against ~20 us for the 10x10 eigen-decomposition of the action matrix that Stewenius, Engels and Nister's
// (2006) Groebner-basis formulation needs (fovea's solver until session 21). Measured in docs/SFM.md ("Two-view
// and multi-view geometry"): the true E within 4e-10 in 2000 of 2000 random samples, missed in 0.14 % of
// near-planar ones (near-double roots) against 0.01 % for the eigen-decomposition.
#pragma once

#include <Eigen/Core>
#include <Eigen/SVD>
#include <array>
#include <cmath>

#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::sfm {

/// Normalised image coordinates (K^-1 applied, z = 1) of the five pairs.
struct FivePointSample {
  std::array<Eigen::Vector3d, 5> x1, x2;
};

/// Writes the essential matrices E with x2^T E x1 = 0 for all five pairs (unit Frobenius norm, up to ten, the
/// real solutions) and returns how many. A degenerate sample (repeated or collinear points) gives 0.
/// Compiled once, in algo/src/sfm/five_point.cpp.
int solveFivePoint(const FivePointSample& s, std::array<Eigen::Matrix3d, 10>& out);

/// The four (R, t) with E ~ [t]x R, |t| = 1: the two rotations U W V^T, U W^T V^T with t = +-u_3.
inline std::array<geo::Pose3d, 4> decomposeEssential(const Eigen::Matrix3d& E) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(E, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU(), V = svd.matrixV();
  if (U.determinant() < 0) U = -U;
  if (V.determinant() < 0) V = -V;
  Eigen::Matrix3d W;
  W << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  const Eigen::Matrix3d Ra = U * W * V.transpose(), Rb = U * W.transpose() * V.transpose();
  const Eigen::Vector3d t = U.col(2);
  return {geo::Pose3d(Ra, t), geo::Pose3d(Ra, -t), geo::Pose3d(Rb, t), geo::Pose3d(Rb, -t)};
}

/// Whether the point seen along x1 (camera 1) and x2 (camera 2, x2 ~ R x1 + t) lies in front of both: the
/// depths (d1, d2) of d2 x2 = d1 R x1 + t in least squares, both positive.
inline bool inFrontOfBoth(const geo::Pose3d& T_2_1, const Eigen::Vector3d& x1, const Eigen::Vector3d& x2) {
  const Eigen::Vector3d a = T_2_1.R * x1;
  // [a, -x2] (d1, d2)^T = -t, by its 2x2 normal equations.
  const double aa = a.dot(a), ab = -a.dot(x2), bb = x2.dot(x2);
  const double ra = -a.dot(T_2_1.t), rb = x2.dot(T_2_1.t);
  const double det = aa * bb - ab * ab;
  if (!(std::abs(det) > 1e-12 * aa * bb)) return false;  // parallel rays: no depth
  const double d1 = (ra * bb - ab * rb) / det, d2 = (aa * rb - ab * ra) / det;
  return d1 > 0 && d2 > 0;
}

}  // namespace fovea::sfm
