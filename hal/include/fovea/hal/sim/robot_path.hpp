// Robot paths for the simulator: the presets (drive-by, orbit, static-grid, spin), path files, and sampling.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/hal/sim/scene.hpp"

namespace fovea::hal::sim {

/// A planar robot pose at a time: WPILib field frame, heading about +Z (0 = facing +X, the red wall).
struct PathKey {
  double time_s = 0;
  double x_m = 0, y_m = 0;
  double heading_rad = 0;
};

/// A timed robot path. Sampling interpolates with a Catmull-Rom spline through the keys (x, y and the unwrapped
/// heading), so velocity is continuous and motion blur has a well-defined direction; before the first and after
/// the last key the pose holds.
struct RobotPath {
  std::string name;
  std::vector<PathKey> keys;  ///< strictly increasing time_s
  /// The path ends where it started (the orbit, the spin): N frames over it are spread over N steps of the
  /// loop, so that the last is not the first again (a zero-baseline duplicate).
  bool loop = false;

  [[nodiscard]] double startS() const { return keys.empty() ? 0 : keys.front().time_s; }
  [[nodiscard]] double endS() const { return keys.empty() ? 0 : keys.back().time_s; }
  /// The robot at time `time_s`, on the floor (z = 0).
  [[nodiscard]] geo::Pose3d sample(double time_s) const;
};

/// Names of the presets, for --help.
[[nodiscard]] std::vector<std::string_view> pathPresetNames();

/// A preset lasting `duration_s` (a loop's `duration_s` is once around):
///  - "drive-by": past the blue stage tags (15, 16), the wing notes, then turning to the blue speaker (7, 8);
///  - "orbit": a circle of 1.6 m radius around (3.0, 5.0), facing its centre (textured carpet, notes, walls);
///  - "static-grid": standing at (5.5, 2.4) facing +X, swaying +-8 degrees, with a grid of notes ahead;
///  - "spin": turning once in place at (3.6, 4.8);
///  - "note-grid": the static grid's stance and sway with notes spread so no two touch in the image.
[[nodiscard]] Expected<RobotPath> presetPath(std::string_view name, double duration_s);

/// The notes a preset puts on the carpet (field frame). static-grid: rows every 0.5 m from 0.5 m to 5 m ahead of
/// the robot, up to three per row 0.7 m apart (odd rows shifted 0.35 m), those within +-28 degrees of the
/// heading; note-grid: rows every 0.5 m from 0.5 m to 5 m, notes 2.1 m apart (each row shifted 0.7 m more)
/// within +-30 degrees; the others: the published starting notes plus two more near the drive-by.
[[nodiscard]] std::vector<SceneNote> presetNotes(std::string_view name);

/// Parses a path file: one key per line, "time_s,x_m,y_m,heading_rad" (commas or spaces), an optional header
/// line starting with a letter, '#' comments. Errors name "<origin>:<line>".
[[nodiscard]] Expected<RobotPath> parsePathFile(std::string_view text, std::string_view origin);
[[nodiscard]] Expected<RobotPath> readPathFile(const std::string& path);

}  // namespace fovea::hal::sim
