// Backend selection for board cameras. Board data picks the backend; no #if per board.
#include "fovea/fw/daemon/camera_factory.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <numbers>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/fw/daemon/signals.hpp"
#include "fovea/fw/progress.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/libcamera/libcamera_module.hpp"
#include "fovea/hal/replay/replay_camera.hpp"
#include "fovea/hal/sim/simulate.hpp"
#include "fovea/hal/v4l2/v4l2_camera.hpp"

namespace fovea::fw {
namespace {

// BGR when asked, or (kFromPipelines) when a pipeline reads colour: the note pipeline's HSV threshold; tags and
// sfm read luma only.
bool wantsColour(const BoardCamera& camera, FrameColour colour) {
  if (colour != FrameColour::kFromPipelines) return colour == FrameColour::kColour;
  return std::find(camera.pipelines.begin(), camera.pipelines.end(), "note") != camera.pipelines.end();
}

Expected<std::unique_ptr<hal::Camera>> makeV4l2(const BoardCamera& camera, bool colour) {
  hal::v4l2::V4l2Config config;
  config.name = camera.name;
  config.identity = camera.identity;
  config.pixel_format = camera.pixel_format;
  config.width_px = camera.width_px;
  config.height_px = camera.height_px;
  config.fps = camera.fps;
  config.buffer_count = camera.buffers;
  config.output = colour ? hal::v4l2::FrameOutput::kBgr : hal::v4l2::FrameOutput::kGray;
  for (const auto& [name, value] : camera.controls) config.controls.push_back({name, value});
  return std::make_unique<hal::v4l2::V4l2Camera>(std::move(config));
}

// A libcamera camera through the fovea_libcamera module; controls by libcamera's names.
Expected<std::unique_ptr<hal::Camera>> makeLibcamera(const BoardCamera& camera) {
  hal::libcam::LibcameraConfig config;
  config.name = camera.name;
  config.camera_id = camera.identity.starts_with("libcamera:") ? "" : camera.identity;  // the default: the first
  const auto format = libcameraPixelFormat(camera);  // parseBoard checked it; a board built in code may not be
  if (!format) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "pixel format not available from this libcamera camera",
                                     "camera %s: %s", camera.name.c_str(), camera.pixel_format.c_str()));
  }
  config.pixel_format = *format;
  config.width_px = camera.width_px;
  config.height_px = camera.height_px;
  config.fps = camera.fps;
  config.buffer_count = camera.buffers;
  for (const auto& [name, value] : camera.controls) {
    if (name == "ExposureTime") config.exposure_us = static_cast<int>(value);
    if (name == "AnalogueGain") config.analogue_gain = static_cast<float>(value);
    if (!isLibcameraControl(name)) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "control not available on libcamera cameras",
                                       "camera %s: %s (ExposureTime in us, AnalogueGain)", camera.name.c_str(),
                                       name.c_str()));
    }
  }
  return hal::libcam::makeCamera(config);
}

// A replay camera plays like a device: paced by its capture times, stamped in CLOCK_MONOTONIC when each is due
// (what NT4's timestamps and latencies and the robot heading's age are measured against), looping, so the
// daemon runs until stopped, and dropping (counted as driver drops) what a device's `buffers` queue could not
// have held for a slow reader.
Expected<std::unique_ptr<hal::Camera>> makeReplay(const std::string& path, const BoardCamera& camera, bool colour) {
  auto source = hal::openReplaySource(path);
  if (!source) return std::unexpected(source.error());
  hal::ReplayOptions options;
  options.realtime = true;
  options.live_clock = true;
  // One origin for the process: the board's simulated cameras render the same instants, and started together
  // they play them together (the tag fusion pairs their frames by capture time).
  static const auto origin = std::make_shared<hal::ReplayClockOrigin>();
  options.clock_origin = origin;
  options.loop = true;
  options.drop_late_after_us = static_cast<std::int64_t>(std::max(1, camera.buffers) * 1e6 / std::max(1.0, camera.fps));
  options.pixel_format = colour ? PixelFormat::kBgr8 : PixelFormat::kGray8;
  auto replay = hal::ReplayCamera::create(std::move(*source), options);
  if (!replay) return std::unexpected(replay.error());
  return std::unique_ptr<hal::Camera>(std::move(*replay));
}

// Frames a simulated camera renders once and then replays in a loop (3 s of a drive-by at the camera's rate):
// rendering is far slower than real time, and the daemon measures pipelines, not the renderer.
constexpr double kSimSeconds = 3.0;

// A sim camera: the drive-by rendered once per camera configuration into the cache, then replayed.
Expected<std::unique_ptr<hal::Camera>> makeSim(const Board& board, const BoardCamera& camera,
                                               const geo::CameraIntrinsics& intrinsics, bool colour) {
  constexpr double kDeg = std::numbers::pi / 180.0;
  hal::sim::SimConfig config;
  config.frames = std::max(1, static_cast<int>(camera.fps * kSimSeconds));
  config.camera.name = camera.name;
  config.camera.intrinsics = intrinsics;
  config.camera.fps = camera.fps;
  config.camera.T_robot_camera = geo::T_robot_cameraFromMount(camera.mount.x_m, camera.mount.y_m, camera.mount.z_m,
                                                              camera.mount.roll_deg * kDeg,
                                                              camera.mount.pitch_deg * kDeg, camera.mount.yaw_deg * kDeg);
  config.camera.has_mounting = true;
  config.camera.has_mount_rpy = true;
  const double mount[6] = {camera.mount.x_m, camera.mount.y_m, camera.mount.z_m,
                           camera.mount.roll_deg, camera.mount.pitch_deg, camera.mount.yaw_deg};
  std::copy(std::begin(mount), std::end(mount), config.camera.mount);
  config.layout_name = board.layout;
  auto layout = hal::loadFieldLayout(resolveBoardPath(board, board.layout));
  if (!layout) return std::unexpected(layout.error());
  config.layout = std::move(*layout);
  config.seed = std::hash<std::string>{}(camera.name);
  config.stop_requested = &stopSignalPending;  // SIGTERM during this first render stops it, not after it

  // The cache key is everything that changes the frames.
  char key[256];
  std::snprintf(key, sizeof key, "%s-%s-%dx%d-%.2f-%.4f-%.4f-%.4f-%.2f-%.2f-%.2f-%.1f-%.1f-%.1f-%d", board.name.c_str(),
                camera.name.c_str(), camera.width_px, camera.height_px, camera.fps, intrinsics.fx, intrinsics.cx,
                intrinsics.cy, camera.mount.x_m, camera.mount.y_m, camera.mount.z_m, camera.mount.roll_deg,
                camera.mount.pitch_deg, camera.mount.yaw_deg, config.frames);
  const char* cache_env = std::getenv("FOVEA_CACHE");
  const char* home = std::getenv("HOME");
  const std::filesystem::path cache = cache_env != nullptr && *cache_env != '\0' ? std::filesystem::path(cache_env)
                                      : home != nullptr ? std::filesystem::path(home) / ".cache/fovea"
                                                        : std::filesystem::path("/tmp/fovea-cache");
  const std::filesystem::path dir = cache / "sim" / std::to_string(std::hash<std::string>{}(key));
  std::error_code ec;
  if (!std::filesystem::exists(dir / "frames.csv", ec)) {
    std::printf("fovea: camera %s: rendering %d simulated frames once into %s\n", camera.name.c_str(), config.frames,
                dir.c_str());
    std::fflush(stdout);
    const std::filesystem::path partial = dir.string() + ".partial";
    std::filesystem::remove_all(partial, ec);
    // A first render takes seconds to minutes (a slow board, a large camera): its progress, in the daemon's log.
    ProgressLine progress("fovea: camera " + camera.name, stdout, ::isatty(STDOUT_FILENO) == 1);
    config.progress = [&progress](int done, int total) { progress.update("rendering", done, total); };
    auto rendered = hal::sim::simulateRecording(config, partial.string());
    progress.finish();
    if (!rendered) {
      std::filesystem::remove_all(partial, ec);
      return std::unexpected(rendered.error());
    }
    std::filesystem::remove_all(dir, ec);
    std::filesystem::rename(partial, dir, ec);
    if (ec) {
      return std::unexpected(makeError(Errc::kIo, "cannot store the rendered frames", "%s: %s", dir.c_str(),
                                       ec.message().c_str()));
    }
  }
  return makeReplay(dir.string(), camera, colour);
}

}  // namespace

Expected<std::unique_ptr<hal::Camera>> makeBoardCamera(const Board& board, const BoardCamera& camera,
                                                       const geo::CameraIntrinsics& intrinsics, FrameColour colour) {
  const bool bgr = wantsColour(camera, colour);
  if (camera.backend == "v4l2") return makeV4l2(camera, bgr);
  if (camera.backend == "replay") return makeReplay(resolveBoardPath(board, camera.source), camera, bgr);
  if (camera.backend == "sim") return makeSim(board, camera, intrinsics, bgr);
  if (camera.backend == "libcamera") return makeLibcamera(camera);
  return std::unexpected(makeError(Errc::kUnsupported, "camera backend not available in this build",
                                   "camera %s: backend %s", camera.name.c_str(), camera.backend.c_str()));
}

}  // namespace fovea::fw
