// `fovea run`: the daemon. Runs a board's cameras and pipelines until stopped (or for N frames / S seconds).
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include "cli/commands.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/fw/daemon/camera_factory.hpp"
#include "fovea/fw/daemon/daemon.hpp"

namespace fovea::fw::cli {
namespace cmd_run {  // named after the file, not anonymous (commands.hpp)

struct Options {
  std::string board = "host-sim";
  std::string nt4;  // HOST[:PORT] or "off": replaces the board's "nt4" server (empty: the board's)
  RunOptions run;
};

Expected<Board> loadAnyBoard(const Options& options) {
  // (applied to every board read, so a SIGHUP reload keeps the override)
  auto board = loadBoardOrBuiltin(options.board);
  if (!board) return board;
  FOVEA_TRY(applyNt4Override(*board, options.nt4));
  return board;
}

int run(const Options& options) {
  // Signals are blocked before any thread starts, so every thread inherits the mask and only the main loop sees them.
  auto signals = SignalWatch::create();
  if (!signals) {
    printError("run", signals.error());
    return 1;
  }
  auto board = loadAnyBoard(options);
  if (!board) {
    printError("run", board.error());
    return 2;
  }
  auto daemon = Daemon::create(*board, options.run, [&](const BoardCamera& cam, const geo::CameraIntrinsics& k) {
    return makeBoardCamera(*board, cam, k);
  });
  if (!daemon) {
    if (stopSignalPending()) {  // SIGTERM/SIGINT during start-up (a sim camera's render stops for it): a requested stop
      std::printf("fovea run: stopped during start-up (%s)\n", daemon.error().message);
      return 0;
    }
    printError("run", daemon.error());
    return 2;
  }
  if (auto started = (*daemon)->start(); !started) {
    printError("run", started.error());
    return 1;
  }
  return (*daemon)->run(&*signals, [&]() { return loadAnyBoard(options); });
}

Command addRunCommand(CLI::App& app) {
  auto options = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand("run", "Run the daemon: a board's cameras, pipelines, logs and health");
  sub->add_option("--board", options->board, "board file (board.json) or built-in board name")->capture_default_str();
  sub->add_option("--frames", options->run.frames, "stop after N frames per camera (0: until stopped)")
      ->capture_default_str();
  sub->add_option("--duration-s", options->run.duration_s, "stop after S seconds (0: no limit)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--log-dir", options->run.log_dir, "write results.jsonl and poses.csv here (size-capped, rotated)");
  sub->add_option_function<unsigned>(
         "--log-max-mb", [options](unsigned mb) { options->run.log_max_bytes = std::uint64_t{mb} << 20; },
         "MiB per log file before rotation (default 64)")
      ->check(CLI::Range(1u, 65535u));
  sub->add_option("--nt4", options->nt4,
                  "publish over NT4 to HOST[:PORT] instead of the board's \"nt4\" server, or 'off' (docs/NT4.md)");
  sub->add_option("--health-period-s", options->run.health_period_s, "seconds between health lines (0: none)")
      ->capture_default_str();
  sub->add_flag("--quiet", options->run.quiet, "no periodic health lines (the final summary is still printed)");
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"run", &addRunCommand};

}  // namespace cmd_run
}  // namespace fovea::fw::cli
