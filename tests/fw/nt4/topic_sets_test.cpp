// Tests for the topic-set payloads: the packed PhotonPipelineResult and Limelight's arrays against
// hand-computed fixtures, the transform helpers, and the board switches.
#include "fovea/fw/nt4/topic_sets.hpp"

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

using namespace fovea::fw::nt4;

namespace {

std::vector<std::uint8_t> fromHex(std::string_view hex) {
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i + 1 < hex.size(); i += 2) {
    out.push_back(static_cast<std::uint8_t>(std::stoi(std::string(hex.substr(i, 2)), nullptr, 16)));
  }
  return out;
}

CameraSnapshot photonSnapshot() {
  CameraSnapshot s;
  s.tag_count = 1;
  TagObservation& t = s.tags[0];
  t.id = 7;
  t.tx_deg = 1.5;
  t.ty_deg = -2.25;
  t.area_percent = 0.5;
  t.skew_deg = 0;
  t.ambiguity = 0.125;
  t.T_camera_tag_best = {1, 2, 3, 1, 0, 0, 0};
  t.T_camera_tag_alt = {4, 5, 6, 0, 1, 0, 0};
  t.corners_px = {{{10, 20}, {30, 20}, {30, 40}, {10, 40}}};
  t.used_in_pose = true;
  s.has_multitag = true;
  s.T_field_camera = {7, 8, 9, 1, 0, 0, 0};
  s.multitag_reprojection_px = 0.5;
  return s;
}

}  // namespace

TEST_CASE("PhotonPipelineResult packs byte for byte", "[fw][nt4]") {
  // Fixture computed independently with Python's struct module, little-endian: '<qqqq' metadata (42, 1000000,
  // 1002000, 5000), '<b' 1 target, '<dddd' yaw pitch area skew, '<ii' id 7 and -1, '<f' -1.0, 2 x '<7d'
  // transforms, '<d' ambiguity, 2 x ('<b' 4, '<8d' corners), '<b' 1 (multi-tag present), 2 x '<7d', '<ddd'
  // 0.5 0.5 0.0, '<b' 1, '<h' 7: 467 bytes.
  const auto expected = fromHex(
      "2a0000000000000040420f0000000000104a0f0000000000881300000000000001000000000000f83f00000000000002"
      "c0000000000000e03f000000000000000007000000ffffffff000080bf000000000000f03f0000000000000040000000"
      "0000000840000000000000f03f0000000000000000000000000000000000000000000000000000000000001040000000"
      "000000144000000000000018400000000000000000000000000000f03f00000000000000000000000000000000000000"
      "000000c03f04000000000000244000000000000034400000000000003e4000000000000034400000000000003e400000"
      "0000000044400000000000002440000000000000444004000000000000244000000000000034400000000000003e4000"
      "000000000034400000000000003e40000000000000444000000000000024400000000000004440010000000000001c40"
      "00000000000020400000000000002240000000000000f03f000000000000000000000000000000000000000000000000"
      "0000000000001c4000000000000020400000000000002240000000000000f03f00000000000000000000000000000000"
      "0000000000000000000000000000e03f000000000000e03f0000000000000000010700");
  REQUIRE(expected.size() == 467);
  std::array<std::uint8_t, kPhotonResultMaxBytes> out{};
  const PhotonMetadata meta{.sequence = 42, .capture_us = 1'000'000, .publish_us = 1'002'000, .since_last_pong_us = 5000};
  const std::size_t n = packPhotonResult(photonSnapshot(), meta, out);
  REQUIRE(n == expected.size());
  CHECK(std::equal(expected.begin(), expected.end(), out.begin()));
}

TEST_CASE("An empty PhotonPipelineResult is metadata, no targets, no multi-tag", "[fw][nt4]") {
  std::array<std::uint8_t, kPhotonResultMaxBytes> out{};
  const std::size_t n = packPhotonResult(CameraSnapshot{}, PhotonMetadata{.sequence = 1, .capture_us = 2,
                                                                          .publish_us = 3, .since_last_pong_us = 4},
                                         out);
  REQUIRE(n == 34);
  CHECK(out[32] == 0);  // target count
  CHECK(out[33] == 0);  // multi-tag absent
}

TEST_CASE("A full PhotonPipelineResult fits its documented capacity", "[fw][nt4]") {
  CameraSnapshot s = photonSnapshot();
  s.tag_count = CameraSnapshot::kMaxTags;
  for (auto& t : s.tags) t = s.tags[0];
  std::array<std::uint8_t, kPhotonResultMaxBytes> out{};
  const std::size_t n = packPhotonResult(s, PhotonMetadata{}, out);
  CHECK(n == 32 + 1 + 16 * 294 + 1 + 112 + 24 + 1 + 16 * 2);
  std::array<std::uint8_t, 100> small{};
  CHECK(packPhotonResult(s, PhotonMetadata{}, small) == 0);
}

TEST_CASE("The PhotonVision schema names carry the issue's UUID", "[fw][nt4]") {
  const auto schemas = photonSchemas();
  REQUIRE_FALSE(schemas.empty());
  CHECK(schemas.back().name == "photonstruct:PhotonPipelineResult:4b2ff16a964b5e2bf04be0c1454d91c4");
  CHECK(kPhotonResultUuid == "4b2ff16a964b5e2bf04be0c1454d91c4");
  // Every nested photonstruct the result's schema names is itself published.
  for (const auto& e : schemas) {
    std::string_view text = e.schema;
    for (std::size_t pos = 0; (pos = text.find(':', pos)) != std::string_view::npos; ++pos) {
      const std::size_t start = text.rfind(';', pos) == std::string_view::npos ? 0 : text.rfind(';', pos) + 1;
      std::string type(text.substr(start, pos + 33 - start));
      if (type.starts_with("optional ")) type = type.substr(9);
      bool found = false;
      for (const auto& other : schemas) found = found || other.name == "photonstruct:" + type;
      INFO(type);
      CHECK(found);
    }
  }
}

TEST_CASE("Limelight botpose arrays for the three origins", "[fw][nt4]") {
  CameraSnapshot s;
  s.has_pose = true;
  const double h = std::sqrt(0.5);
  s.T_field_robot = {10, 3, 0, h, 0, 0, h};  // yaw 90 degrees
  s.capture_latency_us = 1000;
  s.processing_latency_us = 19000;
  s.tag_count = 2;
  s.tags[0].id = 3;
  s.tags[0].tx_deg = -4;
  s.tags[0].ty_deg = 2;
  s.tags[0].area_percent = 1.0;
  s.tags[0].distance_camera_m = 2.0;
  s.tags[0].distance_robot_m = 2.2;
  s.tags[0].ambiguity = 0.1;
  s.tags[0].T_camera_tag_best = {2, 0, 0, 1, 0, 0, 0};
  s.tags[1].id = 4;
  s.tags[1].area_percent = 0.5;
  s.tags[1].distance_camera_m = 3.0;
  s.tags[1].T_camera_tag_best = {2, 1.5, 2, 1, 0, 0, 0};
  const FieldSize field;  // 16.541 x 8.211
  std::array<double, kLimelightBotposeMax> out{};
  // Hand-computed: header [x, y, z, roll, pitch, yaw, latency 20 ms, 2 tags, span sqrt(1.5^2 + 2^2) = 2.5,
  // mean distance 2.5, mean area 0.75], then 7 per tag.
  REQUIRE(limelightBotpose(s, LimelightOrigin::kBlue, field, out) == 25);
  const std::array<double, 25> blue = {10, 3, 0, 0, 0, 90, 20, 2, 2.5, 2.5, 0.75, 3, -4, 2, 1.0, 2.0, 2.2, 0.1,
                                       4, 0, 0, 0.5, 3.0, 0, 0};
  for (std::size_t i = 0; i < blue.size(); ++i) {
    INFO("element " << i);
    CHECK(out[i] == Approx(blue[i]).margin(1e-9));
  }
  REQUIRE(limelightBotpose(s, LimelightOrigin::kFieldCenter, field, out) == 25);
  CHECK(out[0] == Approx(10 - 8.2705));
  CHECK(out[1] == Approx(3 - 4.1055));
  CHECK(out[5] == Approx(90));
  REQUIRE(limelightBotpose(s, LimelightOrigin::kRed, field, out) == 25);
  CHECK(out[0] == Approx(6.541));
  CHECK(out[1] == Approx(5.211));
  CHECK(out[5] == Approx(-90));
  std::array<double, 7 * CameraSnapshot::kMaxTags> raw{};
  REQUIRE(limelightRawFiducials(s, raw) == 14);
  CHECK(raw[7] == 4);
  CHECK(raw[4] == 2.0);
  CHECK(primaryTag(s) == 0);
  s.has_pose = false;
  CHECK(limelightBotpose(s, LimelightOrigin::kBlue, field, out) == 0);  // no pose: an empty array
}

TEST_CASE("Limelight camera space is OpenCV axes with roll pitch yaw in degrees", "[fw][nt4]") {
  std::array<double, 6> out{};
  // A tag 2 m ahead, 1 m left, 0.5 m up in WPILib camera axes is at x -1 (left), y -0.5 (up), z 2 in OpenCV's.
  toLimelightSpace(Transform3{2, 1, 0.5, 1, 0, 0, 0}, out);
  CHECK(out[0] == Approx(-1));
  CHECK(out[1] == Approx(-0.5));
  CHECK(out[2] == Approx(2));
  CHECK(out[3] == Approx(0).margin(1e-9));
  // A 30-degree yaw about WPILib's up axis is a -30-degree rotation about OpenCV's down axis (its pitch).
  const double a = 15.0 * std::numbers::pi / 180.0;
  toLimelightSpace(Transform3{0, 0, 0, std::cos(a), 0, 0, std::sin(a)}, out);
  CHECK(out[3] == Approx(0).margin(1e-9));
  CHECK(out[4] == Approx(-30));
  CHECK(out[5] == Approx(0).margin(1e-9));
  // inverse() undoes a transform.
  const Transform3 T{1, 2, 3, std::cos(a), 0, 0, std::sin(a)};
  const Transform3 I = inverse(inverse(T));
  CHECK(I.x_m == Approx(1));
  CHECK(I.y_m == Approx(2));
  CHECK(I.qz == Approx(std::sin(a)));
  const Transform3 inv = inverse(T);
  // R^T t for a 30-degree yaw: x' = -(cos30 * 1 + sin30 * 2), y' = -(-sin30 * 1 + cos30 * 2), z' = -3.
  CHECK(inv.x_m == Approx(-(std::cos(2 * a) * 1 + std::sin(2 * a) * 2)));
  CHECK(inv.y_m == Approx(-(-std::sin(2 * a) * 1 + std::cos(2 * a) * 2)));
  CHECK(inv.z_m == Approx(-3));
}

TEST_CASE("Topic sets come from the board camera entry", "[fw][nt4]") {
  auto parse = [](const std::string& text) {
    auto doc = fovea::hal::json::parse(text, "board.json");
    REQUIRE(doc.has_value());
    const fovea::hal::json::Where where("board.json", *doc);
    return parseTopicSets(where);
  };
  auto defaults = parse(R"({"name":"front"})");
  REQUIRE(defaults.has_value());
  CHECK(*defaults == TopicSets{});
  auto all = parse(R"({"nt4":{"sets":["seed","limelight","photonvision"],"limelight_name":"shooter"}})");
  REQUIRE(all.has_value());
  CHECK_FALSE(all->fovea);
  CHECK(all->seed);
  CHECK(all->limelight);
  CHECK(all->photonvision);
  CHECK(all->limelight_name == "shooter");
  auto bad = parse(R"({"nt4":{"sets":["fovea","glowworm"]}})");
  REQUIRE_FALSE(bad.has_value());
  CHECK(std::string(bad.error().contextView()).find("$.nt4.sets[1]") != std::string::npos);
  CHECK_FALSE(parse(R"({"nt4":{"sets":"fovea"}})").has_value());
  CHECK_FALSE(parse(R"({"nt4":{"limelight_name":5}})").has_value());
}
