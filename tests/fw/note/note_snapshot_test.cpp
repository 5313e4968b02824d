// The note pipeline's hand-off to the daemon: snapshots (byte copies of a frame's result read back as the same
// JSON) and the NT4 publisher's record (robot-frame notes, best first), without allocating.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstddef>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>

#include "algo/note/render.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/fw/pipeline.hpp"
#include "support/alloc_counter.hpp"
#include "support/frames.hpp"

using namespace fovea;

namespace {

// A 640x480 camera, 0.5 m up, 0.2 m ahead of the robot's centre, pitched 15 deg down (as in the detector tests).
fw::PipelineSetup calibratedSetup() {
  fw::PipelineSetup setup;
  setup.camera_name = "front";
  setup.intrinsics = geo::intrinsicsFromHfov(640, 480, 2 * std::atan(320.0 / 500.0));
  setup.T_robot_camera = geo::T_robot_cameraFromMount<double>(0.2, 0.0, 0.5, 0, 15.0 * std::numbers::pi / 180.0, 0);
  return setup;
}

hal::Frame bgrFrame(const test::BgrImage& img) {
  return test::bgrFrame(reinterpret_cast<const std::uint8_t*>(img.pixels.data()), img.width, img.height, 3 * img.width);
}

// Slot memory as the daemon gives it: snapshotBytes() bytes aligned to max_align_t.
struct Slot {
  explicit Slot(std::size_t bytes)
      : storage(std::make_unique<std::max_align_t[]>(bytes / sizeof(std::max_align_t) + 1)) {}
  std::unique_ptr<std::max_align_t[]> storage;
  [[nodiscard]] void* data() const { return storage.get(); }
};

}  // namespace

TEST_CASE("Note snapshots read back as the JSON of their own frame", "[fw][note][snapshot]") {
  auto p = fw::makePipeline("note", calibratedSetup());
  REQUIRE(p.has_value());
  fw::FramePipeline& pipe = **p;
  REQUIRE(pipe.snapshotBytes() > 0);
  test::BgrImage two(640, 480), none(640, 480);
  REQUIRE(test::drawNote(two, calibratedSetup().intrinsics, calibratedSetup().T_robot_camera, 1.4, 0.3));
  REQUIRE(test::drawNote(two, calibratedSetup().intrinsics, calibratedSetup().T_robot_camera, 2.6, -0.5));

  Slot slot_two(pipe.snapshotBytes()), slot_none(pipe.snapshotBytes());
  REQUIRE(pipe.process(bgrFrame(two)).has_value());
  nlohmann::json direct_two;
  pipe.resultJson(direct_two);
  pipe.snapshot(slot_two.data());
  REQUIRE(direct_two["notes"].size() == 2);

  REQUIRE(pipe.process(bgrFrame(none)).has_value());
  nlohmann::json direct_none;
  pipe.resultJson(direct_none);
  pipe.snapshot(slot_none.data());
  CHECK(direct_none["notes"].empty());

  // The logger writes a slot after the camera thread has moved on: the slot, not the pipeline, holds the frame.
  nlohmann::json from_two, from_none;
  pipe.snapshotJson(slot_two.data(), from_two);
  pipe.snapshotJson(slot_none.data(), from_none);
  CHECK(from_two == direct_two);
  CHECK(from_two.dump() == direct_two.dump());
  CHECK(from_none == direct_none);
}

TEST_CASE("Published notes are the placed notes in the robot frame, best first", "[fw][note][snapshot]") {
  const fw::PipelineSetup setup = calibratedSetup();
  auto p = fw::makePipeline("note", setup);
  REQUIRE(p.has_value());
  test::BgrImage img(640, 480);
  // Left and ahead, right and farther, near and right: three notes at known robot-frame positions.
  REQUIRE(test::drawNote(img, setup.intrinsics, setup.T_robot_camera, 1.3, 0.35));
  REQUIRE(test::drawNote(img, setup.intrinsics, setup.T_robot_camera, 2.8, -0.6));
  REQUIRE(test::drawNote(img, setup.intrinsics, setup.T_robot_camera, 1.9, -0.1));
  REQUIRE((*p)->process(bgrFrame(img)).has_value());
  nlohmann::json j;
  (*p)->resultJson(j);
  REQUIRE(j["notes"].size() == 3);

  fw::nt4::CameraSnapshot s;
  s.sequence = 42;  // the daemon's fields stay as they are
  s.tag_count = 2;
  s.notes[5].x_m = 9.0;  // stale entries from an earlier frame are cleared
  (*p)->fillPublished(s);
  CHECK(s.sequence == 42);
  CHECK(s.tag_count == 2);
  REQUIRE(s.note_count == 3);
  CHECK(s.notes[5].x_m == 0.0);
  for (std::size_t i = 0; i < 3; ++i) {
    const auto& o = s.notes[i];
    const auto& n = j["notes"][i];
    CHECK(o.x_m == n["x_m"].get<double>());
    CHECK(o.y_m == n["y_m"].get<double>());
    CHECK(o.distance_m == n["distance_m"].get<double>());
    CHECK(o.bearing_rad == n["bearing_rad"].get<double>());
    CHECK(o.score == n["score"].get<double>());
    CHECK(o.distance_m == Approx(std::hypot(o.x_m, o.y_m)));
    CHECK(o.bearing_rad == Approx(std::atan2(o.y_m, o.x_m)));
    if (i > 0) CHECK(o.score <= s.notes[i - 1].score);
  }
  // The best is the nearest here (size over distance): (1.3, 0.35), to the left (y > 0, bearing > 0).
  CHECK(s.notes[0].x_m == Approx(1.3).margin(0.05));
  CHECK(s.notes[0].y_m == Approx(0.35).margin(0.05));
  CHECK(s.notes[0].bearing_rad > 0);
  bool right_far = false;
  for (std::size_t i = 0; i < 3; ++i) {
    right_far = right_far || (std::abs(s.notes[i].x_m - 2.8) < 0.1 && std::abs(s.notes[i].y_m + 0.6) < 0.1);
  }
  CHECK(right_far);

  // Nothing in view: note_count 0, every entry zero.
  test::BgrImage blank(640, 480);
  REQUIRE((*p)->process(bgrFrame(blank)).has_value());
  (*p)->fillPublished(s);
  CHECK(s.note_count == 0);
  CHECK(s.notes[0].x_m == 0.0);
  CHECK(s.notes[0].score == 0.0);
}

TEST_CASE("Without a calibration no note is published (no floor position)", "[fw][note][snapshot]") {
  fw::PipelineSetup setup;
  setup.options = {{"width_px", "640"}, {"height_px", "480"}};
  auto p = fw::makePipeline("note", setup);
  REQUIRE(p.has_value());
  test::BgrImage img(640, 480);
  const fw::PipelineSetup cal = calibratedSetup();
  REQUIRE(test::drawNote(img, cal.intrinsics, cal.T_robot_camera, 1.5, 0.0));
  REQUIRE((*p)->process(bgrFrame(img)).has_value());
  nlohmann::json j;
  (*p)->resultJson(j);
  REQUIRE(j["notes"].size() == 1);
  CHECK(j["notes"][0]["method"] == "none");
  fw::nt4::CameraSnapshot s;
  (*p)->fillPublished(s);
  CHECK(s.note_count == 0);
}

TEST_CASE("The note pipeline's frame, snapshot and publish allocate nothing over 1000 frames",
          "[fw][note][snapshot][nomalloc]") {
  const fw::PipelineSetup setup = calibratedSetup();
  auto p = fw::makePipeline("note", setup);
  REQUIRE(p.has_value());
  test::BgrImage a(640, 480), b(640, 480);
  REQUIRE(test::drawNote(a, setup.intrinsics, setup.T_robot_camera, 1.5, 0.2));
  REQUIRE(test::drawNote(b, setup.intrinsics, setup.T_robot_camera, 2.2, -0.4));
  REQUIRE(test::drawNote(b, setup.intrinsics, setup.T_robot_camera, 1.2, 0.3));
  const hal::Frame fa = bgrFrame(a), fb = bgrFrame(b);
  Slot slot((*p)->snapshotBytes());
  fw::nt4::CameraSnapshot s;
  REQUIRE((*p)->process(fa).has_value());  // warm-up
  int published = 0;
  {
    test::AllocGuard guard;
    for (int i = 0; i < 1000; ++i) {
      if (!(*p)->process(i % 2 == 0 ? fa : fb).has_value()) break;
      (*p)->snapshot(slot.data());
      (*p)->fillPublished(s);
      published += s.note_count;
    }
    CHECK(guard.counts().allocations == 0);
  }
  CHECK(published == 1500);
}
