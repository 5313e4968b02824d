// Backend selection for board cameras. Board data picks the backend; no #if per board.
#include "fovea/fw/daemon/camera_factory.hpp"

#include <algorithm>

#include "fovea/hal/v4l2/v4l2_camera.hpp"

namespace fovea::fw {
namespace {

bool needsColour(const BoardCamera& camera) {
  return std::find(camera.pipelines.begin(), camera.pipelines.end(), "note") != camera.pipelines.end();
}

Expected<std::unique_ptr<hal::Camera>> makeV4l2(const BoardCamera& camera) {
  hal::v4l2::V4l2Config config;
  config.name = camera.name;
  config.identity = camera.identity;
  config.pixel_format = camera.pixel_format;
  config.width_px = camera.width_px;
  config.height_px = camera.height_px;
  config.fps = camera.fps;
  config.buffer_count = camera.buffers;
  config.output = needsColour(camera) ? hal::v4l2::FrameOutput::kBgr : hal::v4l2::FrameOutput::kGray;
  for (const auto& [name, value] : camera.controls) config.controls.push_back({name, value});
  return std::make_unique<hal::v4l2::V4l2Camera>(std::move(config));
}

}  // namespace

Expected<std::unique_ptr<hal::Camera>> makeBoardCamera(const Board& /*board*/, const BoardCamera& camera,
                                                       const geo::CameraIntrinsics& /*intrinsics*/) {
  if (camera.backend == "v4l2") return makeV4l2(camera);
  return std::unexpected(makeError(Errc::kUnsupported, "camera backend not available in this build yet",
                                   "camera %s: backend %s", camera.name.c_str(), camera.backend.c_str()));
}

}  // namespace fovea::fw
