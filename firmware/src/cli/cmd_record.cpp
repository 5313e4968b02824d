// `fovea record`: captures N frames from a board's camera (V4L2, libcamera, or the daemon's simulated and replay
// cameras) into a recording directory, with the robot's gyro heading from NT4 when the board has a server
// (docs/RECORDING.md).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "cli/commands.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/fw/daemon/camera_factory.hpp"
#include "fovea/fw/nt4/robot_heading.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/clock.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/v4l2/v4l2_camera.hpp"

namespace fovea::fw::cli {
namespace cmd_record {  // named after the file, not anonymous (commands.hpp)

struct Options {
  std::string board = "host-sim";
  std::string camera;
  int frames = 100;
  std::string out;
  std::string pixel_format;  // empty: the board's
  bool gray = false;
  int buffers = 0;  // 0: the board's
  int timeout_ms = 2000;
  std::vector<std::string> controls;
  std::string image_format = "jpg";
  int jpeg_quality = 95;
  std::string nt4;                    // HOST[:PORT] or "off" (empty: the board's "nt4" server)
  double robot_yaw_max_gap_ms = 100;  // a heading sample further than this from a frame's capture is not written
  double nt4_wait_s = 2;              // how long to wait for the clock sync and two headings before the first frame
};

// The robot's heading over NT4, when the board has a server (or --nt4 names one): Limelight's
// robot_orientation_set of the camera's Limelight name, which is what the daemon reads for its pipelines.
// Waits up to --nt4-wait-s for the clock sync and two recent samples (a rate to carry them by), so that the first
// frames get a heading too; a robot that never answers costs the headings, not the recording.
Expected<std::unique_ptr<nt4::RobotHeadingFeed>> startHeadingFeed(const Board& board, const BoardCamera& cam,
                                                                  const Options& options) {
  if (!board.nt4.enabled) return std::unique_ptr<nt4::RobotHeadingFeed>{};
  nt4::ClientOptions client;
  client.host = board.nt4.server;
  client.port = static_cast<std::uint16_t>(board.nt4.port);
  client.client_name = board.nt4.client_name + "-record";  // a second client beside a running daemon's
  client.offer_v41 = board.nt4.offer_v41;
  const std::string name = cam.nt4.limelight_name.empty() ? cam.name : cam.nt4.limelight_name;
  const auto max_gap_us = static_cast<std::int64_t>(std::llround(options.robot_yaw_max_gap_ms * 1e3));
  auto feed = nt4::RobotHeadingFeed::start(client, "/limelight-" + name + "/robot_orientation_set", max_gap_us);
  if (!feed) return feed;
  const std::int64_t deadline_us = hal::monotonicUs() + static_cast<std::int64_t>(options.nt4_wait_s * 1e6);
  while (!(*feed)->ready() && hal::monotonicUs() < deadline_us) {
    (*feed)->poll();  // faster than a robot loop: every sample
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  std::fprintf(stderr, "fovea record: robot heading from %s on %s:%d (%s)\n", (*feed)->topic().c_str(),
               board.nt4.server.c_str(), board.nt4.port,
               (*feed)->ready()              ? "receiving"
               : (*feed)->status().connected ? "connected, not two recent headings yet: frames get one once they come"
                                             : "not connected yet: frames get a heading once it is");
  return feed;
}

Expected<hal::v4l2::ControlSetting> parseControl(const std::string& text) {
  const auto eq = text.find('=');
  char* end = nullptr;
  const long long value = eq == std::string::npos ? 0 : std::strtoll(text.c_str() + eq + 1, &end, 10);
  if (eq == std::string::npos || eq == 0 || end == text.c_str() + eq + 1 || *end != '\0') {
    return std::unexpected(
        makeError(Errc::kInvalidArgument, "--control: expected name=integer", "'%s'", text.c_str()));
  }
  return hal::v4l2::ControlSetting{text.substr(0, eq), value};
}

int run(const Options& options) {
  auto board = loadBoardOrBuiltin(options.board);
  if (board) {
    if (auto overridden = applyNt4Override(*board, options.nt4); !overridden)
      board = std::unexpected(overridden.error());
  }
  if (!board) {
    printError("record", board.error());
    return 2;
  }
  const BoardCamera* cam = nullptr;
  for (const auto& c : board->cameras) {
    if (c.name == options.camera) cam = &c;
  }
  if (cam == nullptr) {
    printError("record", makeError(Errc::kNotFound, "no camera of that name on the board", "'%s' on %s",
                                   options.camera.c_str(), board->name.c_str()));
    return 2;
  }
  // V4L2 directly (its formats and log); any other backend through the daemon's camera factory: libcamera, and
  // the simulated and replay cameras, which play in real time as live ones do (no truth is written: `fovea sim`
  // writes that).
  const bool v4l2_camera = cam->backend == "v4l2";
  if (!v4l2_camera && !options.pixel_format.empty()) {
    printError("record", makeError(Errc::kInvalidConfig,
                                   "--format is for V4L2 cameras: the others give BGR, or "
                                   "with --gray luma",
                                   "camera '%s' has backend %s", cam->name.c_str(), cam->backend.c_str()));
    return 2;
  }

  hal::v4l2::V4l2Config config;
  config.name = cam->name;
  config.identity = cam->identity;
  config.pixel_format = options.pixel_format.empty() ? cam->pixel_format : options.pixel_format;
  config.width_px = cam->width_px;
  config.height_px = cam->height_px;
  config.fps = cam->fps;
  config.buffer_count = options.buffers > 0 ? options.buffers : cam->buffers;
  for (const auto& [name, value] : cam->controls) config.controls.push_back({name, static_cast<std::int64_t>(value)});
  config.output = options.gray ? hal::v4l2::FrameOutput::kGray : hal::v4l2::FrameOutput::kBgr;
  for (const auto& text : options.controls) {
    auto control = parseControl(text);
    if (!control) {
      printError("record", control.error());
      return 2;
    }
    config.controls.push_back(*control);
  }

  hal::RecordingCamera meta;
  meta.name = cam->name;
  meta.fps = cam->fps;
  meta.pixel_format = options.gray ? PixelFormat::kGray8 : PixelFormat::kBgr8;
  if (!cam->calibration.empty()) {
    const auto base = std::filesystem::path(board->origin).parent_path();
    auto calibration = hal::loadCalibration((base / cam->calibration).string());
    if (!calibration) {
      printError("record", calibration.error());
      return 2;
    }
    meta.intrinsics = calibration->intrinsics;
  } else {
    meta.intrinsics = geo::intrinsicsFromHfov(cam->width_px, cam->height_px, cam->hfov_deg * std::numbers::pi / 180);
  }
  constexpr double kDeg = std::numbers::pi / 180;
  const auto& m = cam->mount;
  meta.T_robot_camera =
      geo::T_robot_cameraFromMount(m.x_m, m.y_m, m.z_m, m.roll_deg * kDeg, m.pitch_deg * kDeg, m.yaw_deg * kDeg);
  meta.has_mounting = true;
  meta.has_mount_rpy = true;
  const double mount[6] = {m.x_m, m.y_m, m.z_m, m.roll_deg, m.pitch_deg, m.yaw_deg};
  std::copy(std::begin(mount), std::end(mount), meta.mount);

  std::unique_ptr<hal::Camera> camera;
  if (!v4l2_camera) {
    // Through the daemon's factory, in colour unless --gray (libcamera: RGB888 as B, G, R bytes, or YUV420 for
    // its Y plane).
    BoardCamera asked = *cam;
    if (cam->backend == "libcamera") asked.pixel_format = options.gray ? "YU12" : "BGR3";
    if (options.buffers > 0) asked.buffers = options.buffers;
    asked.controls.clear();  // the board's and --control's, in order; the factory refuses non-libcamera names
    for (const auto& c : config.controls) asked.controls.emplace_back(c.name, c.value);
    auto made =
        makeBoardCamera(*board, asked, meta.intrinsics, options.gray ? FrameColour::kGray : FrameColour::kColour);
    if (!made) {
      printError("record", made.error());
      return 1;
    }
    camera = std::move(*made);
    if (auto opened = camera->open(); !opened) {
      printError("record", opened.error());
      return 1;
    }
  } else {
    auto v4l2 = std::make_unique<hal::v4l2::V4l2Camera>(config);
    if (auto opened = v4l2->open(); !opened) {
      printError("record", opened.error());
      return 1;
    }
    for (const auto& line : v4l2->log()) std::fprintf(stderr, "fovea record: %s: %s\n", cam->name.c_str(), line.c_str());
    if (v4l2->mode().width_px != cam->width_px || v4l2->mode().height_px != cam->height_px) {
      printError("record", makeError(Errc::kUnsupported, "the camera runs another size than the board says",
                                     "%dx%d", v4l2->mode().width_px, v4l2->mode().height_px));
      return 1;
    }
    camera = std::move(v4l2);
  }
  auto heading = startHeadingFeed(*board, *cam, options);
  if (!heading) {
    printError("record", heading.error());
    return 1;
  }
  int with_heading = 0;

  hal::RecordingWriter writer;
  const auto format =
      options.image_format == "png" ? hal::RecordingWriter::ImageFormat::kPng : hal::RecordingWriter::ImageFormat::kJpeg;
  if (auto opened = writer.open(options.out, meta, format, options.jpeg_quality); !opened) {
    printError("record", opened.error());
    return 1;
  }
  if (auto started = camera->start(); !started) {
    printError("record", started.error());
    return 1;
  }
  std::int64_t first_sequence = -1;
  int written = 0;
  int corrupt = 0;
  while (written < options.frames) {
    auto lease = camera->acquire(options.timeout_ms);
    if (!lease) {
      if (lease.error().code == Errc::kBadInput && ++corrupt < 100) continue;  // a corrupt frame: dropped, counted
      printError("record", lease.error());
      break;
    }
    const auto& frame = lease->frame();
    if (frame.planes.width_px != cam->width_px || frame.planes.height_px != cam->height_px) {  // libcamera may adjust
      printError("record", makeError(Errc::kUnsupported, "the camera runs another size than the board says",
                                     "%dx%d", frame.planes.width_px, frame.planes.height_px));
      break;
    }
    if (first_sequence < 0) first_sequence = static_cast<std::int64_t>(frame.info.sequence);
    // Index = driver sequence since the first frame: frames the driver dropped show as gaps (docs/RECORDING.md).
    const std::int64_t index = static_cast<std::int64_t>(frame.info.sequence) - first_sequence;
    Status saved = options.gray ? writer.writeImage(index, frame.planes.planes[0])
                                : writer.writeImage(index, BgrView(reinterpret_cast<const Bgr8*>(frame.planes.planes[0].data()),
                                                                   frame.planes.width_px, frame.planes.height_px,
                                                                   frame.planes.planes[0].strideBytes()));
    if (!saved) {
      printError("record", saved.error());
      break;
    }
    // CLOCK_MONOTONIC, the format's clock and the robot heading's (the factory's sim and replay cameras stamp
    // their frames so too, when each is due).
    const std::int64_t capture_us = frame.info.capture_us;
    const std::optional<double> yaw_deg = *heading ? (*heading)->atCaptureDeg(capture_us) : std::nullopt;
    with_heading += yaw_deg ? 1 : 0;
    writer.addFrame({.index = index,
                     .capture_us = capture_us,
                     .file = writer.frameFile(index),
                     .exposure_us = frame.info.exposure_us,
                     .gain = frame.info.gain,
                     .robot_yaw_deg = yaw_deg});
    ++written;
  }
  camera->stop();
  if (auto closed = writer.close(); !closed) {
    printError("record", closed.error());
    return 1;
  }
  const auto stats = camera->stats();
  std::printf("recorded %d frames of '%s' into %s (driver drops %llu, corrupt %llu, timeouts %llu)\n", written,
              cam->name.c_str(), options.out.c_str(), static_cast<unsigned long long>(stats.driver_drops),
              static_cast<unsigned long long>(stats.corrupt_frames), static_cast<unsigned long long>(stats.timeouts));
  if (*heading) {
    std::printf("robot heading on %d of %d frames (from %s)\n", with_heading, written, (*heading)->topic().c_str());
    if (with_heading == 0 && written > 0) {
      std::fprintf(stderr,
                   "fovea record: no frame got a robot heading: is the robot publishing %s, and within "
                   "%.0f ms of the frames? (frames.csv has no robot_yaw_deg column)\n",
                   (*heading)->topic().c_str(), options.robot_yaw_max_gap_ms);
    }
  }
  return written == options.frames ? 0 : 1;
}

Command addRecordCommand(CLI::App& app) {
  auto options = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand("record",
                                     "Record frames from a board's camera (V4L2, libcamera, sim, replay) into a "
                                     "recording directory, with the robot's gyro heading over NT4");
  sub->add_option("--board", options->board, "board file (board.json) or built-in board name")->capture_default_str();
  sub->add_option("--camera", options->camera, "the board's name for the camera")->required();
  sub->add_option("--frames", options->frames, "frames to record")->capture_default_str()->check(CLI::Range(1, 1000000));
  sub->add_option("--out", options->out, "recording directory to create")->required();
  sub->add_option("--format", options->pixel_format,
                  "camera pixel format (MJPG, YUYV, GREY, NV12); default: the board's pixel_format");
  sub->add_flag("--gray", options->gray, "record the luma plane only (gray8) instead of BGR");
  sub->add_option("--buffers", options->buffers, "driver buffers; default: the board's buffers")
      ->check(CLI::Range(2, 16));
  sub->add_option("--timeout-ms", options->timeout_ms, "wait per frame before giving up")->capture_default_str();
  sub->add_option("--control", options->controls,
                  "camera control name=value, applied after the board's controls (repeatable)");
  sub->add_option("--image-format", options->image_format, "jpg or png")
      ->capture_default_str()
      ->check(CLI::IsMember({"jpg", "png"}));
  sub->add_option("--jpeg-quality", options->jpeg_quality, "JPEG quality of the written frames")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  sub->add_option("--nt4", options->nt4,
                  "record the robot's heading (robot_orientation_set of the camera's Limelight name) from HOST[:PORT] "
                  "instead of the board's \"nt4\" server, or 'off' (docs/CAMERAS.md)");
  sub->add_option("--robot-yaw-max-gap-ms", options->robot_yaw_max_gap_ms,
                  "a heading sample further than this from a frame's capture is not written (the frame's cell stays "
                  "empty)")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 10'000.0));
  sub->add_option("--nt4-wait-s", options->nt4_wait_s,
                  "wait this long for the NT4 connection and two headings before the first frame")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 60.0));
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"record", &addRecordCommand};

}  // namespace cmd_record
}  // namespace fovea::fw::cli
