// Tests of video replay through the fovea_video module (hal/video/, loaded on demand): a video written here with
// OpenCV's VideoWriter plays frame by frame with its size and rate, and a file that is no video is refused.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <opencv2/videoio.hpp>
#include <string>

#include "fovea/hal/replay/replay_camera.hpp"
#include "fovea/hal/replay/video_reader.hpp"

using namespace fovea;
using namespace fovea::hal;

namespace {

constexpr int kW = 64, kH = 48, kFrames = 6;

// An MJPG AVI of kFrames frames at 25 fps; frame i is uniform grey 30 * i + 20. Empty when this OpenCV cannot
// write one (no FFmpeg backend).
std::string writeVideo() {
  const auto path = std::filesystem::temp_directory_path() / ("fovea-video-" + std::to_string(::getpid()) + ".avi");
  cv::VideoWriter writer;
  if (!writer.open(path.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25.0, cv::Size(kW, kH))) {
    return {};
  }
  for (int i = 0; i < kFrames; ++i) writer.write(cv::Mat(kH, kW, CV_8UC3, cv::Scalar::all(30 * i + 20)));
  writer.release();
  return path.string();
}

}  // namespace

TEST_CASE("A video file replays frame by frame through the fovea_video module", "[replay][video]") {
  const std::string path = writeVideo();
  if (path.empty()) {
    WARN("SKIPPED: this OpenCV cannot write an MJPG AVI (no FFmpeg backend)");
    return;
  }
  auto source = openReplaySource(path);
  REQUIRE(source.has_value());
  CHECK(source->kind == ReplaySourceKind::kVideo);
  CHECK(source->camera.intrinsics.width_px == kW);
  CHECK(source->camera.intrinsics.height_px == kH);
  CHECK(source->camera.fps == Approx(25.0));
  ReplayOptions options;
  options.pixel_format = PixelFormat::kGray8;
  auto camera = ReplayCamera::create(std::move(*source), options);
  REQUIRE(camera.has_value());
  REQUIRE((*camera)->open().has_value());
  REQUIRE((*camera)->start().has_value());
  int frames = 0;
  for (int guard = 0; guard < 20; ++guard) {
    auto lease = (*camera)->acquire(100);
    if (!lease) break;
    const int value = lease->frame().planes.planes[0].data()[kW * kH / 2];
    CHECK(std::abs(value - (30 * frames + 20)) <= 3);  // MJPG is lossy, a uniform frame nearly not
    CHECK(lease->frame().info.capture_us == frames * 40000);
    ++frames;
  }
  CHECK(frames == kFrames);
  std::filesystem::remove(path);
}

TEST_CASE("A file that is no video is refused with the reason", "[replay][video]") {
  const auto junk = std::filesystem::temp_directory_path() / ("fovea-not-video-" + std::to_string(::getpid()) + ".bin");
  {
    std::FILE* f = std::fopen(junk.c_str(), "wb");
    REQUIRE(f != nullptr);
    std::fputs("not a video at all", f);
    std::fclose(f);
  }
  auto reader = openVideo(junk.string());
  REQUIRE_FALSE(reader.has_value());
  CHECK(reader.error().code == Errc::kBadInput);
  auto source = openReplaySource(junk.string());
  REQUIRE_FALSE(source.has_value());
  CHECK(std::string(source.error().message).find("not a recording, an image folder or a video") != std::string::npos);
  std::filesystem::remove(junk);
}
