// The daemon: a board's cameras, one worker thread each, a logger thread, health, watchdog and reload.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "fovea/algo/core/slot_queue.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/fw/daemon/camera_worker.hpp"
#include "fovea/fw/daemon/rotating_log.hpp"
#include "fovea/fw/daemon/signals.hpp"
#include "fovea/fw/daemon/shared_pose.hpp"
#include "fovea/fw/daemon/tag_fusion.hpp"
#include "fovea/fw/nt4/publisher.hpp"

namespace fovea::fw {

struct RunOptions {
  std::uint64_t frames = 0;       ///< stop after this many frames per camera (0: run until stopped)
  double duration_s = 0;          ///< stop after this long (0: no limit)
  std::string log_dir;            ///< results.jsonl and poses.csv go here (empty: no logs)
  std::uint64_t log_max_bytes = 64ull << 20;  ///< per log file before rotation (64 MiB: hours of results)
  int log_keep = 4;               ///< rotated files kept per log
  double health_period_s = 5;     ///< how often the health line is printed (0: never)
  std::size_t queue_slots = 32;   ///< results queued per camera for the logger (~1 s at 30 fps)
  double stuck_periods = 10;      ///< a pipeline busy longer than this many frame periods is reported stuck
  bool quiet = false;             ///< no health lines (the final summary is still printed)
};

/// Builds a camera for a board entry (the composition root decides which backend class that is).
using CameraFactory =
    std::function<Expected<std::unique_ptr<hal::Camera>>(const BoardCamera& camera, const geo::CameraIntrinsics&)>;

/// Builds a pipeline by name for a camera (default: the build's registry, fw::makePipeline).
using PipelineMaker = std::function<Expected<std::unique_ptr<FramePipeline>>(std::string_view name,
                                                                             const PipelineSetup& setup)>;

/// One camera's health as the daemon reports it.
struct CameraHealthLine {
  std::string camera;
  double fps = 0;
  std::int64_t p50_us = 0, p99_us = 0;
  std::uint64_t frames = 0, queue_drops = 0, driver_drops = 0, bad_frames = 0, pipeline_errors = 0;
  std::uint64_t disconnects = 0, reconnects = 0, stuck_reports = 0, restarts = 0;
  bool connected = false;
};

class Daemon {
 public:
  /// Resolves the board into cameras and pipelines (allocating everything the frame path will need) and
  /// prints the footprint. Errors name the camera and the problem.
  [[nodiscard]] static Expected<std::unique_ptr<Daemon>> create(const Board& board, const RunOptions& options,
                                                                CameraFactory factory,
                                                                PipelineMaker pipelines = makePipeline);
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  /// Starts the cameras, their threads and the logger.
  [[nodiscard]] Status start();

  /// Runs until a stop signal, the frame budget or the duration; SIGHUP calls `reload`, and a board it
  /// returns replaces the running one (an error keeps the old board and is reported). Returns the exit code.
  int run(const SignalWatch* signals, const std::function<Expected<Board>()>& reload);

  /// Stops the cameras and the logger, flushing the logs. Within ~1 s (one acquire timeout plus a frame).
  void stop();

  [[nodiscard]] std::vector<CameraHealthLine> healthLines();
  [[nodiscard]] const Board& board() const { return board_; }
  [[nodiscard]] std::uint64_t reloads() const { return reloads_; }
  [[nodiscard]] std::uint64_t failedReloads() const { return failed_reloads_; }
  /// The NT4 publisher when the board has `"nt4"` enabled, else null.
  [[nodiscard]] const nt4::Publisher* publisher() const { return publisher_.get(); }
  /// The multi-camera tag fusion when two or more cameras run tags and the board's window is not 0, else null.
  [[nodiscard]] const TagFusion* fusion() const { return fusion_.get(); }

 private:
  struct CameraRuntime;
  class Sink;

  Daemon(const Board& board, const RunOptions& options, CameraFactory factory, PipelineMaker pipelines);
  Status build();
  Status buildPublisher();
  void buildFusion();
  void loggerLoop();
  void drainOnce();
  void printHealth(bool final_summary);
  void checkStuck();

  Board board_;
  RunOptions options_;
  CameraFactory factory_;
  PipelineMaker pipeline_maker_;
  geo::FieldLayout layout_;
  std::vector<std::unique_ptr<CameraRuntime>> cameras_;
  std::unique_ptr<Sink> sink_;
  std::unique_ptr<nt4::Publisher> publisher_;
  std::unique_ptr<TagFusion> fusion_;
  SharedRobotPose shared_pose_;       // the newest robot pose of any camera, for the others' tag search
  std::mutex fused_publish_mutex_;    // fused poses come from every camera thread; the publisher slot has one writer
  nt4::CameraSnapshot fused_published_;  // under fused_publish_mutex_
  std::vector<FusedPose> fused_taken_;   // logger thread
  RotatingLog results_log_;
  RotatingLog pose_log_;
  std::thread logger_;
  std::atomic<bool> logger_stop_{false};
  std::uint64_t reloads_ = 0;
  std::uint64_t failed_reloads_ = 0;
  double last_cpu_s_ = 0;
  std::int64_t last_health_us_ = 0;
  bool running_ = false;
};

}  // namespace fovea::fw
