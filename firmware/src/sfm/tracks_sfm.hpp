// `fovea sfm-tracks`: the incremental mapper on given 2D feature tracks (OpenCV's SfM samples' format), with no
// feature front-end: the geometry back-end (two-view verification, PnP registration, triangulation, bundle
// adjustment) tested alone.
#pragma once

#include <Eigen/Core>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/sfm/incremental_mapper.hpp"

namespace fovea::fw::sfm {

/// The mapper's gates for tracks: such files hold tens of clean tracks, not thousands of noisy matches, so a
/// pair, a registration and the initial pair need 8 (the default gates of photos are 25, 20 and 15).
[[nodiscard]] ::fovea::sfm::MapperOptions tracksMapperOptions();

struct TracksSfmOptions {
  std::filesystem::path tracks;  ///< the tracks file
  std::filesystem::path out;     ///< output folder (created)
  std::string calibration;       ///< intrinsics file (its size is the image size), or:
  std::optional<double> focal_px;
  std::optional<Eigen::Vector2d> principal_point_px;  ///< with focal_px; default the image centre
  int width_px = 0, height_px = 0;  ///< with focal_px; default twice the principal point
  /// > 0: frames at most this far apart are paired, and every overlap-th frame with every other such (wide
  /// baselines for the initial pair); 0: every pair. Pairs must share min_verified_matches tracks.
  int overlap = 10;
  ::fovea::sfm::MapperOptions mapper = tracksMapperOptions();
  bool verbose = false;
};

struct TracksSfmResult {
  ::fovea::sfm::ReconstructionStats stats;
  int tracks = 0, frames = 0, candidate_pairs = 0, verified_pairs = 0;
  int short_tracks = 0;  ///< track lines that end before the last frame
  double wall_s = 0;
  std::string intrinsics_source;
};

/// Reads the tracks, reconstructs and writes DIR/cameras.txt, images.txt, points3D.txt (images named
/// frame0000, frame0001, ... in file order), points.ply and trajectory.tum. Errors name what is wrong: no or
/// two kinds of intrinsics, a size that is not given and cannot be derived (kInvalidConfig), an unreadable or
/// malformed tracks file (kNotFound / kBadInput), fewer than two frames, no pair sharing enough tracks, no
/// parallax (kDegenerate), unwritable output (kIo).
[[nodiscard]] Expected<TracksSfmResult> runTracksSfm(const TracksSfmOptions& options);

/// One line: "registered 98/100 frames, 63 points from 63 tracks, ... reprojection RMSE 0.99 px, 2.0 s".
void printTracksSummary(const TracksSfmResult& result, std::FILE* out);

}  // namespace fovea::fw::sfm
