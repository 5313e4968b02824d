// The running daemon under signals, as systemd drives it: SIGHUP with a broken board keeps the old one and
// reports it, SIGHUP with a good board swaps to it, SIGTERM stops cameras and flushes logs within 1 s.
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "daemon_fixtures.hpp"
#include "fake_camera.hpp"
#include "fovea/fw/daemon/daemon.hpp"
#include "fovea/fw/daemon/signals.hpp"

namespace fs = std::filesystem;

using fovea::test::countLines;
using fovea::test::smallBoard;

TEST_CASE("SIGHUP reloads or keeps the board, SIGTERM stops and flushes within 1 s", "[fw][daemon][signals]") {
  // Blocked before any daemon thread exists, so every thread inherits the mask (as in fovea run).
  auto signals = fovea::fw::SignalWatch::create();
  REQUIRE(signals.has_value());
  const fs::path logs = fs::temp_directory_path() / ("fovea-signals-test-" + std::to_string(getpid()));
  fs::remove_all(logs);
  fovea::fw::RunOptions options;
  options.log_dir = logs.string();
  options.quiet = true;
  auto cameras = [](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<fovea::test::FakeCamera>(cam.width_px, cam.height_px);
    camera->period_us = 10'000;  // 100 fps
    return camera;
  };
  auto pipelines = [](std::string_view name, const fovea::fw::PipelineSetup&)
      -> fovea::Expected<std::unique_ptr<fovea::fw::FramePipeline>> {
    return std::make_unique<fovea::test::CountingPipeline>(std::string(name));
  };
  auto daemon = fovea::fw::Daemon::create(smallBoard("first", {"a"}), options, cameras, pipelines);
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->start().has_value());

  int reload_calls = 0;
  auto reload = [&]() -> fovea::Expected<fovea::fw::Board> {
    ++reload_calls;
    if (reload_calls == 1) {
      return std::unexpected(fovea::makeError(fovea::Errc::kBadInput, "missing field", "board.json: $.cameras"));
    }
    return smallBoard("second", {"a", "b"});
  };
  // Signals go to this thread (the one waiting on the signalfd), not the process: threads that other test cases
  // of this binary left running (OpenCV's pool, say) do not block them, and a process-directed SIGHUP could
  // land there and end the process.
  const pthread_t waiter = pthread_self();
  std::chrono::steady_clock::time_point term_sent;
  std::thread sender([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    pthread_kill(waiter, SIGHUP);  // a broken board: refused, the first keeps running
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    pthread_kill(waiter, SIGHUP);  // a good one: swapped in
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    term_sent = std::chrono::steady_clock::now();
    pthread_kill(waiter, SIGTERM);
  });
  const int code = (*daemon)->run(&*signals, reload);
  const auto returned = std::chrono::steady_clock::now();
  sender.join();

  CHECK(code == 0);
  CHECK(reload_calls == 2);
  CHECK((*daemon)->failedReloads() == 1);
  CHECK((*daemon)->reloads() == 1);
  CHECK((*daemon)->board().name == "second");
  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 2);
  CHECK(health[1].camera == "b");
  CHECK(health[1].frames > 10);  // the reloaded board's new camera ran
  const double stop_s = std::chrono::duration<double>(returned - term_sent).count();
  INFO("SIGTERM to run() returning: " << stop_s << " s");
  CHECK(stop_s < 1.0);
  // Flushed: every frame of the second board (its workers' counts) is in the log, nothing lost at stop.
  std::uint64_t frames = 0, dropped = 0;
  for (const auto& h : health) {
    frames += h.frames;
    dropped += h.queue_drops;
  }
  CHECK(countLines(logs / "results.jsonl") >= frames - dropped);
  fs::remove_all(logs);
}
