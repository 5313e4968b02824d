// The "tags" FramePipeline: AprilTag detection, per-tag poses, the robot's field pose and aiming per frame.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/tags/aiming.hpp"
#include "fovea/algo/tags/field_pose.hpp"
#include "fovea/algo/tags/tag_detector.hpp"
#include "fovea/algo/tags/tag_roi.hpp"
#include "fovea/fw/pipeline.hpp"

namespace fovea::fw {

/// Everything `--set tags.<key>=<value>` can change (docs/TAGS.md lists the keys).
struct TagPipelineConfig {
  tags::DetectorConfig detector{};
  tags::EstimatorConfig estimator{};
  bool filter_by_layout = true;        ///< ignore IDs the field layout does not have
  double prior_max_age_s = 1.0;        ///< the last field pose guides a lone tag's flip for this long
  tags::RoiConfig roi{};               ///< region-of-interest search around tags predicted from the last pose
  std::vector<tags::AimTarget> aim_targets;
};

/// Parses `setup.options` on top of the defaults (family and tag size default to the layout's). Errors
/// (kInvalidConfig) name the key and the value: unknown keys, unknown family, tag size <= 0, out-of-range values.
[[nodiscard]] Expected<TagPipelineConfig> parseTagPipelineConfig(const PipelineSetup& setup);

/// The factory registered as "tags".
[[nodiscard]] Expected<std::unique_ptr<FramePipeline>> makeTagPipeline(const PipelineSetup& setup);

/// JSON of a pose: {"t": [x, y, z], "q": [w, x, y, z]} (docs/RESULTS.md).
[[nodiscard]] nlohmann::json poseJson(const geo::Pose3d& T);

}  // namespace fovea::fw
