// Board cameras to hal cameras: a libcamera camera comes from the fovea_libcamera module with the board's
// identity, and an unknown sensor is a kNotFound at open() (the supervisor's reconnect loop then retries it).
#include "fovea/fw/daemon/camera_factory.hpp"

#include <catch2/catch.hpp>
#include <string>

namespace {

fovea::fw::BoardCamera libcameraCamera(const std::string& identity) {
  fovea::fw::BoardCamera camera;
  camera.name = "csi";
  camera.backend = "libcamera";
  camera.identity = identity;
  camera.width_px = 1280;
  camera.height_px = 800;
  camera.fps = 60;
  camera.pipelines = {"tags"};
  return camera;
}

}  // namespace

TEST_CASE("A board's libcamera camera is made through the module and names a missing sensor", "[fw][libcamera]") {
  const fovea::fw::Board board;
  const fovea::geo::CameraIntrinsics intrinsics;
#ifdef FOVEA_TEST_LIBCAMERA_MODULE
  auto camera = fovea::fw::makeBoardCamera(board, libcameraCamera("/base/soc/i2c0mux/i2c@1/ov9281@60"), intrinsics);
  REQUIRE(camera.has_value());
  CHECK((*camera)->name() == "csi");
  const auto opened = (*camera)->open();
  REQUIRE_FALSE(opened.has_value());
  CHECK(opened.error().code == fovea::Errc::kNotFound);
  CHECK(std::string(opened.error().contextView()).find("ov9281@60") != std::string::npos);
#else
  auto camera = fovea::fw::makeBoardCamera(board, libcameraCamera("libcamera:csi"), intrinsics);
  REQUIRE_FALSE(camera.has_value());
  CHECK(camera.error().code == fovea::Errc::kUnsupported);
  WARN("SKIPPED the module half: this build has no libcamera, so no fovea_libcamera module");
#endif
  // A control the board parser would refuse is refused here too, for boards built in code.
  auto odd = libcameraCamera("libcamera:csi");
  odd.controls = {{"brightness", 3}};
  const auto refused = fovea::fw::makeBoardCamera(board, odd, intrinsics);
  REQUIRE_FALSE(refused.has_value());
  CHECK(refused.error().code == fovea::Errc::kInvalidConfig);
}
