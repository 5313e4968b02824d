// The per-camera pipeline interface the frame loop drives (replay and the daemon): one frame in, one result out.
#pragma once

#include <cstdint>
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
#include "fovea/fw/nt4/snapshot.hpp"
#include "fovea/hal/camera.hpp"

// Only a pointer crosses this interface; the tag pipeline and the fusion include field_pose.hpp themselves
// (it is the heaviest header here: ~7 s of compile per file that includes this one).
namespace fovea::tags {
struct CameraTags;
}  // namespace fovea::tags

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

/// What the robot tells the pipelines (over NT4), as of the frame about to be processed.
struct RobotInputs {
  bool has_yaw = false;
  double yaw_rad = 0;          ///< robot heading in the WPILib field frame (CCW positive), from the gyro
  std::int64_t age_us = 0;     ///< how old the sample is (server clock), for the pipeline to judge
  /// When it was measured, in the cameras' clock (a frame's capture_us); `yaw_time_known` false when the sample
  /// carried no server time (then only its value is known, not how old it is).
  std::int64_t yaw_sample_us = 0;
  bool yaw_time_known = false;
  /// The newest robot pose on the field from any camera's tags (or their fusion), shared by the daemon: a
  /// camera that sees no tag itself learns from it where tags should appear (the tag pipeline's ROI search)
  /// and which flip of a lone tag is right.
  bool has_pose = false;
  geo::Pose3d T_field_robot;
  std::int64_t pose_capture_us = 0;  ///< capture time of the frame(s) it came from (the cameras' clock)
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

  // Snapshots carry a frame's result from the camera thread to the publisher and logger threads without
  // allocating: the daemon reserves snapshotBytes() per pipeline in each queue slot at start-up, the camera
  // thread copies the result there with snapshot(), and the other threads read it back with snapshotJson()
  // (or the publisher's typed accessors). A pipeline without snapshot support returns 0.

  /// Bytes of this pipeline's snapshot (constant after construction; the result struct's size).
  [[nodiscard]] virtual std::size_t snapshotBytes() const { return 0; }
  /// Copies this frame's result into `dst` (snapshotBytes() bytes, aligned to alignof(std::max_align_t)).
  virtual void snapshot(void* /*dst*/) const {}
  /// The JSON of a snapshot taken by snapshot(), as resultJson() would have written it for that frame.
  virtual void snapshotJson(const void* /*src*/, nlohmann::json& out) const { resultJson(out); }

  /// Writes this frame's result into the camera's publisher record (its own fields only: the tag pipeline
  /// the pose and tags, the note pipeline the notes; the daemon fills sequence, times and fps). Called on the
  /// camera thread right after process(); allocates nothing. A pipeline with nothing to publish leaves it.
  virtual void fillPublished(nt4::CameraSnapshot& /*out*/) const {}

  /// The robot's inputs before each frame (camera thread, allocation-free): the tag pipeline uses the gyro
  /// yaw as its prior for single-tag solves (MegaTag2's idea). Default: ignored.
  virtual void setRobotInputs(const RobotInputs& /*inputs*/) {}

  /// This frame's tag observations with the camera they came from, for the daemon's multi-camera fusion
  /// (valid until the next process(); camera thread). Null for pipelines without tags, or without a layout.
  [[nodiscard]] virtual const tags::CameraTags* fusionTags() const { return nullptr; }

  /// This frame's robot pose on the field, when the pipeline made one (the tag pipeline's field pose), for the
  /// daemon to share with the other cameras (RobotInputs::T_field_robot). Camera thread, allocation-free.
  [[nodiscard]] virtual bool robotPose(geo::Pose3d& /*T_field_robot*/) const { return false; }
};

using PipelineFactory = Expected<std::unique_ptr<FramePipeline>> (*)(const PipelineSetup& setup);

/// Makes the pipeline called `name` (kNotFound for an unknown name, or the factory's error).
[[nodiscard]] Expected<std::unique_ptr<FramePipeline>> makePipeline(std::string_view name, const PipelineSetup& setup);

/// Names of the pipelines this build has.
[[nodiscard]] std::vector<std::string_view> pipelineNames();

}  // namespace fovea::fw
