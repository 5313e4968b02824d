// Host tests of the V4L2 backend's device-free parts: names, identity checks, node resolution, state errors.
// Streaming, controls and unplug run against the kernel's vivid driver in a VM (tests/devices, scripts/devices).
#include "fovea/hal/v4l2/v4l2_device.hpp"

#include <linux/videodev2.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <unistd.h>

#include "fovea/hal/v4l2/v4l2_camera.hpp"
#include "fovea/hal/v4l2/v4l2_controls.hpp"

namespace v4l2 = fovea::hal::v4l2;
using fovea::Errc;

TEST_CASE("fourcc names convert both ways", "[hal][v4l2]") {
  CHECK(v4l2::fourccName(V4L2_PIX_FMT_MJPEG) == "MJPG");
  CHECK(v4l2::fourccName(V4L2_PIX_FMT_YUYV) == "YUYV");
  CHECK(v4l2::fourccName(V4L2_PIX_FMT_GREY) == "GREY");
  auto nv12 = v4l2::fourccFromName("NV12");
  REQUIRE(nv12);
  CHECK(*nv12 == V4L2_PIX_FMT_NV12);
  auto bad = v4l2::fourccFromName("MJPEG");
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code == Errc::kInvalidArgument);
}

TEST_CASE("control labels become v4l2-ctl names", "[hal][v4l2]") {
  CHECK(v4l2::controlName("Exposure Time, Absolute") == "exposure_time_absolute");
  CHECK(v4l2::controlName("White Balance, Automatic") == "white_balance_automatic");
  CHECK(v4l2::controlName("Power Line Frequency") == "power_line_frequency");
  CHECK(v4l2::controlName("Limited RGB Range (16-235)") == "limited_rgb_range_16_235");
  CHECK(v4l2::controlName("brightness") == "brightness");
  std::vector<v4l2::ControlInfo> controls(1);
  controls[0].name = "exposure_time_absolute";
  CHECK(v4l2::findControl(controls, "Exposure Time, Absolute") == &controls[0]);
  CHECK(v4l2::findControl(controls, "gain") == nullptr);
}

TEST_CASE("identity check refuses another model or another port naming both", "[hal][v4l2]") {
  v4l2::CameraIdentity front{.node = "/dev/video0", .by_path = "", .by_id = "", .port = "usb-xhci-hcd.0-1.2",
                             .model = "uvcvideo: HD USB Camera"};
  auto same = front;
  same.node = "/dev/video4";  // replugged: another node number, same port and model
  CHECK(v4l2::checkSameCamera(front, same));

  auto other_model = front;
  other_model.model = "uvcvideo: Arducam OV9281";
  auto refused = v4l2::checkSameCamera(front, other_model);
  REQUIRE_FALSE(refused);
  CHECK(refused.error().code == Errc::kInvalidConfig);
  const std::string context(refused.error().contextView());
  CHECK(context.find("HD USB Camera") != std::string::npos);
  CHECK(context.find("Arducam OV9281") != std::string::npos);

  auto other_port = front;
  other_port.port = "usb-xhci-hcd.0-1.3";
  auto swapped = v4l2::checkSameCamera(front, other_port);
  REQUIRE_FALSE(swapped);
  CHECK(std::string(swapped.error().contextView()).find("1.3") != std::string::npos);
}

TEST_CASE("node resolution reports missing cameras and non-devices", "[hal][v4l2]") {
  auto missing = v4l2::resolveNode("platform-no-such-port-video-index0");
  REQUIRE_FALSE(missing);
  CHECK(missing.error().code == Errc::kNotFound);
  CHECK(std::string(missing.error().contextView()).find("no-such-port") != std::string::npos);
  auto regular = v4l2::resolveNode("/proc/self/status");
  REQUIRE_FALSE(regular);
  CHECK(regular.error().code == Errc::kInvalidConfig);
  CHECK_FALSE(v4l2::resolveNode(""));
  auto null_device = v4l2::resolveNode("/dev/null");  // a character device, just not a camera
  REQUIRE(null_device);
  CHECK(*null_device == "/dev/null");
}

TEST_CASE("V4l2Camera reports config and state errors before touching a device", "[hal][v4l2]") {
  v4l2::V4l2Config config{.name = "front", .identity = "/dev/v4l/by-path/nothing-here"};
  v4l2::V4l2Camera camera(config);
  CHECK(camera.name() == "front");
  auto opened = camera.open();
  REQUIRE_FALSE(opened);
  CHECK(opened.error().code == Errc::kNotFound);
  auto started = camera.start();
  REQUIRE_FALSE(started);
  CHECK(started.error().code == Errc::kState);
  auto acquired = camera.acquire(1);
  REQUIRE_FALSE(acquired);
  CHECK(acquired.error().code == Errc::kState);

  config.buffer_count = 40;
  v4l2::V4l2Camera too_many(config);
  auto refused = too_many.open();
  REQUIRE_FALSE(refused);
  CHECK(refused.error().code == Errc::kInvalidConfig);

  config.buffer_count = 4;
  config.pixel_format = "H264";
  v4l2::V4l2Camera h264(config);
  refused = h264.open();
  REQUIRE_FALSE(refused);
  CHECK(refused.error().code == Errc::kUnsupported);

  config.pixel_format = "YUYV";
  config.identity = "/dev/null";  // opens, but QUERYCAP fails: not a V4L2 device
  v4l2::V4l2Camera not_v4l2(config);
  refused = not_v4l2.open();
  REQUIRE_FALSE(refused);
  CHECK(refused.error().code == Errc::kUnsupported);
  CHECK_FALSE(not_v4l2.isOpen());
}

TEST_CASE("frame output names parse", "[hal][v4l2]") {
  CHECK(v4l2::frameOutputFromName("gray").value() == v4l2::FrameOutput::kGray);
  CHECK(v4l2::frameOutputFromName("bgr").value() == v4l2::FrameOutput::kBgr);
  CHECK(v4l2::frameOutputFromName("native").value() == v4l2::FrameOutput::kNative);
  CHECK_FALSE(v4l2::frameOutputFromName("rgb"));
}

TEST_CASE("a real camera streams when one is attached", "[.hw][hal][v4l2]") {
  const auto nodes = v4l2::listCaptureNodes();
  if (nodes.empty()) {
    WARN("no /dev/video* capture node: skipped");
    return;
  }
  v4l2::V4l2Camera camera({.name = "hw", .identity = nodes.front(), .pixel_format = "YUYV", .width_px = 640,
                           .height_px = 480, .fps = 30});
  auto opened = camera.open();
  if (!opened) {
    WARN("cannot open " << nodes.front() << " in YUYV 640x480: " << opened.error().message);
    return;
  }
  REQUIRE(camera.start());
  auto lease = camera.acquire(2000);
  CHECK(lease);
}
