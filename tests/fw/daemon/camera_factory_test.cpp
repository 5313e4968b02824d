// Board cameras to hal cameras: a libcamera camera comes from the fovea_libcamera module with the board's
// identity, and an unknown sensor is a kNotFound at open() (the supervisor's reconnect loop then retries it);
// frames are BGR or luma as the caller asks, or as the camera's pipelines need.
#include "fovea/fw/daemon/camera_factory.hpp"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <string>
#include <vector>

#include "fovea/hal/recording.hpp"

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

// A two-frame colour recording (PNG) in a temporary folder.
std::filesystem::path colourRecording() {
  constexpr int kW = 32, kH = 24;
  const auto dir = std::filesystem::temp_directory_path() / ("fovea-factory-colour-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  fovea::hal::RecordingCamera camera;
  camera.name = "cam";
  camera.intrinsics = fovea::geo::intrinsicsFromHfov(kW, kH, 1.0);
  camera.pixel_format = fovea::PixelFormat::kBgr8;
  fovea::hal::RecordingWriter writer;
  REQUIRE(writer.open(dir.string(), camera, fovea::hal::RecordingWriter::ImageFormat::kPng).has_value());
  const std::vector<fovea::Bgr8> bgr(static_cast<std::size_t>(kW * kH), fovea::Bgr8{0, 0, 200});  // red
  for (int i = 0; i < 2; ++i) {
    REQUIRE(writer.writeImage(i, fovea::BgrView(bgr.data(), kW, kH)).has_value());
    writer.addFrame({i, 1000 + 20000 * i, writer.frameFile(i), 0, 0});
  }
  REQUIRE(writer.close().has_value());
  return dir;
}

}  // namespace

TEST_CASE("A board camera's frames are BGR or luma as asked, or as its pipelines need", "[fw][daemon]") {
  const auto dir = colourRecording();
  fovea::fw::Board board;
  fovea::fw::BoardCamera camera;
  camera.name = "cam";
  camera.backend = "replay";
  camera.source = dir.string();
  camera.fps = 50;
  const auto format = [&](const std::vector<std::string>& pipelines, fovea::fw::FrameColour colour) {
    camera.pipelines = pipelines;
    auto made = fovea::fw::makeBoardCamera(board, camera, fovea::geo::CameraIntrinsics{}, colour);
    REQUIRE(made.has_value());
    REQUIRE((*made)->open().has_value());
    REQUIRE((*made)->start().has_value());
    auto lease = (*made)->acquire(1000);
    REQUIRE(lease.has_value());
    return lease->frame().planes.format;
  };
  using fovea::PixelFormat;
  using fovea::fw::FrameColour;
  // The daemon's rule: the note pipeline reads colour, tags and sfm read luma.
  CHECK(format({"note"}, FrameColour::kFromPipelines) == PixelFormat::kBgr8);
  CHECK(format({"tags", "sfm"}, FrameColour::kFromPipelines) == PixelFormat::kGray8);
  // `fovea record` asks outright, whatever pipelines the board names.
  CHECK(format({"tags"}, FrameColour::kColour) == PixelFormat::kBgr8);
  CHECK(format({}, FrameColour::kColour) == PixelFormat::kBgr8);
  CHECK(format({"note"}, FrameColour::kGray) == PixelFormat::kGray8);
  std::filesystem::remove_all(dir);
}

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
