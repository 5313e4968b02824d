// Renders a simulated recording: the scene from the layout, the robot along its path, frames in parallel,
// then frames.csv, truth.json and trajectory.tum.
#include "fovea/hal/sim/simulate.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <numbers>
#include <optional>
#include <thread>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/geometry/units.hpp"

namespace fovea::hal::sim {

RecordingCamera defaultSimCamera() {
  RecordingCamera camera;
  camera.name = "front";
  camera.intrinsics = geo::intrinsicsFromHfov(1280, 720, 70.0 * std::numbers::pi / 180.0);
  camera.intrinsics.model = geo::DistortionModel::kRadTan5;
  camera.intrinsics.dist[0] = -0.08;
  camera.intrinsics.dist[1] = 0.02;
  const double mount[6] = {0.30, 0.0, 0.45, 0.0, 5.0, 0.0};
  std::copy(std::begin(mount), std::end(mount), camera.mount);
  camera.has_mount_rpy = true;
  camera.has_mounting = true;
  const double deg = std::numbers::pi / 180.0;
  camera.T_robot_camera = geo::T_robot_cameraFromMount(mount[0], mount[1], mount[2], mount[3] * deg, mount[4] * deg,
                                                       mount[5] * deg);
  camera.fps = 30;
  camera.pixel_format = PixelFormat::kBgr8;
  return camera;
}

Expected<SimSummary> simulateRecording(const SimConfig& config, const std::string& out_dir) {
  if (config.frames <= 0) return fail(Errc::kInvalidConfig, "frames must be positive");
  if (!(config.camera.fps > 0)) return fail(Errc::kInvalidConfig, "fps must be positive");
  if (config.exposure_us < 0 || config.exposure_us > 1000000) {
    return fail(Errc::kInvalidConfig, "exposure must be 0..1000000 us");
  }
  if (!(config.gain >= 0) || config.gain > 64) return fail(Errc::kInvalidConfig, "gain must be 0..64");
  const double dt_s = 1.0 / config.camera.fps;
  RobotPath path = config.path;
  int frames = config.frames;
  const bool preset = path.keys.empty();
  if (preset) {
    auto p = presetPath(config.path_name, std::max(dt_s, (frames - 1) * dt_s));
    if (!p) return std::unexpected(p.error());
    // Once around a loop in `frames` steps: frame i at i / frames of it, never back at the start (before
    // session 20 the last frame of an orbit was the first again, a zero-baseline pair in every SfM set).
    if (p->loop) p = presetPath(config.path_name, frames * dt_s);
    if (!p) return std::unexpected(p.error());
    path = std::move(*p);
  } else {
    // A path file sets the duration: at most one frame per 1/fps over its span.
    frames = std::min(frames, static_cast<int>(std::floor((path.endS() - path.startS()) / dt_s + 1e-9)) + 1);
  }

  SceneOptions scene_options;
  scene_options.notes = presetNotes(preset ? config.path_name : "drive-by");
  scene_options.distractors = config.distractors;
  scene_options.seed = config.seed;
  auto scene = buildCrescendoScene(config.layout, scene_options);
  if (!scene) return std::unexpected(scene.error());
  auto shared_scene = std::make_shared<const Scene>(std::move(*scene));
  auto renderer = Renderer::create(config.camera.intrinsics, shared_scene, config.render);
  if (!renderer) return std::unexpected(renderer.error());

  RecordingWriter writer;
  FOVEA_TRY(writer.open(out_dir, config.camera, config.format, config.jpeg_quality));

  Truth truth;
  truth.generator = config.generator;
  truth.scene = config.scene;
  truth.path = config.path_name;
  truth.seed = config.seed;
  truth.camera = config.camera.name;
  truth.layout_name = config.layout_name;
  truth.family = config.layout.family;
  truth.tag_size_m = config.layout.tag_size_m;
  truth.T_robot_camera = config.camera.T_robot_camera;
  for (const auto& n : shared_scene->notes) truth.notes_field.push_back({n.id, n.x_m, n.y_m});
  truth.frames.resize(static_cast<std::size_t>(frames));

  const int hw = static_cast<int>(std::max(1U, std::thread::hardware_concurrency()));
  const int threads = std::clamp(config.threads > 0 ? config.threads : hw, 1, std::max(1, frames));
  std::atomic<int> next{0};
  std::mutex error_mutex;
  std::optional<Error> first_error;
  const auto started = std::chrono::steady_clock::now();
  const Renderer& r = **renderer;
  const double half_exposure_s = 0.5e-6 * config.exposure_us;

  auto worker = [&] {
    RenderBuffers buffers;
    std::vector<Bgr8> pixels(static_cast<std::size_t>(config.camera.intrinsics.width_px) *
                             static_cast<std::size_t>(config.camera.intrinsics.height_px));
    const MutableBgrView view(pixels.data(), config.camera.intrinsics.width_px, config.camera.intrinsics.height_px);
    for (;;) {
      const int i = next.fetch_add(1);
      if (i >= frames) return;
      {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (first_error) return;
        if (config.stop_requested != nullptr && config.stop_requested()) {
          first_error = makeError(Errc::kState, "rendering stopped on request", "after %d of %d frames", i, frames);
          return;
        }
      }
      const double t_s = path.startS() + i * dt_s;
      const geo::Pose3d T_field_robot = path.sample(t_s);
      FrameRequest request;
      request.T_field_camera = T_field_robot * config.camera.T_robot_camera;
      request.T_field_camera_open = path.sample(t_s - half_exposure_s) * config.camera.T_robot_camera;
      request.T_field_camera_close = path.sample(t_s + half_exposure_s) * config.camera.T_robot_camera;
      request.exposure_us = config.exposure_us;
      request.gain = config.gain;
      request.noise_seed = config.seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(i) + 1;
      Status status = r.render(request, buffers, view);
      if (status) status = writer.writeImage(i, BgrView(view));
      if (!status) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!first_error) first_error = status.error();
        return;
      }
      FrameTruth ft = r.truth(T_field_robot, config.camera.T_robot_camera, config.layout);
      ft.frame = i;
      ft.file = writer.frameFile(i);
      ft.time_us = config.start_us + static_cast<std::int64_t>(std::llround(i * dt_s * 1e6));
      ft.capture_us = ft.time_us - config.exposure_us / 2;
      ft.exposure_us = config.exposure_us;
      ft.gain = config.gain;
      truth.frames[static_cast<std::size_t>(i)] = std::move(ft);
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (first_error) return std::unexpected(*first_error);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();

  SimSummary summary;
  summary.frames = frames;
  summary.threads = threads;
  summary.wall_s = wall_s;
  summary.render_ms_per_frame = 1e3 * wall_s / frames;
  summary.duration_s = (frames - 1) * dt_s;
  for (const auto& f : truth.frames) {
    RecordingFrame row{f.frame, f.capture_us, f.file, f.exposure_us, f.gain};
    if (config.robot_yaw) row.robot_yaw_deg = geo::toPose2(f.T_field_robot).theta_rad * geo::kDegPerRad;
    writer.addFrame(row);
    if (std::any_of(f.tags.begin(), f.tags.end(), [](const TruthTag& t) { return t.in_image && t.occluded_fraction == 0; })) {
      ++summary.frames_with_tags;
    }
    if (std::any_of(f.notes.begin(), f.notes.end(), [](const TruthNote& n) { return n.in_image && n.occluded_fraction == 0; })) {
      ++summary.frames_with_notes;
    }
  }
  FOVEA_TRY(writer.close());
  FOVEA_TRY(writeTruth(out_dir + "/truth.json", truth));
  FOVEA_TRY(writeTrajectoryTum(out_dir + "/trajectory.tum", truth));
  return summary;
}

}  // namespace fovea::hal::sim
