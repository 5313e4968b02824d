// `fovea sfm-tracks`: the incremental mapper on a file of 2D feature tracks, no feature front-end (docs/SFM.md).
#include <cstdio>
#include <memory>
#include <string>

#include "cli/commands.hpp"
#include "sfm/tracks_sfm.hpp"

namespace fovea::fw::cli {
namespace cmd_sfm_tracks {  // named after the file, not anonymous (commands.hpp)

struct TracksCliOptions {
  sfm::TracksSfmOptions run;
  std::string tracks, out, image_size, principal_point;
  double focal_px = 0;
};

// "A<sep>B" as two numbers, nothing else on the line.
bool parseTwo(const std::string& text, char sep, double& a, double& b) {
  char tail = 0;
  const std::string format = std::string("%lf") + sep + "%lf%c";
  return std::sscanf(text.c_str(), format.c_str(), &a, &b, &tail) == 2;
}

int runTracks(TracksCliOptions& o) {
  o.run.tracks = o.tracks;
  o.run.out = o.out;
  if (o.focal_px != 0) o.run.focal_px = o.focal_px;
  if (!o.image_size.empty()) {
    double w = 0, h = 0;
    if (!parseTwo(o.image_size, 'x', w, h) || !(w >= 1 && h >= 1) || w != static_cast<int>(w) || h != static_cast<int>(h)) {
      printError("sfm-tracks", makeError(Errc::kInvalidConfig, "--image-size must be WxH in whole pixels", "%s", o.image_size.c_str()));
      return 2;
    }
    o.run.width_px = static_cast<int>(w);
    o.run.height_px = static_cast<int>(h);
  }
  if (!o.principal_point.empty()) {
    double cx = 0, cy = 0;
    if (!parseTwo(o.principal_point, ',', cx, cy)) {
      printError("sfm-tracks", makeError(Errc::kInvalidConfig, "--principal-point must be CX,CY in pixels", "%s", o.principal_point.c_str()));
      return 2;
    }
    o.run.principal_point_px = Eigen::Vector2d(cx, cy);
  }
  auto result = sfm::runTracksSfm(o.run);
  if (!result) {
    printError("sfm-tracks", result.error());
    return 1;
  }
  std::fprintf(stdout, "fovea sfm-tracks: %d tracks over %d frames, intrinsics from %s; wrote %s (cameras.txt, images.txt, points3D.txt, points.ply, trajectory.tum)\n",
               result->tracks, result->frames, result->intrinsics_source.c_str(), o.out.c_str());
  sfm::printTracksSummary(*result, stdout);
  return 0;
}

Command addSfmTracksCommand(CLI::App& app) {
  auto o = std::make_shared<TracksCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "sfm-tracks", "Incremental SfM on given 2D feature tracks (OpenCV SfM samples' format): the geometry back-end alone (docs/SFM.md)");
  sub->add_option("tracks", o->tracks, "tracks file: one line per track, 'x y' per frame, '-1 -1' where unseen")->required();
  sub->add_option("--out", o->out, "output folder: cameras.txt, images.txt, points3D.txt, points.ply, trajectory.tum")
      ->required();
  auto* cal = sub->add_option("--calibration", o->run.calibration, "intrinsics file (its size is the image size)");
  auto* focal = sub->add_option("--focal-px", o->focal_px, "focal length in pixels");
  cal->excludes(focal);
  sub->add_option("--principal-point", o->principal_point, "CX,CY in pixels with --focal-px (default: the image centre)")
      ->excludes(cal);
  sub->add_option("--image-size", o->image_size, "WxH with --focal-px (default: twice the principal point)")->excludes(cal);
  sub->add_option("--overlap", o->run.overlap, "pair frames at most N apart, and every N-th frame with every other N-th (0: every pair); pairs share 8+ tracks")
      ->capture_default_str();
  sub->add_flag("--verbose", o->run.verbose, "registrations and bundle adjustments");
  return {sub, [o] { return runTracks(*o); }};
}

const Registration kSfmTracksRegistration{"sfm-tracks", &addSfmTracksCommand};

}  // namespace cmd_sfm_tracks

}  // namespace fovea::fw::cli
