// Camera poses from three world points and their viewing rays (P3P), in fixed-size Eigen (no allocation):
// Grunert's formulation. With the distances s_i along the unit rays f_i, the law of cosines for each side of
// the triangle gives three quadratics; in the ratios u = s2/s1, v = s3/s1 two of them are quadratics in u whose
// sum is linear in u, and substituting that u into one of them leaves a quartic in v. Each real root gives the
// three camera-frame points, and the pose is the rigid fit of the world triangle onto them.
#pragma once

#include <Eigen/Core>
#include <array>

#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::sfm {

/// Writes the poses T_camera_world that put world point p_world[i] on the unit ray bearing[i] (camera frame)
/// for all three, and returns how many (up to four). Collinear or repeated points give 0 or meaningless poses,
/// which a RANSAC's scoring rejects.
/// Compiled once, in algo/src/sfm/p3p.cpp (its eigen-decomposition is costly to compile in every includer).
int solveP3p(const std::array<Eigen::Vector3d, 3>& p_world, const std::array<Eigen::Vector3d, 3>& bearing,
             std::array<geo::Pose3d, 4>& out);

}  // namespace fovea::sfm
