// The replay camera: recordings, image folders and video files behind the same Camera interface as real
// cameras (leases, capture timestamps from frames.csv), with pacing, looping, a frame range and fault injection.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/hal/camera.hpp"
#include "fovea/hal/recording.hpp"

namespace fovea::hal {

/// Deterministic faults for tests (docs/RECORDING.md, "Fault injection"). Positions count frames read from the
/// source since open(), 0-based; "every N" hits positions N-1, 2N-1, ...
struct FaultPlan {
  int drop_every = 0;          ///< skip the frame silently (sequence gap, counted as driver_drops)
  int corrupt_every = 0;       ///< hand out nothing: acquire fails with kBadInput (counted as corrupt_frames)
  int duplicate_ts_every = 0;  ///< the frame carries the previous frame's capture_us
  int disconnect_at = -1;      ///< before reading this position: kDeviceLost, and open() fails for ...
  int disconnect_ms = 0;       ///< ... this long; then the camera reopens and resumes at the same position
  friend bool operator==(const FaultPlan&, const FaultPlan&) = default;
};

/// Adds one fault given as "drop:N", "corrupt:N", "duplicate-ts:N" or "disconnect:AT:MS" (kInvalidArgument
/// naming the spec otherwise).
[[nodiscard]] Status addFault(FaultPlan& plan, std::string_view spec);

/// Where replayed time meets the local clock for cameras played together: the first to play claims it (its first
/// frame's recorded time is now), and any other that starts playing within `join_window_us` of that moment plays
/// its frames of the same recorded time at the same local time, as cameras triggered together would. The
/// daemon's simulated cameras share one: their frames are renders of the same instants, and the multi-camera tag
/// fusion pairs frames by capture time. A camera starting later (a reload, a reconnect) takes its own origin
/// rather than a timeline it has fallen behind, and so does one whose first recorded time is more than the
/// window from the origin's (another recording's timeline).
class ReplayClockOrigin {
 public:
  explicit ReplayClockOrigin(std::int64_t join_window_us = 1'000'000) : join_window_us_(join_window_us) {}
  /// (recorded_us, local_us) of the shared origin, or the caller's own when it comes too late (or first).
  std::pair<std::int64_t, std::int64_t> claim(std::int64_t recorded_us, std::int64_t local_us);

 private:
  std::mutex mutex_;
  std::int64_t join_window_us_;
  bool set_ = false;
  std::int64_t recorded_us_ = 0, local_us_ = 0;
};

struct ReplayOptions {
  bool realtime = false;   ///< pace by capture_us differences; else as fast as possible
  /// Realtime only: a frame whose due time passed more than this long ago is skipped and counted in
  /// `driver_drops`, as a device drops what its full buffer queue cannot hold (0: never skip, play every frame).
  std::int64_t drop_late_after_us = 0;
  /// Realtime only: stamp each frame with the CLOCK_MONOTONIC time it became due, as a device stamps its frames,
  /// instead of the recording's capture time (the daemon's sim and replay cameras: NT4's timestamps and
  /// latencies, and the robot heading's age, are against the local clock). The frame is still the recording's
  /// (FrameInfo::source_index).
  bool live_clock = false;
  /// live_clock: an origin shared with the cameras played beside this one (null: this camera's first frame).
  std::shared_ptr<ReplayClockOrigin> clock_origin;
  bool loop = false;       ///< start again after the last frame, capture times continuing
  int start_index = 0;     ///< first position of the frame list to play
  int stop_index = -1;     ///< one past the last position (-1: the end)
  std::optional<PixelFormat> pixel_format;  ///< kBgr8 or kGray8; default: camera.json's
  int slots = 3;           ///< frames that can be leased at once
  FaultPlan faults;
};

enum class ReplaySourceKind : std::uint8_t { kRecording, kImageFolder, kVideo };

[[nodiscard]] std::string_view replaySourceKindName(ReplaySourceKind kind);

/// What a replay plays: its kind, the camera (from camera.json, or a calibration given separately) and the frame
/// list (empty for a video, which is read as it plays).
struct ReplaySource {
  ReplaySourceKind kind = ReplaySourceKind::kRecording;
  std::string path;
  RecordingCamera camera;
  bool has_intrinsics = false;  ///< false: an image folder or video without a calibration (fx = fy = 0)
  std::string camera_origin;    ///< where the camera came from (camera.json, --camera file, "none")
  std::vector<RecordingFrame> frames;
};

/// Opens `path`: a recording directory (has frames.csv), an image folder (.png, .jpg, .jpeg, .pgm, .ppm, .bmp
/// files, sorted by name) or a video file. `camera_file`, when not empty, replaces the recording's camera.json
/// (and gives an image folder or video its calibration; its size must then match the frames). Errors:
/// a missing path, a directory that is neither (kBadInput), malformed camera.json / frames.csv (file and line).
[[nodiscard]] Expected<ReplaySource> openReplaySource(const std::string& path, const std::string& camera_file = "");

/// Counters beyond CameraStats.
struct ReplayStats {
  std::uint64_t duplicate_timestamps = 0;  ///< frames whose capture_us equals the previous frame's
  std::uint64_t loops = 0;
  std::uint64_t positions_read = 0;        ///< frames read from the source (before faults)
};

/// Why the last acquire() that failed with kBadInput skipped a frame.
struct ReplaySkip {
  int position = -1;
  std::string source;
  std::string reason;
};

class ReplayCamera final : public Camera {
 public:
  /// Allocates the frame slots (kInvalidConfig for a bad range or slot count).
  [[nodiscard]] static Expected<std::unique_ptr<ReplayCamera>> create(ReplaySource source, ReplayOptions options);
  ~ReplayCamera() override;

  [[nodiscard]] std::string_view name() const override { return source_.camera.name; }
  [[nodiscard]] Status open() override;
  [[nodiscard]] Status start() override;
  /// The next frame. kNotFound "end of replay" once every frame was played (and not looping): finished() is
  /// then true. kBadInput for an unusable frame (lastSkip() says which), kDeviceLost for a simulated
  /// disconnect, kTimeout when every slot is leased or (realtime) the frame is not due within timeout_ms.
  [[nodiscard]] Expected<FrameLease> acquire(int timeout_ms) override;
  void stop() override;
  void close() override;
  [[nodiscard]] CameraStats stats() const override { return stats_; }

  [[nodiscard]] ReplayStats replayStats() const { return replay_stats_; }
  [[nodiscard]] const ReplaySource& source() const { return source_; }
  [[nodiscard]] bool finished() const { return finished_; }
  [[nodiscard]] const ReplaySkip& lastSkip() const { return last_skip_; }
  /// The source name of a frame handed out: the frames.csv file, the image's file name, or "video:<n>".
  [[nodiscard]] std::string frameSource(const FrameInfo& info) const;
  /// The robot's gyro heading frames.csv recorded with a frame (robot_yaw_deg), if any.
  [[nodiscard]] std::optional<double> robotYawDeg(const FrameInfo& info) const;
  /// Image size and pixel format of the frames handed out.
  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  [[nodiscard]] PixelFormat pixelFormat() const { return format_; }

 protected:
  void releaseSlot(int slot) override;

 private:
  ReplayCamera() = default;
  struct Slot {
    std::vector<std::uint8_t> data;
    bool leased = false;
  };
  struct Codec;  // OpenCV state (decoder output, video capture), kept out of this header

  [[nodiscard]] Status decodeInto(int position, Slot& slot, std::string& source, std::string& reason);
  /// The frames.csv row of a frame handed out (null for a video, or an index not in the recording).
  [[nodiscard]] const RecordingFrame* frameRow(const FrameInfo& info) const;

  ReplaySource source_;
  ReplayOptions options_;
  PixelFormat format_ = PixelFormat::kBgr8;
  int width_ = 0, height_ = 0;
  std::vector<Slot> slots_;
  std::unique_ptr<Codec> codec_;
  bool opened_ = false, started_ = false, finished_ = false;
  bool lost_ = false;
  std::chrono::steady_clock::time_point lost_since_{};
  bool disconnect_done_ = false;
  int position_ = 0;          // next position in the frame list
  int video_frame_ = 0;       // frames read from the video so far
  std::int64_t loop_offset_us_ = 0;
  std::int64_t last_capture_us_ = 0;
  bool have_last_capture_ = false;
  std::uint64_t sequence_ = 0;
  std::int64_t pace_first_us_ = 0;
  std::chrono::steady_clock::time_point pace_start_{};
  std::int64_t pace_start_local_us_ = 0;  // CLOCK_MONOTONIC at pace_start_ (live_clock's stamps)
  bool pace_started_ = false;
  CameraStats stats_{};
  ReplayStats replay_stats_{};
  ReplaySkip last_skip_;
  std::vector<std::uint8_t> file_bytes_;
};

}  // namespace fovea::hal
