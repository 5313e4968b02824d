// The replay frame loop behind `fovea replay`: a replay camera, the requested pipelines, one results.jsonl line
// per frame (docs/RESULTS.md).
#pragma once

#include <array>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::fw {

/// What to replay and how: the source, the overrides of the command line, faults and range.
struct ReplayRequest {
  std::string source;                   ///< recording, image folder or video
  std::string camera_file;              ///< --camera: a camera.json replacing the recording's
  std::string calibration_file;         ///< --calibration: fovea, PhotonVision or OpenCV calibration
  std::string board = "host-sim";       ///< board file or built-in name (layout, pipelines, mount by camera name)
  std::vector<std::string> pipelines;   ///< empty: the board camera's, else "tags,note"
  std::string out;                      ///< results.jsonl ("" : none, "-": stdout)
  std::string layout;                   ///< --layout (file or builtin:<name>); "": the board's
  std::string tag_family;               ///< --tag-family
  double tag_size_m = 0;                ///< --tag-size-m (0: the layout's)
  std::optional<std::array<double, 6>> mount;  ///< --mount x,y,z (m), roll,pitch,yaw (deg)
  std::vector<std::string> sets;        ///< --set pipeline.key=value, in order
  std::vector<std::string> faults;      ///< --fault specs (docs/RECORDING.md)
  bool realtime = false;
  bool loop = false;
  int start_index = 0;
  int stop_index = -1;
  std::int64_t max_frames = -1;         ///< stop after this many frames handed out (-1: all)
  std::string sfm_out;                  ///< --sfm-out DIR: the sfm pipeline's model, cloud and trajectory
  bool gray = false;                    ///< hand out gray frames instead of the camera.json format
  bool robot_yaw = true;                ///< hand frames.csv's robot_yaw_deg to the pipelines (as NT4's gyro yaw)
  /// After each frame: frames done and the frames the run will play (0 when unknown: a video, or --loop without
  /// --max-frames), for `fovea replay`'s progress line. Empty: nothing.
  std::function<void(std::int64_t done, std::int64_t total)> progress;
};

/// What a replay did.
struct ReplaySummary {
  std::int64_t frames = 0;
  std::int64_t skipped = 0;
  double wall_s = 0;
  double fps = 0;
  std::int64_t latency_median_us = 0, latency_p99_us = 0, latency_max_us = 0;
  std::vector<std::string> pipelines;        ///< built
  std::vector<std::string> missing;          ///< requested, not in this build
  std::vector<std::pair<std::string, std::int64_t>> pipeline_errors;  ///< frames a pipeline failed on
  std::uint64_t driver_drops = 0, corrupt_frames = 0, disconnects = 0, reconnects = 0, duplicate_timestamps = 0;
};

/// The key a pipeline's result is stored under in results.jsonl ("note" -> "notes"; others: their name).
[[nodiscard]] std::string resultKey(std::string_view pipeline);

/// Runs the replay. Warnings and notes (missing pipelines, identity mounting) go to `log`. Errors: the source,
/// the board, an override that does not parse, a calibration for another size, the results file.
[[nodiscard]] Expected<ReplaySummary> runReplay(const ReplayRequest& request, std::FILE* log);

}  // namespace fovea::fw
