// The V4L2 device test run inside the VM against the kernel's vivid driver: enumerate, stream, controls, unplug.
// Built -static for aarch64 and armhf by scripts/devices/run and started by the VM's init; prints one line per
// check and a closing "FOVEA-DEVTEST" line the script looks for.
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <sys/utsname.h>

#include "fovea/hal/clock.hpp"
#include "fovea/hal/v4l2/v4l2_camera.hpp"
#include "fovea/hal/v4l2/v4l2_device.hpp"

// Counts operator new in this static binary: the frame loop (acquire, the lease's release) must not allocate.
// (malloc calls from inside libc are not seen; the backend's own code allocates only through new.)
namespace {
std::uint64_t g_news = 0;
}  // namespace
void* operator new(std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  std::abort();
}
// GCC flags free() in a replacement operator delete as a mismatch; it is the matching half of the new above.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace {

using fovea::Errc;
using fovea::hal::monotonicUs;
using fovea::hal::v4l2::V4l2Camera;
using fovea::hal::v4l2::V4l2Config;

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

// The by-path name udev would give vivid's first instance; the VM's init makes the link (there is no udev).
constexpr const char* kByPath = "platform-vivid.0-video-index0";

V4l2Config vividConfig(const char* format, fovea::hal::v4l2::FrameOutput output = fovea::hal::v4l2::FrameOutput::kNative) {
  V4l2Config config;
  config.name = "vivid";
  config.identity = kByPath;
  config.pixel_format = format;
  config.width_px = 640;
  config.height_px = 480;
  config.fps = 30;
  config.buffer_count = 4;
  config.output = output;
  return config;
}

// Streams `frames` frames and checks sequence numbers, monotonic driver timestamps and plane sizes.
void streamTest(const char* format, int frames) {
  V4l2Camera camera(vividConfig(format));
  auto opened = camera.open();
  if (!opened) std::printf("  open: %s\n", describe(opened.error()).c_str());
  check(opened.has_value(), (std::string("open ") + format + " 640x480 30 fps by by-path name").c_str());
  if (!opened) return;
  for (const auto& line : camera.log()) std::printf("  %s\n", line.c_str());
  check(camera.mode().width_px == 640 && camera.mode().height_px == 480, "driver chose 640x480");
  auto started = camera.start();
  check(started.has_value(), "start (REQBUFS 4 mmap buffers, STREAMON)");
  if (!started) return;
  std::int64_t first_us = 0, last_us = 0, min_lag_us = INT64_MAX, max_lag_us = INT64_MIN;
  std::uint64_t first_seq = 0, last_seq = 0;
  bool monotonic = true, increasing = true, planes_ok = true;
  std::uint64_t gaps = 0;
  int got = 0;
  const std::uint64_t news_before = g_news;
  for (int i = 0; i < frames; ++i) {
    auto lease = camera.acquire(2000);
    if (!lease) {
      std::printf("  acquire %d: %s\n", i, describe(lease.error()).c_str());
      break;
    }
    const auto& frame = lease->frame();
    const std::int64_t now_us = monotonicUs();
    if (got == 0) {
      first_us = frame.info.capture_us;
      first_seq = frame.info.sequence;
    } else {
      monotonic = monotonic && frame.info.capture_us > last_us;
      // Under a loaded host the emulated CPU can miss frames; each miss must show as a counted sequence gap.
      increasing = increasing && frame.info.sequence > last_seq;
      if (frame.info.sequence > last_seq) gaps += frame.info.sequence - last_seq - 1;
    }
    min_lag_us = std::min(min_lag_us, now_us - frame.info.capture_us);
    max_lag_us = std::max(max_lag_us, now_us - frame.info.capture_us);
    planes_ok = planes_ok && frame.planes.width_px == 640 && frame.planes.height_px == 480 &&
                frame.planes.planes[0].data() != nullptr;
    last_us = frame.info.capture_us;
    last_seq = frame.info.sequence;
    ++got;
  }
  const std::uint64_t loop_news = g_news - news_before;
  const double span_s = static_cast<double>(last_us - first_us) * 1e-6;
  std::printf("  %s: %d frames, sequence %llu..%llu, capture_us %lld..%lld (%.3f s, %.2f fps), age at dequeue "
              "%.2f..%.2f ms, driver drops %llu, dequeue-time stamps %llu, end-of-frame stamps moved back %llu\n",
              format, got, static_cast<unsigned long long>(first_seq), static_cast<unsigned long long>(last_seq),
              static_cast<long long>(first_us), static_cast<long long>(last_us), span_s,
              got > 1 ? (got - 1) / span_s : 0.0, static_cast<double>(min_lag_us) * 1e-3,
              static_cast<double>(max_lag_us) * 1e-3,
              static_cast<unsigned long long>(camera.stats().driver_drops),
              static_cast<unsigned long long>(camera.counters().dequeue_timestamps),
              static_cast<unsigned long long>(camera.counters().end_of_frame_timestamps));
  check(got == frames, (std::string(format) + ": all frames arrived").c_str());
  std::printf("  allocations in the %d-frame acquire/release loop: %llu\n", got, static_cast<unsigned long long>(loop_news));
  check(loop_news == 0, "no allocation in the frame loop (nomalloc)");
  check(monotonic, "timestamps strictly increasing (driver CLOCK_MONOTONIC stamps)");
  check(camera.counters().dequeue_timestamps == 0, "every buffer carried V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC");
  check(min_lag_us >= 0 && max_lag_us < 1'000'000, "start-of-exposure stamps are on the process clock, before the dequeue (age 0..1 s)");
  check(increasing && gaps == camera.stats().driver_drops,
        "sequence numbers increasing, every gap counted as a driver drop");
  check(planes_ok, "planes 640x480 point into the mapped buffers");
  // The driver's own rate from its sequence counter (frames it produced, dropped ones included).
  const double driver_fps = span_s > 0 ? static_cast<double>(last_seq - first_seq) / span_s : 0.0;
  std::printf("  driver rate from sequence numbers: %.2f fps\n", driver_fps);
  check(camera.mode().interval.fps() > 20.0 && driver_fps > 20.0,
        "rate set by VIDIOC_S_PARM (over 20 fps, not vivid's 5 fps default)");
  camera.stop();
  camera.close();
}

void controlTest() {
  V4l2Config with_controls = vividConfig("YUYV");
  with_controls.controls = {{"brightness", 200}, {"contrast", 100}};
  V4l2Camera configured(with_controls);
  auto opened = configured.open();
  check(opened.has_value(), "open with board controls brightness=200 contrast=100");
  if (!opened) {
    std::printf("  %s\n", describe(opened.error()).c_str());
    return;
  }
  for (const auto& line : configured.log()) {
    if (line.starts_with("control")) std::printf("  %s\n", line.c_str());
  }
  auto brightness = configured.getControl("Brightness");
  check(brightness && *brightness == 200, "brightness reads back 200 (looked up by the driver's label)");
  auto set = configured.setControl({"brightness", 77});
  check(set && *set == 77, "brightness set to 77 while open, read back 77");
  auto out_of_range = configured.setControl({"brightness", 300});
  if (!out_of_range) std::printf("  brightness=300: %s\n", describe(out_of_range.error()).c_str());
  check(!out_of_range && out_of_range.error().code == Errc::kInvalidConfig, "brightness=300 refused by range check");
  auto unknown = configured.setControl({"exposure_time_absolute", 100});
  if (!unknown) std::printf("  exposure_time_absolute: %s\n", describe(unknown.error()).c_str());
  check(!unknown && unknown.error().code == Errc::kNotFound, "a control vivid lacks is kNotFound with a list");
}

void errorTest() {
  auto mjpg = vividConfig("MJPG");
  V4l2Camera no_mjpg(mjpg);
  auto opened = no_mjpg.open();
  if (!opened) std::printf("  MJPG: %s\n", describe(opened.error()).c_str());
  check(!opened && opened.error().code == Errc::kUnsupported, "MJPG refused as unsupported, offered formats listed");

  auto odd = vividConfig("YUYV");
  odd.width_px = 641;
  V4l2Camera odd_size(odd);
  opened = odd_size.open();
  if (!opened) std::printf("  641x480: %s\n", describe(opened.error()).c_str());
  check(!opened && opened.error().code == Errc::kUnsupported, "641x480 refused, offered sizes listed");

  V4l2Camera first(vividConfig("YUYV"));
  V4l2Camera second(vividConfig("YUYV"));
  check(first.open().has_value() && first.start().has_value(), "first handle streams");
  auto busy = second.open();
  if (busy) busy = second.start();
  if (!busy) std::printf("  second handle: %s\n", describe(busy.error()).c_str());
  check(!busy && busy.error().code == Errc::kIo, "second handle on a streaming camera: busy (EBUSY)");
  second.close();
  first.close();

  auto missing = vividConfig("YUYV");
  missing.identity = "platform-nothing-video-index0";
  V4l2Camera gone(missing);
  opened = gone.open();
  if (!opened) std::printf("  missing: %s\n", describe(opened.error()).c_str());
  check(!opened && opened.error().code == Errc::kNotFound, "unknown by-path name: kNotFound");
}

// vivid's "Disconnect" button unregisters its nodes (ioctls then fail with ENODEV, poll with POLLERR) until the
// last file handle closes, when it registers them again: an unplug and replug on one port.
void unplugTest() {
  V4l2Camera camera(vividConfig("GREY"));
  check(camera.open().has_value() && camera.start().has_value(), "GREY stream before unplug");
  int before = 0;
  for (int i = 0; i < 5; ++i) before += camera.acquire(2000).has_value() ? 1 : 0;
  std::printf("  before unplug: %d frames\n", before);
  auto pressed = camera.setControl({"disconnect", 1});
  check(pressed.has_value(), "vivid Disconnect pressed (simulated unplug)");
  const std::int64_t unplug_us = monotonicUs();
  auto after = camera.acquire(2000);
  if (!after) std::printf("  acquire after unplug: %s\n", describe(after.error()).c_str());
  check(!after && after.error().code == Errc::kDeviceLost, "acquire after unplug reports kDeviceLost");
  check(camera.stats().disconnects == 1, "disconnect counted");
  camera.close();  // the last handle: vivid registers its nodes again ("replug")
  auto reopened = camera.open();
  int retries = 0;
  while (!reopened && retries < 50) {  // the supervisor's backoff loop, in small
    usleep(20'000);
    ++retries;
    reopened = camera.open();
  }
  if (!reopened) std::printf("  reopen: %s\n", describe(reopened.error()).c_str());
  check(reopened.has_value(), "reopened by the same by-path identity, identity check passed");
  check(reopened.has_value() && camera.start().has_value(), "streaming again");
  int again = 0;
  std::int64_t first_us = 0;
  for (int i = 0; i < 5; ++i) {
    auto lease = camera.acquire(2000);
    if (!lease) break;
    if (again == 0) first_us = lease->frame().info.capture_us;
    ++again;
  }
  std::printf("  after reopen (%d retries): %d frames, first frame %.1f ms after the unplug, disconnects %llu "
              "reconnects %llu frames total %llu\n",
              retries, again, static_cast<double>(first_us - unplug_us) * 1e-3,
              static_cast<unsigned long long>(camera.stats().disconnects),
              static_cast<unsigned long long>(camera.stats().reconnects),
              static_cast<unsigned long long>(camera.stats().frames));
  check(again == 5, "5 frames after reopen");
  check(camera.stats().reconnects == 1 && camera.stats().frames == 10, "stats survive the reconnect");
  check(first_us - unplug_us < 1'000'000, "resumed within 1 s of the device reappearing");
  camera.close();
}

// Identity: the same camera object refuses another camera on its by-path name, and a pinned model refuses vivid.
void identityTest() {
  V4l2Camera camera(vividConfig("YUYV"));
  check(camera.open().has_value(), "learn identity of vivid-000");
  std::printf("  identity: model '%s' port '%s' node %s by-path %s\n", camera.identity().model.c_str(),
              camera.identity().port.c_str(), camera.identity().node.c_str(), camera.identity().by_path.c_str());
  camera.close();
  // Replug another camera on that port: repoint the by-path link at vivid's second instance.
  const std::string link = std::string("/dev/v4l/by-path/") + kByPath;
  const bool swapped = unlink(link.c_str()) == 0 && symlink("/dev/video1", link.c_str()) == 0;
  check(swapped, "by-path link now points at /dev/video1 (vivid-001)");
  auto refused = camera.open();
  if (!refused) std::printf("  %s\n", describe(refused.error()).c_str());
  check(!refused && refused.error().code == Errc::kInvalidConfig, "another camera on the port: refused, both named");
  camera.close();
  (void)(unlink(link.c_str()) == 0 && symlink("/dev/video0", link.c_str()) == 0);

  auto pinned = vividConfig("YUYV");
  pinned.expected_model = "uvcvideo: HD USB Camera";
  V4l2Camera elp(pinned);
  refused = elp.open();
  if (!refused) std::printf("  %s\n", describe(refused.error()).c_str());
  check(!refused && refused.error().code == Errc::kInvalidConfig, "board pins an ELP model, vivid found: refused");
}

void grayOutputTest() {
  V4l2Camera camera(vividConfig("YUYV", fovea::hal::v4l2::FrameOutput::kGray));
  bool ok = camera.open().has_value() && camera.start().has_value();
  std::uint64_t news = 0;
  for (int i = 0; ok && i < 10; ++i) {
    const std::uint64_t before = g_news;
    auto lease = camera.acquire(2000);
    ok = lease.has_value() && lease->frame().planes.format == fovea::PixelFormat::kGray8 &&
         lease->frame().planes.planes[0].width() == 640 && lease->frame().planes.planes[0].strideBytes() == 640;
    news += g_news - before;
  }
  check(ok, "YUYV camera with gray output hands out packed 640x480 luma planes (10 frames)");
  check(news == 0, "no allocation converting YUYV to grey in the frame loop (nomalloc)");
}

}  // namespace

int main(int argc, char** argv) {
  utsname un{};
  uname(&un);
  std::printf("fovea device test (%s binary, %zu-bit time_t) on %s %s %s\n", FOVEA_DEVTEST_ARCH, sizeof(time_t) * 8,
              un.sysname, un.release, un.machine);
  if (argc > 1 && std::strcmp(argv[1], "devices") == 0) {
    // What `fovea devices` prints, from the same hal function.
    for (const auto& node : fovea::hal::v4l2::listCaptureNodes()) {
      auto fd = fovea::hal::v4l2::openNode(node);
      if (!fd) continue;
      auto info = fovea::hal::v4l2::queryDevice(*fd, node);
      close(*fd);
      if (info) fovea::hal::v4l2::printDeviceInfo(stdout, *info);
    }
    return 0;
  }
  const auto nodes = fovea::hal::v4l2::listCaptureNodes();
  std::printf("capture nodes: %zu\n", nodes.size());
  check(nodes.size() >= 2, "vivid's two capture nodes enumerated");
  streamTest("YUYV", 30);
  streamTest("GREY", 30);
  controlTest();
  errorTest();
  grayOutputTest();
  identityTest();
  unplugTest();
  std::printf("FOVEA-DEVTEST %s %s: %d checks, %d failed\n", FOVEA_DEVTEST_ARCH, g_failed == 0 ? "PASS" : "FAIL",
              g_checks, g_failed);
  return g_failed == 0 ? 0 : 1;
}
