// The camera interface every backend implements (V4L2, libcamera, replay, simulation): lend a frame, take it back.
#pragma once

#include <cstdint>
#include <string_view>
#include <utility>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"

namespace fovea::hal {

/// What a camera knows about one frame.
struct FrameInfo {
  std::uint64_t sequence = 0;   ///< the driver's frame counter; gaps are frames the driver dropped
  std::int64_t capture_us = 0;  ///< start of exposure (or the driver's best estimate), CLOCK_MONOTONIC
  std::int32_t exposure_us = 0; ///< 0 when unknown
  float gain = 0.0F;            ///< analogue gain, 0 when unknown
  std::int32_t source_index = -1;  ///< index in a recording, -1 for live cameras
};

/// One lent frame: its planes (pointing into the camera's buffer) and what the camera knows about it.
struct Frame {
  PlaneSet planes;
  FrameInfo info;
};

/// Counters every camera keeps. Monotonic over the camera's life, across reconnects.
struct CameraStats {
  std::uint64_t frames = 0;          ///< frames handed out
  std::uint64_t driver_drops = 0;    ///< frames lost before we saw them (sequence gaps)
  std::uint64_t corrupt_frames = 0;  ///< frames dropped because their data was unusable
  std::uint64_t timeouts = 0;        ///< acquire() calls that waited in vain
  std::uint64_t disconnects = 0;     ///< times the device went away
  std::uint64_t reconnects = 0;      ///< times it came back
};

class Camera;

/// A borrowed frame. It must go back to its camera (its destructor does that); while held, the buffer cannot be
/// reused by the driver, so pipelines hold it no longer than one frame's processing. Move-only.
class FrameLease {
 public:
  FrameLease() = default;
  FrameLease(Camera* owner, int slot, const Frame& frame) : owner_(owner), slot_(slot), frame_(frame) {}
  FrameLease(const FrameLease&) = delete;
  FrameLease& operator=(const FrameLease&) = delete;
  FrameLease(FrameLease&& other) noexcept
      : owner_(std::exchange(other.owner_, nullptr)), slot_(other.slot_), frame_(other.frame_) {}
  FrameLease& operator=(FrameLease&& other) noexcept {
    if (this != &other) {
      release();
      owner_ = std::exchange(other.owner_, nullptr);
      slot_ = other.slot_;
      frame_ = other.frame_;
    }
    return *this;
  }
  ~FrameLease() { release(); }

  [[nodiscard]] const Frame& frame() const { return frame_; }
  [[nodiscard]] int slot() const { return slot_; }
  [[nodiscard]] bool valid() const { return owner_ != nullptr; }
  /// Gives the buffer back now (the destructor does it otherwise).
  void release();

 private:
  Camera* owner_ = nullptr;
  int slot_ = -1;
  Frame frame_{};
};

/// A source of frames. Two phases: open() allocates and may fail; after start(), acquire() and the lease's
/// release do not allocate. acquire() fails with kTimeout when nothing came within `timeout_ms`, with
/// kDeviceLost when the device went away (reopen with open()), and with kBadInput for one unusable frame
/// (counted; the next call goes on).
class Camera {
 public:
  virtual ~Camera() = default;

  /// The board's name for this camera ("front", "left-rear").
  [[nodiscard]] virtual std::string_view name() const = 0;
  [[nodiscard]] virtual Status open() = 0;
  [[nodiscard]] virtual Status start() = 0;
  [[nodiscard]] virtual Expected<FrameLease> acquire(int timeout_ms) = 0;
  virtual void stop() = 0;
  virtual void close() = 0;
  [[nodiscard]] virtual CameraStats stats() const = 0;

 protected:
  friend class FrameLease;
  /// Takes back the buffer lent as `slot`.
  virtual void releaseSlot(int slot) = 0;
};

}  // namespace fovea::hal
