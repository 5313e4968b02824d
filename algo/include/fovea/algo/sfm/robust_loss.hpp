// Robust losses for reprojection errors: rho(s) of the squared residual norm s, with the same definitions as
// Ceres (so costs compare one to one): cost = 1/2 sum rho(|r|^2).
#pragma once

#include <cmath>
#include <cstdint>

namespace fovea::sfm {

enum class LossKind : std::uint8_t {
  kTrivial,  ///< rho(s) = s: least squares
  kHuber,    ///< rho(s) = s for s <= a^2, 2 a sqrt(s) - a^2 beyond: linear growth past a pixels
  kCauchy,   ///< rho(s) = a^2 log(1 + s / a^2): bounded influence, redescending
};

/// rho(s) and its first derivative rho'(s) at one squared residual norm.
template <class S>
struct LossValue {
  S rho;
  S rho1;  ///< d rho / d s, the weight of the residual in iteratively reweighted least squares
};

/// A robust loss with its scale `a` in the residual's units (pixels for reprojection errors).
template <class S>
struct RobustLoss {
  LossKind kind = LossKind::kTrivial;
  S scale_px = S(1);

  bool operator==(const RobustLoss&) const = default;

  /// rho and rho' at squared norm s >= 0 (Huber 1964; Cauchy as in Triggs et al. 2000, "Bundle Adjustment - A
  /// Modern Synthesis", sec. 3.3).
  [[nodiscard]] LossValue<S> evaluate(S s) const {
    const S a2 = scale_px * scale_px;
    switch (kind) {
      case LossKind::kTrivial: return {s, S(1)};
      case LossKind::kHuber: {
        if (s <= a2) return {s, S(1)};
        const S r = std::sqrt(s);
        return {S(2) * scale_px * r - a2, scale_px / r};
      }
      case LossKind::kCauchy: {
        const S sum = S(1) + s / a2;
        return {a2 * std::log(sum), S(1) / sum};
      }
    }
    return {s, S(1)};
  }
};

}  // namespace fovea::sfm
