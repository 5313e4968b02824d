// The daemon under faults: three cameras, one unplugged and back, one with a stuck pipeline; the others never
// stop, the lost one returns, the counters say what happened, and the logs hold every frame.
#include "fovea/fw/daemon/daemon.hpp"

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "daemon_fixtures.hpp"
#include "fake_camera.hpp"

namespace fs = std::filesystem;

namespace {

fovea::fw::Board threeCameraBoard() { return fovea::test::smallBoard("fault-test", {"steady", "unplugged", "stuck"}); }

using fovea::test::countLines;

}  // namespace

TEST_CASE("The daemon keeps every other camera running through an unplug and a stuck pipeline", "[fw][daemon]") {
  const fs::path logs = fs::temp_directory_path() / ("fovea-daemon-test-" + std::to_string(getpid()));
  fs::remove_all(logs);
  fovea::fw::RunOptions options;
  options.frames = 300;
  options.log_dir = logs.string();
  options.quiet = true;
  options.stuck_periods = 10;  // 10 x 10 ms at 100 fps

  fovea::test::FakeCamera* unplugged = nullptr;
  auto cameras = [&](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<fovea::test::FakeCamera>(cam.width_px, cam.height_px);
    if (cam.name == "unplugged") {
      camera->lose_at = 50;
      camera->failed_reopens = 2;
      unplugged = camera.get();
    }
    return camera;
  };
  int made = 0;
  auto pipelines = [&](std::string_view name, const fovea::fw::PipelineSetup& setup)
      -> fovea::Expected<std::unique_ptr<fovea::fw::FramePipeline>> {
    auto p = std::make_unique<fovea::test::CountingPipeline>(std::string(name));
    if (setup.camera_name == "stuck") {
      p->stall_at = 30;
      p->stall_ms = 400;
    }
    ++made;
    return p;
  };
  auto daemon = fovea::fw::Daemon::create(threeCameraBoard(), options, cameras, pipelines);
  REQUIRE(daemon.has_value());
  CHECK(made == 3);
  REQUIRE((*daemon)->start().has_value());
  CHECK((*daemon)->run(nullptr, {}) == 0);

  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 3);
  for (const auto& h : health) {
    INFO("camera " << h.camera);
    CHECK(h.frames == 300);
    CHECK(h.pipeline_errors == 0);
  }
  CHECK(health[0].disconnects == 0);
  CHECK(health[1].disconnects == 1);
  CHECK(health[1].reconnects == 1);
  REQUIRE(unplugged != nullptr);
  CHECK(unplugged->opens == 1 + 2 + 1);
  CHECK(health[2].stuck_reports == 1);
  CHECK(health[0].stuck_reports == 0);
  // The stuck camera was restarted once its frame was done (and came back at once); the others never were.
  CHECK(health[2].restarts == 1);
  CHECK(health[2].reconnects == 1);
  CHECK(health[0].restarts == 0);
  CHECK(health[1].restarts == 0);

  // Every frame reached the logs (the queue is drained at stop), unless the queue dropped it: then it says so.
  const std::uint64_t dropped = health[0].queue_drops + health[1].queue_drops + health[2].queue_drops;
  CHECK(countLines(logs / "results.jsonl") + dropped == 900);
  CHECK(countLines(logs / "poses.csv") + dropped == 901);  // with its header line
  std::ifstream csv(logs / "poses.csv");
  std::string header;
  std::getline(csv, header);
  CHECK(header == "camera,x,y,theta,fps,time");
  fs::remove_all(logs);
}

TEST_CASE("A board whose pipeline cannot be built is refused at start-up with its name", "[fw][daemon]") {
  fovea::fw::RunOptions options;
  auto cameras = [](const fovea::fw::BoardCamera&, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> { return std::make_unique<fovea::test::FakeCamera>(); };
  auto pipelines = [](std::string_view, const fovea::fw::PipelineSetup&)
      -> fovea::Expected<std::unique_ptr<fovea::fw::FramePipeline>> {
    return std::unexpected(fovea::makeError(fovea::Errc::kInvalidConfig, "tag size must be positive", "0 m"));
  };
  auto daemon = fovea::fw::Daemon::create(threeCameraBoard(), options, cameras, pipelines);
  REQUIRE_FALSE(daemon.has_value());
  CHECK(std::string(daemon.error().message) == "tag size must be positive");
}

TEST_CASE("A camera missing at start-up is waited for while the others run, and a bounded run refuses it", "[fw][daemon]") {
  fovea::fw::RunOptions options;
  options.duration_s = 1.0;
  options.quiet = true;
  fovea::test::FakeCamera* late = nullptr;
  auto cameras = [&](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<fovea::test::FakeCamera>(cam.width_px, cam.height_px);
    camera->period_us = 10'000;  // 100 fps
    if (cam.name == "late") {
      camera->absent_opens = 3;  // plugged in after ~350 ms of backoff (50 + 100 + 200 ms)
      late = camera.get();
    }
    return camera;
  };
  auto pipelines = [](std::string_view name, const fovea::fw::PipelineSetup&)
      -> fovea::Expected<std::unique_ptr<fovea::fw::FramePipeline>> {
    return std::make_unique<fovea::test::CountingPipeline>(std::string(name));
  };
  const auto board = fovea::test::smallBoard("late-test", {"steady", "late"});
  auto daemon = fovea::fw::Daemon::create(board, options, cameras, pipelines);
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->start().has_value());
  CHECK((*daemon)->run(nullptr, {}) == 0);
  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 2);
  CHECK(health[0].frames > 50);  // the steady camera ran from the start
  CHECK(health[0].disconnects == 0);
  CHECK(health[1].frames > 10);  // the late one came and ran
  CHECK(health[1].frames < health[0].frames);
  CHECK(health[1].disconnects == 1);
  CHECK(health[1].reconnects == 1);
  REQUIRE(late != nullptr);
  CHECK(late->opens == 4);

  // With --frames N a missing camera would never deliver its N: start-up says so instead.
  options.duration_s = 0;
  options.frames = 20;
  auto bounded = fovea::fw::Daemon::create(board, options, cameras, pipelines);
  REQUIRE(bounded.has_value());
  const auto started = (*bounded)->start();
  REQUIRE_FALSE(started.has_value());
  CHECK(started.error().code == fovea::Errc::kNotFound);
}
