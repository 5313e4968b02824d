// Tests for fovea/algo/tags/tag_detector.hpp: libapriltag's pixel convention and corner order, the filters,
// the capacity drop, the decode-table size, bad configurations, and allocations.
#include "fovea/algo/tags/tag_detector.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <optional>
#include <opencv2/core.hpp>

#include "algo/tags/tag_render.hpp"
#include "support/alloc_counter.hpp"

using namespace fovea;
using fovea::geo::Vec2;

namespace {

using Corners = std::array<Vec2<double>, 4>;

/// An upright, slightly rotated and sheared quad of about `size` px around (cx, cy): BL, BR, TR, TL.
Corners quadAt(double cx, double cy, double size, double skew = 0.0) {
  const double h = size / 2;
  return {Vec2<double>(cx - h + skew, cy + h + 0.3), Vec2<double>(cx + h + 0.2, cy + h - skew),
          Vec2<double>(cx + h - skew, cy - h + 0.1), Vec2<double>(cx - h - 0.4, cy - h + skew)};
}

struct Scene {
  cv::Mat image;
  std::vector<std::pair<int, Corners>> tags;
};

Scene makeScene(int width, int height, const std::vector<std::pair<int, Corners>>& tags) {
  static const test::TagImages images;
  Scene s{cv::Mat(height, width, CV_8UC1, cv::Scalar(150)), tags};
  for (const auto& [id, corners] : tags) test::drawTag(s.image, images.image(id), images.borderOffset(), corners);
  return s;
}

GrayView viewOf(const cv::Mat& m) { return GrayView(m.ptr<std::uint8_t>(), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)); }

tags::TagDetector makeDetector(tags::DetectorConfig config) {
  auto d = tags::TagDetector::create(config);
  REQUIRE(d.has_value());
  return std::move(*d);
}

}  // namespace

TEST_CASE("libapriltag corners sit half a pixel off and the wrapper removes it", "[algo][tags]") {
  // Rendered tags with exactly known corners (OpenCV convention), decimate 1 and no edge refinement so the
  // corners are libapriltag's quad fit alone.
  const Scene scene = makeScene(320, 240, {{3, quadAt(90.3, 110.6, 70.0, 2.0)}, {11, quadAt(230.7, 120.2, 64.0, -3.0)}});
  auto detector = makeDetector({.decimate = 1.0F, .refine_edges = false});
  zarray_t* raw = detector.detectRaw(viewOf(scene.image));
  REQUIRE(zarray_size(raw) == 2);
  Vec2<double> raw_offset = Vec2<double>::Zero();
  for (int i = 0; i < zarray_size(raw); ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(raw, i, &det);
    const auto& truth = det->id == 3 ? scene.tags[0].second : scene.tags[1].second;
    for (int c = 0; c < 4; ++c) raw_offset += Vec2<double>(det->p[c][0], det->p[c][1]) - truth[std::size_t(c)];
  }
  raw_offset /= 8.0;
  INFO("libapriltag raw corner offset (px): " << raw_offset.transpose());
  // The fact the wrapper relies on: libapriltag's corners are about +0.5 px in x and in y.
  CHECK(raw_offset.x() > 0.3);
  CHECK(raw_offset.x() < 0.6);
  CHECK(raw_offset.y() > 0.3);
  CHECK(raw_offset.y() < 0.6);

  FixedVector<tags::TagDetection> table(8);
  tags::DetectionCounts counts;
  detector.collect(raw, scene.image.cols, scene.image.rows, nullptr, table, counts);
  tags::TagDetector::release(raw);
  REQUIRE(table.size() == 2);
  double worst = 0, mean_x = 0, mean_y = 0;
  for (const auto& d : table) {
    const auto& truth = d.id == 3 ? scene.tags[0].second : scene.tags[1].second;
    // Corner order: index 0 is the upright tag's bottom-left, then bottom-right, top-right, top-left.
    for (int c = 0; c < 4; ++c) {
      const Vec2<double> e = d.corners_px[std::size_t(c)] - truth[std::size_t(c)];
      worst = std::max(worst, e.norm());
      mean_x += e.x() / 8;
      mean_y += e.y() / 8;
    }
  }
  INFO("after the shift: mean (" << mean_x << ", " << mean_y << ") px, worst " << worst << " px");
  CHECK(std::abs(mean_x) < 0.1);
  CHECK(std::abs(mean_y) < 0.1);
  CHECK(worst < 0.35);
}

TEST_CASE("The detector filters by Hamming edge margin and layout and counts capacity drops", "[algo][tags]") {
  static const test::TagImages images;
  cv::Mat canvas(240, 400, CV_8UC1, cv::Scalar(150));
  // Tag 5 with one data bit flipped: Hamming 1.
  cv::Mat flipped = images.image(5);
  flipped.at<std::uint8_t>(4, 4) = static_cast<std::uint8_t>(255 - flipped.at<std::uint8_t>(4, 4));
  test::drawTag(canvas, flipped, images.borderOffset(), quadAt(60, 70, 60));
  test::drawTag(canvas, images.image(1), images.borderOffset(), quadAt(160, 70, 60));
  test::drawTag(canvas, images.image(2), images.borderOffset(), quadAt(260, 70, 60));
  test::drawTag(canvas, images.image(9), images.borderOffset(), quadAt(160, 170, 60));
  // Tag 4 near the right edge: its right corners 8 px inside the last column (a sliver of its white margin
  // left, as on a clipped real tag).
  test::drawTag(canvas, images.image(4), images.borderOffset(),
                {Vec2<double>(340, 200), Vec2<double>(391, 200), Vec2<double>(391, 140), Vec2<double>(340, 140)});
  const GrayView view = viewOf(canvas);

  tags::DetectionCounts counts;
  {
    auto detector = makeDetector({.bits_corrected = 1, .max_hamming = 0, .edge_margin_px = 10.0, .capacity = 8});
    FixedVector<tags::TagDetection> table(8);
    detector.detect(view, nullptr, table, counts);
    CHECK(counts.rejected_hamming == 1);
    CHECK(counts.rejected_edge == 1);
    CHECK(counts.kept == 3);
    CHECK(table.size() == 3);
  }
  {
    auto detector = makeDetector({.bits_corrected = 1, .max_hamming = 1, .edge_margin_px = 0.0, .capacity = 8});
    FixedVector<tags::TagDetection> table(8);
    detector.detect(view, nullptr, table, counts);
    CHECK(counts.kept == 5);
    bool saw_hamming_1 = false;
    for (const auto& d : table) saw_hamming_1 = saw_hamming_1 || (d.id == 5 && d.hamming == 1);
    CHECK(saw_hamming_1);
  }
  {
    // Layout with tags 1 and 9 only; capacity 1: one kept, one dropped and counted, 2 unknown IDs.
    geo::FieldLayout layout;
    layout.tags = {{1, {}}, {9, {}}};
    auto detector = makeDetector({.bits_corrected = 1, .max_hamming = 0, .edge_margin_px = 10.0, .capacity = 1});
    FixedVector<tags::TagDetection> table(1);
    detector.detect(view, &layout, table, counts);
    CHECK(counts.rejected_unknown_id == 1);  // tag 2 (5 and 4 went to Hamming and edge)
    CHECK(counts.kept == 1);
    CHECK(counts.dropped_capacity == 1);
    CHECK(table.dropped() == 1);
  }
  {
    // A decision margin above any real decode rejects everything.
    auto detector = makeDetector({.min_decision_margin = 1e6F, .edge_margin_px = 0.0});
    FixedVector<tags::TagDetection> table(8);
    detector.detect(view, nullptr, table, counts);
    CHECK(counts.kept == 0);
    CHECK(counts.rejected_margin == counts.raw - counts.rejected_hamming);
    CHECK(counts.rejected_margin >= 4);
  }
}

TEST_CASE("Bad detector settings are refused with the field named", "[algo][tags]") {
  auto message = [](const tags::DetectorConfig& c) {
    auto s = tags::validate(c);
    return s ? std::string("ok") : std::string(s.error().message);
  };
  CHECK(message({}) == "ok");
  CHECK(message({.bits_corrected = 4}).find("bits_corrected") != std::string::npos);
  CHECK(message({.threads = 0}).find("threads") != std::string::npos);
  CHECK(message({.decimate = 0.5F}).find("decimate") != std::string::npos);
  CHECK(message({.sigma = -1.0F}).find("sigma") != std::string::npos);
  CHECK(message({.bits_corrected = 1, .max_hamming = 2}).find("max_hamming") != std::string::npos);
  CHECK(message({.edge_margin_px = -1}).find("edge_margin") != std::string::npos);
  CHECK(message({.capacity = 0}).find("capacity") != std::string::npos);
  CHECK(tags::parseTagFamily("tag36h11").value() == tags::TagFamily::k36h11);
  CHECK(tags::parseTagFamily("16h5").value() == tags::TagFamily::k16h5);
  auto bad = tags::parseTagFamily("25h9");
  REQUIRE_FALSE(bad.has_value());
  CHECK(std::string(bad.error().contextView()) == "'25h9'");
}

TEST_CASE("The quick-decode table size matches what libapriltag allocates", "[algo][tags][nomalloc]") {
  constexpr double kMiB = 1024.0 * 1024.0;
  // The figures: ~35 MiB at 2 bits, over 1 GiB at 3 for tag36h11.
  CHECK(tags::quickDecodeTableBytes(tags::TagFamily::k36h11, 2) / kMiB == Approx(34.85).margin(0.1));
  CHECK(tags::quickDecodeTableBytes(tags::TagFamily::k36h11, 3) > std::uint64_t(1) << 30);
  for (int bits : {0, 1, 2}) {
    test::AllocGuard guard;
    auto d = tags::TagDetector::create({.bits_corrected = bits, .max_hamming = 0});
    const auto counted = guard.counts().bytes;
    REQUIRE(d.has_value());
    const auto expected = tags::quickDecodeTableBytes(tags::TagFamily::k36h11, bits);
    INFO("bits " << bits << ": allocated " << counted << " B, table " << expected << " B");
    CHECK(counted >= expected);
    CHECK(counted < expected + 64 * 1024);  // the family and detector structs are small
  }
}

TEST_CASE("Detectors of one family share one quick-decode table and either may go first", "[algo][tags][nomalloc]") {
  const Scene scene = makeScene(320, 240, {{3, quadAt(90, 110, 60)}});
  auto first = tags::TagDetector::create({.bits_corrected = 1, .max_hamming = 0});
  REQUIRE(first.has_value());
  std::uint64_t second_bytes = 0;
  std::optional<tags::TagDetector> second;
  {
    test::AllocGuard guard;
    auto made = tags::TagDetector::create({.bits_corrected = 1, .max_hamming = 0});
    second_bytes = guard.counts().bytes;
    REQUIRE(made.has_value());
    second.emplace(std::move(*made));
  }
  INFO("the second detector allocated " << second_bytes << " B");
  CHECK(second_bytes < tags::quickDecodeTableBytes(tags::TagFamily::k36h11, 1) / 4);  // no second table
  // The first goes; the second still decodes with the table the first built.
  { tags::TagDetector gone(std::move(*first)); }
  FixedVector<tags::TagDetection> table(8);
  tags::DetectionCounts counts;
  zarray_t* raw = second->detectRaw(viewOf(scene.image));
  second->collect(raw, 320, 240, nullptr, table, counts);
  tags::TagDetector::release(raw);
  REQUIRE(table.size() == 1);
  CHECK(table[0].id == 3);
  // Another bit count is another table.
  auto other = tags::TagDetector::create({.bits_corrected = 0, .max_hamming = 0});
  REQUIRE(other.has_value());
}

TEST_CASE("fovea's detection path allocates nothing and libapriltag's allocations do not grow", "[algo][tags][nomalloc]") {
  const Scene scene = makeScene(320, 240, {{3, quadAt(90, 110, 60)}, {8, quadAt(220, 120, 50, 4)}});
  auto detector = makeDetector({});
  FixedVector<tags::TagDetection> table(8);
  tags::DetectionCounts counts;
  zarray_t* raw = detector.detectRaw(viewOf(scene.image));
  {
    test::AllocGuard guard;
    for (int frame = 0; frame < 1000; ++frame) detector.collect(raw, 320, 240, nullptr, table, counts);
    CHECK(guard.counts().allocations == 0);
  }
  tags::TagDetector::release(raw);
  CHECK(counts.kept == 2);
  // libapriltag inside apriltag_detector_detect: the same count every frame (it frees all of it on return).
  std::vector<std::uint64_t> per_frame;
  for (int frame = 0; frame < 20; ++frame) {
    std::uint64_t n = 0;
    {
      test::AllocGuard guard(test::AllocScope::kAllThreads);
      zarray_t* r = detector.detectRaw(viewOf(scene.image));
      n = guard.counts().allocations;
      tags::TagDetector::release(r);
    }
    per_frame.push_back(n);
  }
  INFO("libapriltag allocations per frame: first " << per_frame.front() << ", last " << per_frame.back());
  CHECK(per_frame.front() > 0);
  CHECK(per_frame.back() <= per_frame[1]);
  CHECK(per_frame.back() == per_frame[per_frame.size() - 2]);
}
