// The "sfm" FramePipeline: streaming monocular SfM (algo/sfm/stream/stream_mapper.hpp) for replay and the daemon,
// with --set sfm.<key>=<value> options, and the export of its map for `fovea replay --sfm-out DIR`.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "fovea/fw/pipeline.hpp"

namespace fovea::fw {

/// The factory registered as "sfm". Options (keys without "sfm."): max_keyframes, max_landmarks, max_features,
/// window_keyframes, max_fixed_keyframes, pyramid_levels, grid_cols, grid_rows, keyframe_fraction,
/// max_keyframe_interval, hfov_deg (intrinsics from a field of view when there is no calibration),
/// record_frames (how many frame poses to keep for the trajectory export; 0: none); the map -> field fit from the
/// shared robot pose (RobotInputs, docs/SFM.md "Scale and frame"): field_fit (true/false), field_pairs,
/// field_min_inliers, field_min_inlier_fraction, field_inlier_m, field_inlier_deg, field_max_residual_m,
/// field_max_residual_deg, field_min_spread_m, field_max_scale_error, field_pair_max_dt_us; the KLT's
/// klt_min_eigen, klt_skip_flat_coarse, klt_fb_px; relocalise_frames, initialise_while_lost, arena_budget_mb; the
/// robot gyro's rotation prior (RobotInputs' heading, docs/SFM.md "the gyro's rotation prior" and "the gyro's
/// check"): gyro, gyro_max_age_ms, gyro_max_rate_deg_s, gyro_check_deg, gyro_check_fraction, gyro_retrust_checks,
/// gyro_retrust_min_turn_deg. kInvalidConfig for an unknown key, a malformed value, or no intrinsics.
[[nodiscard]] Expected<std::unique_ptr<FramePipeline>> makeSfmPipeline(const PipelineSetup& setup);

/// Writes DIR/cameras.txt, images.txt, points3D.txt (COLMAP text model of the current map's keyframes and
/// landmarks), points.ply and trajectory.tum (every recorded frame pose of the current map, timestamp = frame
/// position) for a pipeline made by makeSfmPipeline; in the field frame (metres) when the map -> field fit in use is
/// metric, else in the map's frame. `image_name(frame_position)` names a frame as the input
/// does. kInvalidArgument when `pipeline` is not an sfm pipeline; kDegenerate when no map was ever built.
[[nodiscard]] Status writeSfmOutputs(const FramePipeline& pipeline, const std::filesystem::path& dir,
                                     const std::function<std::string(std::int64_t)>& image_name);

/// A one-line summary of the final map (keyframes, landmarks, frames tracked/lost/relocalised, map resets, frames
/// that used the gyro's turn or left it out as distrusted or unchecked) and
/// its scale: "scale metric, field frame" with the fit's pairs, inliers, residual and scale, or "scale arbitrary".
[[nodiscard]] std::string sfmSummary(const FramePipeline& pipeline);

}  // namespace fovea::fw
