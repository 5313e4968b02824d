// Rendering a whole simulated recording (frames, camera.json, frames.csv, truth.json, trajectory.tum), in
// parallel across frames, deterministically from a seed.
#pragma once

#include <cstdint>
#include <string>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/sim/renderer.hpp"
#include "fovea/hal/sim/robot_path.hpp"

namespace fovea::hal::sim {

/// The simulator's default camera: 1280x720, 70 degree horizontal field of view, mild barrel distortion
/// (radtan5 k1 = -0.08, k2 = 0.02), 0.30 m ahead of the robot's centre, 0.45 m up, pitched 5 degrees down.
[[nodiscard]] RecordingCamera defaultSimCamera();

struct SimConfig {
  std::string generator = "fovea sim";  ///< written to truth.json
  std::string scene = "crescendo";
  std::string path_name = "drive-by";  ///< a preset name, or the path file's name (for truth.json)
  RobotPath path;                      ///< empty: the preset `path_name` over the frames' duration
  int frames = 300;
  RecordingCamera camera = defaultSimCamera();
  geo::FieldLayout layout;             ///< the tags to draw (its family and tag size)
  std::string layout_name = "builtin:2024-crescendo";
  std::uint64_t seed = 1;
  std::int32_t exposure_us = 4000;
  float gain = 1.0F;
  RenderOptions render;
  bool distractors = true;
  bool robot_yaw = false;  ///< frames.csv gets robot_yaw_deg: the true heading, as a perfect gyro's
  RecordingWriter::ImageFormat format = RecordingWriter::ImageFormat::kJpeg;
  int jpeg_quality = 90;
  int threads = 0;                     ///< frames rendered at once; 0: one per hardware thread
  std::int64_t start_us = 1000000;     ///< capture_us of the first frame
  /// Polled before each frame by every rendering thread; true stops the rendering with kCancelled (the daemon
  /// passes a stop-signal check, so SIGTERM during a long first render does not wait for it to finish). The
  /// error is then kState, "rendering stopped on request".
  bool (*stop_requested)() = nullptr;
};

struct SimSummary {
  int frames = 0;
  double wall_s = 0;
  double render_ms_per_frame = 0;   ///< wall time per frame (all threads)
  int threads = 0;
  int frames_with_tags = 0;         ///< frames where at least one tag is fully in view and unoccluded
  int frames_with_notes = 0;
  double duration_s = 0;            ///< simulated time covered
};

/// Renders `config` into the recording directory `out_dir`. Errors: the scene or renderer's configuration,
/// a path with no keys, I/O; kState when `config.stop_requested` said so (`out_dir` is then incomplete).
[[nodiscard]] Expected<SimSummary> simulateRecording(const SimConfig& config, const std::string& out_dir);

}  // namespace fovea::hal::sim
