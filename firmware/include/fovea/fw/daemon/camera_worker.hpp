// One camera's thread: acquire a frame, run that camera's pipelines, hand the result on; reconnect when lost.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "fovea/fw/daemon/latency_histogram.hpp"
#include "fovea/fw/pipeline.hpp"
#include "fovea/hal/camera.hpp"

namespace fovea::fw {

/// What a worker hands on per frame: which camera, the frame's identity and timing, each pipeline's status.
/// Plain data (copied through a ResultQueue); pipelines' results are read from them by the sink.
struct FrameRecord {
  static constexpr int kMaxPipelines = 4;  // tags, note, sfm, and one spare

  int camera_index = 0;
  hal::FrameInfo info;
  std::int64_t acquired_us = 0;  ///< when the camera handed the frame out (monotonic)
  std::int64_t latency_us = 0;   ///< from acquired_us to the last pipeline's result
  double fps = 0;                ///< capture rate, exponential average over the recent frames
  int pipeline_count = 0;
  bool pipeline_ok[kMaxPipelines] = {};
  std::int64_t pipeline_us[kMaxPipelines] = {};
};

/// Receives each processed frame in the worker's thread, while the lease is still held. Must not block: the
/// usual sink copies what it needs into a bounded queue.
class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual void onFrame(const FrameRecord& record, std::span<const std::unique_ptr<FramePipeline>> pipelines) = 0;
  /// Before a frame's pipelines run: hand them the robot's newest inputs. Default: nothing.
  virtual void beforeFrame(int /*camera_index*/, std::span<const std::unique_ptr<FramePipeline>> /*pipelines*/) {}
};

struct WorkerConfig {
  int acquire_timeout_ms = 250;   ///< longer than a frame period at 5 fps
  int reconnect_initial_ms = 50;  ///< first retry after a lost device; doubles each failure
  int reconnect_max_ms = 1000;    ///< cap, so a camera that comes back resumes within ~1 s
  std::uint64_t max_frames = 0;   ///< stop after this many frames (0: run until stopped)
};

/// Counters of one worker, copied out under a lock by health().
struct WorkerHealth {
  std::string camera;
  bool connected = false;
  bool finished = false;              ///< max_frames reached, or the source ended
  std::uint64_t frames = 0;
  std::uint64_t pipeline_errors = 0;
  std::uint64_t timeouts = 0;
  std::uint64_t bad_frames = 0;       ///< frames the camera reported unusable
  std::uint64_t disconnects = 0;
  std::uint64_t reconnects = 0;
  std::uint64_t reconnect_failures = 0;
  std::uint64_t restarts = 0;  ///< camera restarts asked for by the daemon (a stuck pipeline)
  std::int64_t last_progress_us = 0;  ///< monotonic time the loop last completed a step
  std::int64_t busy_since_us = 0;     ///< monotonic start of the frame being processed (0: idle)
  LatencyHistogram latency;           ///< acquired-to-result latency since the last resetWindow()
  std::uint64_t window_frames = 0;    ///< frames since the last resetWindow()
  std::int64_t window_start_us = 0;
  hal::CameraStats camera_stats;
};

/// Runs one camera and its pipelines on its own thread. The frame loop allocates nothing: the lease, the
/// pipelines' process() and the sink are all allocation-free; only reconnecting (open()) may allocate.
class CameraWorker {
 public:
  CameraWorker(int camera_index, std::string name, std::unique_ptr<hal::Camera> camera,
               std::vector<std::unique_ptr<FramePipeline>> pipelines, const WorkerConfig& config, FrameSink& sink);
  CameraWorker(const CameraWorker&) = delete;
  CameraWorker& operator=(const CameraWorker&) = delete;
  ~CameraWorker();

  /// Opens and starts the camera, then its thread. A camera that is not there (kNotFound, kIo, kDeviceLost,
  /// kTimeout: unplugged at boot, or busy) is waited for with the reconnect backoff, as if lost later, and the
  /// error is returned in `absent` for the caller to report; unless max_frames is set (a bounded run would wait
  /// forever). Other errors (a mode or format the camera does not have) fail start().
  [[nodiscard]] Status start(std::optional<Error>* absent = nullptr);
  void requestStop() { stop_.store(true); }
  /// Asks for the camera to be closed and reopened before the next frame (after a stuck pipeline: whatever the
  /// driver queued meanwhile is stale). Any thread; the camera thread acts on it once its frame is done.
  void requestRestart() { restart_.store(true); }
  void join();

  /// A copy of the counters (thread-safe).
  [[nodiscard]] WorkerHealth health() const;
  /// Starts a new fps/latency window (called by whoever prints health).
  void resetWindow();

  [[nodiscard]] const std::string& name() const { return name_; }

 private:
  void run();
  void reconnect();
  bool step();

  int camera_index_;
  std::string name_;
  std::unique_ptr<hal::Camera> camera_;
  std::vector<std::unique_ptr<FramePipeline>> pipelines_;
  WorkerConfig config_;
  FrameSink& sink_;
  double fps_ = 0;                     // worker thread only: FrameRecord::fps
  std::int64_t last_capture_us_ = 0;   // worker thread only: the previous frame's capture time
  std::atomic<bool> stop_{false};
  std::atomic<bool> restart_{false};
  std::thread thread_;
  mutable std::mutex mutex_;  // guards health_; held for a few stores per frame, never across I/O
  WorkerHealth health_;
};

}  // namespace fovea::fw
