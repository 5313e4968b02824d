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
#include <vector>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/geometry/units.hpp"
#include "mix64.hpp"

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

namespace {

// A standard normal number from (seed, frame) alone: the same bytes on every platform (std::normal_distribution's
// are not), whatever order the frames are rendered in.
double hashedGaussian(std::uint64_t seed, int frame) {
  const std::uint64_t a = mix64((seed - 1) * 0x9E3779B97F4A7C15ULL + 2 * static_cast<std::uint64_t>(frame) + 1);
  const std::uint64_t b = mix64(a);
  const double u1 = (static_cast<double>(a >> 11) + 0.5) / 9007199254740992.0;  // (0, 1)
  const double u2 = static_cast<double>(b >> 11) / 9007199254740992.0;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

// The headings frames.csv gets, by SimGyro's formula: the path's heading unwrapped along the frames (and at each
// frame's lagged time, unwrapped against the frame's own).
std::vector<double> reportedHeadingsDeg(const SimConfig& config, const RobotPath& path, int frames, double dt_s) {
  const SimGyro& g = config.gyro;
  const auto heading = [&](double t_s) { return geo::toPose2(path.sample(t_s)).theta_rad; };
  std::vector<double> out(static_cast<std::size_t>(frames));
  const int jump_frame = g.jump_frame >= 0 ? g.jump_frame : frames / 2;
  double unwrapped = 0, first = 0;
  for (int i = 0; i < frames; ++i) {
    const double t_s = path.startS() + i * dt_s;
    const double h = heading(t_s);
    unwrapped = i == 0 ? h : unwrapped + geo::wrapAngleRad(h - geo::wrapAngleRad(unwrapped));
    if (i == 0) first = unwrapped;
    const double lagged = unwrapped + (g.lag_s > 0 ? geo::wrapAngleRad(heading(t_s - g.lag_s) - h) : 0.0);
    // first + scale (lagged - first), written as the true heading (in (-180, 180], as before the faults) plus
    // what the faults change: a perfect gyro's column keeps its bytes.
    const double fault_rad = (lagged - unwrapped) + (g.scale - 1) * (lagged - first);
    double deg = h * geo::kDegPerRad + fault_rad * geo::kDegPerRad + g.drift_deg_per_s * i * dt_s;
    if (g.noise_deg > 0) deg += g.noise_deg * hashedGaussian(config.seed, i);
    if (g.jump_deg != 0 && i >= jump_frame) deg += g.jump_deg;
    out[static_cast<std::size_t>(i)] = deg;
  }
  return out;
}

}  // namespace

Status validateSimGyro(const SimGyro& gyro, int frames) {
  if (!std::isfinite(gyro.scale)) return fail(Errc::kInvalidConfig, "gyro scale must be finite");
  if (!(gyro.lag_s >= 0 && gyro.lag_s <= 1)) return fail(Errc::kInvalidConfig, "gyro lag must be 0..1 s");
  if (!(gyro.noise_deg >= 0 && gyro.noise_deg <= 90)) return fail(Errc::kInvalidConfig, "gyro noise must be 0..90 deg");
  if (!(std::abs(gyro.drift_deg_per_s) <= 1000)) {
    return fail(Errc::kInvalidConfig, "gyro drift must be within +-1000 deg/s");
  }
  if (!std::isfinite(gyro.jump_deg)) return fail(Errc::kInvalidConfig, "gyro jump must be finite");
  if (gyro.jump_frame < -1 || gyro.jump_frame >= frames) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "gyro jump frame must be -1 (the middle) or a frame",
                                     "%d of %d frames", gyro.jump_frame, frames));
  }
  return {};
}

Expected<SimSummary> simulateRecording(const SimConfig& config, const std::string& out_dir) {
  if (config.frames <= 0) return fail(Errc::kInvalidConfig, "frames must be positive");
  if (config.robot_yaw) FOVEA_TRY(validateSimGyro(config.gyro, config.frames));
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
  std::atomic<int> next{0}, written{0};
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
      if (config.progress) config.progress(++written, frames);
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
  const std::vector<double> yaw_deg =
      config.robot_yaw ? reportedHeadingsDeg(config, path, frames, dt_s) : std::vector<double>{};
  for (const auto& f : truth.frames) {
    RecordingFrame row{f.frame, f.capture_us, f.file, f.exposure_us, f.gain};
    if (config.robot_yaw) row.robot_yaw_deg = yaw_deg[static_cast<std::size_t>(f.frame)];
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
