// The field's AprilTags: their IDs and poses in the WPILib field frame, plus the tag family and size.
#pragma once

#include <algorithm>
#include <string>
#include <vector>

#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::geo {

/// One tag on the field. T_field_tag maps tag-frame points to the field frame. WPILib's tag frame: +X points
/// out of the tag's face (toward a camera that sees it), +Z up, +Y to the right of a viewer facing the tag.
struct FieldTag {
  int id = 0;
  Pose3d T_field_tag;
};

/// A field layout as WPILib's AprilTagFieldLayout defines it (NWU field frame, origin at the blue alliance wall).
/// Built at start-up; lookups by ID are a binary search over the sorted tags and never allocate.
struct FieldLayout {
  std::string name;            ///< "2024-crescendo", or the file it came from
  double length_m = 0;         ///< field length along +X
  double width_m = 0;          ///< field width along +Y
  std::string family = "36h11";  ///< tag family printed on the field ("36h11", "16h5")
  double tag_size_m = 0;       ///< outer black-border edge length
  std::vector<FieldTag> tags;  ///< sorted by id, unique

  /// The tag with `id`, or nullptr when the layout has none.
  [[nodiscard]] const FieldTag* find(int id) const {
    const auto it = std::lower_bound(tags.begin(), tags.end(), id, [](const FieldTag& t, int v) { return t.id < v; });
    return it != tags.end() && it->id == id ? &*it : nullptr;
  }
};

}  // namespace fovea::geo
