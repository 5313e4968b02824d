// Tests for CameraWorker: frames flow to the sink, a lost camera is reopened with backoff, no allocation.
#include "fovea/fw/daemon/camera_worker.hpp"

#include <catch2/catch.hpp>
#include <chrono>
#include <thread>

#include "fake_camera.hpp"
#include "support/alloc_counter.hpp"

namespace {

struct CountingSink final : fovea::fw::FrameSink {
  std::atomic<int> frames{0};
  std::atomic<int> failed{0};
  void onFrame(const fovea::fw::FrameRecord& record,
               std::span<const std::unique_ptr<fovea::fw::FramePipeline>> /*pipelines*/) override {
    ++frames;
    for (int i = 0; i < record.pipeline_count; ++i) failed += record.pipeline_ok[i] ? 0 : 1;
  }
};

// Builds a worker over `camera` with one counting pipeline; returns the pipeline too.
std::pair<std::unique_ptr<fovea::fw::CameraWorker>, fovea::test::CountingPipeline*> makeWorker(
    std::unique_ptr<fovea::test::FakeCamera> camera, const fovea::fw::WorkerConfig& config,
    fovea::fw::FrameSink& sink) {
  auto pipeline = std::make_unique<fovea::test::CountingPipeline>();
  auto* raw = pipeline.get();
  std::vector<std::unique_ptr<fovea::fw::FramePipeline>> pipelines;
  pipelines.push_back(std::move(pipeline));
  return {std::make_unique<fovea::fw::CameraWorker>(0, "fake", std::move(camera), std::move(pipelines), config, sink),
          raw};
}

}  // namespace

TEST_CASE("A worker runs its pipelines on every frame until its frame budget", "[fw][daemon]") {
  CountingSink sink;
  fovea::fw::WorkerConfig config;
  config.max_frames = 200;
  auto [worker, pipeline] = makeWorker(std::make_unique<fovea::test::FakeCamera>(), config, sink);
  REQUIRE(worker->start().has_value());
  worker->join();
  const auto health = worker->health();
  CHECK(health.finished);
  CHECK(health.frames == 200);
  CHECK(sink.frames == 200);
  CHECK(sink.failed == 0);
  CHECK(pipeline->frames == 200);
  CHECK(health.latency.count() == 200);
}

TEST_CASE("A lost camera is reopened with backoff and frames resume", "[fw][daemon]") {
  CountingSink sink;
  fovea::fw::WorkerConfig config;
  config.max_frames = 100;
  config.reconnect_initial_ms = 5;
  config.reconnect_max_ms = 20;
  auto camera = std::make_unique<fovea::test::FakeCamera>();
  camera->lose_at = 40;
  camera->failed_reopens = 3;
  auto* cam = camera.get();
  auto [worker, pipeline] = makeWorker(std::move(camera), config, sink);
  REQUIRE(worker->start().has_value());
  worker->join();
  const auto health = worker->health();
  CHECK(health.frames == 100);
  CHECK(health.disconnects == 1);
  CHECK(health.reconnect_failures == 3);
  CHECK(health.reconnects == 1);
  CHECK(cam->opens == 1 + 3 + 1);
  CHECK(pipeline->frames == 100);
}

TEST_CASE("The worker's frame loop allocates nothing", "[fw][daemon][nomalloc]") {
  CountingSink sink;
  fovea::fw::WorkerConfig config;
  config.max_frames = 0;  // until stopped
  auto [worker, pipeline] = makeWorker(std::make_unique<fovea::test::FakeCamera>(), config, sink);
  REQUIRE(worker->start().has_value());  // start-up may allocate: the thread, the camera's buffer
  while (pipeline->frames < 100) std::this_thread::yield();
  fovea::test::AllocGuard guard(fovea::test::AllocScope::kAllThreads);
  const int before = pipeline->frames;
  while (pipeline->frames < before + 1000) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const auto counts = guard.counts();
  const int during = pipeline->frames - before;
  worker->requestStop();
  worker->join();
  CHECK(during >= 1000);
  CHECK(counts.allocations == 0);
}
