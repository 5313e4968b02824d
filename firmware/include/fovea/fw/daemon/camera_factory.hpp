// Which hal::Camera class serves a board's camera entry: the one place that maps backend names to backends.
#pragma once

#include <memory>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/hal/camera.hpp"

namespace fovea::fw {

/// Builds the camera for `camera` (v4l2, libcamera, replay, sim). kUnsupported names the backend when this build
/// lacks it. Frames for colour pipelines come as BGR, for grey-only cameras as luma.
[[nodiscard]] Expected<std::unique_ptr<hal::Camera>> makeBoardCamera(const Board& board, const BoardCamera& camera,
                                                                     const geo::CameraIntrinsics& intrinsics);

}  // namespace fovea::fw
