// A libcamera camera (a Pi CSI sensor, vimc in the device-test VM) as a fovea Camera. Built into
// fovea_libcamera.so when libcamera is found; fovea reaches it through libcamera_module.hpp.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/hal/camera.hpp"
#include "fovea/hal/libcamera/libcamera_config.hpp"

namespace fovea::hal::libcam {

/// What libcamera actually configured (validate() may adjust size, format and buffer count).
struct LibcameraMode {
  std::string pixel_format;
  int width_px = 0, height_px = 0;
  unsigned int stride_bytes = 0;
  unsigned int buffer_count = 0;
  bool adjusted = false;  ///< validate() changed the request
};

/// One libcamera camera and one stream. open() starts the CameraManager, acquires the camera, configures the
/// stream and allocates buffers (FrameBufferAllocator) and one request per buffer; start() queues them. Completed
/// requests arrive on libcamera's thread and are handed to acquire() through a fixed ring (no allocation); the
/// lease's release reuses the request (ReuseBuffers) and queues it again. capture_us is the request's
/// SensorTimestamp (start of exposure in CLOCK_MONOTONIC nanoseconds), else the buffer timestamp.
class LibcameraCamera final : public Camera {
 public:
  explicit LibcameraCamera(LibcameraConfig config);
  ~LibcameraCamera() override;
  LibcameraCamera(const LibcameraCamera&) = delete;
  LibcameraCamera& operator=(const LibcameraCamera&) = delete;

  [[nodiscard]] std::string_view name() const override { return config_.name; }
  /// Errors: kNotFound (no such camera; the context lists those found), kIo (acquire: in use), kUnsupported
  /// (format or size rejected by validate()), kInvalidConfig.
  [[nodiscard]] Status open() override;
  [[nodiscard]] Status start() override;
  /// kTimeout, kDeviceLost (the camera's disconnected signal), kBadInput (a cancelled or failed request).
  [[nodiscard]] Expected<FrameLease> acquire(int timeout_ms) override;
  void stop() override;
  void close() override;
  [[nodiscard]] CameraStats stats() const override;
  [[nodiscard]] const LibcameraMode& mode() const { return mode_; }
  [[nodiscard]] const std::string& cameraId() const;

 protected:
  void releaseSlot(int slot) override;

 private:
  struct Impl;
  LibcameraConfig config_;
  LibcameraMode mode_;
  CameraStats saved_stats_;  // the counters while closed, carried into the next open()
  std::unique_ptr<Impl> impl_;
};

/// Ids of the cameras libcamera sees (through the process's one CameraManager). Allocates.
[[nodiscard]] Expected<std::vector<std::string>> listLibcameraCameras();

}  // namespace fovea::hal::libcam
