// `fovea sim`: renders a simulated recording (frames, camera.json, frames.csv, truth.json, trajectory.tum).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "cli/commands.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/fw/progress.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/sim/simulate.hpp"

namespace fovea::fw::cli {
namespace cmd_sim {  // named after the file, not anonymous (commands.hpp)

struct Options {
  std::string scene = "crescendo";
  std::string path = "drive-by";
  std::string camera;
  std::string board;
  std::string camera_name;
  std::string layout = "builtin:2024-crescendo";
  std::string tag_family;
  double tag_size_m = 0;
  std::string mount;
  int frames = 300;
  double fps = 0;
  std::string out;
  std::uint64_t seed = 1;
  int exposure_us = 4000;
  double gain = 1.0;
  bool no_noise = false;
  bool no_blur = false;
  bool no_distractors = false;
  bool robot_yaw = false;
  bool no_progress = false;
  hal::sim::SimGyro gyro;
  double gyro_lag_ms = 0;
  std::string format = "jpg";
  int jpeg_quality = 90;
  int threads = 0;
  int tag_supersample = 4;
};

Status parseMount(const std::string& text, hal::RecordingCamera& camera) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || end != item.c_str() + item.size() || !std::isfinite(x)) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "--mount: expected x,y,z,roll,pitch,yaw (m, deg)", "'%s'",
                                       text.c_str()));
    }
    v.push_back(x);
  }
  if (v.size() != 6) {
    return std::unexpected(
        makeError(Errc::kInvalidArgument, "--mount: expected 6 numbers x,y,z,roll,pitch,yaw (m, deg)", "'%s'", text.c_str()));
  }
  std::copy(v.begin(), v.end(), camera.mount);
  const double deg = std::numbers::pi / 180.0;
  camera.T_robot_camera = geo::T_robot_cameraFromMount(v[0], v[1], v[2], v[3] * deg, v[4] * deg, v[5] * deg);
  camera.has_mount_rpy = true;
  camera.has_mounting = true;
  return {};
}

Expected<hal::RecordingCamera> cameraFromBoard(const Options& options) {
  auto board = loadBoardOrBuiltin(options.board);
  if (!board) return std::unexpected(board.error());
  const BoardCamera* chosen = nullptr;
  for (const auto& cam : board->cameras) {
    if (options.camera_name.empty() || cam.name == options.camera_name) {
      chosen = &cam;
      break;
    }
  }
  if (chosen == nullptr) {
    return std::unexpected(makeError(Errc::kNotFound, "no such camera on the board", "'%s' on %s",
                                     options.camera_name.c_str(), board->name.c_str()));
  }
  hal::RecordingCamera camera;
  camera.name = chosen->name;
  if (!chosen->calibration.empty()) {
    const std::string path =
        (std::filesystem::path(board->origin).parent_path() / chosen->calibration).string();
    auto calibrated = hal::readCameraJson(path);
    if (!calibrated) return std::unexpected(calibrated.error());
    camera.intrinsics = calibrated->intrinsics;
  } else {
    camera.intrinsics = geo::intrinsicsFromHfov(chosen->width_px, chosen->height_px, chosen->hfov_deg * std::numbers::pi / 180.0);
  }
  camera.fps = chosen->fps > 0 ? chosen->fps : 30;
  const auto& m = chosen->mount;
  const double deg = std::numbers::pi / 180.0;
  const double mount[6] = {m.x_m, m.y_m, m.z_m, m.roll_deg, m.pitch_deg, m.yaw_deg};
  std::copy(std::begin(mount), std::end(mount), camera.mount);
  camera.T_robot_camera = geo::T_robot_cameraFromMount(m.x_m, m.y_m, m.z_m, m.roll_deg * deg, m.pitch_deg * deg, m.yaw_deg * deg);
  camera.has_mount_rpy = true;
  camera.has_mounting = true;
  return camera;
}

int run(const Options& options) {
  hal::sim::SimConfig config;
  config.generator = "fovea sim " FOVEA_VERSION;
  if (options.scene != "crescendo") {
    printError("sim", makeError(Errc::kNotFound, "unknown scene (this build has: crescendo)", "'%s'", options.scene.c_str()));
    return 2;
  }
  if (options.out.empty()) {
    printError("sim", makeError(Errc::kInvalidArgument, "--out DIR is required"));
    return 2;
  }
  if (!options.camera.empty() && !options.board.empty()) {
    printError("sim", makeError(Errc::kInvalidArgument, "give --camera or --board, not both"));
    return 2;
  }
  if (!options.camera.empty()) {
    auto camera = hal::readCameraJson(options.camera);
    if (!camera) {
      printError("sim", camera.error());
      return 2;
    }
    config.camera = *camera;
    if (!config.camera.has_mounting) config.camera.T_robot_camera = hal::sim::defaultSimCamera().T_robot_camera;
    config.camera.has_mounting = true;
  } else if (!options.board.empty()) {
    auto camera = cameraFromBoard(options);
    if (!camera) {
      printError("sim", camera.error());
      return 2;
    }
    config.camera = *camera;
  }
  if (!options.mount.empty()) {
    if (auto s = parseMount(options.mount, config.camera); !s) {
      printError("sim", s.error());
      return 2;
    }
  }
  if (options.fps > 0) config.camera.fps = options.fps;
  config.camera.pixel_format = PixelFormat::kBgr8;

  std::vector<std::string> warnings;
  auto layout = hal::loadFieldLayout(options.layout, options.tag_family, options.tag_size_m, &warnings);
  if (!layout) {
    printError("sim", layout.error());
    return 2;
  }
  for (const auto& w : warnings) std::fprintf(stderr, "fovea sim: warning: %s\n", w.c_str());
  config.layout = std::move(*layout);
  config.layout_name = options.layout;

  bool is_preset = false;
  for (auto name : hal::sim::pathPresetNames()) is_preset = is_preset || name == options.path;
  config.path_name = options.path;
  if (!is_preset) {
    auto path = hal::sim::readPathFile(options.path);
    if (!path) {
      printError("sim", path.error());
      if (path.error().code == Errc::kNotFound) {
        std::fprintf(stderr, "fovea sim: --path is a preset (drive-by, orbit, static-grid, spin, note-grid) or a path file\n");
      }
      return 2;
    }
    config.path = std::move(*path);
  }
  config.frames = options.frames;
  config.seed = options.seed;
  config.exposure_us = options.exposure_us;
  config.gain = static_cast<float>(options.gain);
  config.render.noise = !options.no_noise;
  config.render.motion_blur = !options.no_blur;
  config.render.tag_supersample = options.tag_supersample;
  config.distractors = !options.no_distractors;
  config.robot_yaw = options.robot_yaw;
  config.gyro = options.gyro;
  config.gyro.lag_s = options.gyro_lag_ms * 1e-3;  // (checked with the rest by simulateRecording)
  if (options.format == "jpg") {
    config.format = hal::RecordingWriter::ImageFormat::kJpeg;
  } else if (options.format == "png") {
    config.format = hal::RecordingWriter::ImageFormat::kPng;
  } else {
    printError("sim", makeError(Errc::kInvalidArgument, "--format must be jpg or png", "'%s'", options.format.c_str()));
    return 2;
  }
  config.jpeg_quality = options.jpeg_quality;
  config.threads = options.threads;

  std::optional<ProgressLine> progress;
  if (!options.no_progress) {
    progress.emplace("fovea sim");
    config.progress = [&progress](int done, int total) { progress->update("rendering", done, total); };
  }
  auto summary = hal::sim::simulateRecording(config, options.out);
  if (progress) progress->finish();
  if (!summary) {
    printError("sim", summary.error());
    return summary.error().code == Errc::kInvalidConfig ? 2 : 1;  // 2: the settings, as for bad flags
  }
  std::printf("fovea sim: %d frames (%.1f s of %s, camera %s %dx%d) in %.1f s on %d threads: %.1f ms per frame\n",
              summary->frames, summary->duration_s, config.path_name.c_str(), config.camera.name.c_str(),
              config.camera.intrinsics.width_px, config.camera.intrinsics.height_px, summary->wall_s, summary->threads,
              summary->render_ms_per_frame);
  std::printf("fovea sim: tags fully in view in %d frames, notes in %d frames; wrote %s\n", summary->frames_with_tags,
              summary->frames_with_notes, options.out.c_str());
  return 0;
}

Command addSimCommand(CLI::App& app) {
  auto options = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand(
      "sim",
      "Render a simulated recording of the 2024 field with ground truth (camera.json, frames.csv, frames/, "
      "truth.json, trajectory.tum; docs/RECORDING.md)");
  sub->add_option("--scene", options->scene, "scene (crescendo)")->capture_default_str();
  sub->add_option("--path", options->path,
                  "robot path: a preset (drive-by, orbit, static-grid, spin, note-grid) or a path file of "
                  "time_s,x_m,y_m,heading_rad lines")
      ->capture_default_str();
  sub->add_option("--camera", options->camera, "camera.json (or fovea calibration JSON) to render with; default: "
                                               "1280x720, 70 deg hfov, mild barrel distortion, 0.45 m up, 5 deg down");
  sub->add_option("--board", options->board, "take the camera from a board (file or built-in name, e.g. host-sim)");
  sub->add_option("--camera-name", options->camera_name, "which camera of --board (default: its first)");
  sub->add_option("--layout", options->layout, "field layout: WPILib JSON file or builtin:<name>")->capture_default_str();
  sub->add_option("--tag-family", options->tag_family, "tag family to draw (36h11, 16h5, 25h9; default: the layout's)");
  sub->add_option("--tag-size-m", options->tag_size_m, "tag size (outer black border) in metres (default: the layout's)");
  sub->add_option("--mount", options->mount, "T_robot_camera as x,y,z,roll,pitch,yaw (m, deg; pitch > 0 looks down)");
  sub->add_option("--frames", options->frames, "number of frames (a path file may give fewer)")->capture_default_str();
  sub->add_option("--fps", options->fps, "frame rate (default: the camera's, 30)");
  sub->add_option("--out", options->out, "output recording directory")->required();
  sub->add_option("--seed", options->seed, "seed of textures and noise: same seed, same bytes")->capture_default_str();
  sub->add_option("--exposure-us", options->exposure_us, "exposure time; motion blur spans it")->capture_default_str();
  sub->add_option("--gain", options->gain, "analogue gain (brightness and noise scale with it)")->capture_default_str();
  sub->add_flag("--no-noise", options->no_noise, "no sensor noise");
  sub->add_flag("--no-blur", options->no_blur, "no motion blur");
  CLI::Option* yaw = sub->add_flag("--robot-yaw", options->robot_yaw,
                                   "write the robot's true heading to frames.csv (robot_yaw_deg), as a gyro would "
                                   "report it; fovea replay hands it to the pipelines");
  // A wrong gyro, as robot code and sensors get it wrong (SimGyro; docs/RECORDING.md); each needs --robot-yaw.
  auto fault = [&](const char* name, auto& value, const char* help) {
    sub->add_option(name, value, help)->needs(yaw)->capture_default_str();
  };
  fault("--robot-yaw-scale", options->gyro.scale, "the gyro's turn times this (-1: the sign flipped)");
  fault("--robot-yaw-lag-ms", options->gyro_lag_ms, "the gyro reports the heading this long before the frame");
  fault("--robot-yaw-noise-deg", options->gyro.noise_deg, "white noise on each frame's heading (deg, 1 sigma)");
  fault("--robot-yaw-drift-deg-s", options->gyro.drift_deg_per_s, "a heading bias growing this fast");
  fault("--robot-yaw-jump-deg", options->gyro.jump_deg,
        "the heading jumps by this from --robot-yaw-jump-frame on (a gyro re-zeroed mid-run)");
  fault("--robot-yaw-jump-frame", options->gyro.jump_frame, "where the jump is (-1: the middle frame)");
  sub->add_flag("--no-distractors", options->no_distractors, "no red bumpers, red tape or skin-coloured blobs");
  sub->add_flag("--no-progress", options->no_progress, kNoProgressHelp);
  sub->add_option("--format", options->format, "frame files: jpg (like MJPG cameras) or png (lossless)")->capture_default_str();
  sub->add_option("--jpeg-quality", options->jpeg_quality, "JPEG quality 1..100")->capture_default_str();
  sub->add_option("--threads", options->threads, "frames rendered in parallel (0: one per hardware thread)")
      ->capture_default_str();
  sub->add_option("--tag-supersample", options->tag_supersample, "rays per pixel per axis on tags (1..8)")
      ->capture_default_str();
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"sim", &addSimCommand};

}  // namespace cmd_sim

}  // namespace fovea::fw::cli
