// Benchmark of the simulator: per-frame render time of the 1280x720 drive-by on one core, and a whole 300-frame
// recording (render, JPEG, truth) on one thread and on every hardware thread, against the budget of
// 60 s per 300 frames (200 ms per frame). JSON rows on stdout. Usage: fovea_sim_bench [--quick]
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

#include "bench_stats.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/sim/simulate.hpp"

namespace {

using namespace fovea;
using Clock = std::chrono::steady_clock;

constexpr double kBudgetMs = 60000.0 / 300.0;  // the target: 300 frames in 60 s on one core

double peakRssMb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;
}

void row(const char* name, double fovea_ms, const char* inputs, int frames, int threads, double spread_ms = -1) {
  char spread[48] = "";
  if (spread_ms >= 0) std::snprintf(spread, sizeof spread, "\"fovea_spread_ms\": %.3f, ", spread_ms);
  std::printf(
      "{\"name\": \"%s\", \"fovea_ms\": %.3f, %s\"baseline\": \"budget: 300 frames in 60 s on one core\", "
      "\"baseline_ms\": %.3f, \"ratio\": %.3f, \"peak_rss_mb\": %.1f, \"allocs_per_frame\": null, \"inputs\": \"%s\", "
      "\"frames\": %d, \"threads\": %d}\n",
      name, fovea_ms, spread, kBudgetMs, kBudgetMs / fovea_ms, peakRssMb(), inputs, frames, threads);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  auto layout = hal::loadFieldLayout("builtin:2024-crescendo");
  if (!layout) {
    std::fprintf(stderr, "fovea_sim_bench: no layout\n");
    return 1;
  }
  hal::sim::SimConfig config;
  config.layout = *layout;
  config.path_name = "drive-by";
  const int frames = quick ? 6 : 300;
  config.frames = frames;

  // 1. Render only, one thread, every frame of the drive-by: median per frame.
  {
    hal::sim::SceneOptions so;
    so.notes = hal::sim::presetNotes("drive-by");
    auto scene = hal::sim::buildCrescendoScene(*layout, so);
    auto renderer = hal::sim::Renderer::create(config.camera.intrinsics,
                                               std::make_shared<const hal::sim::Scene>(std::move(*scene)), config.render);
    if (!renderer) {
      std::fprintf(stderr, "fovea_sim_bench: renderer refused its configuration\n");
      return 1;
    }
    auto path = hal::sim::presetPath("drive-by", (frames - 1) / 30.0);
    hal::sim::RenderBuffers buffers;
    std::vector<Bgr8> pixels(1280 * 720);
    const MutableBgrView view(pixels.data(), 1280, 720);
    std::vector<double> ms;
    const int sampled = quick ? 4 : 60;  // every fifth frame of the 300
    for (int i = -1; i < sampled; ++i) {  // i = -1: warm-up
      const double t = (i < 0 ? 0 : i) * (static_cast<double>(frames - 1) / std::max(1, sampled - 1)) / 30.0;
      hal::sim::FrameRequest request;
      request.T_field_camera = path->sample(t) * config.camera.T_robot_camera;
      request.T_field_camera_open = path->sample(t - 0.002) * config.camera.T_robot_camera;
      request.T_field_camera_close = path->sample(t + 0.002) * config.camera.T_robot_camera;
      request.noise_seed = static_cast<std::uint64_t>(i + 2);
      const auto start = Clock::now();
      if (!(*renderer)->render(request, buffers, view)) return 1;
      const double elapsed = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
      if (i >= 0) ms.push_back(elapsed);
    }
    row("sim.render.1280x720", bench::median(ms),
        "drive-by frames, 1280x720, radtan5, tag supersampling 4, notes 2, motion blur, noise; render only", sampled, 1,
        bench::spread(ms));
  }

  // 2. A whole recording (render, JPEG q90, truth, files) on one thread, then on every hardware thread.
  const auto dir = std::filesystem::temp_directory_path() / ("fovea-sim-bench-" + std::to_string(::getpid()));
  const int hw = static_cast<int>(std::max(1U, std::thread::hardware_concurrency()));
  for (const int threads : {1, hw}) {
    config.threads = threads;
    auto summary = hal::sim::simulateRecording(config, dir.string());
    std::filesystem::remove_all(dir);
    if (!summary) {
      std::fprintf(stderr, "fovea_sim_bench: simulation failed\n");
      return 1;
    }
    row(threads == 1 ? "sim.sequence.1280x720.1thread" : "sim.sequence.1280x720.all_threads",
        summary->render_ms_per_frame,
        quick ? "drive-by, 6 frames, render + JPEG + truth + files" : "drive-by, 300 frames, render + JPEG + truth + files",
        frames, threads);
    if (hw == 1) break;
  }
  return 0;
}
