// A V4L2 capture device as a fovea Camera: mode set-up, mmap streaming, driver timestamps, identity on reopen.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/hal/camera.hpp"
#include "fovea/hal/decode/mjpeg_decoder.hpp"
#include "fovea/hal/v4l2/v4l2_controls.hpp"
#include "fovea/hal/v4l2/v4l2_device.hpp"

namespace fovea::hal::v4l2 {

/// What acquire() hands out: the driver's own buffer, or grey / BGR planes decoded into preallocated memory.
enum class FrameOutput : std::uint8_t {
  kNative,  ///< the mmap'd buffer itself (zero copy); MJPG frames come as kMjpeg planes
  kGray,    ///< luma only (MJPG decoded luma-only, YUYV/NV12 luma extracted): tag and SfM pipelines
  kBgr,     ///< BGR, for colour pipelines
};

struct V4l2Config {
  std::string name{};               ///< the board's name for the camera ("front")
  std::string identity{};           ///< /dev/videoN, /dev/v4l/by-path/..., /dev/v4l/by-id/... or their last part
  std::string pixel_format = "MJPG";  ///< fourcc name: MJPG, YUYV, GREY, NV12, ...
  int width_px = 1280;
  int height_px = 720;
  double fps = 30;
  int buffer_count = 4;  ///< mmap buffers; one is always with the driver, the rest can be leased or queued
  FrameOutput output = FrameOutput::kNative;
  std::vector<ControlSetting> controls{};  ///< applied after the format, in order, each read back
  /// The model ("driver: card") this camera must be; empty: whatever is found at the first open. A later
  /// open() refuses another model (or another port) with both identities in the message.
  std::string expected_model{};
};

/// The mode the driver chose (VIDIOC_G_FMT / G_PARM after setting), which may differ from the request.
struct ChosenMode {
  std::uint32_t fourcc = 0;
  int width_px = 0, height_px = 0;
  std::uint32_t bytes_per_line = 0;
  std::uint32_t size_image = 0;
  FrameInterval interval;
};

/// Extra counters of a V4L2 camera (CameraStats holds the common ones).
struct V4l2Counters {
  std::uint64_t dequeue_timestamps = 0;  ///< frames stamped at dequeue because the driver's stamp was not monotonic
  std::uint64_t error_buffers = 0;       ///< buffers the driver flagged V4L2_BUF_FLAG_ERROR
  std::uint64_t end_of_frame_timestamps = 0;  ///< end-of-frame stamps moved back one frame interval
};

/// One V4L2 capture node. Two phases: open() resolves the identity, checks it, sets format, size, interval and
/// controls (allocates); start() maps and queues the buffers; acquire() / the lease's release then only move
/// buffers between driver and caller (no allocation, no copy for kNative). A lease must be released before
/// stop() or close() (its pointers are the mapped buffers). After kDeviceLost, close() and open() again: the
/// same identity is looked up afresh (by-path names survive replugging, /dev/videoN numbers do not).
class V4l2Camera final : public Camera {
 public:
  static constexpr int kMaxBuffers = 16;  // four per camera is usual; sixteen leaves room for slow consumers

  explicit V4l2Camera(V4l2Config config);
  ~V4l2Camera() override;
  V4l2Camera(const V4l2Camera&) = delete;
  V4l2Camera& operator=(const V4l2Camera&) = delete;

  [[nodiscard]] std::string_view name() const override { return config_.name; }
  /// Errors: kNotFound, kIo (permission, busy), kDeviceLost, kUnsupported (format not offered: the context
  /// lists what is), kInvalidConfig (a control or an identity that does not fit).
  [[nodiscard]] Status open() override;
  /// REQBUFS (mmap), QUERYBUF, mmap, QBUF every buffer, STREAMON.
  [[nodiscard]] Status start() override;
  /// Waits up to `timeout_ms` (poll) for the next buffer. kTimeout, kDeviceLost (ENODEV, POLLERR), kBadInput
  /// (one corrupt frame, counted and requeued). The frame's capture_us is the driver's buffer timestamp when
  /// it is CLOCK_MONOTONIC (the process clock), else the dequeue time (counted in counters()).
  [[nodiscard]] Expected<FrameLease> acquire(int timeout_ms) override;
  void stop() override;
  void close() override;
  [[nodiscard]] CameraStats stats() const override { return stats_; }

  [[nodiscard]] const CameraIdentity& identity() const { return identity_; }
  [[nodiscard]] const ChosenMode& mode() const { return mode_; }
  [[nodiscard]] const V4l2Counters& counters() const { return counters_; }
  [[nodiscard]] const std::vector<ControlInfo>& controls() const { return controls_; }
  /// Lines saying what open() did: the mode asked for and chosen, each control set and read back.
  [[nodiscard]] const std::vector<std::string>& log() const { return log_; }
  [[nodiscard]] bool isOpen() const { return fd_ >= 0; }
  [[nodiscard]] bool streaming() const { return streaming_; }

  /// Sets a control now (range-checked, read back); see v4l2::setControl.
  [[nodiscard]] Expected<std::int64_t> setControl(const ControlSetting& setting);
  [[nodiscard]] Expected<std::int64_t> getControl(std::string_view name);

 protected:
  void releaseSlot(int slot) override;

 private:
  struct Buffer {
    void* data = nullptr;
    std::size_t length = 0;
    bool leased = false;
    std::vector<std::uint8_t> decoded;  // kGray / kBgr output, sized at start()
  };

  Status configure(const DeviceInfo& info);
  Status applyControls();
  Status lost(const char* where, int err);
  Status requeue(int index);
  Expected<PlaneSet> planesOf(int index, std::size_t bytes_used);
  void note(std::string line);

  V4l2Config config_;
  int fd_ = -1;
  bool streaming_ = false;
  bool was_lost_ = false;
  std::uint32_t generation_ = 0;  // bumps at every start(): leases from an older stream are ignored on release
  CameraIdentity identity_;
  bool have_identity_ = false;
  std::uint32_t fourcc_wanted_ = 0;
  ChosenMode mode_;
  std::int64_t frame_interval_us_ = 0;  // from the interval the driver chose; 0 when it has none
  std::vector<ControlInfo> controls_;
  std::vector<std::string> log_;
  Buffer buffers_[kMaxBuffers];
  int buffer_count_ = 0;
  bool have_sequence_ = false;
  std::uint32_t last_sequence_ = 0;
  std::unique_ptr<decode::MjpegDecoder> decoder_;
  CameraStats stats_;
  V4l2Counters counters_;
};

/// The frame output named in a board file: "native", "gray", "bgr".
[[nodiscard]] Expected<FrameOutput> frameOutputFromName(std::string_view name);

}  // namespace fovea::hal::v4l2
