// `fovea devices`: every V4L2 capture node with its identity (by-path port, model), formats, sizes, rates and
// controls; with --libcamera, libcamera's cameras (CSI sensors) by id; with --board, which board camera each is.
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>

#include "cli/commands.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/hal/libcamera/libcamera_module.hpp"
#include "fovea/hal/v4l2/v4l2_device.hpp"

namespace fovea::fw::cli {
namespace cmd_devices {  // named after the file, not anonymous (commands.hpp)

struct Options {
  std::string camera;  // one identity instead of all nodes
  std::string board;   // name board cameras next to the nodes they resolve to
  bool brief = false;
  bool no_controls = false;
  bool libcamera = false;  // libcamera's cameras instead of V4L2 nodes
};

// libcamera's cameras (through the fovea_libcamera module) and the board's libcamera cameras among them.
int listLibcamera(const Board& board) {
  auto ids = hal::libcam::listCameras();
  if (!ids) {
    printError("devices", ids.error());
    return 1;
  }
  if (ids->empty()) std::printf("no libcamera cameras\n");
  for (const auto& id : *ids) {
    std::printf("libcamera camera %s\n", id.c_str());
    for (const auto& cam : board.cameras) {
      if (cam.backend == "libcamera" && cam.identity == id) {
        std::printf("  board camera '%s' of %s\n", cam.name.c_str(), board.name.c_str());
      }
    }
  }
  for (const auto& cam : board.cameras) {
    const bool first = cam.identity.starts_with("libcamera:");  // no id: the first camera libcamera lists
    if (cam.backend != "libcamera") continue;
    if (first) {
      std::printf("board camera '%s' of %s: %s\n", cam.name.c_str(), board.name.c_str(),
                  ids->empty() ? "not connected (no libcamera camera)" : ("the first, " + ids->front()).c_str());
    } else if (std::find(ids->begin(), ids->end(), cam.identity) == ids->end()) {
      std::printf("board camera '%s' of %s: not connected (%s)\n", cam.name.c_str(), board.name.c_str(),
                  cam.identity.c_str());
    }
  }
  return 0;
}

int run(const Options& options) {
  namespace v4l2 = hal::v4l2;
  std::vector<std::string> nodes;
  if (options.libcamera && !options.camera.empty()) {
    std::fprintf(stderr, "fovea devices: --camera names a V4L2 node; with --libcamera every camera is listed\n");
    return 2;
  }
  if (!options.camera.empty()) {
    auto node = v4l2::resolveNode(options.camera);
    if (!node) {
      printError("devices", node.error());
      return 2;
    }
    nodes.push_back(*node);
  } else {
    nodes = v4l2::listCaptureNodes();
  }
  Board board;
  if (!options.board.empty()) {
    auto loaded = loadBoardOrBuiltin(options.board);
    if (!loaded) {
      printError("devices", loaded.error());
      return 2;
    }
    board = std::move(*loaded);
  }
  if (options.libcamera) return listLibcamera(board);
  if (nodes.empty()) {
    std::printf("no V4L2 capture devices (/dev/video*)\n");
  }
  int failures = 0;
  for (const auto& node : nodes) {
    auto fd = v4l2::openNode(node);
    if (!fd) {
      printError("devices", fd.error());
      ++failures;
      continue;
    }
    auto info = v4l2::queryDevice(*fd, node);
    ::close(*fd);
    if (!info) {
      printError("devices", info.error());
      ++failures;
      continue;
    }
    if (options.no_controls) info->controls.clear();
    if (options.brief) {
      std::printf("%s  %s  port %s  by-path %s  formats: %s\n", node.c_str(), info->identity.model.c_str(),
                  info->identity.port.c_str(), info->identity.by_path.empty() ? "-" : info->identity.by_path.c_str(),
                  v4l2::supportedModesSummary(*info).c_str());
    } else {
      v4l2::printDeviceInfo(stdout, *info);
    }
    for (const auto& cam : board.cameras) {
      if (cam.backend != "v4l2") continue;
      auto resolved = v4l2::resolveNode(cam.identity);
      if (resolved && *resolved == node) {
        std::printf("  board camera '%s' of %s (identity %s)\n", cam.name.c_str(), board.name.c_str(),
                    cam.identity.c_str());
      }
    }
  }
  for (const auto& cam : board.cameras) {
    if (cam.backend == "v4l2" && !v4l2::resolveNode(cam.identity)) {
      std::printf("board camera '%s' of %s: not connected (%s)\n", cam.name.c_str(), board.name.c_str(),
                  cam.identity.c_str());
    }
  }
  return failures == 0 ? 0 : 1;
}

Command addDevicesCommand(CLI::App& app) {
  auto options = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand(
      "devices", "List V4L2 cameras: identity (port, by-path, model), formats, sizes, frame rates, controls; "
                 "or libcamera's cameras by id");
  sub->add_option("--camera", options->camera, "only this camera: /dev/videoN, a /dev/v4l/by-path or by-id name");
  sub->add_option("--board", options->board, "board file or built-in board: say which board camera each node is");
  sub->add_flag("--brief", options->brief, "one line per camera");
  sub->add_flag("--no-controls", options->no_controls, "leave out the control list");
  sub->add_flag("--libcamera", options->libcamera, "list libcamera's cameras (CSI sensors) by id instead");
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"devices", &addDevicesCommand};

}  // namespace cmd_devices
}  // namespace fovea::fw::cli
