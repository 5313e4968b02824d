// WPILib field layout JSON parsing with path-naming errors, and the built-in 2024 Crescendo layout.
#include "fovea/hal/field_layout_io.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>

namespace fovea::hal {
namespace {

constexpr double kInch_m = 0.0254;

// 2024 Crescendo tag positions as published in the game manual (inches, yaw in degrees about +Z).
struct PublishedTag {
  int id;
  double x_in, y_in, z_in, yaw_deg;
};
constexpr PublishedTag kCrescendo2024[] = {
    {1, 593.68, 9.68, 53.38, 120},   {2, 637.21, 34.79, 53.38, 120},  {3, 652.73, 196.17, 57.13, 180},
    {4, 652.73, 218.42, 57.13, 180}, {5, 578.77, 323.00, 53.38, 270}, {6, 72.5, 323.00, 53.38, 270},
    {7, -1.50, 218.42, 57.13, 0},    {8, -1.50, 196.17, 57.13, 0},    {9, 14.02, 34.79, 53.38, 60},
    {10, 57.54, 9.68, 53.38, 60},    {11, 468.69, 146.19, 52.00, 300}, {12, 468.69, 177.10, 52.00, 60},
    {13, 441.74, 161.62, 52.00, 180}, {14, 209.48, 161.62, 52.00, 0}, {15, 182.73, 177.10, 52.00, 120},
    {16, 182.73, 146.19, 52.00, 240},
};
constexpr double kCrescendoLength_m = 16.541;  // WPILib's 2024 field: 651.25 in
constexpr double kCrescendoWidth_m = 8.211;    // 323.25 in
constexpr double kCrescendoTagSize_m = 0.1651;  // 6.5 in outer black border

}  // namespace

Expected<geo::FieldLayout> parseFieldLayout(const json::Json& document, std::string_view origin,
                                            std::string_view family, double tag_size_m,
                                            std::vector<std::string>* warnings) {
  const json::Where root(origin, document);
  if (!document.is_object()) return std::unexpected(root.error("a field layout must be a JSON object"));
  if (!(tag_size_m > 0) || !std::isfinite(tag_size_m)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tag size must be positive", "%g m", tag_size_m));
  }
  geo::FieldLayout layout;
  layout.name = std::string(origin);
  layout.family = std::string(family);
  layout.tag_size_m = tag_size_m;
  if (root.has("field")) {
    auto field = root.object("field");
    if (!field) return std::unexpected(field.error());
    auto length = field->number("length");
    auto width = field->number("width");
    if (!length) return std::unexpected(length.error());
    if (!width) return std::unexpected(width.error());
    layout.length_m = *length;
    layout.width_m = *width;
  }
  auto tags = root.array("tags");
  if (!tags) return std::unexpected(tags.error());
  std::set<int> seen;
  for (std::size_t i = 0; i < tags->node().size(); ++i) {
    const json::Where tag = tags->element(i);
    auto id = tag.integer("ID");
    if (!id) return std::unexpected(id.error());
    if (*id < 0 || *id > 4095) return std::unexpected(tag.errorAt("ID", "tag ID must be 0..4095"));
    if (!seen.insert(static_cast<int>(*id)).second) return std::unexpected(tag.errorAt("ID", "duplicate tag ID"));
    auto pose = tag.object("pose");
    if (!pose) return std::unexpected(pose.error());
    auto translation = pose->object("translation");
    if (!translation) return std::unexpected(translation.error());
    auto rotation = pose->object("rotation");
    if (!rotation) return std::unexpected(rotation.error());
    auto quaternion = rotation->object("quaternion");
    if (!quaternion) return std::unexpected(quaternion.error());
    double t[3], q[4];
    const char* t_keys[] = {"x", "y", "z"};
    const char* q_keys[] = {"W", "X", "Y", "Z"};
    for (int k = 0; k < 3; ++k) {
      auto v = translation->number(t_keys[k]);
      if (!v) return std::unexpected(v.error());
      t[k] = *v;
    }
    for (int k = 0; k < 4; ++k) {
      auto v = quaternion->number(q_keys[k]);
      if (!v) return std::unexpected(v.error());
      q[k] = *v;
    }
    const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (norm < 1e-9) return std::unexpected(quaternion->error("quaternion is zero"));
    if (std::abs(norm - 1.0) > 1e-6 && warnings != nullptr) {
      warnings->push_back(quaternion->str() + ": quaternion norm " + std::to_string(norm) + ", normalised");
    }
    layout.tags.push_back({static_cast<int>(*id), geo::Pose3d::fromQuaternion(q[0], q[1], q[2], q[3],
                                                                              geo::Vec3<double>(t[0], t[1], t[2]))});
  }
  std::sort(layout.tags.begin(), layout.tags.end(), [](const auto& a, const auto& b) { return a.id < b.id; });
  return layout;
}

Expected<geo::FieldLayout> builtinFieldLayout(std::string_view name) {
  if (name != "2024-crescendo") {
    return std::unexpected(makeError(Errc::kNotFound, "no such built-in field layout (have: 2024-crescendo)", "%.*s",
                                     static_cast<int>(name.size()), name.data()));
  }
  geo::FieldLayout layout;
  layout.name = "2024-crescendo";
  layout.length_m = kCrescendoLength_m;
  layout.width_m = kCrescendoWidth_m;
  layout.family = "36h11";
  layout.tag_size_m = kCrescendoTagSize_m;
  for (const auto& tag : kCrescendo2024) {
    const double yaw = tag.yaw_deg * std::numbers::pi / 180.0;
    const geo::Mat3<double> R = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    layout.tags.push_back(
        {tag.id, geo::Pose3d(R, geo::Vec3<double>(tag.x_in * kInch_m, tag.y_in * kInch_m, tag.z_in * kInch_m))});
  }
  return layout;
}

Expected<geo::FieldLayout> loadFieldLayout(const std::string& spec, std::string_view family, double tag_size_m,
                                           std::vector<std::string>* warnings) {
  if (spec.starts_with("builtin:")) {
    auto layout = builtinFieldLayout(std::string_view(spec).substr(8));
    if (layout && !family.empty()) layout->family = std::string(family);
    if (layout && tag_size_m > 0) layout->tag_size_m = tag_size_m;
    return layout;
  }
  auto document = json::readFile(spec);
  if (!document) return std::unexpected(document.error());
  return parseFieldLayout(*document, spec, family.empty() ? "36h11" : family,
                          tag_size_m > 0 ? tag_size_m : kCrescendoTagSize_m, warnings);
}

}  // namespace fovea::hal
