// Ellipses for the Note pipeline: the direct least-squares fit (Fitzgibbon 1999, Halir-Flusser 1998), the moments ellipse, distances.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <span>

#include "fovea/algo/core/error.hpp"

namespace fovea::note {

using Point2d = Eigen::Vector2d;

/// An ellipse in pixels: centre, semi-major a >= semi-minor b, and the angle of the major axis from +x toward +y
/// (image down) in radians, in (-pi/2, pi/2].
struct Ellipse {
  double cx = 0, cy = 0;
  double a = 0, b = 0;
  double angle_rad = 0;

  [[nodiscard]] double area() const { return std::numbers::pi * a * b; }
};

/// The ellipse of the conic A x^2 + B xy + C y^2 + D x + E y + F = 0; kDegenerate when it is not a real ellipse.
[[nodiscard]] inline Expected<Ellipse> ellipseFromConic(const Eigen::Matrix<double, 6, 1>& q_in) {
  // The conic's overall sign is free; make [A B/2; B/2 C] positive definite so the smaller eigenvalue is the
  // major axis's.
  const Eigen::Matrix<double, 6, 1> q = q_in[0] + q_in[2] < 0 ? Eigen::Matrix<double, 6, 1>(-q_in) : q_in;
  const double A = q[0], B = q[1], C = q[2], D = q[3], E = q[4], F = q[5];
  const double disc = B * B - 4 * A * C;
  if (!(disc < 0)) return fail(Errc::kDegenerate, "conic is not an ellipse");
  Ellipse e;
  e.cx = (2 * C * D - B * E) / disc;
  e.cy = (2 * A * E - B * D) / disc;
  const double f_centre = A * e.cx * e.cx + B * e.cx * e.cy + C * e.cy * e.cy + D * e.cx + E * e.cy + F;
  // (p - c)^T M (p - c) = -f_centre with M = [A B/2; B/2 C]; its eigenvalues set the semi-axes.
  const double mean = 0.5 * (A + C);
  const double half_diff = std::hypot(0.5 * (A - C), 0.5 * B);
  const double l_small = mean - half_diff, l_large = mean + half_diff;
  const double a2 = -f_centre / l_small, b2 = -f_centre / l_large;
  if (!(a2 > 0 && b2 > 0) || !std::isfinite(a2) || !std::isfinite(b2)) {
    return fail(Errc::kDegenerate, "conic is an imaginary or degenerate ellipse");
  }
  e.a = std::sqrt(a2);
  e.b = std::sqrt(b2);
  // Eigenvector of the smaller eigenvalue (the major axis direction).
  double angle = 0.5 * std::atan2(B, A - C) + 0.5 * std::numbers::pi;  // the direction of l_small
  if (angle > 0.5 * std::numbers::pi) angle -= std::numbers::pi;
  if (angle <= -0.5 * std::numbers::pi) angle += std::numbers::pi;
  e.angle_rad = angle;
  return e;
}

/// The cross product of two rows of a 3x3 matrix, as a column.
[[nodiscard]] inline Eigen::Vector3d rowCross3(const Eigen::Matrix3d& m, int i, int j) {
  return {m(i, 1) * m(j, 2) - m(i, 2) * m(j, 1), m(i, 2) * m(j, 0) - m(i, 0) * m(j, 2),
          m(i, 0) * m(j, 1) - m(i, 1) * m(j, 0)};
}

/// The adjugate of a 3x3 matrix (its inverse times its determinant): m * adjugate3(m) = det(m) I.
[[nodiscard]] inline Eigen::Matrix3d adjugate3(const Eigen::Matrix3d& m) {
  Eigen::Matrix3d adj;
  adj.col(0) = rowCross3(m, 1, 2);
  adj.col(1) = rowCross3(m, 2, 0);
  adj.col(2) = rowCross3(m, 0, 1);
  return adj;
}

/// The real roots of the characteristic polynomial of a general 3x3 matrix, by the closed-form cubic (three
/// real roots by the trigonometric form, one by Cardano's). Returns how many (1 or 3) are in `out`. A small
/// closed form rather than Eigen::EigenSolver: that one template cost the note pipeline's compile ~9 s.
[[nodiscard]] inline int realEigenvalues3(const Eigen::Matrix3d& m, std::array<double, 3>& out) {
  // det(lambda I - m) = lambda^3 - t lambda^2 + c lambda - d.
  const double t = m.trace();
  const double c = m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0) + m(0, 0) * m(2, 2) - m(0, 2) * m(2, 0) +
                   m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1);
  const double d = m.row(0).dot(rowCross3(m, 1, 2).transpose());
  // lambda = x + t / 3 gives the depressed cubic x^3 + p x + q = 0.
  const double p = c - t * t / 3.0;
  const double q = -2.0 * t * t * t / 27.0 + t * c / 3.0 - d;
  const double shift = t / 3.0;
  const double disc = q * q / 4.0 + p * p * p / 27.0;
  if (p < 0 && disc <= 0) {
    const double r = 2.0 * std::sqrt(-p / 3.0);
    const double arg = std::clamp(3.0 * q / (p * r), -1.0, 1.0);  // cos(3 phi)
    const double phi = std::acos(arg) / 3.0;
    for (int k = 0; k < 3; ++k) out[k] = shift + r * std::cos(phi - 2.0 * std::numbers::pi * k / 3.0);
    return 3;
  }
  const double sq = std::sqrt(std::max(disc, 0.0));
  out[0] = shift + std::cbrt(-q / 2.0 + sq) + std::cbrt(-q / 2.0 - sq);
  return 1;
}

/// A unit vector spanning the null space of a (numerically) rank-2 3x3 matrix: the largest cross product of two
/// of its rows. False when the matrix is (close to) zero.
[[nodiscard]] inline bool nullVector3(const Eigen::Matrix3d& m, Eigen::Vector3d& out) {
  const Eigen::Vector3d c01 = rowCross3(m, 0, 1), c02 = rowCross3(m, 0, 2), c12 = rowCross3(m, 1, 2);
  const double n01 = c01.squaredNorm(), n02 = c02.squaredNorm(), n12 = c12.squaredNorm();
  const Eigen::Vector3d& best = n01 >= n02 && n01 >= n12 ? c01 : (n02 >= n12 ? c02 : c12);
  const double n = std::sqrt(std::max({n01, n02, n12}));
  if (!(n > 0) || !std::isfinite(n)) return false;
  out = best / n;
  return true;
}

/// Direct least-squares ellipse fit to points in pixels: Fitzgibbon, Pilu and Fisher, "Direct least square fitting
/// of ellipses" (PAMI 1999), in the numerically stable form of Halir and Flusser (WSCG 1998): the scatter matrix
/// split into quadratic and linear parts, the 3x3 reduced eigenproblem M a1 = lambda a1 with the constraint
/// 4 AC - B^2 = 1, the eigenvector with positive constraint chosen. Points are centred and scaled first (Hartley-
/// style normalisation) so the 4th-power sums stay well conditioned. Always an ellipse when it succeeds.
/// kDegenerate for fewer than 6 points or a singular system (collinear points).
[[nodiscard]] inline Expected<Ellipse> fitEllipseDirect(std::span<const Point2d> points) {
  if (points.size() < 6) return fail(Errc::kDegenerate, "an ellipse fit needs at least 6 points");
  Point2d mean = Point2d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  double spread = 0;
  for (const auto& p : points) spread += (p - mean).cwiseAbs().sum();
  spread /= 2.0 * static_cast<double>(points.size());
  if (!(spread > 1e-9)) return fail(Errc::kDegenerate, "ellipse fit points coincide");
  const double s = 1.0 / spread;

  Eigen::Matrix3d S1 = Eigen::Matrix3d::Zero(), S2 = Eigen::Matrix3d::Zero(), S3 = Eigen::Matrix3d::Zero();
  for (const auto& p : points) {
    const double x = (p.x() - mean.x()) * s, y = (p.y() - mean.y()) * s;
    const Eigen::Vector3d d1(x * x, x * y, y * y);
    const Eigen::Vector3d d2(x, y, 1.0);
    S1.noalias() += d1 * d1.transpose();
    S2.noalias() += d1 * d2.transpose();
    S3.noalias() += d2 * d2.transpose();
  }
  // S3 = sum of (x, y, 1)(x, y, 1)^T is singular exactly when the points are collinear.
  const Eigen::Matrix3d S3_adj = adjugate3(S3);
  const double S3_det = S3.row(0).dot(S3_adj.col(0));
  const double S3_scale = S3.cwiseAbs().maxCoeff();
  if (!(std::abs(S3_det) > 1e-12 * S3_scale * S3_scale * S3_scale)) {
    return fail(Errc::kDegenerate, "ellipse fit: points are collinear");
  }
  const Eigen::Matrix3d T = -(S3_adj / S3_det) * S2.transpose();
  const Eigen::Matrix3d Mfull = S1 + S2 * T;
  // Premultiply by the inverse of the constraint matrix C1 = [0 0 2; 0 -1 0; 2 0 0].
  Eigen::Matrix3d M;
  M.row(0) = Mfull.row(2) / 2.0;
  M.row(1) = -Mfull.row(1);
  M.row(2) = Mfull.row(0) / 2.0;
  // M's eigenvalues are real in exact arithmetic (it comes from a symmetric-definite pencil), and exactly one
  // eigenvector meets the ellipse constraint 4 A C - B^2 > 0.
  std::array<double, 3> lambdas{};
  const int n_real = realEigenvalues3(M, lambdas);
  double best_cond = 0;  // stays 0 when no eigenvector is elliptic
  Eigen::Vector3d a1;
  for (int i = 0; i < n_real; ++i) {
    Eigen::Vector3d v;
    if (!nullVector3(M - lambdas[i] * Eigen::Matrix3d::Identity(), v)) continue;
    const double cond = 4 * v[0] * v[2] - v[1] * v[1];
    if (cond > best_cond) {
      best_cond = cond;
      a1 = v;
    }
  }
  if (!(best_cond > 0)) return fail(Errc::kDegenerate, "ellipse fit: no elliptic solution");
  const Eigen::Vector3d a2 = T * a1;
  // Undo the normalisation: substitute x' = s (x - mx), y' = s (y - my).
  const double A = a1[0] * s * s, B = a1[1] * s * s, C = a1[2] * s * s;
  const double Dn = a2[0] * s, En = a2[1] * s, Fn = a2[2];
  const double mx = mean.x(), my = mean.y();
  Eigen::Matrix<double, 6, 1> q;
  q[0] = A;
  q[1] = B;
  q[2] = C;
  q[3] = -2 * A * mx - B * my + Dn;
  q[4] = -2 * C * my - B * mx + En;
  q[5] = A * mx * mx + B * mx * my + C * my * my - Dn * mx - En * my + Fn;
  return ellipseFromConic(q);
}

/// The ellipse with the same area-normalised second moments as a filled region (a filled ellipse of semi-axes
/// a, b has variances a^2 / 4 and b^2 / 4 along its axes). The fallback when the boundary fit fails.
[[nodiscard]] inline Expected<Ellipse> ellipseFromMoments(double area, double sum_x, double sum_y, double sum_xx,
                                                          double sum_xy, double sum_yy) {
  if (!(area >= 1)) return fail(Errc::kDegenerate, "moments of an empty region");
  Ellipse e;
  e.cx = sum_x / area;
  e.cy = sum_y / area;
  // Pixel centres: add the 1/12 variance of a unit pixel so a one-pixel-thin blob keeps a width.
  const double vxx = sum_xx / area - e.cx * e.cx + 1.0 / 12.0;
  const double vyy = sum_yy / area - e.cy * e.cy + 1.0 / 12.0;
  const double vxy = sum_xy / area - e.cx * e.cy;
  const double mean = 0.5 * (vxx + vyy);
  const double half_diff = std::hypot(0.5 * (vxx - vyy), vxy);
  const double l_large = mean + half_diff, l_small = std::max(mean - half_diff, 1e-12);
  e.a = 2.0 * std::sqrt(l_large);
  e.b = 2.0 * std::sqrt(l_small);
  e.angle_rad = 0.5 * std::atan2(2 * vxy, vxx - vyy);
  return e;
}

/// Approximate geometric distance in pixels from `p` to the ellipse, along the ray from its centre (exact on
/// circles; within a few per cent of the true distance for the near-boundary points it is used on).
[[nodiscard]] inline double ellipseDistance(const Ellipse& e, const Point2d& p) {
  const double c = std::cos(e.angle_rad), s = std::sin(e.angle_rad);
  const double dx = p.x() - e.cx, dy = p.y() - e.cy;
  const double u = c * dx + s * dy, v = -s * dx + c * dy;
  const double r = std::hypot(u / e.a, v / e.b);
  if (r < 1e-12) return e.b;
  return std::abs(r - 1.0) * std::hypot(u, v) / r;
}

/// Signed value (u/a)^2 + (v/b)^2 - 1 of `p`: negative inside the ellipse.
[[nodiscard]] inline double ellipseImplicit(const Ellipse& e, double x, double y) {
  const double c = std::cos(e.angle_rad), s = std::sin(e.angle_rad);
  const double dx = x - e.cx, dy = y - e.cy;
  const double u = (c * dx + s * dy) / e.a, v = (-s * dx + c * dy) / e.b;
  return u * u + v * v - 1.0;
}

/// The angle parameter of `p` around the ellipse (atan2 in the ellipse's normalised frame), in (-pi, pi].
[[nodiscard]] inline double ellipseParameter(const Ellipse& e, const Point2d& p) {
  const double c = std::cos(e.angle_rad), s = std::sin(e.angle_rad);
  const double dx = p.x() - e.cx, dy = p.y() - e.cy;
  return std::atan2((-s * dx + c * dy) / e.b, (c * dx + s * dy) / e.a);
}

}  // namespace fovea::note
