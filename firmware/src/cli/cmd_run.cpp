// `fovea run`: the daemon. Runs a board's cameras and pipelines until stopped (or for N frames / S seconds).
#include <cstdio>
#include <memory>
#include <string>

#include "cli/commands.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/fw/daemon/camera_factory.hpp"
#include "fovea/fw/daemon/daemon.hpp"

namespace fovea::fw::cli {
namespace {

struct Options {
  std::string board = "host-sim";
  RunOptions run;
};

Expected<Board> loadAnyBoard(const std::string& spec) {
  const bool is_file = spec.find('/') != std::string::npos || spec.ends_with(".json");
  return is_file ? loadBoard(spec) : builtinBoard(spec);
}

int run(const Options& options) {
  // Signals are blocked before any thread starts, so every thread inherits the mask and only the main loop sees them.
  auto signals = SignalWatch::create();
  if (!signals) {
    printError("run", signals.error());
    return 1;
  }
  auto board = loadAnyBoard(options.board);
  if (!board) {
    printError("run", board.error());
    return 2;
  }
  auto daemon = Daemon::create(*board, options.run, [&](const BoardCamera& cam, const geo::CameraIntrinsics& k) {
    return makeBoardCamera(*board, cam, k);
  });
  if (!daemon) {
    printError("run", daemon.error());
    return 2;
  }
  if (auto started = (*daemon)->start(); !started) {
    printError("run", started.error());
    return 1;
  }
  return (*daemon)->run(&*signals, [&]() { return loadAnyBoard(options.board); });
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
  sub->add_option("--log-max-mb", options->run.log_max_bytes, "bytes per log file before rotation")
      ->transform([](std::string s) { return std::to_string(std::stoull(s) << 20); });
  sub->add_option("--health-period-s", options->run.health_period_s, "seconds between health lines (0: none)")
      ->capture_default_str();
  sub->add_flag("--quiet", options->run.quiet, "no periodic health lines (the final summary is still printed)");
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"run", &addRunCommand};

}  // namespace
}  // namespace fovea::fw::cli
