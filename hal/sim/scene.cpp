// Builds the simulated 2024 Crescendo field: tags from libapriltag's codes, posts, field elements, distractors.
#include "fovea/hal/sim/scene.hpp"
#include "fovea/algo/geometry/units.hpp"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h11.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace fovea::hal::sim {
namespace {


// A libapriltag family, created and destroyed with its matching functions.
struct Family {
  apriltag_family_t* family = nullptr;
  void (*destroy)(apriltag_family_t*) = nullptr;
  ~Family() {
    if (family != nullptr) destroy(family);
  }
};

bool makeFamily(std::string_view name, Family& out) {
  if (name == "36h11" || name == "tag36h11") {
    out.family = tag36h11_create();
    out.destroy = &tag36h11_destroy;
  } else if (name == "16h5" || name == "tag16h5") {
    out.family = tag16h5_create();
    out.destroy = &tag16h5_destroy;
  } else if (name == "25h9" || name == "tag25h9") {
    out.family = tag25h9_create();
    out.destroy = &tag25h9_destroy;
  } else {
    return false;
  }
  return out.family != nullptr;
}

geo::Pose3d yawPose(double x, double y, double z, double yaw_rad) {
  return geo::Pose3d(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix(), Eigen::Vector3d(x, y, z));
}

// A box given in the frame of `T_field_frame` by its min and max corners there.
SceneBox boxInFrame(const geo::Pose3d& T_field_frame, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, Albedo side,
                    Albedo top, float texture) {
  SceneBox box;
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  box.T_field_box = geo::Pose3d(T_field_frame.R, T_field_frame * centre);
  box.half_extents_m = 0.5 * (hi - lo);
  box.side = side;
  box.top = top;
  box.texture = texture;
  return box;
}

// A robot: a bumper ring (coloured sides) and a grey chassis above it.
void addRobot(Scene& scene, double x, double y, double yaw_rad, Albedo bumper) {
  const geo::Pose3d T = yawPose(x, y, 0, yaw_rad);
  const Albedo grey{90, 90, 95};
  scene.boxes.push_back(boxInFrame(T, {-0.42, -0.42, 0.03}, {0.42, 0.42, 0.16}, bumper, Albedo{60, 60, 60}, 0.08F));
  scene.boxes.push_back(boxInFrame(T, {-0.33, -0.33, 0.16}, {0.33, 0.33, 0.55}, grey, grey, 0.4F));
}

}  // namespace

std::array<geo::Vec3<double>, 4> tagCornersInTag(double tag_size_m) {
  const double s = tag_size_m / 2;
  return {geo::Vec3<double>(0, -s, -s), geo::Vec3<double>(0, s, -s), geo::Vec3<double>(0, s, s),
          geo::Vec3<double>(0, -s, s)};
}

std::vector<SceneNote> crescendoStartingNotes() {
  // Published 2024 positions (game manual field drawings), metres in the WPILib field frame.
  const double wing_x = 2.8956, length = 16.541;
  const double wing_y[] = {4.1021, 5.5499, 6.9977};
  const double centre_y[] = {0.7529, 2.4293, 4.1057, 5.7821, 7.4585};
  std::vector<SceneNote> notes;
  int id = 0;
  for (double y : wing_y) notes.push_back({id++, wing_x, y});
  for (double y : centre_y) notes.push_back({id++, length / 2, y});
  for (double y : wing_y) notes.push_back({id++, length - wing_x, y});
  return notes;
}

Expected<Scene> buildCrescendoScene(const geo::FieldLayout& layout, const SceneOptions& options) {
  if (!(layout.tag_size_m > 0)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tag size must be positive", "%g m", layout.tag_size_m));
  }
  Family family;
  if (!makeFamily(layout.family, family)) {
    return std::unexpected(makeError(Errc::kUnsupported, "the simulator draws tag families 36h11, 16h5 and 25h9",
                                     "family '%s'", layout.family.c_str()));
  }
  Scene scene;
  scene.texture_seed = options.seed;
  const double length = layout.length_m > 0 ? layout.length_m : 16.541;
  const double width = layout.width_m > 0 ? layout.width_m : 8.211;
  // The room encloses the field and every tag (2024's speaker tags sit 1.5 in behind the alliance wall line).
  Eigen::Vector3d lo(0, 0, 0), hi(length, width, 6.0);
  for (const auto& tag : layout.tags) {
    lo.x() = std::min(lo.x(), tag.T_field_tag.t.x());
    lo.y() = std::min(lo.y(), tag.T_field_tag.t.y());
    hi.x() = std::max(hi.x(), tag.T_field_tag.t.x());
    hi.y() = std::max(hi.y(), tag.T_field_tag.t.y());
  }
  scene.room_min_m = lo - Eigen::Vector3d(0.08, 0.08, 0);
  scene.room_max_m = hi + Eigen::Vector3d(0.08, 0.08, 0);
  scene.room_min_m.z() = 0;

  const Albedo post{150, 150, 155};
  const Albedo dark{55, 55, 60};
  for (const auto& tag : layout.tags) {
    if (tag.id < 0 || static_cast<std::uint32_t>(tag.id) >= family.family->ncodes) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "tag id not in the family", "id %d, family %s has %u codes",
                                       tag.id, layout.family.c_str(), family.family->ncodes));
    }
    image_u8_t* image = apriltag_to_image(family.family, tag.id);
    if (image == nullptr) return std::unexpected(makeError(Errc::kInvalidConfig, "libapriltag could not draw tag", "id %d", tag.id));
    SceneTag st;
    st.id = tag.id;
    st.T_field_tag = tag.T_field_tag;
    st.total_width = image->width;
    st.bit_m = layout.tag_size_m / family.family->width_at_border;
    st.cells.resize(static_cast<std::size_t>(image->width) * static_cast<std::size_t>(image->height));
    for (int y = 0; y < image->height; ++y) {
      for (int x = 0; x < image->width; ++x) {
        st.cells[static_cast<std::size_t>(y * image->width + x)] = image->buf[y * image->stride + x] > 127 ? 255 : 0;
      }
    }
    image_u8_destroy(image);

    if (options.field_elements) {
      // A backing post behind the tag, from the floor to above it, so no tag floats (tag frame: -X is behind).
      const double z = tag.T_field_tag.t.z();
      const double half_w = st.bit_m * st.total_width * 0.5 + 0.08;
      const bool source = tag.T_field_tag.t.y() < 1.2 || tag.T_field_tag.t.y() > width - 1.2;
      // Source tags (near the field's corners) sit on a diagonal wall: make their plate wide and tall.
      const double w = (source && std::abs(std::remainder(std::atan2(tag.T_field_tag.R(1, 0), tag.T_field_tag.R(0, 0)),
                                                          std::numbers::pi / 2)) > 0.1)
                           ? 1.0
                           : half_w;
      scene.boxes.push_back(boxInFrame(tag.T_field_tag, {-0.25, -w, -z}, {-0.002, w, 0.35}, post, dark, 0.35F));
    }
    scene.tags.push_back(std::move(st));
  }

  if (options.field_elements) {
    // Speakers (blue at x = 0, red at x = length): a subwoofer block at the base and the hood above the tags.
    const Albedo grey{80, 80, 85};
    for (int side = 0; side < 2; ++side) {
      const double x0 = side == 0 ? scene.room_min_m.x() : scene.room_max_m.x() - 0.92;
      const double x1 = x0 + 0.92;
      const double yc = 5.548;
      scene.boxes.push_back(boxInFrame(geo::Pose3d(), {x0, yc - 0.6, 0}, {x1, yc + 0.6, 0.35}, grey, dark, 0.5F));
      const double hx0 = side == 0 ? scene.room_min_m.x() : scene.room_max_m.x() - 0.5;
      scene.boxes.push_back(
          boxInFrame(geo::Pose3d(), {hx0, yc - 1.05, 1.98}, {hx0 + 0.5, yc + 1.05, 2.11}, dark, grey, 0.5F));
    }
  }

  // Floor markings: alliance-coloured starting and wing lines, the white centre line.
  const Albedo red_tape{45, 40, 200};
  const Albedo blue_tape{190, 80, 40};
  const Albedo white_tape{215, 215, 215};
  scene.stripes.push_back({1.93, 0.0, 1.93, width, 0.0254, blue_tape});
  scene.stripes.push_back({5.87, 0.0, 5.87, width, 0.0254, blue_tape});
  scene.stripes.push_back({length / 2, 0.0, length / 2, width, 0.0254, white_tape});
  scene.stripes.push_back({length - 5.87, 0.0, length - 5.87, width, 0.0254, red_tape});
  scene.stripes.push_back({length - 1.93, 0.0, length - 1.93, width, 0.0254, red_tape});

  if (options.distractors) {
    // Not on the real field: placed where the presets look, to test colour-only detectors.
    scene.stripes.push_back({3.4, 6.25, 5.2, 6.25, 0.0254, red_tape});
    scene.stripes.push_back({1.2, 2.4, 1.2, 3.6, 0.0254, red_tape});
    scene.stripes.push_back({6.4, 0.6, 6.4, 3.6, 0.0254, red_tape});
    addRobot(scene, 4.3, 6.9, 20 * geo::kRadPerDeg, Albedo{40, 40, 200});    // red bumper: hue about 0
    addRobot(scene, 7.6, 3.1, -35 * geo::kRadPerDeg, Albedo{30, 70, 225});   // orange-red bumper: hue about 6, in a note's range
    addRobot(scene, 1.2, 1.4, 75 * geo::kRadPerDeg, Albedo{40, 45, 205});
    const Albedo skin{140, 170, 225};  // OpenCV HSV about (11, 96, 225): inside the seed's note range
    const Albedo skin2{120, 150, 205};
    scene.blobs.push_back({{scene.room_min_m.x() + 0.15, 2.6, 1.15}, {0.08, 0.09, 0.11}, skin});
    scene.blobs.push_back({{scene.room_min_m.x() + 0.15, 7.1, 1.30}, {0.08, 0.09, 0.11}, skin2});
    scene.blobs.push_back({{0.9, width - 0.1, 0.85}, {0.05, 0.03, 0.06}, skin});
    scene.blobs.push_back({{3.0, scene.room_min_m.y() + 0.1, 0.55}, {0.06, 0.04, 0.05}, skin});
    scene.blobs.push_back({{10.0, scene.room_min_m.y() + 0.12, 0.9}, {0.09, 0.08, 0.11}, skin2});
    scene.blobs.push_back({{5.2, 7.5, 0.05}, {0.07, 0.05, 0.05}, skin});  // a glove on the carpet
  }
  scene.notes = options.notes;
  return scene;
}

}  // namespace fovea::hal::sim
