// `fovea sfm-tracks`: tracks file -> MapperInput -> IncrementalMapper -> COLMAP text model, PLY and TUM files.
#include "sfm/tracks_sfm.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <opencv2/core/utility.hpp>

#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/sfm_io.hpp"
#include "sfm/model_output.hpp"

namespace fovea::fw::sfm {
namespace {

Expected<geo::CameraIntrinsics> tracksIntrinsics(const TracksSfmOptions& o, std::string& source) {
  if (o.calibration.empty() == !o.focal_px.has_value()) {
    return fail(Errc::kInvalidConfig, o.calibration.empty() ? "no intrinsics: give --calibration FILE or --focal-px F"
                                                            : "give only one of --calibration and --focal-px");
  }
  if (!o.calibration.empty()) {
    auto cal = hal::loadCalibration(o.calibration);
    if (!cal) return std::unexpected(cal.error());
    source = "calibration " + o.calibration;
    return cal->intrinsics;
  }
  if (!(*o.focal_px > 0) || !std::isfinite(*o.focal_px)) return fail(Errc::kInvalidConfig, "--focal-px must be a positive number");
  geo::CameraIntrinsics k;
  k.fx = k.fy = *o.focal_px;
  k.width_px = o.width_px;
  k.height_px = o.height_px;
  if (o.principal_point_px) {
    k.cx = o.principal_point_px->x();
    k.cy = o.principal_point_px->y();
    if (k.width_px == 0) k.width_px = static_cast<int>(std::lround(2 * k.cx));
    if (k.height_px == 0) k.height_px = static_cast<int>(std::lround(2 * k.cy));
  } else {
    k.cx = 0.5 * (k.width_px - 1);
    k.cy = 0.5 * (k.height_px - 1);
  }
  if (k.width_px <= 0 || k.height_px <= 0) {
    return fail(Errc::kInvalidConfig, "no image size: give --image-size WxH or --principal-point CX,CY with --focal-px");
  }
  source = "--focal-px";
  return k;
}

}  // namespace

::fovea::sfm::MapperOptions tracksMapperOptions() {
  ::fovea::sfm::MapperOptions m;
  m.min_verified_matches = 8;
  m.pnp.min_inliers = 8;
  m.min_init_points = 8;
  return m;
}

Expected<TracksSfmResult> runTracksSfm(const TracksSfmOptions& o) {
  const auto t_start = std::chrono::steady_clock::now();
  if (o.out.empty()) return fail(Errc::kInvalidConfig, "no output folder (--out DIR)");
  TracksSfmResult result;
  auto K = tracksIntrinsics(o, result.intrinsics_source);
  if (!K) return std::unexpected(K.error());
  if (auto valid = geo::validateIntrinsics(*K); !valid) return std::unexpected(valid.error());
  auto tracks = hal::readFeatureTracks(o.tracks);
  if (!tracks) return std::unexpected(tracks.error());
  result.tracks = static_cast<int>(tracks->px.size());
  result.frames = tracks->frames;
  result.short_tracks = tracks->short_tracks;
  if (tracks->frames < 2) {
    return std::unexpected(makeError(Errc::kDegenerate, "one frame: structure from motion needs two or more views",
                                     "%s", o.tracks.string().c_str()));
  }
  // Frame f's features are the tracks it sees, in file order; feature_of[t][f] is track t's there (-1: unseen).
  const auto n_frames = static_cast<std::size_t>(tracks->frames);
  ::fovea::sfm::MapperInput input;
  input.K = {K->fx, K->fy, K->cx, K->cy};
  input.width_px = K->width_px;
  input.height_px = K->height_px;
  input.keypoints_px.resize(n_frames);
  std::vector<std::vector<int>> feature_of(tracks->px.size(), std::vector<int>(n_frames, -1));
  for (std::size_t t = 0; t < tracks->px.size(); ++t) {
    for (std::size_t f = 0; f < n_frames; ++f) {
      if (!tracks->seen(t, f)) continue;
      const Eigen::Vector2d p = tracks->px[t][f];
      auto u = geo::undistortPixel<double>(*K, p);
      feature_of[t][f] = static_cast<int>(input.keypoints_px[f].size());
      input.keypoints_px[f].push_back(u ? *u : p);
    }
  }
  for (std::size_t i = 0; i < n_frames; ++i) {
    for (std::size_t j = i + 1; j < n_frames; ++j) {
      // Neighbours within the overlap carry the tracks from frame to frame; pairs of every overlap-th frame
      // add the wide baselines that the initial pair needs, without verifying every pair of a long sequence.
      const auto n = static_cast<std::size_t>(o.overlap);
      if (o.overlap > 0 && j - i > n && (i % n != 0 || j % n != 0)) continue;
      ::fovea::sfm::ImagePair pair{static_cast<int>(i), static_cast<int>(j), {}};
      for (const auto& feat : feature_of) {
        if (feat[i] >= 0 && feat[j] >= 0) pair.matches.push_back({feat[i], feat[j]});
      }
      if (static_cast<int>(pair.matches.size()) >= o.mapper.min_verified_matches) input.pairs.push_back(std::move(pair));
    }
  }
  result.candidate_pairs = static_cast<int>(input.pairs.size());
  if (input.pairs.empty()) {
    return std::unexpected(makeError(Errc::kDegenerate, "no two frames share enough tracks", "%d needed",
                                     o.mapper.min_verified_matches));
  }
  ::fovea::sfm::MapperOptions mapper_options = o.mapper;
  if (o.verbose) mapper_options.log = [](const char* line) { std::fprintf(stderr, "fovea sfm-tracks: %s\n", line); };
  ::fovea::sfm::IncrementalMapper mapper(input, mapper_options);
  auto rec = mapper.reconstruct();
  if (!rec) return std::unexpected(rec.error());
  result.verified_pairs = rec->verified_pairs;
  result.stats = ::fovea::sfm::reconstructionStats(*rec, input);
  if (result.stats.registered < 2) return fail(Errc::kDegenerate, "no model: fewer than two frames registered");
  std::vector<std::string> names;
  for (std::size_t f = 0; f < n_frames; ++f) {
    char name[32];
    std::snprintf(name, sizeof name, "frame%04zu", f);
    names.emplace_back(name);
  }
  const auto grey = [](int, int) { return std::array<std::uint8_t, 3>{160, 160, 160}; };  // tracks carry no colour
  if (auto w = writeModel(*rec, input, grey, names, o.out); !w) return std::unexpected(w.error());
  result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return result;
}

void printTracksSummary(const TracksSfmResult& r, std::FILE* out) {
  std::fprintf(out,
               "fovea sfm-tracks: registered %d/%d frames, %d points from %d tracks, mean track length %.2f, "
               "%.1f observations per frame, reprojection RMSE %.3f px, %.2f s (%d candidate pairs, %d verified)\n",
               r.stats.registered, r.frames, r.stats.points, r.tracks, r.stats.mean_track_length,
               r.stats.observations_per_image, r.stats.rmse_px, r.wall_s, r.candidate_pairs, r.verified_pairs);
  if (r.short_tracks > 0) {
    std::fprintf(out, "fovea sfm-tracks: note: %d track line(s) end before the last frame (unseen after their end)\n",
                 r.short_tracks);
  }
}

}  // namespace fovea::fw::sfm
