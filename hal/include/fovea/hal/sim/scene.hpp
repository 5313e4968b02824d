// What the simulator draws: the field's tags, notes, boxes, distractors and textured surfaces, as plain data.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::hal::sim {

/// A surface colour in OpenCV's channel order, 0..255 at full light (ambient + diffuse = 1, exposure 1).
struct Albedo {
  float b = 0, g = 0, r = 0;
};

/// 2024 Note geometry (game manual): a torus of 14 in outer diameter and 2 in thickness, lying flat.
inline constexpr double kNoteOuterDiameter_m = 0.3556;
inline constexpr double kNoteThickness_m = 0.0508;
inline constexpr double kNoteTubeRadius_m = kNoteThickness_m / 2;                          // 1 in
inline constexpr double kNoteRingRadius_m = kNoteOuterDiameter_m / 2 - kNoteTubeRadius_m;  // 6 in: centre ring
inline constexpr double kNoteCenterHeight_m = kNoteTubeRadius_m;

/// A tag drawn from its family's own bit pattern (libapriltag's apriltag_to_image), in its layout pose.
struct SceneTag {
  int id = 0;
  geo::Pose3d T_field_tag;  ///< WPILib tag frame: +X out of the face, +Y right of a viewer facing it, +Z up
  double bit_m = 0;         ///< edge of one bit cell: tag_size_m / width_at_border
  int total_width = 0;      ///< cells across the whole image, white border included (10 for 36h11)
  std::vector<std::uint8_t> cells;  ///< total_width^2 values, row-major, row 0 at the top, 0 black / 255 white
};

/// An oriented box: posts behind tags, field elements, robots (red bumpers).
struct SceneBox {
  geo::Pose3d T_field_box;                           ///< box centre and axes
  Eigen::Vector3d half_extents_m = Eigen::Vector3d::Zero();
  Albedo side;                                       ///< colour of the four side faces
  Albedo top;                                        ///< colour of the +Z and -Z faces
  float texture = 0.25F;                             ///< strength of the procedural texture (0: flat colour)
};

/// An ellipsoid (skin-coloured blobs: hands and faces by the field).
struct SceneBlob {
  Eigen::Vector3d center_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d radii_m = Eigen::Vector3d::Constant(0.1);
  Albedo albedo;
};

/// A straight strip of tape on the carpet.
struct SceneStripe {
  double x0_m = 0, y0_m = 0, x1_m = 0, y1_m = 0;
  double half_width_m = 0.0254;  ///< 2 in tape
  Albedo albedo;
};

/// A note on the carpet (its torus centre at kNoteCenterHeight_m).
struct SceneNote {
  int id = 0;
  double x_m = 0, y_m = 0;
};

/// The whole scene. The room (carpet, walls, ceiling) is an axis-aligned box [room_min, room_max].
struct Scene {
  std::string name = "crescendo";
  Eigen::Vector3d room_min_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d room_max_m = Eigen::Vector3d(16.541, 8.211, 6.0);
  double wall_border_height_m = 0.5;  ///< the field perimeter's height; banners above it
  std::vector<SceneTag> tags;
  std::vector<SceneBox> boxes;
  std::vector<SceneNote> notes;
  std::vector<SceneBlob> blobs;
  std::vector<SceneStripe> stripes;
  Albedo carpet{110, 112, 108};
  Albedo wall{95, 95, 100};
  Albedo ceiling{40, 40, 45};
  Albedo note{20, 105, 250};   ///< orange: OpenCV HSV about (12, 235, 250)
  Eigen::Vector3d light_dir = Eigen::Vector3d(0.3, 0.2, 1.0).normalized();  ///< toward the light
  float ambient = 0.65F;
  float diffuse = 0.35F;
  std::uint64_t texture_seed = 1;  ///< procedural textures (carpet, walls, boxes)
};

/// What goes into a Crescendo scene besides the layout's tags.
struct SceneOptions {
  std::vector<SceneNote> notes;
  bool distractors = true;      ///< red and orange bumpers, red tape, skin-coloured blobs
  bool field_elements = true;   ///< posts behind tags, speaker and stage blocks
  std::uint64_t seed = 1;
};

/// Builds the 2024 field around `layout`: carpet, perimeter and banner walls, one textured post or backing plate
/// behind each tag, the layout's tags drawn from libapriltag's codes for `layout.family` ("36h11", "16h5",
/// "25h9"), the given notes, and distractors. Errors: an unknown family (kUnsupported), a tag id the family
/// lacks (kInvalidConfig), tag size <= 0.
[[nodiscard]] Expected<Scene> buildCrescendoScene(const geo::FieldLayout& layout, const SceneOptions& options);

/// The tag corners in WPILib's tag frame, in libapriltag's order (bottom-left, bottom-right, top-right,
/// top-left as seen facing the tag): (0, -s, -s), (0, s, -s), (0, s, s), (0, -s, s) with s = tag_size_m / 2.
[[nodiscard]] std::array<geo::Vec3<double>, 4> tagCornersInTag(double tag_size_m);

/// The 2024 notes' published starting positions (game manual): three wing notes per alliance, five on the
/// centre line.
[[nodiscard]] std::vector<SceneNote> crescendoStartingNotes();

}  // namespace fovea::hal::sim
