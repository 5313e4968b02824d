// `fovea board`: validates a board file (or a built-in board) and prints what it defines.
#include <cstdio>
#include <memory>
#include <string>

#include "cli/commands.hpp"
#include "fovea/fw/board.hpp"

namespace fovea::fw::cli {
namespace cmd_board {  // named after the file, not anonymous (commands.hpp)

struct Options {
  std::string board = "host-sim";
  bool list = false;
};

int run(const Options& options) {
  if (options.list) {
    for (auto name : builtinBoardNames()) std::printf("%.*s\n", static_cast<int>(name.size()), name.data());
    return 0;
  }
  auto board = loadBoardOrBuiltin(options.board);
  if (!board) {
    printError("board", board.error());
    return 2;
  }
  std::printf("board %s (%s): %s\n", board->name.c_str(), board->arch.c_str(), board->description.c_str());
  std::printf("  source: %s\n  layout: %s\n", board->origin.c_str(), board->layout.c_str());
  for (const auto& cam : board->cameras) {
    std::string pipelines;
    for (const auto& p : cam.pipelines) pipelines += (pipelines.empty() ? "" : ",") + p;
    std::printf("  camera %-10s %-9s %4dx%-4d %5.1f fps  mount (%.2f, %.2f, %.2f) m rpy (%.1f, %.1f, %.1f) deg  "
                "pipelines %s  identity %s\n",
                cam.name.c_str(), cam.backend.c_str(), cam.width_px, cam.height_px, cam.fps, cam.mount.x_m,
                cam.mount.y_m, cam.mount.z_m, cam.mount.roll_deg, cam.mount.pitch_deg, cam.mount.yaw_deg,
                pipelines.empty() ? "-" : pipelines.c_str(), cam.identity.c_str());
  }
  return 0;
}

Command addBoardCommand(CLI::App& app) {
  auto options = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand("board", "Validate a board definition and print its cameras");
  sub->add_option("--board", options->board, "board file (board.json) or built-in board name")
      ->capture_default_str();
  sub->add_flag("--list", options->list, "list the built-in boards");
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"board", &addBoardCommand};

}  // namespace cmd_board

}  // namespace fovea::fw::cli
