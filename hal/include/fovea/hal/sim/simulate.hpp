// Rendering a whole simulated recording (frames, camera.json, frames.csv, truth.json, trajectory.tum), in
// parallel across frames, deterministically from a seed.
#pragma once

#include <cstdint>
#include <functional>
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

/// How the simulated gyro reports the robot's heading (frames.csv's robot_yaw_deg, with SimConfig::robot_yaw):
/// perfect by default, or with the faults robot code and sensors have, to measure what a wrong gyro costs
/// (docs/SFM.md, "the gyro's check"). The reported heading of frame i, at time t:
///   h(t0) + scale * (h(t - lag_s) - h(t0)) + drift_deg_per_s * (t - t0) + noise + (jump_deg from jump_frame on)
/// with h the path's heading unwrapped over the frames and t0 the first frame's time, written as the true heading
/// in (-180, 180] plus those terms' change (so a perfect gyro's column is the true heading, to the bit).
struct SimGyro {
  double scale = 1.0;          ///< the turn times this: -1 is the sign flipped (a clockwise-positive gyro)
  double lag_s = 0;            ///< the heading this long before the frame (an age the sample's time hides)
  double noise_deg = 0;        ///< white noise per frame (standard deviation), from the sim's seed
  double drift_deg_per_s = 0;  ///< a bias that grows with time
  double jump_deg = 0;         ///< added from jump_frame on: robot code re-zeroing its gyro mid-run
  int jump_frame = -1;         ///< -1: the middle frame
};

/// Checks a gyro model's numbers (finite, lag 0-1 s, noise 0-90 deg, drift within 1000 deg/s, jump frame -1 or
/// a frame); the error names the field.
[[nodiscard]] Status validateSimGyro(const SimGyro& gyro, int frames);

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
  bool robot_yaw = false;  ///< frames.csv gets robot_yaw_deg: the heading as `gyro` reports it
  SimGyro gyro;
  RecordingWriter::ImageFormat format = RecordingWriter::ImageFormat::kJpeg;
  int jpeg_quality = 90;
  int threads = 0;                     ///< frames rendered at once; 0: one per hardware thread
  std::int64_t start_us = 1000000;     ///< capture_us of the first frame
  /// Polled before each frame by every rendering thread; true stops the rendering with kCancelled (the daemon
  /// passes a stop-signal check, so SIGTERM during a long first render does not wait for it to finish). The
  /// error is then kState, "rendering stopped on request".
  bool (*stop_requested)() = nullptr;
  /// After each frame written: frames done and `frames`, for a progress line. Called by the rendering threads
  /// (any of them, one at a time per frame, not in frame order); empty: nothing.
  std::function<void(int done, int total)> progress;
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
