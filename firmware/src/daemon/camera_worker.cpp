// The camera thread's loop: acquire, process, hand on, release; on a lost device, reopen with backoff.
#include "fovea/fw/daemon/camera_worker.hpp"

#include <algorithm>
#include <chrono>

#include "fovea/hal/clock.hpp"

namespace fovea::fw {

CameraWorker::CameraWorker(int camera_index, std::string name, std::unique_ptr<hal::Camera> camera,
                           std::vector<std::unique_ptr<FramePipeline>> pipelines, const WorkerConfig& config,
                           FrameSink& sink)
    : camera_index_(camera_index),
      name_(std::move(name)),
      camera_(std::move(camera)),
      pipelines_(std::move(pipelines)),
      config_(config),
      sink_(sink) {
  health_.camera = name_;
}

CameraWorker::~CameraWorker() {
  requestStop();
  join();
}

Status CameraWorker::start(std::optional<Error>* absent) {
  if (pipelines_.size() > static_cast<std::size_t>(FrameRecord::kMaxPipelines)) {
    return std::unexpected(makeError(Errc::kCapacity, "too many pipelines on one camera", "%s: %zu (max %d)",
                                     name_.c_str(), pipelines_.size(), FrameRecord::kMaxPipelines));
  }
  Status opened = camera_->open();
  if (opened) opened = camera_->start();
  bool waiting = false;
  if (!opened) {
    const Errc code = opened.error().code;
    const bool not_there = code == Errc::kNotFound || code == Errc::kIo || code == Errc::kDeviceLost ||
                           code == Errc::kTimeout;
    if (!not_there || config_.max_frames != 0) return opened;
    if (absent != nullptr) *absent = opened.error();
    camera_->close();
    waiting = true;
  }
  {
    std::lock_guard lock(mutex_);
    health_.connected = !waiting;
    if (waiting) ++health_.disconnects;
    health_.window_start_us = health_.last_progress_us = hal::monotonicUs();
  }
  thread_ = std::thread([this, waiting] {
    if (waiting) reconnect();  // opens it with backoff; returns at once when stopped
    run();
  });
  return {};
}

void CameraWorker::join() {
  if (thread_.joinable()) thread_.join();
}

WorkerHealth CameraWorker::health() const {
  std::lock_guard lock(mutex_);
  return health_;  // camera_stats included: copied by the camera thread, which alone touches the camera
}

void CameraWorker::resetWindow() {
  std::lock_guard lock(mutex_);
  health_.latency.reset();
  health_.window_frames = 0;
  health_.window_start_us = hal::monotonicUs();
}

void CameraWorker::run() {
  while (!stop_.load(std::memory_order_relaxed)) {
    if (!step()) break;
  }
  camera_->stop();
  camera_->close();
  std::lock_guard lock(mutex_);
  health_.connected = false;
  health_.busy_since_us = 0;
}

// One iteration: returns false when the worker is done (frame budget reached or the source ended).
bool CameraWorker::step() {
  if (restart_.exchange(false)) {
    {
      std::lock_guard lock(mutex_);
      ++health_.restarts;
      health_.connected = false;
    }
    reconnect();  // closes the camera and opens it again, with backoff if it does not come back at once
  }
  auto lease = camera_->acquire(config_.acquire_timeout_ms);
  const std::int64_t acquired_us = hal::monotonicUs();
  if (!lease) {
    {
      std::lock_guard lock(mutex_);
      health_.last_progress_us = acquired_us;
      health_.camera_stats = camera_->stats();
      switch (lease.error().code) {
        case Errc::kTimeout: ++health_.timeouts; return true;
        case Errc::kBadInput: ++health_.bad_frames; return true;
        case Errc::kNotFound:  // a finite source (a recording) has no more frames
          health_.finished = true;
          return false;
        default: break;
      }
      ++health_.disconnects;
      health_.connected = false;
    }
    reconnect();  // without the lock: it sleeps, and health() must stay readable meanwhile
    return true;
  }
  {
    std::lock_guard lock(mutex_);
    health_.busy_since_us = acquired_us;
    health_.camera_stats = camera_->stats();
  }
  FrameRecord record;
  record.camera_index = camera_index_;
  record.info = lease->frame().info;
  record.acquired_us = acquired_us;
  record.pipeline_count = static_cast<int>(pipelines_.size());
  if (last_capture_us_ != 0 && record.info.capture_us > last_capture_us_) {
    const double fps = 1e6 / static_cast<double>(record.info.capture_us - last_capture_us_);
    fps_ = fps_ == 0 ? fps : 0.9 * fps_ + 0.1 * fps;
  }
  last_capture_us_ = record.info.capture_us;
  record.fps = fps_;
  int errors = 0;
  sink_.beforeFrame(camera_index_, pipelines_);
  for (std::size_t i = 0; i < pipelines_.size(); ++i) {
    const std::int64_t t0 = hal::monotonicUs();
    record.pipeline_ok[i] = pipelines_[i]->process(lease->frame()).has_value();
    record.pipeline_us[i] = hal::monotonicUs() - t0;
    if (!record.pipeline_ok[i]) ++errors;
  }
  const std::int64_t done_us = hal::monotonicUs();
  record.latency_us = done_us - acquired_us;
  sink_.onFrame(record, pipelines_);
  lease->release();

  std::lock_guard lock(mutex_);
  ++health_.frames;
  ++health_.window_frames;
  health_.pipeline_errors += static_cast<std::uint64_t>(errors);
  health_.latency.record(record.latency_us);
  health_.last_progress_us = done_us;
  health_.busy_since_us = 0;
  if (config_.max_frames != 0 && health_.frames >= config_.max_frames) {
    health_.finished = true;
    return false;
  }
  return true;
}

// Reopens the camera by the same identity, doubling the wait after each failure up to reconnect_max_ms. Other
// cameras run on their own threads, so waiting here blocks nobody else.
void CameraWorker::reconnect() {
  camera_->stop();
  camera_->close();
  int wait_ms = config_.reconnect_initial_ms;
  while (!stop_.load()) {
    // In slices, so a stop (SIGTERM: exit within 1 s) does not wait out a whole backoff step.
    for (int slept_ms = 0; slept_ms < wait_ms && !stop_.load(); slept_ms += 50) {
      std::this_thread::sleep_for(std::chrono::milliseconds(std::min(50, wait_ms - slept_ms)));
    }
    if (stop_.load()) break;
    auto opened = camera_->open();
    if (opened && camera_->start()) {
      std::lock_guard lock(mutex_);
      ++health_.reconnects;
      health_.connected = true;
      health_.camera_stats = camera_->stats();
      return;
    }
    camera_->close();
    {
      std::lock_guard lock(mutex_);
      ++health_.reconnect_failures;
      health_.last_progress_us = hal::monotonicUs();
    }
    wait_ms = std::min(wait_ms * 2, config_.reconnect_max_ms);
  }
}

}  // namespace fovea::fw
