// Angle unit factors, one definition for the whole tree: `angle_deg * kRadPerDeg` is in radians.
#pragma once

#include <numbers>

namespace fovea::geo {

inline constexpr double kRadPerDeg = std::numbers::pi / 180.0;
inline constexpr double kDegPerRad = 180.0 / std::numbers::pi;

}  // namespace fovea::geo
