// Board definitions: which cameras a board has, how they are mounted, what runs on each. Loaded from JSON data.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/fw/nt4/topic_sets.hpp"
#include "fovea/hal/json.hpp"

namespace fovea::fw {

/// Where a camera sits on the robot: position in the WPILib robot frame (X forward, Y left, Z up) in metres and
/// orientation as WPILib roll, pitch, yaw in degrees (a camera tilted up has a negative pitch).
struct CameraMount {
  double x_m = 0, y_m = 0, z_m = 0;
  double roll_deg = 0, pitch_deg = 0, yaw_deg = 0;
};

struct BoardCamera {
  std::string name;      ///< the board's name for it, used in topics and logs
  std::string backend;   ///< "sim", "replay", "v4l2", "libcamera"
  std::string identity;  ///< physical identity: a /dev/v4l/by-path name, a libcamera id, "sim:<name>"
  int width_px = 0;
  int height_px = 0;
  double fps = 0;
  double hfov_deg = 0;      ///< horizontal field of view for an uncalibrated camera (0: use `calibration`)
  std::string calibration;  ///< calibration file, relative to the board file (empty: derive from hfov_deg)
  CameraMount mount;
  std::vector<std::string> pipelines;  ///< "tags", "note", "sfm"
  // Capture settings of real cameras (v4l2, libcamera); ignored by sim and replay.
  std::string pixel_format = "MJPG";  ///< fourcc name (MJPG, YUYV, GREY, NV12, ...)
  int buffers = 4;                    ///< driver buffers: one filling, one processing, two spare
  std::vector<std::pair<std::string, long long>> controls;  ///< applied in order after the format is set
  std::string source;  ///< replay: the recording or image folder to play (relative to the board file)
  /// Pipeline options, `"options": {"tags.roi": true, "note.hsv_low": [3, 90, 111]}`: (pipeline, key, value as
  /// text) in file order, applied on top of the pipeline's defaults (and before `--set`). docs/BOARDS.md.
  struct PipelineOption {
    std::string pipeline, key, value;
  };
  std::vector<PipelineOption> options;
  /// The options of one pipeline as PipelineSetup wants them (key, value).
  [[nodiscard]] std::vector<std::pair<std::string, std::string>> optionsFor(std::string_view pipeline) const;
  nt4::TopicSets nt4;  ///< which NT4 topic sets this camera publishes (`"nt4": {"sets": [...]}`; default fovea's)
};

/// Where results go over NetworkTables 4 (board `"nt4"` object; absent: the daemon publishes nothing).
struct BoardNt4 {
  bool enabled = false;
  std::string server;           ///< roboRIO address; from `"team"` it is 10.TE.AM.2
  int port = 5810;              ///< NT4's unsecure WebSocket port
  std::string client_name;      ///< resource /nt/<client_name>; default "fovea-<board name>" (set with or without "nt4")
  bool offer_v41 = true;        ///< false: offer NT 4.0 only
};

struct Board {
  std::string name;
  std::string description;
  std::string arch;    ///< "any", "arm64", "armhf"
  std::string layout;  ///< field layout file, or "builtin:<name>"
  std::string origin;  ///< where it was read from (a path, or "builtin:<name>")
  std::vector<BoardCamera> cameras;
  BoardNt4 nt4;
  /// Tag observations of different cameras whose capture times lie within this window are solved together
  /// into one robot pose (the daemon's multi-camera fusion); 0 turns fusion off.
  double tag_fusion_window_ms = 10;
};

/// Parses and validates a board document; errors name `origin` and the JSON path of the fault.
[[nodiscard]] Expected<Board> parseBoard(const hal::json::Json& document, std::string_view origin);

/// A path from a board file (calibration, layout, replay source) resolved against the board file's folder.
/// Absolute paths, "builtin:" names and paths of built-in boards (relative to the working directory) stay as they are.
[[nodiscard]] std::string resolveBoardPath(const Board& board, const std::string& path);

/// The libcamera pixel format a libcamera camera's entry asks for (docs/BOARDS.md): the board's fourcc names
/// GREY, YUYV, NV12, YU12 and BGR3 map to libcamera's R8, YUYV, NV12, YUV420 and RGB888; the default (MJPG) picks
/// RGB888 where the note pipeline runs (it needs colour), else YUV420 (tags and SfM read its Y plane in place).
/// nullopt for any other name, or a format without colour on a camera that runs the note pipeline.
[[nodiscard]] std::optional<std::string> libcameraPixelFormat(const BoardCamera& camera);
/// The controls libcamera cameras take from a board: ExposureTime (us) and AnalogueGain.
[[nodiscard]] bool isLibcameraControl(std::string_view name);

/// Reads a board file.
[[nodiscard]] Expected<Board> loadBoard(const std::string& path);

/// A board compiled into the binary ("host-sim"), so fovea runs without any files.
[[nodiscard]] Expected<Board> builtinBoard(std::string_view name);

/// Names of the boards compiled into the binary.
[[nodiscard]] std::vector<std::string_view> builtinBoardNames();

/// A board named as the commands take it: a path (one with a '/' or ending in .json) is read, any other name is
/// a built-in board.
[[nodiscard]] Expected<Board> loadBoardOrBuiltin(const std::string& spec);

/// The commands' `--nt4 HOST[:PORT]|off`: points the board's NT4 client at HOST (PORT, else the board's port) or
/// switches it off; an empty spec keeps the board's. kBadInput names a bad port or an empty host.
[[nodiscard]] Status applyNt4Override(Board& board, const std::string& spec);

}  // namespace fovea::fw
