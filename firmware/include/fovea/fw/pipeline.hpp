// The per-camera pipeline interface the frame loop drives (replay and the daemon): one frame in, one result out.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/hal/camera.hpp"

namespace fovea::fw {

/// Everything a pipeline needs at start-up for one camera.
struct PipelineSetup {
  std::string camera_name;
  geo::CameraIntrinsics intrinsics;
  geo::Pose3d T_robot_camera;              ///< camera mounting, OpenCV camera frame
  const geo::FieldLayout* layout = nullptr; ///< may be null (no tags)
  /// Per-pipeline overrides from the board file or `--set <pipeline>.<key>=<value>`, for this pipeline only,
  /// applied in order on top of the pipeline's defaults. An unknown key is an error naming it.
  std::vector<std::pair<std::string, std::string>> options;
};

/// One pipeline on one camera. Construction (the factory) allocates and may fail; process() does not allocate.
class FramePipeline {
 public:
  virtual ~FramePipeline() = default;

  /// "tags", "note", "sfm": also the key of its result in results.jsonl.
  [[nodiscard]] virtual std::string_view name() const = 0;

  /// Processes one frame. A frame the pipeline cannot use (wrong format) is an error; "nothing found" is a
  /// normal, empty result.
  [[nodiscard]] virtual Status process(const hal::Frame& frame) = 0;

  /// This frame's result as the JSON object stored under name() (docs/RESULTS.md). Called off the frame path.
  virtual void resultJson(nlohmann::json& out) const = 0;

  /// The effective configuration, echoed in the results header.
  virtual void configJson(nlohmann::json& out) const = 0;
};

using PipelineFactory = Expected<std::unique_ptr<FramePipeline>> (*)(const PipelineSetup& setup);

/// Makes the pipeline called `name` (kNotFound for an unknown name, or the factory's error).
[[nodiscard]] Expected<std::unique_ptr<FramePipeline>> makePipeline(std::string_view name, const PipelineSetup& setup);

/// Names of the pipelines this build has.
[[nodiscard]] std::vector<std::string_view> pipelineNames();

}  // namespace fovea::fw
