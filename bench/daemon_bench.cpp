// Throughput of the daemon: the host-sim-six board (six 1280x720 cameras at 30 fps, tags in ROI mode and notes on
// every one) run in this process for a fixed time. Frames are rendered beforehand (the sim cameras' cache) and
// replayed in real time, dropping what a device would drop when fovea falls behind, so the figures are the
// pipelines' and the daemon's, not the renderer's. JSON rows on stdout, per camera and overall.
// Usage: fovea_daemon_bench [--quick] [--board NAME|FILE] [--duration-s S]
//   --quick: one camera of the board for 3 s (scripts/test's check that the bench runs).
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "fovea/fw/board.hpp"
#include "fovea/fw/daemon/camera_factory.hpp"
#include "fovea/fw/daemon/daemon.hpp"

namespace {

using namespace fovea;

double peakRssMb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;
}

// One row; the baseline is the frame period: a camera keeps up when its latency stays under it and nothing drops.
void row(const std::string& name, double fovea_ms, double period_ms, const fw::CameraHealthLine& h, int cameras,
         double duration_s, const char* inputs) {
  std::printf(
      "{\"name\": \"%s\", \"fovea_ms\": %.3f, \"baseline\": \"frame period at %.0f fps (real time)\", "
      "\"baseline_ms\": %.3f, \"ratio\": %.3f, \"peak_rss_mb\": %.1f, \"allocs_per_frame\": null, "
      "\"inputs\": \"%s\", \"cameras\": %d, \"duration_s\": %.1f, \"fps\": %.2f, \"latency_p50_ms\": %.3f, "
      "\"latency_p99_ms\": %.3f, \"frames\": %llu, \"driver_drops\": %llu, \"queue_drops\": %llu}\n",
      name.c_str(), fovea_ms, 1000.0 / period_ms, period_ms, period_ms / fovea_ms, peakRssMb(), inputs, cameras,
      duration_s, h.fps, static_cast<double>(h.p50_us) / 1000.0, static_cast<double>(h.p99_us) / 1000.0,
      static_cast<unsigned long long>(h.frames), static_cast<unsigned long long>(h.driver_drops),
      static_cast<unsigned long long>(h.queue_drops));
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::string board_name = "host-sim-six";
  double duration_s = 30;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--quick") {
      quick = true;
      duration_s = 3;
    } else if (arg == "--board" && i + 1 < argc) {
      board_name = argv[++i];
    } else if (arg == "--duration-s" && i + 1 < argc) {
      duration_s = std::atof(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: fovea_daemon_bench [--quick] [--board NAME|FILE] [--duration-s S]\n");
      return 2;
    }
  }
  const bool is_file = board_name.find('/') != std::string::npos || board_name.ends_with(".json");
  auto board = is_file ? fw::loadBoard(board_name) : fw::builtinBoard(board_name);
  if (!board) {
    std::fprintf(stderr, "fovea_daemon_bench: board %s: %s (%s)\n", board_name.c_str(), board.error().message,
                 board.error().context.data());
    return 1;
  }
  if (quick) board->cameras.resize(1);
  board->nt4.enabled = false;  // the NT4 publisher has its own bench (nt4_bench)

  fw::RunOptions options;
  options.duration_s = duration_s;
  options.quiet = true;
  options.health_period_s = 0;
  // The daemon prints its footprint and summary on stdout; keep stdout for the JSON rows.
  std::fflush(stdout);
  const int saved_stdout = dup(1);
  if (saved_stdout < 0 || dup2(2, 1) < 0) return 1;
  auto daemon = fw::Daemon::create(*board, options, [&](const fw::BoardCamera& cam, const geo::CameraIntrinsics& k) {
    return fw::makeBoardCamera(*board, cam, k);
  });
  if (!daemon) {
    std::fprintf(stderr, "fovea_daemon_bench: %s (%s)\n", daemon.error().message, daemon.error().context.data());
    return 1;
  }
  if (!(*daemon)->start()) return 1;
  const int code = (*daemon)->run(nullptr, nullptr);
  const auto lines = (*daemon)->healthLines();
  (*daemon)->stop();
  std::fflush(stdout);
  dup2(saved_stdout, 1);
  close(saved_stdout);
  if (code != 0 || lines.empty()) return 1;

  const double period_ms = 1000.0 / board->cameras.front().fps;
  char inputs[256];
  std::snprintf(inputs, sizeof inputs, "board %s: %zu x %dx%d sim cameras at %.0f fps, replayed drive-by, %.0f s",
                board->name.c_str(), board->cameras.size(), board->cameras.front().width_px,
                board->cameras.front().height_px, board->cameras.front().fps, duration_s);
  // Per camera: fovea_ms is the p50 latency (capture to result); overall: the worst camera's p50, the lowest
  // fps, every drop.
  fw::CameraHealthLine all;
  all.fps = 1e9;
  std::vector<double> p50;
  for (const auto& h : lines) {
    row("daemon." + board->name + "." + h.camera, static_cast<double>(h.p50_us) / 1000.0, period_ms, h,
        static_cast<int>(lines.size()), duration_s, inputs);
    all.fps = std::min(all.fps, h.fps);
    all.p50_us = std::max(all.p50_us, h.p50_us);
    all.p99_us = std::max(all.p99_us, h.p99_us);
    all.frames += h.frames;
    all.driver_drops += h.driver_drops;
    all.queue_drops += h.queue_drops;
  }
  row("daemon." + board->name, static_cast<double>(all.p50_us) / 1000.0, period_ms, all,
      static_cast<int>(lines.size()), duration_s, inputs);
  return 0;
}
