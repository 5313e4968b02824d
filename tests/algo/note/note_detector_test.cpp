// Tests of the Note detector on images drawn here: projected tori placed on the floor, distractors, bad input, capacity, allocation.
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "algo/note/render.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/note/note_detector.hpp"
#include "support/alloc_counter.hpp"

using namespace fovea;
using fovea::test::BgrImage;

namespace {
// A 640x480 camera (f = 500 px, hfov 65 deg) 0.5 m up, 0.2 m forward, pitched 15 deg down, with mild distortion.
geo::CameraIntrinsics camera640() {
  geo::CameraIntrinsics k = geo::intrinsicsFromHfov(640, 480, 2 * std::atan(320.0 / 500.0));
  k.model = geo::DistortionModel::kRadTan5;
  k.dist[0] = -0.05;
  k.dist[1] = 0.01;
  return k;
}
geo::Pose3d mount640() {
  return geo::T_robot_cameraFromMount<double>(0.2, 0.0, 0.5, 0, 15.0 * std::numbers::pi / 180.0, 0);
}
note::Config config640() {
  note::Config c;
  c.width_px = 640;
  c.height_px = 480;
  return c;
}
}  // namespace

TEST_CASE("Notes drawn on the floor are found and placed by the calibrated ray within 3 percent", "[algo][note]") {
  // The synthetic torus check of issue 5 (the simulator's note grid is in tests/fw/note/note_sim_test.cpp):
  // Notes 0.8 m to 4 m ahead at several bearings, one per frame, projected from the known mount; method (b) must
  // land within 3 % of distance.
  const auto k = camera640();
  const auto T = mount640();
  auto det = note::NoteDetector::make(config640(), {k, T});
  REQUIRE(det.has_value());
  int in_view = 0, found = 0;
  double worst_rel = 0, sum_rel_seed = 0;
  for (double d : {0.8, 1.2, 1.8, 2.5, 3.2, 4.0}) {
    for (double bearing_deg : {-20.0, 0.0, 15.0}) {
      const double b = bearing_deg * std::numbers::pi / 180.0;
      const double x = d * std::cos(b), y = d * std::sin(b);
      BgrImage img(640, 480);
      if (!fovea::test::drawNote(img, k, T, x, y)) continue;
      ++in_view;
      note::NoteResult r;
      REQUIRE(det->process(img.view(), r).has_value());
      if (r.count < 1) continue;
      ++found;
      const auto& n = r.notes[r.best];
      CHECK(n.method == note::PlacementMethod::kRay);
      const double err = std::hypot(n.position.x_m - x, n.position.y_m - y);
      worst_rel = std::max(worst_rel, err / d);
      sum_rel_seed += std::hypot(n.seed.x_m - x, n.seed.y_m - y) / d;
      CHECK(n.position.distance_m == Approx(std::hypot(x, y)).epsilon(0.03));
      CHECK(n.position.bearing_rad == Approx(std::atan2(y, x)).margin(0.03));
    }
  }
  INFO("in view " << in_view << ", found " << found << ", worst ray error " << worst_rel * 100
                  << " % of distance, mean seed-method error " << 100 * sum_rel_seed / std::max(found, 1) << " %");
  CHECK(in_view >= 12);
  CHECK(found == in_view);
  CHECK(worst_rel <= 0.03);
}

TEST_CASE("Distractors that pass the colour test are not Notes", "[algo][note]") {
  const auto k = camera640();
  const auto T = mount640();
  auto det = note::NoteDetector::make(config640(), {k, T});
  REQUIRE(det.has_value());
  BgrImage img(640, 480);
  // A tall orange bar (a person, a pole), a long thin strip (alliance tape), a solid disc far too big for its floor
  // position, and a torn texture of orange dots.
  for (int y = 60; y < 260; ++y)
    for (int x = 40; x < 70; ++x) img.at(x, y) = fovea::test::kNoteOrange;
  for (int y = 400; y < 408; ++y)
    for (int x = 100; x < 500; ++x) img.at(x, y) = fovea::test::kNoteOrange;
  fovea::test::drawRing(img, 420, 300, 120, 60, 0.0);
  for (int y = 60; y < 160; y += 3)
    for (int x = 300; x < 420; x += 3) img.at(x, y) = img.at(x + 1, y) = fovea::test::kNoteOrange;
  note::NoteResult r;
  REQUIRE(det->process(img.view(), r).has_value());
  CHECK(r.count == 0);
  CHECK(r.best == -1);
}

TEST_CASE("A ring partly hidden behind a square is still found", "[algo][note]") {
  const auto k = camera640();
  const auto T = mount640();
  auto det = note::NoteDetector::make(config640(), {k, T});
  REQUIRE(det.has_value());
  BgrImage img(640, 480);
  REQUIRE(fovea::test::drawNote(img, k, T, 1.5, 0.0));
  // Find the ring's bounding box and cover its left quarter with a white square (a tag in front of it).
  int x_min = 640, x_max = 0;
  for (int y = 0; y < 480; ++y)
    for (int x = 0; x < 640; ++x)
      if (img.at(x, y) == fovea::test::kNoteOrange) { x_min = std::min(x_min, x); x_max = std::max(x_max, x); }
  const int cut = x_min + (x_max - x_min) / 4;
  for (int y = 0; y < 480; ++y)
    for (int x = x_min - 2; x <= cut; ++x) img.at(x, y) = Bgr8{250, 250, 250};
  note::NoteResult r;
  REQUIRE(det->process(img.view(), r).has_value());
  REQUIRE(r.count == 1);
  CHECK(r.notes[0].position.distance_m == Approx(std::hypot(1.5, 0.0)).epsilon(0.06));
}

TEST_CASE("Notes are ranked by size over distance and cut at max_notes", "[algo][note]") {
  const auto k = camera640();
  const auto T = mount640();
  auto cfg = config640();
  cfg.max_notes = 2;
  auto det = note::NoteDetector::make(cfg, {k, T});
  REQUIRE(det.has_value());
  BgrImage img(640, 480);
  REQUIRE(fovea::test::drawNote(img, k, T, 3.0, 0.6));
  REQUIRE(fovea::test::drawNote(img, k, T, 1.2, -0.2));
  REQUIRE(fovea::test::drawNote(img, k, T, 2.2, -0.7));
  note::NoteResult r;
  REQUIRE(det->process(img.view(), r).has_value());
  CHECK(r.candidates == 3);
  REQUIRE(r.count == 2);
  CHECK(r.dropped_notes == 1);
  CHECK(r.best == 0);
  CHECK(r.notes[0].position.distance_m == Approx(std::hypot(1.2, 0.2)).epsilon(0.03));
  CHECK(r.notes[0].score > r.notes[1].score);
}

TEST_CASE("The 12 over 14 ring correction shrinks the reported ellipse", "[algo][note]") {
  BgrImage img(320, 240);
  fovea::test::drawRing(img, 160, 120, 70, 30, 0.6);
  note::Config c;
  c.width_px = 320;
  c.height_px = 240;
  auto plain = note::NoteDetector::make(c);
  c.ring_correction = true;
  auto corrected = note::NoteDetector::make(c);
  REQUIRE(plain.has_value());
  REQUIRE(corrected.has_value());
  note::NoteResult a, b;
  REQUIRE(plain->process(img.view(), a).has_value());
  REQUIRE(corrected->process(img.view(), b).has_value());
  REQUIRE(a.count == 1);
  REQUIRE(b.count == 1);
  CHECK(a.notes[0].method == note::PlacementMethod::kNone);  // no calibration: pixels only
  CHECK(a.notes[0].ellipse.a == Approx(70).margin(2.0));
  CHECK(b.notes[0].ellipse.a == Approx(a.notes[0].ellipse.a * 12.0 / 14.0).epsilon(1e-9));
  CHECK(b.notes[0].ellipse.b == Approx(a.notes[0].ellipse.b - a.notes[0].ellipse.a * 2.0 / 14.0).epsilon(1e-9));
}

TEST_CASE("Exclusion regions hide the robot's own bumper", "[algo][note]") {
  BgrImage img(320, 240);
  fovea::test::drawRing(img, 160, 190, 60, 25, 0.6);
  note::Config c;
  c.width_px = 320;
  c.height_px = 240;
  auto open = note::NoteDetector::make(c);
  c.exclusions[0] = note::rectangleRegion(0, 150, 320, 90);
  c.exclusion_count = 1;
  auto masked = note::NoteDetector::make(c);
  REQUIRE(open.has_value());
  REQUIRE(masked.has_value());
  note::NoteResult a, b;
  REQUIRE(open->process(img.view(), a).has_value());
  REQUIRE(masked->process(img.view(), b).has_value());
  CHECK(a.count == 1);
  CHECK(b.count == 0);
}

TEST_CASE("Bad frames and bad configs give clear errors", "[algo][note]") {
  auto det = note::NoteDetector::make(config640());
  REQUIRE(det.has_value());
  note::NoteResult r;
  const auto empty = det->process(BgrView{}, r);
  REQUIRE_FALSE(empty.has_value());
  CHECK(empty.error().code == Errc::kBadInput);
  BgrImage small(320, 240);
  const auto wrong = det->process(small.view(), r);
  REQUIRE_FALSE(wrong.has_value());
  CHECK(wrong.error().code == Errc::kBadInput);
  CHECK(std::string(wrong.error().contextView()).find("320x240") != std::string::npos);

  const auto refuse = [](auto edit) {
    note::Config c;
    edit(c);
    auto made = note::NoteDetector::make(c);
    return !made.has_value() && made.error().code == Errc::kInvalidConfig;
  };
  CHECK(refuse([](note::Config& c) { c.hsv.h_high = 180; }));
  CHECK(refuse([](note::Config& c) { c.hsv.h_low = -3; }));
  CHECK(refuse([](note::Config& c) { c.hsv.s_high = 300; }));
  CHECK(refuse([](note::Config& c) { c.hsv.v_low = -1; }));
  CHECK(refuse([](note::Config& c) { c.min_area_px = -5; }));
  CHECK(refuse([](note::Config& c) { c.blur_radius_px = -1; }));
  CHECK(refuse([](note::Config& c) { c.width_px = -640; }));
  CHECK(refuse([](note::Config& c) { c.blob_capacity = -1; }));
  CHECK(refuse([](note::Config& c) { c.max_notes = note::kMaxNotes + 1; }));
  CHECK(refuse([](note::Config& c) { c.downsample = 3; }));
  CHECK(refuse([](note::Config& c) { c.exclusion_count = 1; }));  // a region with no vertices
  CHECK(refuse([](note::Config& c) { c.min_axis_ratio = 0.9; c.max_axis_ratio = 0.5; }));
  // A calibration of another size than the frames.
  auto k = camera640();
  note::Config c;
  auto mismatch = note::NoteDetector::make(c, {k, mount640()});
  REQUIRE_FALSE(mismatch.has_value());
  CHECK(mismatch.error().code == Errc::kInvalidConfig);
}

TEST_CASE("Ten thousand tiny blobs stay within the blob capacity with counted drops", "[algo][note]") {
  BgrImage img(400, 400);
  for (int y = 1; y < 400; y += 4)
    for (int x = 1; x < 400; x += 4) img.at(x, y) = fovea::test::kNoteOrange;  // 100 x 100 = 10 000 single pixels
  note::Config c;
  c.width_px = 400;
  c.height_px = 400;
  c.downsample = 1;
  c.blur = note::BlurMode::kNone;
  c.min_area_px = 1;
  c.blob_capacity = 64;
  auto det = note::NoteDetector::make(c);
  REQUIRE(det.has_value());
  note::NoteResult r;
  REQUIRE(det->process(img.view(), r).has_value());
  CHECK(r.blobs.components == 10000);
  CHECK(det->workspace().finalMask().width() == 400);
  CHECK(r.blobs.dropped_full == 10000 - 64);
  CHECK(r.count == 0);
  // With the default minimum area they never enter the table: counted as too small instead.
  c.min_area_px = 300;
  auto det2 = note::NoteDetector::make(c);
  REQUIRE(det2.has_value());
  REQUIRE(det2->process(img.view(), r).has_value());
  CHECK(r.blobs.too_small == 10000);
  CHECK(r.blobs.dropped_full == 0);
}

TEST_CASE("The note detector allocates nothing over 1000 frames", "[algo][note][nomalloc]") {
  // Small frames (96x64) keep 1000 frames quick under ASan and qemu; every stage runs, calibration included.
  const geo::CameraIntrinsics k = geo::intrinsicsFromHfov(96, 64, 1.1);
  const geo::Pose3d T = geo::T_robot_cameraFromMount<double>(0, 0, 0.5, 0, 0.3, 0);
  note::Config c;
  c.width_px = 96;
  c.height_px = 64;
  c.min_area_px = 100;
  c.max_size_ratio = 0;
  c.max_range_m = 0;
  c.blur_radius_px = 2;  // the rings here are 3 px thick at half resolution
  c.exclusions[0] = note::rectangleRegion(0, 58, 96, 6);
  c.exclusion_count = 1;
  auto det = note::NoteDetector::make(c, {k, T});
  REQUIRE(det.has_value());
  BgrImage a(96, 64), b(96, 64);
  fovea::test::drawRing(a, 48, 30, 30, 14, 0.6);
  fovea::test::drawRing(b, 55, 35, 28, 13, 0.6);
  for (int y = 3; y < 20; y += 3)
    for (int x = 3; x < 20; x += 3) b.at(x, y) = fovea::test::kNoteOrange;
  // A third frame whose blob fails the filters, so the split pass (a second labelling) runs too.
  BgrImage welded(96, 64);
  fovea::test::drawRing(welded, 30, 30, 22, 12, 0.6);
  fovea::test::drawRing(welded, 30 + 46, 30, 22, 12, 0.6);
  for (int y = 10; y < 50; ++y) welded.at(52, y) = fovea::test::kNoteOrange;
  note::NoteResult r;
  REQUIRE(det->process(a.view(), r).has_value());  // warm-up
  REQUIRE(det->process(welded.view(), r).has_value());
  int found = 0, split_passes = 0;
  fovea::test::AllocGuard guard;
  for (int i = 0; i < 1000; ++i) {
    const BgrImage& img = i % 3 == 0 ? a : (i % 3 == 1 ? b : welded);
    if (!det->process(img.view(), r).has_value()) break;
    found += r.count;
    split_passes += r.split_blobs.runs > 0 ? 1 : 0;
  }
  const auto counts = guard.counts();
  CHECK(counts.allocations == 0);
  CHECK(found >= 666);
  CHECK(split_passes >= 333);
}

TEST_CASE("Two Notes the blur welds together are split again in the unblurred mask", "[algo][note]") {
  // Two rings 4 px apart: the majority filter (radius 3 at half resolution) fills the gap, and the welded blob
  // fails the shape filters; the split pass finds both rings in the threshold AND blurred mask.
  BgrImage img(640, 480);
  fovea::test::drawRing(img, 250, 240, 60, 26, 0.6);
  fovea::test::drawRing(img, 250 + 124, 240, 60, 26, 0.6);  // outer edges 4 px apart
  auto cfg = config640();
  cfg.split_min_explained = 0;
  auto plain = note::NoteDetector::make(cfg);
  REQUIRE(plain.has_value());
  note::NoteResult r;
  REQUIRE(plain->process(img.view(), r).has_value());
  CHECK(r.count == 0);  // one welded blob, turned down
  REQUIRE(r.blobs.components - r.blobs.too_small == 1);

  cfg.split_min_explained = 0.5;
  auto split = note::NoteDetector::make(cfg);
  REQUIRE(split.has_value());
  REQUIRE(split->process(img.view(), r).has_value());
  REQUIRE(r.count == 2);
  CHECK(r.rejected.split == 1);
  const double x0 = std::min(r.notes[0].ellipse.cx, r.notes[1].ellipse.cx);
  const double x1 = std::max(r.notes[0].ellipse.cx, r.notes[1].ellipse.cx);
  CHECK(x0 == Approx(250).margin(2));
  CHECK(x1 == Approx(374).margin(2));
  // The verdicts: the welded blob marked split, followed by its two accepted pieces.
  const auto verdicts = split->lastVerdicts();
  int pieces = 0, split_blobs = 0;
  for (const auto& v : verdicts) {
    pieces += v.piece && v.verdict == note::Verdict::kAccepted ? 1 : 0;
    split_blobs += v.verdict == note::Verdict::kSplit ? 1 : 0;
  }
  CHECK(pieces == 2);
  CHECK(split_blobs == 1);
}

TEST_CASE("Two Notes one behind the other are turned down by the silhouette height, not placed as one", "[algo][note]") {
  // From 0.3 m up, a Note 1 m behind another at 2.5 m overlaps it in the image: one blob of a Note's width and
  // about twice its height. The semi-minor size check refuses it (it would be a Note placed between the two).
  const geo::CameraIntrinsics k = camera640();
  const geo::Pose3d T = geo::T_robot_cameraFromMount<double>(0.2, 0.0, 0.3, 0, 6.0 * std::numbers::pi / 180.0, 0);
  auto det = note::NoteDetector::make(config640(), {k, T});
  REQUIRE(det.has_value());
  BgrImage one(640, 480), two(640, 480);
  REQUIRE(fovea::test::drawNote(one, k, T, 2.5, 0.0));
  REQUIRE(fovea::test::drawNote(two, k, T, 2.5, 0.0));
  REQUIRE(fovea::test::drawNote(two, k, T, 3.3, 0.0));
  note::NoteResult r;
  REQUIRE(det->process(one.view(), r).has_value());
  REQUIRE(r.count == 1);  // a single Note passes the same check
  CHECK(r.notes[0].position.distance_m == Approx(2.5).epsilon(0.03));
  REQUIRE(det->process(two.view(), r).has_value());
  for (int i = 0; i < r.count; ++i) {
    // Whatever is reported must be one of the two Notes, not a blend of them.
    const double d = r.notes[i].position.distance_m;
    CHECK((std::abs(d - 2.5) < 0.1 || std::abs(d - 3.3) < 0.12));
  }
}
