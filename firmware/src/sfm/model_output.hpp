// The files both SfM commands write from a reconstruction: the COLMAP text model (cameras.txt, images.txt,
// points3D.txt), points.ply with colours and trajectory.tum.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/sfm/incremental_mapper.hpp"
#include "fovea/hal/sfm_io.hpp"

namespace fovea::fw::sfm {

/// The colour (r, g, b) under feature `feature` of image `image`, for points.ply.
using FeatureColour = std::function<std::array<std::uint8_t, 3>(int image, int feature)>;

/// The reconstruction as a COLMAP model: one PINHOLE camera, registered images (ids 1.. in input order, named
/// `names`) with every keypoint, points with their inlier track, mean reprojection error and mean colour.
[[nodiscard]] hal::SfmModel toModel(const ::fovea::sfm::Reconstruction& r, const ::fovea::sfm::MapperInput& in,
                                    const FeatureColour& colour, const std::vector<std::string>& names);

/// Writes DIR/cameras.txt, images.txt, points3D.txt, points.ply and trajectory.tum (T_world_camera of each
/// registered image, the timestamp its index in the input). kIo naming the file when one cannot be written.
[[nodiscard]] Status writeModel(const ::fovea::sfm::Reconstruction& r, const ::fovea::sfm::MapperInput& in,
                                const FeatureColour& colour, const std::vector<std::string>& names,
                                const std::filesystem::path& dir);

}  // namespace fovea::fw::sfm
