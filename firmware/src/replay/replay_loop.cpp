// The replay frame loop: source + overrides -> camera and pipelines -> results.jsonl (header, frames, summary).
#include "replay/replay_loop.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <thread>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/geometry/units.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/fw/daemon/shared_pose.hpp"
#include "fovea/fw/pipeline.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/clock.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/replay/replay_camera.hpp"
#include "pipelines/sfm_pipeline.hpp"

namespace fovea::fw {
namespace {

using Json = nlohmann::json;

std::string canonicalPipeline(std::string_view name) { return name == "notes" ? "note" : std::string(name); }

std::string describeError(const Error& e) {
  std::array<char, 320> text{};
  return std::string(describe(e, text));
}

Json nullOr(const std::string& s) { return s.empty() ? Json(nullptr) : Json(s); }

class Output {
 public:
  Status open(const std::string& path) {
    if (path.empty()) return {};
    if (path == "-") {
      file_ = stdout;
      return {};
    }
    file_ = std::fopen(path.c_str(), "wb");
    owned_ = true;
    if (file_ == nullptr) {
      return std::unexpected(makeError(Errc::kIo, "cannot write the results file", "%s: %s", path.c_str(), std::strerror(errno)));
    }
    return {};
  }
  void line(const Json& j) {
    if (file_ == nullptr) return;
    const std::string text = j.dump();
    std::fwrite(text.data(), 1, text.size(), file_);
    std::fputc('\n', file_);
  }
  ~Output() {
    if (owned_ && file_ != nullptr) std::fclose(file_);
  }

 private:
  std::FILE* file_ = nullptr;
  bool owned_ = false;
};

}  // namespace

std::string resultKey(std::string_view pipeline) {
  if (pipeline == "note" || pipeline == "notes") return "notes";
  return std::string(pipeline);
}

Expected<ReplaySummary> runReplay(const ReplayRequest& request, std::FILE* log) {
  constexpr double kDeg = std::numbers::pi / 180.0;
  auto source = hal::openReplaySource(request.source, request.camera_file);
  if (!source) return std::unexpected(source.error());

  if (!request.calibration_file.empty()) {
    auto calibration = hal::loadCalibration(request.calibration_file);
    if (!calibration) return std::unexpected(calibration.error());
    const auto& k = calibration->intrinsics;
    const auto& have = source->camera.intrinsics;
    if (have.width_px > 0 && (k.width_px != have.width_px || k.height_px != have.height_px)) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "the calibration is for another image size",
                                       "%s is %dx%d, the frames are %dx%d", request.calibration_file.c_str(), k.width_px,
                                       k.height_px, have.width_px, have.height_px));
    }
    source->camera.intrinsics = k;
    source->has_intrinsics = true;
    source->camera_origin = request.calibration_file;
  }

  // The board: defaults for the layout, the pipelines and the mounting of a camera with the recording's name.
  const bool board_is_file = request.board.find('/') != std::string::npos || request.board.ends_with(".json");
  auto board = board_is_file ? loadBoard(request.board) : builtinBoard(request.board);
  if (!board) return std::unexpected(board.error());
  const BoardCamera* board_camera = nullptr;
  for (const auto& cam : board->cameras) {
    if (cam.name == source->camera.name) board_camera = &cam;
  }
  if (!source->camera.has_mounting && board_camera != nullptr) {
    const auto& m = board_camera->mount;
    source->camera.T_robot_camera =
        geo::T_robot_cameraFromMount(m.x_m, m.y_m, m.z_m, m.roll_deg * kDeg, m.pitch_deg * kDeg, m.yaw_deg * kDeg);
    source->camera.has_mounting = true;
  }
  if (request.mount) {
    const auto& m = *request.mount;
    source->camera.T_robot_camera = geo::T_robot_cameraFromMount(m[0], m[1], m[2], m[3] * kDeg, m[4] * kDeg, m[5] * kDeg);
    source->camera.has_mounting = true;
  }
  if (!source->camera.has_mounting && log != nullptr) {
    std::fprintf(log, "fovea replay: no mounting for camera '%s' (camera.json, board or --mount): using the identity\n",
                 source->camera.name.c_str());
  }
  if (!source->has_intrinsics && log != nullptr) {
    std::fprintf(log, "fovea replay: no calibration (give --calibration or --camera): pipelines that need one will refuse\n");
  }

  const std::string layout_spec = !request.layout.empty() ? request.layout : board->layout;
  std::vector<std::string> warnings;
  auto layout = hal::loadFieldLayout(layout_spec, request.tag_family, request.tag_size_m, &warnings);
  if (!layout) return std::unexpected(layout.error());
  if (log != nullptr) {
    for (const auto& w : warnings) std::fprintf(log, "fovea replay: warning: %s\n", w.c_str());
  }

  std::vector<std::string> requested;
  if (!request.pipelines.empty()) {
    for (const auto& p : request.pipelines) requested.push_back(canonicalPipeline(p));
  } else if (board_camera != nullptr && !board_camera->pipelines.empty()) {
    for (const auto& p : board_camera->pipelines) requested.push_back(canonicalPipeline(p));
  } else {
    requested = {"tags", "note"};
  }
  std::map<std::string, std::vector<std::pair<std::string, std::string>>> options;
  const bool wants_sfm = std::find(requested.begin(), requested.end(), "sfm") != requested.end();
  if (!request.sfm_out.empty()) {
    if (!wants_sfm) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "--sfm-out needs the sfm pipeline (--pipelines sfm)"));
    }
    // The host keeps (nearly) the whole map and every frame's pose for the export; board and --set override.
    options["sfm"] = {{"max_keyframes", "400"}, {"max_landmarks", "60000"}, {"record_frames", "100000"}};
  }
  // The board camera's options first, so --set overrides them (options apply in order).
  if (board_camera != nullptr) {
    for (const auto& o : board_camera->options) {
      if (std::find(requested.begin(), requested.end(), canonicalPipeline(o.pipeline)) != requested.end()) {
        options[canonicalPipeline(o.pipeline)].emplace_back(o.key, o.value);
      }
    }
  }
  for (const auto& set : request.sets) {
    const auto dot = set.find('.');
    const auto eq = set.find('=');
    if (dot == std::string::npos || eq == std::string::npos || dot > eq || dot == 0 || eq == dot + 1) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "--set: expected pipeline.key=value", "'%s'", set.c_str()));
    }
    const std::string pipeline = canonicalPipeline(set.substr(0, dot));
    if (std::find(requested.begin(), requested.end(), pipeline) == requested.end()) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "--set names a pipeline that is not requested", "'%s'",
                                       set.c_str()));
    }
    options[pipeline].emplace_back(set.substr(dot + 1, eq - dot - 1), set.substr(eq + 1));
  }

  hal::ReplayOptions replay_options;
  replay_options.realtime = request.realtime;
  replay_options.loop = request.loop;
  replay_options.start_index = request.start_index;
  replay_options.stop_index = request.stop_index;
  if (request.gray) replay_options.pixel_format = PixelFormat::kGray8;
  for (const auto& f : request.faults) FOVEA_TRY(hal::addFault(replay_options.faults, f));
  const hal::RecordingCamera camera_meta = source->camera;
  const std::string camera_origin = source->camera_origin;
  const hal::ReplaySourceKind kind = source->kind;
  auto camera = hal::ReplayCamera::create(std::move(*source), replay_options);
  if (!camera) return std::unexpected(camera.error());
  hal::ReplayCamera& cam = **camera;
  FOVEA_TRY(cam.open());
  if (camera_meta.intrinsics.width_px > 0 &&
      (cam.width() != camera_meta.intrinsics.width_px || cam.height() != camera_meta.intrinsics.height_px)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "the calibration is for another image size",
                                     "calibration %dx%d, frames %dx%d", camera_meta.intrinsics.width_px,
                                     camera_meta.intrinsics.height_px, cam.width(), cam.height()));
  }
  FOVEA_TRY(cam.start());

  PipelineSetup setup;
  setup.camera_name = camera_meta.name;
  setup.intrinsics = camera_meta.intrinsics;
  if (setup.intrinsics.width_px <= 0) {
    setup.intrinsics.width_px = cam.width();
    setup.intrinsics.height_px = cam.height();
  }
  setup.T_robot_camera = camera_meta.T_robot_camera;
  setup.layout = &*layout;
  ReplaySummary summary;
  std::vector<std::unique_ptr<FramePipeline>> pipelines;
  Json pipeline_configs = Json::object();
  for (const auto& name : requested) {
    setup.options = options.count(name) != 0 ? options[name] : std::vector<std::pair<std::string, std::string>>{};
    auto pipeline = makePipeline(name, setup);
    if (!pipeline) {
      if (pipeline.error().code == Errc::kNotFound && std::string(pipeline.error().message) == "no such pipeline in this build") {
        summary.missing.push_back(name);
        if (log != nullptr) std::fprintf(log, "fovea replay: pipeline '%s' is not in this build; running without it\n", name.c_str());
      } else {
        // A pipeline asked for that refuses its options or calibration is a mistake to fix, not a run to make
        // without it (a mistyped --set once replayed a whole recording with no pipeline and exit status 0).
        return std::unexpected(makeError(pipeline.error().code, "a pipeline refused its setup", "%s: %s", name.c_str(),
                                         describeError(pipeline.error()).c_str()));
      }
      continue;
    }
    Json config = Json::object();
    (*pipeline)->configJson(config);
    pipeline_configs[std::string((*pipeline)->name())] = config;
    summary.pipelines.push_back(name);
    pipelines.push_back(std::move(*pipeline));
  }

  Output out;
  FOVEA_TRY(out.open(request.out));
  const auto& k = setup.intrinsics;
  Json distortion = Json::array();
  for (int i = 0; i < geo::coefficientCount(k.model); ++i) distortion.push_back(k.dist[static_cast<std::size_t>(i)]);
  Json set_list = Json::array();
  for (const auto& s : request.sets) set_list.push_back(s);
  Json fault_list = Json::array();
  for (const auto& f : request.faults) fault_list.push_back(f);
  Json mount = request.mount ? Json(*request.mount) : Json(nullptr);
  Json header = {{"type", "header"},
                 {"schema", "fovea-results"},
                 {"version", 1},
                 {"fovea_version", FOVEA_VERSION},
                 {"source", request.source},
                 {"source_kind", std::string(hal::replaySourceKindName(kind))},
                 {"camera",
                  {{"name", camera_meta.name},
                   {"width", cam.width()},
                   {"height", cam.height()},
                   {"fx", k.fx},
                   {"fy", k.fy},
                   {"cx", k.cx},
                   {"cy", k.cy},
                   {"model", std::string(hal::distortionModelName(k.model))},
                   {"distortion", distortion},
                   {"T_robot_camera", hal::poseToJson(setup.T_robot_camera)},
                   {"calibration_from", camera_origin}}},
                 {"board", board->name},
                 {"layout",
                  {{"name", layout_spec},
                   {"family", layout->family},
                   {"tag_size_m", layout->tag_size_m},
                   {"tags", layout->tags.size()}}},
                 {"pipelines_requested", requested},
                 {"pipelines", pipeline_configs},
                 {"pipelines_missing", summary.missing},
                 {"overrides",
                  {{"calibration", nullOr(request.calibration_file)},
                   {"layout", nullOr(request.layout)},
                   {"tag_family", nullOr(request.tag_family)},
                   {"tag_size_m", request.tag_size_m > 0 ? Json(request.tag_size_m) : Json(nullptr)},
                   {"mount", mount},
                   {"set", set_list}}},
                 {"faults", fault_list},
                 {"realtime", request.realtime}};
  out.line(header);

  std::map<std::int64_t, std::string> frame_names;  // position -> name, for --sfm-out
  std::vector<std::int64_t> latencies;
  std::vector<std::int64_t> errors(pipelines.size(), 0);
  std::vector<std::int64_t> timing(pipelines.size(), 0);
  SharedRobotPose shared_pose;
  // The frames this run will play, for the progress line: the range of the frame list (a video has none), or
  // --max-frames; unknown (0) when looping without it.
  std::int64_t planned = static_cast<std::int64_t>(cam.source().frames.size());
  if (planned > 0) {
    const std::int64_t stop = request.stop_index >= 0 ? std::min<std::int64_t>(request.stop_index, planned) : planned;
    planned = std::max<std::int64_t>(0, stop - std::max(0, request.start_index));
  }
  if (request.loop) planned = 0;
  if (request.max_frames >= 0) planned = planned > 0 ? std::min(planned, request.max_frames) : request.max_frames;
  const auto started = std::chrono::steady_clock::now();
  for (;;) {
    if (request.max_frames >= 0 && summary.frames >= request.max_frames) break;
    auto lease = cam.acquire(1000);
    if (!lease) {
      const Errc code = lease.error().code;
      if (code == Errc::kNotFound) break;
      if (code == Errc::kTimeout) continue;
      if (code == Errc::kBadInput) {
        ++summary.skipped;
        const auto& skip = cam.lastSkip();
        out.line({{"type", "skip"},
                  {"position", skip.position},
                  {"source", skip.source},
                  {"reason", skip.reason.empty() ? describeError(lease.error()) : skip.reason}});
        continue;
      }
      if (code == Errc::kDeviceLost) {
        // Reopen until the camera comes back (a real camera's reconnect; bounded so a dead source ends the run).
        const auto lost_at = std::chrono::steady_clock::now();
        bool back = false;
        while (std::chrono::steady_clock::now() - lost_at < std::chrono::seconds(30)) {
          if (cam.open() && cam.start()) {
            back = true;
            break;
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(5));
        }
        if (!back) return std::unexpected(makeError(Errc::kDeviceLost, "replay camera did not come back within 30 s"));
        continue;
      }
      return std::unexpected(lease.error());
    }
    const hal::Frame& frame = lease->frame();
    if (!request.sfm_out.empty()) frame_names[frame.info.source_index] = cam.frameSource(frame.info);
    const std::int64_t t0 = hal::monotonicUs();
    Json line = {{"type", "frame"},
                 {"frame", frame.info.source_index},
                 {"source", cam.frameSource(frame.info)},
                 {"camera", camera_meta.name},
                 {"sequence", frame.info.sequence},
                 {"capture_us", frame.info.capture_us}};
    std::vector<Status> statuses;
    statuses.reserve(pipelines.size());
    // As the daemon does (Sink::beforeFrame / onFrame): every pipeline gets the newest robot pose any pipeline
    // made before this frame (the tag pipeline's ROI search, the sfm pipeline's field fit).
    RobotInputs inputs;
    inputs.has_pose = shared_pose.latest(inputs.T_field_robot, inputs.pose_capture_us);
    if (const std::optional<double> yaw_deg = request.robot_yaw ? cam.robotYawDeg(frame.info) : std::nullopt) {
      inputs.has_yaw = true;  // recorded with the frame: age 0, measured at its capture
      inputs.yaw_rad = *yaw_deg * geo::kRadPerDeg;
      inputs.yaw_sample_us = frame.info.capture_us;
      inputs.yaw_time_known = true;
    }
    for (const auto& p : pipelines) p->setRobotInputs(inputs);
    for (std::size_t i = 0; i < pipelines.size(); ++i) {
      const std::int64_t start = hal::monotonicUs();
      statuses.push_back(pipelines[i]->process(frame));
      timing[i] = hal::monotonicUs() - start;
    }
    for (std::size_t i = 0; i < pipelines.size(); ++i) {
      if (geo::Pose3d T_field_robot; statuses[i] && pipelines[i]->robotPose(T_field_robot)) {
        shared_pose.offer(T_field_robot, frame.info.capture_us);
      }
    }
    const std::int64_t latency = hal::monotonicUs() - t0;
    lease->release();
    latencies.push_back(latency);
    line["latency_us"] = latency;
    line["exposure_us"] = frame.info.exposure_us;
    line["gain"] = frame.info.gain;
    Json timings = Json::object();
    for (std::size_t i = 0; i < pipelines.size(); ++i) {
      const std::string key = resultKey(pipelines[i]->name());
      timings[key] = timing[i];
      Json result = Json::object();
      if (statuses[i]) {
        pipelines[i]->resultJson(result);
      } else {
        ++errors[i];
        result = {{"error", describeError(statuses[i].error())}};
      }
      line[key] = std::move(result);
    }
    line["timing_us"] = timings;
    out.line(line);
    ++summary.frames;
    if (request.progress) request.progress(summary.frames, planned);
  }
  summary.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  for (const auto& pipeline : pipelines) {
    if (pipeline->name() != "sfm") continue;
    if (log != nullptr) std::fprintf(log, "fovea replay: sfm: %s\n", sfmSummary(*pipeline).c_str());
    if (request.sfm_out.empty()) continue;
    FOVEA_TRY(writeSfmOutputs(*pipeline, request.sfm_out, [&](std::int64_t position) {
      const auto it = frame_names.find(position);
      return it != frame_names.end() ? it->second : std::to_string(position);
    }));
    if (log != nullptr) {
      std::fprintf(log, "fovea replay: wrote %s (cameras.txt, images.txt, points3D.txt, points.ply, trajectory.tum)\n",
                   request.sfm_out.c_str());
    }
  }
  summary.fps = summary.wall_s > 0 ? static_cast<double>(summary.frames) / summary.wall_s : 0;
  if (!latencies.empty()) {
    std::sort(latencies.begin(), latencies.end());
    summary.latency_median_us = latencies[latencies.size() / 2];
    summary.latency_p99_us = latencies[std::min(latencies.size() - 1, latencies.size() * 99 / 100)];
    summary.latency_max_us = latencies.back();
  }
  const auto stats = cam.stats();
  summary.driver_drops = stats.driver_drops;
  summary.corrupt_frames = stats.corrupt_frames;
  summary.disconnects = stats.disconnects;
  summary.reconnects = stats.reconnects;
  summary.duplicate_timestamps = cam.replayStats().duplicate_timestamps;
  Json pipeline_errors = Json::object();
  for (std::size_t i = 0; i < pipelines.size(); ++i) {
    pipeline_errors[resultKey(pipelines[i]->name())] = errors[i];
    summary.pipeline_errors.emplace_back(std::string(pipelines[i]->name()), errors[i]);
  }
  out.line({{"type", "summary"},
            {"frames", summary.frames},
            {"skipped", summary.skipped},
            {"camera_stats",
             {{"frames", stats.frames},
              {"driver_drops", stats.driver_drops},
              {"corrupt_frames", stats.corrupt_frames},
              {"timeouts", stats.timeouts},
              {"disconnects", stats.disconnects},
              {"reconnects", stats.reconnects},
              {"duplicate_timestamps", summary.duplicate_timestamps}}},
            {"pipeline_errors", pipeline_errors},
            {"wall_s", summary.wall_s},
            {"fps", summary.fps},
            {"latency_us",
             {{"median", summary.latency_median_us}, {"p99", summary.latency_p99_us}, {"max", summary.latency_max_us}}}});
  return summary;
}

}  // namespace fovea::fw
