// Tests for fovea/hal/field_layout_io.hpp: the built-in 2024 layout against WPILib's file, and bad layouts.
#include "fovea/hal/field_layout_io.hpp"

#include <catch2/catch.hpp>

#include "support/data.hpp"

namespace {
std::string errorOf(const std::string& text) {
  auto doc = fovea::hal::json::parse(text, "layout.json");
  REQUIRE(doc.has_value());
  auto layout = fovea::hal::parseFieldLayout(*doc, "layout.json", "36h11", 0.1651);
  if (layout) return "ok";
  return std::string(layout.error().message) + " | " + std::string(layout.error().contextView());
}
const char* kTag = R"({"ID": 1, "pose": {"translation": {"x": 1, "y": 2, "z": 0.5},
                       "rotation": {"quaternion": {"W": 1, "X": 0, "Y": 0, "Z": 0}}}})";
}  // namespace

TEST_CASE("The built-in 2024 layout matches WPILib's 2024-crescendo.json", "[hal][layout][data]") {
  auto builtin = fovea::hal::builtinFieldLayout("2024-crescendo");
  REQUIRE(builtin.has_value());
  CHECK(builtin->tags.size() == 16);
  CHECK(builtin->tag_size_m == 0.1651);
  // Blue speaker centre tag 7 faces +X (into the field).
  const auto* tag7 = builtin->find(7);
  REQUIRE(tag7 != nullptr);
  CHECK((tag7->T_field_tag.R * fovea::geo::Vec3<double>::UnitX()).x() == Approx(1.0));
  CHECK(builtin->find(17) == nullptr);

  FOVEA_REQUIRE_DATA(file, "frc-field-layouts/2024-crescendo.json");
  auto wpilib = fovea::hal::loadFieldLayout(file.string());
  REQUIRE(wpilib.has_value());
  REQUIRE(wpilib->tags.size() == builtin->tags.size());
  CHECK(wpilib->length_m == Approx(builtin->length_m).epsilon(1e-3));
  CHECK(wpilib->width_m == Approx(builtin->width_m).epsilon(1e-3));
  for (std::size_t i = 0; i < builtin->tags.size(); ++i) {
    INFO("tag " << builtin->tags[i].id);
    CHECK(wpilib->tags[i].id == builtin->tags[i].id);
    CHECK((wpilib->tags[i].T_field_tag.t - builtin->tags[i].T_field_tag.t).norm() < 1e-3);  // inches rounded
    CHECK(fovea::geo::rotationDistanceRad(wpilib->tags[i].T_field_tag, builtin->tags[i].T_field_tag) < 1e-6);
  }
}

TEST_CASE("The 2023 layout reads with its own family and size", "[hal][layout][data]") {
  FOVEA_REQUIRE_DATA(file, "frc-field-layouts/2023-chargedup.json");
  auto layout = fovea::hal::loadFieldLayout(file.string(), "16h5", 0.1524);
  REQUIRE(layout.has_value());
  CHECK(layout->tags.size() == 8);
  CHECK(layout->family == "16h5");
  CHECK(layout->length_m == Approx(16.54175));
}

TEST_CASE("Bad layouts are refused with the JSON path", "[hal][layout]") {
  CHECK(errorOf(std::string(R"({"tags": [)") + kTag + "]}") == "ok");
  CHECK(errorOf(std::string(R"({"tags": [)") + kTag + "," + kTag + "]}") ==
        "duplicate tag ID | layout.json: $.tags[1].ID");
  CHECK(errorOf(R"({"tags": [{"ID": 2}]})") == "missing field | layout.json: $.tags[0].pose");
  CHECK(errorOf(R"({"field": {}})") == "missing field | layout.json: $.field.length");
  std::string zero = std::string(R"({"tags": [)") + kTag + "]}";
  zero.replace(zero.find("\"W\": 1"), 6, "\"W\": 0");
  CHECK(errorOf(zero) == "quaternion is zero | layout.json: $.tags[0].pose.rotation.quaternion");
}

TEST_CASE("A non-unit quaternion is normalised with a warning", "[hal][layout]") {
  std::string text = std::string(R"({"tags": [)") + kTag + "]}";
  text.replace(text.find("\"W\": 1"), 6, "\"W\": 2");
  auto doc = fovea::hal::json::parse(text, "layout.json");
  REQUIRE(doc.has_value());
  std::vector<std::string> warnings;
  auto layout = fovea::hal::parseFieldLayout(*doc, "layout.json", "36h11", 0.1651, &warnings);
  REQUIRE(layout.has_value());
  REQUIRE(warnings.size() == 1);
  CHECK(warnings[0].find("normalised") != std::string::npos);
  CHECK((layout->tags[0].T_field_tag.R - Eigen::Matrix3d::Identity()).norm() < 1e-12);
}

TEST_CASE("Tag size must be positive and unknown built-ins are named", "[hal][layout]") {
  auto doc = fovea::hal::json::parse(R"({"tags": []})", "layout.json");
  REQUIRE(doc.has_value());
  CHECK_FALSE(fovea::hal::parseFieldLayout(*doc, "layout.json", "36h11", 0.0).has_value());
  auto missing = fovea::hal::loadFieldLayout("builtin:2019-deepspace");
  REQUIRE_FALSE(missing.has_value());
  CHECK(missing.error().code == fovea::Errc::kNotFound);
}
