// The libcamera backend through fovea_libcamera.so (loaded on demand): a missing or foreign module is a clear
// kUnsupported; the real module lists libcamera's cameras and turns an unknown id into kNotFound naming what it
// found, as often as asked (one CameraManager per process: a second one would abort). Streaming from a real
// camera is the devices area's vimc test.
#include <catch2/catch.hpp>
#include <string>

#include "fovea/hal/libcamera/libcamera_module.hpp"
#include "fovea/hal/module.hpp"

namespace libcam = fovea::hal::libcam;

namespace {
std::string text(const fovea::Error& e) { return std::string(e.message) + ": " + std::string(e.contextView()); }
}  // namespace

TEST_CASE("A missing libcamera module is kUnsupported, naming where it was looked for", "[libcamera]") {
  const auto api = libcam::loadModuleAt("/nonexistent/fovea_libcamera.so");
  REQUIRE_FALSE(api.has_value());
  CHECK(api.error().code == fovea::Errc::kUnsupported);
  CHECK(text(api.error()).find("/nonexistent/fovea_libcamera.so") != std::string::npos);
  CHECK(text(api.error()).find("FOVEA_LIBCAMERA_MODULE") != std::string::npos);
}

TEST_CASE("A shared library that is not the libcamera module is refused", "[libcamera]") {
  // fovea_video.so is a real module of this build, without fovea_libcamera_module.
  const auto api = libcam::loadModuleAt(fovea::hal::modulePath("FOVEA_VIDEO_MODULE", "fovea_video.so"));
  REQUIRE_FALSE(api.has_value());
  CHECK(api.error().code == fovea::Errc::kUnsupported);
  CHECK(text(api.error()).find("fovea_libcamera_module") != std::string::npos);
}

#ifdef FOVEA_TEST_LIBCAMERA_MODULE
TEST_CASE("The libcamera module lists cameras and reports an unknown camera id as not found", "[libcamera]") {
  const auto api = libcam::loadModuleAt(fovea::hal::modulePath("FOVEA_LIBCAMERA_MODULE", "fovea_libcamera.so"));
  REQUIRE(api.has_value());
  CHECK((*api)->version == libcam::kModuleApiVersion);
  const auto ids = libcam::listCameras();
  REQUIRE(ids.has_value());  // this machine may have none; the call must still work
  for (int round = 0; round < 3; ++round) {  // the shared manager is started and stopped each round
    auto camera = libcam::makeCamera({.name = "csi", .camera_id = "/no/such/sensor@10"});
    REQUIRE(camera.has_value());
    CHECK((*camera)->name() == "csi");
    const auto opened = (*camera)->open();
    REQUIRE_FALSE(opened.has_value());
    CHECK(opened.error().code == fovea::Errc::kNotFound);
    CHECK(text(opened.error()).find("/no/such/sensor@10") != std::string::npos);
    CHECK(text(opened.error()).find("found:") != std::string::npos);
    CHECK(libcam::listCameras().has_value());
  }
  // A format libcamera has no name for in fovea is refused before any camera is touched.
  auto odd = libcam::makeCamera({.name = "csi", .pixel_format = "MJPG"});
  REQUIRE(odd.has_value());
  const auto refused = (*odd)->open();
  REQUIRE_FALSE(refused.has_value());
  CHECK(refused.error().code == fovea::Errc::kUnsupported);
}
#else
TEST_CASE("The libcamera module lists cameras and reports an unknown camera id as not found", "[libcamera]") {
  WARN("SKIPPED: this build has no libcamera (pkg-config libcamera not found), so no fovea_libcamera module");
}
#endif
