// Which hal::Camera class serves a board's camera entry: the one place that maps backend names to backends.
#pragma once

#include <cstdint>
#include <memory>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/hal/camera.hpp"

namespace fovea::fw {

/// What a camera's frames carry: BGR, luma, or (the daemon's choice) BGR when one of the camera's pipelines
/// reads colour (the note pipeline) and luma otherwise.
enum class FrameColour : std::uint8_t { kFromPipelines, kColour, kGray };

/// Builds the camera for `camera` (v4l2, libcamera, replay, sim). kUnsupported names the backend when this build
/// lacks it. Frames come as `colour` says for v4l2, replay and sim cameras; a libcamera camera delivers what its
/// pixel_format asks (RGB888 as B, G, R bytes, or YUV420's Y plane).
[[nodiscard]] Expected<std::unique_ptr<hal::Camera>> makeBoardCamera(const Board& board, const BoardCamera& camera,
                                                                     const geo::CameraIntrinsics& intrinsics,
                                                                     FrameColour colour = FrameColour::kFromPipelines);

}  // namespace fovea::fw
