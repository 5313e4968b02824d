// Board file parsing and validation: every rejected value is reported with its file and JSON path.
#include "fovea/fw/board.hpp"

#include <algorithm>
#include <array>
#include <cstdlib>
#include <filesystem>
#include <set>

#include "embedded_boards.hpp"

namespace fovea::fw {
namespace {

using hal::json::Where;

constexpr std::array kBackends = {"sim", "replay", "v4l2", "libcamera"};
constexpr std::array kPipelines = {"tags", "note", "sfm"};

template <class List>
bool oneOf(const List& list, const std::string& value) {
  return std::any_of(list.begin(), list.end(), [&](const char* s) { return value == s; });
}

Expected<CameraMount> parseMount(const Where& where) {
  CameraMount m;
  auto x = where.number("x_m");
  auto y = where.number("y_m");
  auto z = where.number("z_m");
  auto roll = where.numberOr("roll_deg", 0);
  auto pitch = where.numberOr("pitch_deg", 0);
  auto yaw = where.numberOr("yaw_deg", 0);
  for (const auto* v : {&x, &y, &z, &roll, &pitch, &yaw}) {
    if (!*v) return std::unexpected(v->error());
  }
  m = {*x, *y, *z, *roll, *pitch, *yaw};
  if (std::abs(m.pitch_deg) > 90) return std::unexpected(where.errorAt("pitch_deg", "pitch must be within +-90 deg"));
  return m;
}

Expected<BoardCamera> parseCamera(const Where& where) {
  BoardCamera cam;
  auto name = where.string("name");
  if (!name) return std::unexpected(name.error());
  if (name->empty()) return std::unexpected(where.errorAt("name", "camera name must not be empty"));
  cam.name = *name;

  auto backend = where.string("backend");
  if (!backend) return std::unexpected(backend.error());
  if (!oneOf(kBackends, *backend)) {
    return std::unexpected(where.errorAt("backend", "unknown backend (sim, replay, v4l2, libcamera)"));
  }
  cam.backend = *backend;

  auto identity = where.stringOr("identity", "");
  auto width = where.integer("width_px");
  auto height = where.integer("height_px");
  auto fps = where.number("fps");
  auto hfov = where.numberOr("hfov_deg", 0);
  auto calibration = where.stringOr("calibration", "");
  if (!identity) return std::unexpected(identity.error());
  if (!width) return std::unexpected(width.error());
  if (!height) return std::unexpected(height.error());
  if (!fps) return std::unexpected(fps.error());
  if (!hfov) return std::unexpected(hfov.error());
  if (!calibration) return std::unexpected(calibration.error());
  if (*width <= 0 || *width > 16384) return std::unexpected(where.errorAt("width_px", "width must be 1..16384"));
  if (*height <= 0 || *height > 16384) return std::unexpected(where.errorAt("height_px", "height must be 1..16384"));
  if (*fps <= 0 || *fps > 1000) return std::unexpected(where.errorAt("fps", "fps must be in (0, 1000]"));
  if (*hfov < 0 || *hfov >= 180) return std::unexpected(where.errorAt("hfov_deg", "hfov_deg must be in [0, 180)"));
  if (*hfov == 0 && calibration->empty()) {
    return std::unexpected(where.error("a camera needs either hfov_deg or a calibration file"));
  }
  cam.identity = identity->empty() ? cam.backend + ":" + cam.name : *identity;
  cam.width_px = static_cast<int>(*width);
  cam.height_px = static_cast<int>(*height);
  cam.fps = *fps;
  cam.hfov_deg = *hfov;
  cam.calibration = *calibration;

  auto mount = where.object("mount");
  if (!mount) return std::unexpected(mount.error());
  auto parsed_mount = parseMount(*mount);
  if (!parsed_mount) return std::unexpected(parsed_mount.error());
  cam.mount = *parsed_mount;

  auto pixel_format = where.stringOr("pixel_format", "MJPG");
  auto buffers = where.integerOr("buffers", 4);
  auto source = where.stringOr("source", "");
  if (!pixel_format) return std::unexpected(pixel_format.error());
  if (!buffers) return std::unexpected(buffers.error());
  if (!source) return std::unexpected(source.error());
  if (pixel_format->empty() || pixel_format->size() > 4) {
    return std::unexpected(where.errorAt("pixel_format", "pixel_format must be a fourcc name (MJPG, YUYV, GREY, ...)"));
  }
  if (*buffers < 2 || *buffers > 16) return std::unexpected(where.errorAt("buffers", "buffers must be 2..16"));
  if (cam.backend == "replay" && source->empty()) {
    return std::unexpected(where.error("a replay camera needs a source (recording or image folder)"));
  }
  cam.pixel_format = *pixel_format;
  cam.buffers = static_cast<int>(*buffers);
  cam.source = *source;
  if (where.has("controls")) {
    auto controls = where.object("controls");
    if (!controls) return std::unexpected(controls.error());
    for (const auto& [key, value] : controls->node().items()) {
      if (!value.is_number_integer()) return std::unexpected(controls->errorAt(key, "control values are integers"));
      cam.controls.emplace_back(key, value.get<long long>());
    }
  }

  auto pipelines = where.array("pipelines");
  if (!pipelines) return std::unexpected(pipelines.error());
  for (std::size_t i = 0; i < pipelines->node().size(); ++i) {
    const Where p = pipelines->element(i);
    if (!p.node().is_string() || !oneOf(kPipelines, p.node().get<std::string>())) {
      return std::unexpected(p.error("unknown pipeline (tags, note, sfm)"));
    }
    cam.pipelines.push_back(p.node().get<std::string>());
  }
  if (where.has("options")) {
    auto options = where.object("options");
    if (!options) return std::unexpected(options.error());
    for (const auto& [name, value] : options->node().items()) {
      const auto dot = name.find('.');
      const std::string pipeline = dot == std::string::npos ? "" : name.substr(0, dot);
      if (dot == std::string::npos || dot + 1 == name.size() ||
          std::find(cam.pipelines.begin(), cam.pipelines.end(), pipeline) == cam.pipelines.end()) {
        return std::unexpected(options->errorAt(name, "an option is <pipeline>.<key> for a pipeline this camera runs"));
      }
      const std::string key = name.substr(dot + 1);
      if (value.is_string()) {
        cam.options.push_back({pipeline, key, value.get<std::string>()});
      } else if (value.is_boolean() || value.is_number()) {
        cam.options.push_back({pipeline, key, value.dump()});
      } else if (value.is_array() && !value.empty() &&
                 std::all_of(value.begin(), value.end(), [](const auto& v) { return v.is_number(); })) {
        std::string text;  // [3, 90, 111] -> "3,90,111"
        for (const auto& v : value) text += (text.empty() ? "" : ",") + v.dump();
        cam.options.push_back({pipeline, key, text});
      } else if (value.is_array() && !value.empty() &&
                 std::all_of(value.begin(), value.end(), [](const auto& v) { return v.is_string(); })) {
        // A repeated option, in order: "note.exclude_rect": ["0,640,1280,80", "0,0,100,100"].
        for (const auto& v : value) cam.options.push_back({pipeline, key, v.get<std::string>()});
      } else {
        return std::unexpected(options->errorAt(
            name, "option values are strings, numbers, booleans, arrays of numbers or arrays of strings"));
      }
    }
  }
  if (cam.backend == "libcamera") {
    if (!libcameraPixelFormat(cam)) {
      return std::unexpected(where.errorAt(
          "pixel_format", "libcamera cameras take GREY, YUYV, NV12, YU12 or BGR3; BGR3 (or none) with the note pipeline"));
    }
    for (const auto& [key, value] : cam.controls) {
      if (!isLibcameraControl(key)) {
        return std::unexpected(where.object("controls")->errorAt(
            key, "libcamera cameras take the controls ExposureTime (us) and AnalogueGain"));
      }
    }
  }
  auto sets = nt4::parseTopicSets(where);
  if (!sets) return std::unexpected(sets.error());
  cam.nt4 = std::move(*sets);
  return cam;
}

// `"nt4": {"team": 639 | "server": "10.6.39.2", "port": 5810, "client_name": "...", "protocol": "4.1" | "4.0"}`.
Expected<BoardNt4> parseNt4(const Where& root, const std::string& board_name) {
  BoardNt4 nt4;
  nt4.client_name = "fovea-" + board_name;  // also for `fovea run --nt4` on a board without "nt4"
  if (!root.has("nt4")) return nt4;
  auto where = root.object("nt4");
  if (!where) return std::unexpected(where.error());
  auto enabled = where->booleanOr("enabled", true);
  auto server = where->stringOr("server", "");
  auto team = where->integerOr("team", 0);
  auto port = where->integerOr("port", 5810);
  auto client_name = where->stringOr("client_name", nt4.client_name);
  auto protocol = where->stringOr("protocol", "4.1");
  if (!enabled) return std::unexpected(enabled.error());
  if (!server) return std::unexpected(server.error());
  if (!team) return std::unexpected(team.error());
  if (!port) return std::unexpected(port.error());
  if (!client_name) return std::unexpected(client_name.error());
  if (!protocol) return std::unexpected(protocol.error());
  if (*team < 0 || *team > 25599) return std::unexpected(where->errorAt("team", "team must be 1..25599"));
  if (!server->empty() && *team != 0) {
    return std::unexpected(where->error("give either server or team, not both"));
  }
  if (server->empty() && *team == 0 && *enabled) {
    return std::unexpected(where->error("nt4 needs a server address or a team number"));
  }
  if (*port <= 0 || *port > 65535) return std::unexpected(where->errorAt("port", "port must be 1..65535"));
  if (client_name->empty() || client_name->find('@') != std::string::npos) {
    return std::unexpected(where->errorAt("client_name", "client_name must be non-empty and without '@'"));
  }
  if (*protocol != "4.1" && *protocol != "4.0") return std::unexpected(where->errorAt("protocol", "protocol must be 4.1 or 4.0"));
  nt4.enabled = *enabled;
  // FRC's static addressing: team 639 -> 10.6.39.2, team 25 -> 10.0.25.2, team 12345 -> 10.123.45.2.
  nt4.server = *team != 0 ? "10." + std::to_string(*team / 100) + "." + std::to_string(*team % 100) + ".2" : *server;
  nt4.port = static_cast<int>(*port);
  nt4.client_name = *client_name;
  nt4.offer_v41 = *protocol == "4.1";
  return nt4;
}

}  // namespace

std::optional<std::string> libcameraPixelFormat(const BoardCamera& camera) {
  const bool colour = std::find(camera.pipelines.begin(), camera.pipelines.end(), "note") != camera.pipelines.end();
  if (camera.pixel_format == "MJPG") return colour ? "RGB888" : "YUV420";  // the default: no CSI pipeline gives MJPG
  if (camera.pixel_format == "BGR3") return "RGB888";  // DRM's RGB888 is B, G, R in memory
  if (colour) return std::nullopt;
  static constexpr std::pair<const char*, const char*> kNames[] = {
      {"GREY", "R8"}, {"YUYV", "YUYV"}, {"NV12", "NV12"}, {"YU12", "YUV420"}};
  for (const auto& [fourcc, name] : kNames) {
    if (camera.pixel_format == fourcc) return name;
  }
  return std::nullopt;
}

bool isLibcameraControl(std::string_view name) { return name == "ExposureTime" || name == "AnalogueGain"; }

Expected<Board> parseBoard(const hal::json::Json& document, std::string_view origin) {
  const Where root(origin, document);
  if (!document.is_object()) return std::unexpected(root.error("a board file must be a JSON object"));
  Board board;
  board.origin = std::string(origin);
  auto name = root.string("name");
  auto description = root.stringOr("description", "");
  auto arch = root.stringOr("arch", "any");
  auto layout = root.stringOr("layout", "builtin:2024-crescendo");
  if (!name) return std::unexpected(name.error());
  if (!description) return std::unexpected(description.error());
  if (!arch) return std::unexpected(arch.error());
  if (!layout) return std::unexpected(layout.error());
  if (*arch != "any" && *arch != "arm64" && *arch != "armhf") {
    return std::unexpected(root.errorAt("arch", "arch must be any, arm64 or armhf"));
  }
  board.name = *name;
  board.description = *description;
  board.arch = *arch;
  board.layout = *layout;

  auto cameras = root.array("cameras");
  if (!cameras) return std::unexpected(cameras.error());
  if (cameras->node().empty()) return std::unexpected(cameras->error("a board needs at least one camera"));
  std::set<std::string> names;
  for (std::size_t i = 0; i < cameras->node().size(); ++i) {
    auto cam = parseCamera(cameras->element(i));
    if (!cam) return std::unexpected(cam.error());
    if (!names.insert(cam->name).second) {
      return std::unexpected(cameras->element(i).errorAt("name", "duplicate camera name"));
    }
    board.cameras.push_back(std::move(*cam));
  }
  auto nt4 = parseNt4(root, board.name);
  if (!nt4) return std::unexpected(nt4.error());
  board.nt4 = std::move(*nt4);
  auto window = root.numberOr("tag_fusion_window_ms", 10);
  if (!window) return std::unexpected(window.error());
  if (!(*window >= 0 && *window <= 1000)) {
    return std::unexpected(root.errorAt("tag_fusion_window_ms", "must be 0 (off) to 1000 ms"));
  }
  board.tag_fusion_window_ms = *window;
  return board;
}

std::vector<std::pair<std::string, std::string>> BoardCamera::optionsFor(std::string_view pipeline) const {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& o : options) {
    if (o.pipeline == pipeline) out.emplace_back(o.key, o.value);
  }
  return out;
}

std::string resolveBoardPath(const Board& board, const std::string& path) {
  if (path.empty() || path.starts_with("builtin:") || std::filesystem::path(path).is_absolute()) return path;
  if (board.origin.starts_with("builtin:")) return path;
  return (std::filesystem::path(board.origin).parent_path() / path).string();
}

Expected<Board> loadBoard(const std::string& path) {
  auto document = hal::json::readFile(path);
  if (!document) return std::unexpected(document.error());
  return parseBoard(*document, path);
}

Expected<Board> builtinBoard(std::string_view name) {
  for (const auto& embedded : embeddedBoards()) {
    if (embedded.name == name) {
      const std::string origin = "builtin:" + std::string(name);
      auto document = hal::json::parse(embedded.json, origin);
      if (!document) return std::unexpected(document.error());
      return parseBoard(*document, origin);
    }
  }
  return std::unexpected(makeError(Errc::kNotFound, "no such built-in board", "%.*s", static_cast<int>(name.size()),
                                   name.data()));
}

std::vector<std::string_view> builtinBoardNames() {
  std::vector<std::string_view> names;
  for (const auto& embedded : embeddedBoards()) names.push_back(embedded.name);
  return names;
}

Expected<Board> loadBoardOrBuiltin(const std::string& spec) {
  const bool is_file = spec.find('/') != std::string::npos || spec.ends_with(".json");
  return is_file ? loadBoard(spec) : builtinBoard(spec);
}

Status applyNt4Override(Board& board, const std::string& spec) {
  if (spec.empty()) return {};
  if (spec == "off") {
    board.nt4.enabled = false;
    return {};
  }
  std::string host = spec;
  int port = board.nt4.port;
  if (const auto colon = spec.rfind(':'); colon != std::string::npos) {
    host = spec.substr(0, colon);
    const std::string digits = spec.substr(colon + 1);
    char* end = nullptr;
    const long value = std::strtol(digits.c_str(), &end, 10);
    if (digits.empty() || *end != '\0' || value <= 0 || value > 65535) {
      return std::unexpected(
          makeError(Errc::kBadInput, "--nt4: bad port (expected HOST[:PORT], PORT 1..65535)", "'%s'", spec.c_str()));
    }
    port = static_cast<int>(value);
  }
  if (host.empty()) {
    return std::unexpected(
        makeError(Errc::kBadInput, "--nt4: empty host (expected HOST[:PORT] or off)", "'%s'", spec.c_str()));
  }
  board.nt4.enabled = true;
  board.nt4.server = host;
  board.nt4.port = port;
  return {};
}

}  // namespace fovea::fw
