// The libcamera device test run inside the VM against vimc (built out of tree): the camera is found, one stream
// configured, 10 frames captured with increasing SensorTimestamps. Prints a closing "FOVEA-DEVTEST" line.
#include <algorithm>
#include <array>
#include <cstdio>
#include <string>

#include "fovea/hal/libcamera/libcamera_camera.hpp"

namespace {

int g_checks = 0;
int g_failed = 0;

void check(bool ok, const char* what) {
  ++g_checks;
  if (!ok) ++g_failed;
  std::printf("[%s] %s\n", ok ? "ok  " : "FAIL", what);
}

std::string describe(const fovea::Error& error) {
  std::array<char, 320> text{};
  return std::string(fovea::errcName(error.code)) + ": " + std::string(fovea::describe(error, text));
}

}  // namespace

int main() {
  namespace lc = fovea::hal::libcam;
  std::printf("fovea libcamera device test (%s binary)\n", FOVEA_DEVTEST_ARCH);
  auto ids = lc::listLibcameraCameras();
  if (ids) {
    for (const auto& id : *ids) std::printf("  libcamera camera: %s\n", id.c_str());
  } else {
    std::printf("  %s\n", describe(ids.error()).c_str());
  }
  check(ids && !ids->empty(), "libcamera sees a camera (vimc)");
  std::string id;
  if (ids) {
    for (const auto& found : *ids) {
      if (found.find("Sensor B") != std::string::npos) id = found;
    }
  }
  lc::LibcameraCamera camera({.name = "vimc", .camera_id = id, .pixel_format = "RGB888", .width_px = 640,
                              .height_px = 480, .fps = 30, .buffer_count = 4, .exposure_us = 0, .analogue_gain = 0.0F});
  auto opened = camera.open();
  if (!opened) std::printf("  open: %s\n", describe(opened.error()).c_str());
  check(opened.has_value(), "open: acquire, configure one RGB888 stream, allocate buffers and requests");
  if (opened) {
    const auto& mode = camera.mode();
    std::printf("  camera %s: %s %dx%d stride %u, %u buffers%s\n", camera.cameraId().c_str(), mode.pixel_format.c_str(),
                mode.width_px, mode.height_px, mode.stride_bytes, mode.buffer_count,
                mode.adjusted ? " (adjusted by validate())" : "");
    auto started = camera.start();
    if (!started) std::printf("  start: %s\n", describe(started.error()).c_str());
    check(started.has_value(), "start: requests queued");
    int frames = 0;
    bool increasing = true;
    std::int64_t first_us = 0, last_us = 0;
    std::uint64_t first_seq = 0, last_seq = 0;
    for (int i = 0; started && i < 10; ++i) {
      auto lease = camera.acquire(3000);
      if (!lease) {
        std::printf("  acquire %d: %s\n", i, describe(lease.error()).c_str());
        break;
      }
      const auto& info = lease->frame().info;
      if (frames == 0) {
        first_us = info.capture_us;
        first_seq = info.sequence;
      } else {
        increasing = increasing && info.capture_us > last_us;
      }
      last_us = info.capture_us;
      last_seq = info.sequence;
      ++frames;
    }
    std::printf("  vimc: %d frames, sequence %llu..%llu, capture_us %lld..%lld (%.3f s), drops %llu\n", frames,
                static_cast<unsigned long long>(first_seq), static_cast<unsigned long long>(last_seq),
                static_cast<long long>(first_us), static_cast<long long>(last_us), (last_us - first_us) * 1e-6,
                static_cast<unsigned long long>(camera.stats().driver_drops));
    check(frames == 10, "10 frames captured");
    check(increasing, "SensorTimestamp increasing");
    // libcamera allows one CameraManager per process (a second aborts): listing while streaming shares it.
    auto again = lc::listLibcameraCameras();
    check(again && std::find(again->begin(), again->end(), camera.cameraId()) != again->end(),
          "cameras listed while one streams (one shared CameraManager)");
    camera.stop();
    camera.close();
  }
  std::printf("FOVEA-DEVTEST libcamera-%s %s: %d checks, %d failed\n", FOVEA_DEVTEST_ARCH,
              g_failed == 0 ? "PASS" : "FAIL", g_checks, g_failed);
  return g_failed == 0 ? 0 : 1;
}
