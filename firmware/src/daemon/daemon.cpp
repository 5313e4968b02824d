// The daemon's composition: cameras and pipelines from the board, the logger thread, health, watchdog, reload.
#include "fovea/fw/daemon/daemon.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <numbers>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/fw/daemon/process_health.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/clock.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/algo/geometry/units.hpp"

namespace fovea::fw {
namespace {

constexpr std::size_t kAlign = alignof(std::max_align_t);

std::size_t alignUp(std::size_t n) { return (n + kAlign - 1) / kAlign * kAlign; }

// The key a pipeline's result is stored under in results.jsonl (docs/RESULTS.md).
std::string resultKey(std::string_view pipeline) { return pipeline == "note" ? "notes" : std::string(pipeline); }

Expected<geo::CameraIntrinsics> intrinsicsFor(const Board& board, const BoardCamera& cam) {
  if (cam.calibration.empty()) return geo::intrinsicsFromHfov(cam.width_px, cam.height_px, cam.hfov_deg * geo::kRadPerDeg);
  auto calibration = hal::loadCalibration(resolveBoardPath(board, cam.calibration));
  if (!calibration) return std::unexpected(calibration.error());
  const auto& k = calibration->intrinsics;
  if (k.width_px == cam.width_px && k.height_px == cam.height_px) return k;
  auto scaled = geo::scaleIntrinsics(k, cam.width_px, cam.height_px);
  if (!scaled) return std::unexpected(scaled.error());
  if (scaled->aspect_changed) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "calibration is for another aspect ratio",
                                     "camera %s: calibration %dx%d, mode %dx%d", cam.name.c_str(), k.width_px,
                                     k.height_px, cam.width_px, cam.height_px));
  }
  std::fprintf(stderr, "fovea run: camera %s: calibration %dx%d scaled to %dx%d\n", cam.name.c_str(), k.width_px,
               k.height_px, cam.width_px, cam.height_px);
  return scaled->intrinsics;
}

// Yaw (rad) of a {"t", "q": [w, x, y, z]} transform.
double yawOf(const nlohmann::json& transform) {
  const auto& q = transform.at("q");
  const double w = q.at(0), x = q.at(1), y = q.at(2), z = q.at(3);
  return std::atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

}  // namespace

/// Everything the daemon keeps per camera.
struct Daemon::CameraRuntime {
  BoardCamera config;
  geo::CameraIntrinsics intrinsics;
  std::unique_ptr<CameraWorker> worker;
  std::vector<const FramePipeline*> pipelines;  // owned by the worker
  std::vector<std::size_t> offsets;             // snapshot offsets inside a slot (after the FrameRecord)
  std::unique_ptr<SlotQueue> queue;
  double frame_period_us = 0;
  std::uint64_t stuck_reports = 0;
  bool stuck_now = false;
  nt4::CameraSnapshot published;      // camera thread only: this frame's record for the NT4 publisher
};

/// The workers' sink: copies the record and each pipeline's snapshot into the camera's queue.
class Daemon::Sink final : public FrameSink {
 public:
  explicit Sink(Daemon& daemon) : daemon_(daemon) {}
  void onFrame(const FrameRecord& record, std::span<const std::unique_ptr<FramePipeline>> pipelines) override {
    CameraRuntime& cam = *daemon_.cameras_[static_cast<std::size_t>(record.camera_index)];
    // A full log queue (counted by the queue) loses the frame for the logs only: the robot still gets it.
    if (const int slot = cam.queue->acquire(); slot >= 0) {
      std::byte* bytes = cam.queue->bytes(slot).data();
      std::memcpy(bytes, &record, sizeof record);
      for (std::size_t i = 0; i < pipelines.size(); ++i) {
        if (pipelines[i]->snapshotBytes() > 0) pipelines[i]->snapshot(bytes + cam.offsets[i]);
      }
      cam.queue->publish(slot);
    }
    if (daemon_.publisher_) publish(cam, record, pipelines);
    for (std::size_t i = 0; i < pipelines.size(); ++i) {
      if (!record.pipeline_ok[i]) continue;
      if (geo::Pose3d T_field_robot; pipelines[i]->robotPose(T_field_robot)) {
        daemon_.shared_pose_.offer(T_field_robot, record.info.capture_us);
      }
      const tags::CameraTags* view = daemon_.fusion_ ? pipelines[i]->fusionTags() : nullptr;
      if (view == nullptr) continue;
      if (auto fused = daemon_.fusion_->offer(static_cast<std::size_t>(record.camera_index), *view)) {
        daemon_.shared_pose_.offer(fused->T_field_robot, fused->capture_us);
        publishFused(record, *fused);
      }
    }
  }

  // The newest robot pose any camera made (SharedRobotPose), and the robot's gyro heading from Limelight's
  // robot_orientation_set ([yaw, yaw rate, pitch, ...] in degrees, WPILib field frame) of this camera, when the
  // robot publishes it.
  void beforeFrame(int camera_index, std::span<const std::unique_ptr<FramePipeline>> pipelines) override {
    RobotInputs inputs;
    inputs.has_pose = daemon_.shared_pose_.latest(inputs.T_field_robot, inputs.pose_capture_us);
    const nt4::InputSlot::Sample sample =
        daemon_.publisher_ ? daemon_.publisher_->robotOrientation(static_cast<std::size_t>(camera_index))
                           : nt4::InputSlot::Sample{};
    if (sample.valid && sample.count >= 1) {
      inputs.has_yaw = true;
      inputs.yaw_rad = sample.values[0] * geo::kRadPerDeg;
      const std::int64_t offset_us = daemon_.publisher_->serverOffsetUs();  // server - local
      inputs.yaw_time_known = sample.server_time_us > 0;
      inputs.age_us = inputs.yaw_time_known ? offset_us + hal::monotonicUs() - sample.server_time_us : 0;
      inputs.yaw_sample_us = sample.server_time_us - offset_us;  // in the local clock (the cameras')
    }
    for (const auto& p : pipelines) p->setRobotInputs(inputs);
  }

 private:
  // Fills the camera's preallocated NT4 record from this frame and hands it to the publisher (a triple-buffer
  // copy: the camera thread never waits on the network). The record starts empty every frame, so nothing of
  // the previous frame (a tag, a note) can leak into this one; each pipeline that succeeded adds its part.
  void publish(CameraRuntime& cam, const FrameRecord& record, std::span<const std::unique_ptr<FramePipeline>> pipelines) {
    nt4::CameraSnapshot& s = cam.published;
    s = nt4::CameraSnapshot{};
    s.sequence = record.info.sequence;
    s.capture_us = record.info.capture_us;
    s.processing_latency_us = record.acquired_us + record.latency_us - record.info.capture_us;
    s.fps = record.fps;  // capture_latency_us stays 0: no camera fovea drives reports sensor-to-buffer latency
    for (std::size_t i = 0; i < pipelines.size(); ++i) {
      if (record.pipeline_ok[i]) pipelines[i]->fillPublished(s);
    }
    daemon_.publisher_->publish(static_cast<std::size_t>(record.camera_index), s);
  }

  // The fused pose goes out as the pseudo-camera "fused" (/fovea/fused/..., fovea's own topic set), after the
  // board's cameras in the publisher.
  void publishFused(const FrameRecord& record, const FusedPose& fused) {
    if (!daemon_.publisher_) return;
    const std::lock_guard lock(daemon_.fused_publish_mutex_);
    nt4::CameraSnapshot& s = daemon_.fused_published_;
    s = nt4::CameraSnapshot{};
    s.sequence = daemon_.fusion_->stats().fused;
    s.capture_us = fused.capture_us;
    s.processing_latency_us = record.acquired_us + record.latency_us - fused.capture_us;
    s.fps = record.fps;
    s.has_pose = true;
    const auto q = fused.T_field_robot.quaternionWxyz();
    s.T_field_robot = {fused.T_field_robot.t.x(), fused.T_field_robot.t.y(), fused.T_field_robot.t.z(), q[0], q[1], q[2], q[3]};
    s.std_devs = {fused.std_devs.x_m, fused.std_devs.y_m, fused.std_devs.z_m,
                  fused.std_devs.roll_rad, fused.std_devs.pitch_rad, fused.std_devs.yaw_rad};
    daemon_.publisher_->publish(daemon_.cameras_.size(), s);
  }

  Daemon& daemon_;
};

Daemon::Daemon(const Board& board, const RunOptions& options, CameraFactory factory, PipelineMaker pipelines)
    : board_(board), options_(options), factory_(std::move(factory)), pipeline_maker_(std::move(pipelines)) {}

Daemon::~Daemon() { stop(); }

Expected<std::unique_ptr<Daemon>> Daemon::create(const Board& board, const RunOptions& options,
                                                 CameraFactory factory, PipelineMaker pipelines) {
  std::unique_ptr<Daemon> daemon(new Daemon(board, options, std::move(factory), std::move(pipelines)));
  FOVEA_TRY(daemon->build());
  return daemon;
}

Status Daemon::build() {
  cameras_.clear();
  sink_ = std::make_unique<Sink>(*this);
  std::vector<std::string> warnings;
  auto layout = hal::loadFieldLayout(resolveBoardPath(board_, board_.layout), "", 0, &warnings);
  if (!layout) return std::unexpected(layout.error());
  for (const auto& w : warnings) std::fprintf(stderr, "fovea run: layout: %s\n", w.c_str());
  layout_ = std::move(*layout);

  std::printf("fovea run: board %s, %zu cameras, layout %s (%zu tags)\n", board_.name.c_str(), board_.cameras.size(),
              layout_.name.c_str(), layout_.tags.size());
  std::size_t total_bytes = 0;
  for (std::size_t index = 0; index < board_.cameras.size(); ++index) {
    const BoardCamera& cfg = board_.cameras[index];
    auto runtime = std::make_unique<CameraRuntime>();
    runtime->config = cfg;
    runtime->frame_period_us = 1e6 / cfg.fps;
    auto intrinsics = intrinsicsFor(board_, cfg);
    if (!intrinsics) return std::unexpected(intrinsics.error());
    runtime->intrinsics = *intrinsics;

    PipelineSetup setup;
    setup.camera_name = cfg.name;
    setup.intrinsics = runtime->intrinsics;
    setup.T_robot_camera = geo::T_robot_cameraFromMount(cfg.mount.x_m, cfg.mount.y_m, cfg.mount.z_m,
                                                        cfg.mount.roll_deg * geo::kRadPerDeg, cfg.mount.pitch_deg * geo::kRadPerDeg,
                                                        cfg.mount.yaw_deg * geo::kRadPerDeg);
    setup.layout = &layout_;
    std::vector<std::unique_ptr<FramePipeline>> pipelines;
    std::size_t slot_bytes = alignUp(sizeof(FrameRecord));
    for (const auto& name : cfg.pipelines) {
      setup.options = cfg.optionsFor(name);
      auto pipeline = pipeline_maker_(name, setup);
      if (!pipeline) {
        Error e = pipeline.error();
        std::fprintf(stderr, "fovea run: camera %s: pipeline %s: %s (%s)\n", cfg.name.c_str(), name.c_str(),
                     e.message, e.context.data());
        return std::unexpected(e);
      }
      runtime->offsets.push_back(slot_bytes);
      slot_bytes += alignUp((*pipeline)->snapshotBytes());
      runtime->pipelines.push_back(pipeline->get());
      pipelines.push_back(std::move(*pipeline));
    }
    runtime->queue = std::make_unique<SlotQueue>(options_.queue_slots, slot_bytes);

    auto camera = factory_(cfg, runtime->intrinsics);
    if (!camera) return std::unexpected(camera.error());
    WorkerConfig worker_config;
    worker_config.max_frames = options_.frames;
    runtime->worker = std::make_unique<CameraWorker>(static_cast<int>(index), cfg.name, std::move(*camera),
                                                     std::move(pipelines), worker_config, *sink_);
    const std::size_t queue_bytes = runtime->queue->capacity() * runtime->queue->slotBytes();
    total_bytes += queue_bytes;
    std::printf("fovea run:   camera %-10s %-9s %dx%d @ %.0f fps, pipelines %zu, result queue %zu x %zu B = %zu KiB\n",
                cfg.name.c_str(), cfg.backend.c_str(), cfg.width_px, cfg.height_px, cfg.fps, cfg.pipelines.size(),
                runtime->queue->capacity(), runtime->queue->slotBytes(), queue_bytes / 1024);
    cameras_.push_back(std::move(runtime));
  }
  std::printf("fovea run: result queues total %zu KiB (camera buffers and pipeline workspaces are reported by them)\n",
              total_bytes / 1024);
  buildFusion();
  return buildPublisher();
}

// Multi-camera tag fusion when two or more cameras run tags (up to 32: the fused pose's camera mask).
void Daemon::buildFusion() {
  fusion_.reset();
  fused_taken_.clear();
  const auto tag_cameras = std::count_if(cameras_.begin(), cameras_.end(), [](const auto& cam) {
    return std::find(cam->config.pipelines.begin(), cam->config.pipelines.end(), "tags") != cam->config.pipelines.end();
  });
  if (board_.tag_fusion_window_ms <= 0 || tag_cameras < 2) return;
  constexpr int kMaxTagsPerCamera = 64;
  tags::EstimatorConfig config;
  config.tag_size_m = layout_.tag_size_m;
  fusion_ = std::make_unique<TagFusion>(cameras_.size(), kMaxTagsPerCamera,
                                        static_cast<std::int64_t>(board_.tag_fusion_window_ms * 1000.0), config);
  fused_taken_.reserve(64);
  std::printf("fovea run: tag fusion over %ld cameras, window %.1f ms, %d observations per camera\n",
              static_cast<long>(tag_cameras), board_.tag_fusion_window_ms, kMaxTagsPerCamera);
}

// The NT4 publisher of the board's `"nt4"` object: every camera with its topic sets.
Status Daemon::buildPublisher() {
  publisher_.reset();
  if (!board_.nt4.enabled) return {};
  nt4::PublisherOptions options;
  options.client.host = board_.nt4.server;
  options.client.port = static_cast<std::uint16_t>(board_.nt4.port);
  options.client.client_name = board_.nt4.client_name;
  options.client.offer_v41 = board_.nt4.offer_v41;
  options.version = std::string("fovea ") + FOVEA_VERSION;
  for (const auto& cam : cameras_) options.cameras.push_back({cam->config.name, cam->config.nt4});
  if (fusion_) options.cameras.push_back({"fused", nt4::TopicSets{}, false});  // fovea's own set: /fovea/fused/...
  auto publisher = nt4::Publisher::create(std::move(options));
  if (!publisher) return std::unexpected(publisher.error());
  publisher_ = std::move(*publisher);
  std::printf("fovea run: NT4 to %s:%d as /nt/%s (NT %s%s), %zu cameras x %zu B result slots\n",
              board_.nt4.server.c_str(), board_.nt4.port, board_.nt4.client_name.c_str(),
              board_.nt4.offer_v41 ? "4.1" : "4.0", board_.nt4.offer_v41 ? ", 4.0 fallback" : "", cameras_.size(),
              3 * sizeof(nt4::CameraSnapshot));
  return {};
}

Status Daemon::start() {
  if (!options_.log_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(options_.log_dir, ec);
    FOVEA_TRY(results_log_.open(options_.log_dir + "/results.jsonl", options_.log_max_bytes, options_.log_keep));
    FOVEA_TRY(pose_log_.open(options_.log_dir + "/poses.csv", options_.log_max_bytes, options_.log_keep));
    if (pose_log_.stats().bytes == 0) pose_log_.write("camera,x,y,theta,fps,time");
  }
  // The publisher first: camera threads hand it results (and wake its network thread) from their first frame.
  if (publisher_) {
    auto started = publisher_->start();
    if (!started) {
      stop();
      return std::unexpected(started.error());
    }
  }
  for (auto& cam : cameras_) {
    std::optional<Error> absent;
    auto started = cam->worker->start(&absent);
    if (started && absent) {  // the others run; this one is retried with backoff
      std::fprintf(stderr, "fovea run: camera %s: %s (%s); waiting for it\n", cam->config.name.c_str(),
                   absent->message, absent->context.data());
    }
    if (!started) {
      Error e = started.error();
      std::fprintf(stderr, "fovea run: camera %s: %s (%s)\n", cam->config.name.c_str(), e.message, e.context.data());
      stop();
      return std::unexpected(e);
    }
  }
  logger_stop_ = false;
  logger_ = std::thread([this] { loggerLoop(); });
  running_ = true;
  last_health_us_ = hal::monotonicUs();
  last_cpu_s_ = readProcessHealth().cpu_seconds;
  return {};
}

void Daemon::stop() {
  for (auto& cam : cameras_) {
    if (cam->worker) cam->worker->requestStop();
  }
  for (auto& cam : cameras_) {
    if (cam->worker) cam->worker->join();
  }
  if (logger_.joinable()) {
    logger_stop_ = true;
    logger_.join();
  }
  if (publisher_) publisher_->stop();
  drainOnce();  // what the workers handed on before stopping is written, not lost
  results_log_.close();
  pose_log_.close();
  running_ = false;
}

void Daemon::loggerLoop() {
  while (!logger_stop_.load()) {
    drainOnce();
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

// Writes every queued frame of every camera to the logs. Runs on the logger thread (and once more at stop());
// it formats JSON, so it allocates: it is not the frame path.
void Daemon::drainOnce() {
  for (auto& cam_ptr : cameras_) {
    CameraRuntime& cam = *cam_ptr;
    if (!cam.queue) continue;
    for (int slot = cam.queue->next(); slot >= 0; slot = cam.queue->next()) {
      const std::byte* bytes = cam.queue->bytes(slot).data();
      FrameRecord record;
      std::memcpy(&record, bytes, sizeof record);
      if (results_log_.isOpen() || pose_log_.isOpen()) {
        nlohmann::json line = {{"type", "frame"},
                               {"camera", cam.config.name},
                               {"sequence", record.info.sequence},
                               {"capture_us", record.info.capture_us},
                               {"latency_us", record.latency_us}};
        for (std::size_t i = 0; i < cam.pipelines.size(); ++i) {
          const FramePipeline& p = *cam.pipelines[i];
          nlohmann::json& out = line[resultKey(p.name())];
          if (!record.pipeline_ok[i]) {
            out = {{"error", "pipeline failed on this frame"}};
          } else if (p.snapshotBytes() > 0) {
            p.snapshotJson(bytes + cam.offsets[i], out);
          } else {
            out = nullptr;  // this pipeline cannot hand its result across threads yet
          }
        }
        results_log_.write(line.dump());
        const auto tags = line.find("tags");
        if (tags != line.end() && tags->is_object() && tags->contains("field_pose") &&
            (*tags)["field_pose"].is_object()) {
          const auto& T = (*tags)["field_pose"]["T_field_robot"];
          char csv[160];
          std::snprintf(csv, sizeof csv, "%s,%.4f,%.4f,%.5f,%.1f,%.6f", cam.config.name.c_str(),
                        T["t"][0].get<double>(), T["t"][1].get<double>(), yawOf(T), record.fps,
                        static_cast<double>(record.info.capture_us) * 1e-6);
          pose_log_.write(csv);
        }
      }
      cam.queue->recycle(slot);
    }
  }
  if (fusion_) {
    fused_taken_.clear();
    fusion_->take(fused_taken_);
    if (!results_log_.isOpen() && !pose_log_.isOpen()) return;
    for (const FusedPose& f : fused_taken_) {
      nlohmann::json names = nlohmann::json::array();
      for (std::size_t i = 0; i < cameras_.size() && i < 32; ++i) {
        if ((f.camera_mask >> i) & 1U) names.push_back(cameras_[i]->config.name);
      }
      const nlohmann::json line = {
          {"type", "fused"},
          {"capture_us", f.capture_us},
          {"spread_us", f.spread_us},
          {"cameras", names},
          {"tags_used", f.tags_used},
          {"tags_dropped", f.tags_dropped},
          {"T_field_robot", hal::poseToJson(f.T_field_robot)},
          {"std_devs", {f.std_devs.x_m, f.std_devs.y_m, f.std_devs.z_m, f.std_devs.roll_rad, f.std_devs.pitch_rad,
                        f.std_devs.yaw_rad}}};
      results_log_.write(line.dump());
      char csv[160];  // the seed's columns; fps has no meaning for a fused pose
      std::snprintf(csv, sizeof csv, "fused,%.4f,%.4f,%.5f,,%.6f", f.T_field_robot.t.x(), f.T_field_robot.t.y(),
                    yawOf(line["T_field_robot"]), static_cast<double>(f.capture_us) * 1e-6);
      pose_log_.write(csv);
    }
  }
}

std::vector<CameraHealthLine> Daemon::healthLines() {
  std::vector<CameraHealthLine> lines;
  const std::int64_t now = hal::monotonicUs();
  for (auto& cam : cameras_) {
    const WorkerHealth h = cam->worker->health();
    CameraHealthLine line;
    line.camera = cam->config.name;
    const double window_s = static_cast<double>(now - h.window_start_us) * 1e-6;
    line.fps = window_s > 0 ? static_cast<double>(h.window_frames) / window_s : 0;
    line.p50_us = h.latency.quantileUs(0.5);
    line.p99_us = h.latency.quantileUs(0.99);
    line.frames = h.frames;
    line.queue_drops = cam->queue->dropped();
    line.driver_drops = h.camera_stats.driver_drops;
    line.bad_frames = std::max(h.bad_frames, h.camera_stats.corrupt_frames);  // same frames: camera + worker count
    line.pipeline_errors = h.pipeline_errors;
    line.disconnects = h.disconnects;
    line.reconnects = h.reconnects;
    line.restarts = h.restarts;
    line.stuck_reports = cam->stuck_reports;
    line.connected = h.connected;
    lines.push_back(line);
  }
  return lines;
}

void Daemon::printHealth(bool final_summary) {
  const std::int64_t now = hal::monotonicUs();
  const auto lines = healthLines();
  const ProcessHealth process = readProcessHealth();
  const double wall_s = static_cast<double>(now - last_health_us_) * 1e-6;
  const double cpu_pct = wall_s > 0 ? 100.0 * (process.cpu_seconds - last_cpu_s_) / wall_s : 0;
  const char* tag = final_summary ? "summary" : "health";
  for (const auto& l : lines) {
    // In the final summary a camera that never delivered a frame (absent the whole run) is DOWN, not done.
    const char* state = final_summary ? (l.frames > 0 ? "done" : "DOWN") : (l.connected ? "up  " : "DOWN");
    std::printf("fovea %s: %-10s %s %6.1f fps  latency p50 %6.2f ms p99 %6.2f ms  frames %llu  drops queue %llu "
                "driver %llu  bad %llu  errors %llu  disconnects %llu reconnects %llu  stuck %llu restarts %llu\n",
                tag, l.camera.c_str(), state, l.fps, static_cast<double>(l.p50_us) / 1000.0,
                static_cast<double>(l.p99_us) / 1000.0, static_cast<unsigned long long>(l.frames),
                static_cast<unsigned long long>(l.queue_drops), static_cast<unsigned long long>(l.driver_drops),
                static_cast<unsigned long long>(l.bad_frames), static_cast<unsigned long long>(l.pipeline_errors),
                static_cast<unsigned long long>(l.disconnects), static_cast<unsigned long long>(l.reconnects),
                static_cast<unsigned long long>(l.stuck_reports), static_cast<unsigned long long>(l.restarts));
  }
  char temperature[32] = "n/a";
  if (process.soc_temperature_c) std::snprintf(temperature, sizeof temperature, "%.1f C", *process.soc_temperature_c);
  std::printf("fovea %s: process cpu %.0f %%  rss %.1f MiB (peak %.1f)  soc %s  log errors %llu  reloads %llu "
              "(failed %llu)\n",
              tag, cpu_pct, process.rss_mb, process.peak_rss_mb, temperature,
              static_cast<unsigned long long>(results_log_.stats().write_errors + pose_log_.stats().write_errors),
              static_cast<unsigned long long>(reloads_), static_cast<unsigned long long>(failed_reloads_));
  if (fusion_) {
    const FusionStats f = fusion_->stats();
    std::printf("fovea %s: fusion window %.1f ms  offers %llu  solves %llu  fused poses %llu  log drops %llu\n", tag,
                static_cast<double>(fusion_->windowUs()) / 1000.0, static_cast<unsigned long long>(f.offers),
                static_cast<unsigned long long>(f.solves), static_cast<unsigned long long>(f.fused),
                static_cast<unsigned long long>(f.dropped));
  }
  if (publisher_) {
    const nt4::ClientStatus st = publisher_->status();
    std::printf("fovea %s: nt4 %s %s  offset %lld us rtt %lld us  reconnects %llu  values sent %llu replaced %llu  "
                "enqueue-to-wire p99 %.2f ms\n",
                tag, final_summary ? "closed" : (st.connected ? "connected" : "DISCONNECTED"),
                st.connected ? (st.protocol == nt4::Protocol::kV41 ? "4.1" : "4.0") : "-",
                static_cast<long long>(st.offset_us), static_cast<long long>(st.rtt_us),
                static_cast<unsigned long long>(st.reconnects), static_cast<unsigned long long>(st.core.values_sent),
                static_cast<unsigned long long>(st.core.values_replaced), static_cast<double>(st.latency_p99_us) / 1000.0);
    const nt4::tsp::ClientStatus ts = publisher_->tspStatus();
    if (ts.pings_sent > 0) {
      std::printf("fovea %s: tsp %s  offset %lld us rtt %lld us  pings %llu pongs %llu (kernel-stamped %llu) dropped %llu\n", tag,
                  ts.synced ? "synced" : "not synced", static_cast<long long>(ts.offset_us),
                  static_cast<long long>(ts.rtt_us), static_cast<unsigned long long>(ts.pings_sent),
                  static_cast<unsigned long long>(ts.pongs_received), static_cast<unsigned long long>(ts.kernel_stamped),
                  static_cast<unsigned long long>(ts.pongs_dropped));
    }
  }
  std::fflush(stdout);
  if (!final_summary) {
    for (auto& cam : cameras_) cam->worker->resetWindow();
  }
  last_health_us_ = now;
  last_cpu_s_ = process.cpu_seconds;
}

// A pipeline busy for more than stuck_periods frame periods is reported once per stall. While any camera is
// stuck the systemd watchdog is not fed, so a stall longer than WatchdogSec restarts the whole process.
void Daemon::checkStuck() {
  const std::int64_t now = hal::monotonicUs();
  for (auto& cam : cameras_) {
    const WorkerHealth h = cam->worker->health();
    const bool stuck =
        h.busy_since_us != 0 && static_cast<double>(now - h.busy_since_us) > options_.stuck_periods * cam->frame_period_us;
    if (stuck && !cam->stuck_now) {
      ++cam->stuck_reports;
      std::fprintf(stderr, "fovea run: camera %s: pipeline stuck for %.0f ms (more than %.0f frame periods); "
                   "the camera restarts when the frame is done\n",
                   cam->config.name.c_str(), static_cast<double>(now - h.busy_since_us) / 1000.0,
                   options_.stuck_periods);
      // A thread cannot be interrupted mid-pipeline; once it returns, the camera is reopened so the frames the
      // driver queued meanwhile (stale) are dropped. A pipeline that never returns starves the systemd watchdog.
      cam->worker->requestRestart();
    }
    cam->stuck_now = stuck;
  }
}

int Daemon::run(const SignalWatch* signals, const std::function<Expected<Board>()>& reload) {
  const std::int64_t start_us = hal::monotonicUs();
  notifySystemd("READY=1");
  const long long watchdog_us = systemdWatchdogUs();
  std::int64_t last_watchdog_us = start_us;
  for (;;) {
    const SignalEvent event =
        signals != nullptr ? signals->wait(50) : (std::this_thread::sleep_for(std::chrono::milliseconds(50)), SignalEvent::kNone);
    if (event == SignalEvent::kStop) {
      std::printf("fovea run: stop signal: stopping cameras and flushing logs\n");
      break;
    }
    if (event == SignalEvent::kReload) {
      auto next = reload ? reload() : Expected<Board>(std::unexpected(makeError(Errc::kState, "no board file to reload")));
      if (!next) {
        ++failed_reloads_;
        std::array<char, 320> text{};
        std::fprintf(stderr, "fovea run: reload refused, keeping board %s: %s\n", board_.name.c_str(),
                     describe(next.error(), text).data());
      } else {
        std::printf("fovea run: reloading board %s\n", next->name.c_str());
        const Board previous = board_;
        stop();
        board_ = *next;
        auto rebuilt = build();
        if (rebuilt) rebuilt = start();
        if (!rebuilt) {
          ++failed_reloads_;
          std::array<char, 320> text{};
          std::fprintf(stderr, "fovea run: new board failed (%s); back to %s\n", describe(rebuilt.error(), text).data(),
                       previous.name.c_str());
          board_ = previous;
          if (!build() || !start()) return 1;
        } else {
          ++reloads_;
        }
      }
    }
    checkStuck();
    const std::int64_t now = hal::monotonicUs();
    const bool any_stuck = std::any_of(cameras_.begin(), cameras_.end(), [](const auto& c) { return c->stuck_now; });
    if (watchdog_us > 0 && !any_stuck && now - last_watchdog_us >= watchdog_us) {
      notifySystemd("WATCHDOG=1");
      last_watchdog_us = now;
    }
    if (!options_.quiet && options_.health_period_s > 0 &&
        static_cast<double>(now - last_health_us_) >= options_.health_period_s * 1e6) {
      printHealth(false);
    }
    const bool all_finished = std::all_of(cameras_.begin(), cameras_.end(),
                                          [](const auto& c) { return c->worker->health().finished; });
    if (all_finished) break;
    if (options_.duration_s > 0 && static_cast<double>(now - start_us) >= options_.duration_s * 1e6) break;
  }
  notifySystemd("STOPPING=1");
  stop();
  printHealth(true);
  return 0;
}

}  // namespace fovea::fw
