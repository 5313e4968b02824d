// The simulator's renderer: ray casting a Scene through a calibrated camera (OpenCV distortion), with sensor
// effects (exposure, gain, noise, motion blur), and the exact ground truth of what the camera sees.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/hal/recording_truth.hpp"
#include "fovea/hal/sim/scene.hpp"

namespace fovea::hal::sim {

/// How the image is formed.
struct RenderOptions {
  int tag_supersample = 4;       ///< rays per pixel per axis inside tags' footprints (anti-aliased edges)
  int note_supersample = 2;      ///< the same inside notes' footprints
  bool motion_blur = true;       ///< blur along each pixel's image motion during the exposure
  bool noise = true;             ///< sensor noise (read noise and shot noise, scaled by gain)
  float read_noise = 1.0F;       ///< standard deviation in 8-bit levels at gain 1
  float shot_noise = 0.04F;      ///< variance in 8-bit levels per level of signal, at gain 1
  int reference_exposure_us = 4000;  ///< exposure at which an albedo renders at face value with gain 1
  friend bool operator==(const RenderOptions&, const RenderOptions&) = default;
};

/// One frame to render: the camera pose at mid-exposure, and at the opening and closing of the shutter.
struct FrameRequest {
  geo::Pose3d T_field_camera;
  geo::Pose3d T_field_camera_open;
  geo::Pose3d T_field_camera_close;
  std::int32_t exposure_us = 4000;
  float gain = 1.0F;
  std::uint64_t noise_seed = 0;  ///< the frame's noise; same seed, same image
};

/// Per-thread working memory of the renderer (radiance, depth, per-tile object lists), sized once.
class RenderBuffers {
 public:
  RenderBuffers() = default;

 private:
  friend class Renderer;
  std::vector<float> radiance_;  // 4 floats per pixel: B G R and a pad
  std::vector<float> blurred_;
  std::vector<float> depth_;     // ray length of each pixel's central ray, metres
  std::vector<std::uint32_t> hit_keys_;   // what each pixel's central ray hit (edges: neighbours differ)
  std::vector<std::uint8_t> supersample_;  // rays per axis a pixel gets if it lies on an edge
  std::vector<std::uint16_t> tile_items_;
  std::vector<std::uint16_t> tile_counts_;
  std::vector<std::int32_t> item_boxes_;  // per scene item: x0, y0, x1, y1 of its screen footprint
};

/// Renders a scene through one camera. Built once (the per-pixel ray table is computed at create()); render()
/// is const and may run on several threads at once, each with its own RenderBuffers.
class Renderer {
 public:
  /// Errors: a non-positive image size or focal length (kInvalidConfig).
  [[nodiscard]] static Expected<std::unique_ptr<Renderer>> create(const geo::CameraIntrinsics& intrinsics,
                                                                   std::shared_ptr<const Scene> scene,
                                                                   const RenderOptions& options);

  /// Renders `request` into `out` (intrinsics' size, BGR). Deterministic: the same request gives the same bytes.
  [[nodiscard]] Status render(const FrameRequest& request, RenderBuffers& buffers, MutableBgrView out) const;

  /// The truth of a frame (poses, visible tags with corners, visible notes with ellipses) for a robot at
  /// `T_field_robot` with the camera at `T_robot_camera`. Tags come from `layout` (the scene's own).
  [[nodiscard]] FrameTruth truth(const geo::Pose3d& T_field_robot, const geo::Pose3d& T_robot_camera,
                                 const geo::FieldLayout& layout) const;

  /// True when the segment from `from_field` to `to_field` hits no scene geometry more than `margin_m` before
  /// its end.
  [[nodiscard]] bool lineOfSight(const geo::Vec3<double>& from_field, const geo::Vec3<double>& to_field,
                                 double margin_m) const;

  [[nodiscard]] const geo::CameraIntrinsics& intrinsics() const { return intrinsics_; }
  [[nodiscard]] const Scene& scene() const { return *scene_; }

  struct Impl;
  ~Renderer();

 private:
  Renderer() = default;
  geo::CameraIntrinsics intrinsics_;
  std::shared_ptr<const Scene> scene_;
  RenderOptions options_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fovea::hal::sim
