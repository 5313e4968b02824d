// `fovea replay`: runs the frame loop over a recording, image folder or video and writes results.jsonl.
#include <array>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "cli/commands.hpp"
#include "fovea/fw/progress.hpp"
#include "replay/replay_loop.hpp"

namespace fovea::fw::cli {
namespace cmd_replay {  // named after the file, not anonymous (commands.hpp)

struct Options {
  ReplayRequest request;
  std::string pipelines;
  std::string mount;
  bool no_robot_yaw = false;
  bool no_progress = false;
};

std::vector<std::string> splitComma(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

int run(Options& options) {
  ReplayRequest& request = options.request;
  request.pipelines = splitComma(options.pipelines);
  request.robot_yaw = !options.no_robot_yaw;
  if (!options.mount.empty()) {
    const auto parts = splitComma(options.mount);
    std::array<double, 6> m{};
    bool ok = parts.size() == 6;
    for (std::size_t i = 0; ok && i < 6; ++i) {
      char* end = nullptr;
      m[i] = std::strtod(parts[i].c_str(), &end);
      ok = end == parts[i].c_str() + parts[i].size() && std::isfinite(m[i]);
    }
    if (!ok) {
      printError("replay", makeError(Errc::kInvalidArgument, "--mount: expected x,y,z,roll,pitch,yaw (m, deg)", "'%s'",
                                     options.mount.c_str()));
      return 2;
    }
    request.mount = m;
  }
  std::optional<ProgressLine> progress;
  if (!options.no_progress) {
    progress.emplace("fovea replay");
    request.progress = [&progress](std::int64_t done, std::int64_t total) { progress->update("frames", done, total); };
  }
  auto summary = runReplay(request, stderr);
  if (progress) progress->finish();
  if (!summary) {
    printError("replay", summary.error());
    return 2;
  }
  std::string built;
  for (const auto& p : summary->pipelines) built += (built.empty() ? "" : ",") + p;
  std::fprintf(stderr,
               "fovea replay: %lld frames (%lld skipped) in %.2f s, %.1f fps, latency median %lld us p99 %lld us; "
               "pipelines: %s",
               static_cast<long long>(summary->frames), static_cast<long long>(summary->skipped), summary->wall_s,
               summary->fps, static_cast<long long>(summary->latency_median_us),
               static_cast<long long>(summary->latency_p99_us), built.empty() ? "none" : built.c_str());
  if (!summary->missing.empty()) {
    std::string missing;
    for (const auto& p : summary->missing) missing += (missing.empty() ? "" : ",") + p;
    std::fprintf(stderr, "; not in this build: %s", missing.c_str());
  }
  std::fprintf(stderr, "\n");
  if (summary->driver_drops + summary->corrupt_frames + summary->disconnects + summary->duplicate_timestamps > 0) {
    std::fprintf(stderr,
                 "fovea replay: camera: %llu dropped, %llu corrupt, %llu disconnects, %llu reconnects, %llu duplicate "
                 "timestamps\n",
                 static_cast<unsigned long long>(summary->driver_drops),
                 static_cast<unsigned long long>(summary->corrupt_frames),
                 static_cast<unsigned long long>(summary->disconnects), static_cast<unsigned long long>(summary->reconnects),
                 static_cast<unsigned long long>(summary->duplicate_timestamps));
  }
  for (const auto& [name, count] : summary->pipeline_errors) {
    if (count > 0) std::fprintf(stderr, "fovea replay: pipeline %s failed on %lld frames\n", name.c_str(), static_cast<long long>(count));
  }
  return 0;
}

Command addReplayCommand(CLI::App& app) {
  auto options = std::make_shared<Options>();
  ReplayRequest& r = options->request;
  CLI::App* sub = app.add_subcommand(
      "replay", "Run the frame loop and pipelines over a recording, image folder or video; write results.jsonl "
                "(docs/RESULTS.md)");
  sub->add_option("source", r.source, "recording directory, image folder or video file")->required();
  sub->add_option("--camera", r.camera_file, "camera.json to use instead of the recording's");
  sub->add_option("--calibration", r.calibration_file, "calibration file (fovea JSON, PhotonVision JSON, OpenCV YAML/XML)");
  sub->add_option("--board", r.board, "board file or built-in name: layout, pipelines and mounting defaults")
      ->capture_default_str();
  sub->add_option("--pipelines", options->pipelines,
                  "comma-separated pipelines (tags, note, sfm); default: the board camera's, else tags,note");
  sub->add_option("--out", r.out, "results.jsonl to write ('-' for stdout)");
  sub->add_option("--layout", r.layout, "field layout: WPILib JSON or builtin:<name> (default: the board's)");
  sub->add_option("--tag-family", r.tag_family, "tag family (36h11, 16h5, ...)");
  sub->add_option("--tag-size-m", r.tag_size_m, "tag size (outer black border), metres");
  sub->add_option("--mount", options->mount, "T_robot_camera as x,y,z,roll,pitch,yaw (m, deg; WPILib robot frame)");
  sub->add_option("--set", r.sets, "pipeline option pipeline.key=value (repeatable), e.g. note.hsv_low=3,90,111");
  sub->add_option("--fault", r.faults, "fault injection: drop:N, corrupt:N, duplicate-ts:N, disconnect:AT:MS (repeatable)");
  sub->add_flag("--realtime", r.realtime, "pace frames by their capture times (default: as fast as possible)");
  sub->add_flag("--loop", r.loop, "start again after the last frame");
  sub->add_option("--start", r.start_index, "first frame position to play")->capture_default_str();
  sub->add_option("--stop", r.stop_index, "one past the last frame position (-1: the end)")->capture_default_str();
  sub->add_option("--max-frames", r.max_frames, "stop after this many frames (-1: all)")->capture_default_str();
  sub->add_flag("--gray", r.gray, "hand out gray frames instead of colour");
  sub->add_flag("--no-progress", options->no_progress, kNoProgressHelp);
  sub->add_flag("--no-robot-yaw", options->no_robot_yaw,
                "ignore the gyro heading a recording's frames.csv holds (robot_yaw_deg; by default the pipelines get "
                "it, as the daemon's get NT4's)");
  sub->add_option("--sfm-out", r.sfm_out,
                  "with --pipelines sfm: write DIR/cameras.txt, images.txt, points3D.txt (COLMAP text), points.ply "
                  "and trajectory.tum of the streaming map (docs/SFM.md)");
  return {sub, [options] { return run(*options); }};
}

const Registration kRegistration{"replay", &addReplayCommand};

}  // namespace cmd_replay

}  // namespace fovea::fw::cli
