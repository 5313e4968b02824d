// Reading field layouts: WPILib AprilTagFieldLayout JSON files, and the layouts built into fovea.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/hal/json.hpp"

namespace fovea::hal {

/// Parses a WPILib AprilTagFieldLayout document ({"tags": [{"ID", "pose": {"translation": {x, y, z},
/// "rotation": {"quaternion": {W, X, Y, Z}}}}], "field": {"length", "width"}}). Errors (kBadInput, naming
/// `origin` and the JSON path): missing or non-numeric fields, duplicate IDs, negative IDs, a zero or
/// non-finite quaternion. A quaternion whose norm is off by more than 1e-6 is normalised and a warning is
/// appended to `warnings`. The family and tag size are not in WPILib's format: they are set from the
/// arguments (the board file's values).
[[nodiscard]] Expected<geo::FieldLayout> parseFieldLayout(const json::Json& document, std::string_view origin,
                                                          std::string_view family, double tag_size_m,
                                                          std::vector<std::string>* warnings = nullptr);

/// Loads a layout: "builtin:<name>" for a built-in layout, anything else is a WPILib JSON file. For files, the
/// family and size default to the 2024 game's (36h11, 0.1651 m) unless given; pass 0 / "" to keep defaults.
[[nodiscard]] Expected<geo::FieldLayout> loadFieldLayout(const std::string& spec, std::string_view family = "",
                                                         double tag_size_m = 0,
                                                         std::vector<std::string>* warnings = nullptr);

/// The layouts built into fovea: "2024-crescendo" (16 tags, tag36h11, 0.1651 m), written from the game
/// manual's published tag positions.
[[nodiscard]] Expected<geo::FieldLayout> builtinFieldLayout(std::string_view name);

}  // namespace fovea::hal
