// Overload faults (docs/RELIABILITY.md): 280 AprilTags in one frame and 10 000 blobs in one frame. Every table is
// sized at start-up; a frame with more than fits is processed, the overflow dropped and counted, nothing allocated
// by fovea and nothing written out of bounds (the asan area runs these too).
#include <catch2/catch.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/tags/tag_render.hpp"
#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/note/note_detector.hpp"
#include "fovea/algo/tags/tag_detector.hpp"
#include "support/alloc_counter.hpp"

namespace {

// 280 upright tag36h11 tags, ids 0..279, 40 px each (4 px per module) on a 48 px grid of 20 x 14: 1000 x 720.
cv::Mat twoHundredEightyTags() {
  cv::Mat canvas(720, 1000, CV_8UC1, cv::Scalar(255));
  const fovea::test::TagImages tags;
  for (int id = 0; id < 280; ++id) {
    const int col = id % 20, row = id / 20;
    cv::Mat big;
    cv::resize(tags.image(id), big, cv::Size(40, 40), 0, 0, cv::INTER_NEAREST);
    big.copyTo(canvas(cv::Rect(20 + col * 48, 24 + row * 48, 40, 40)));
  }
  return canvas;
}

}  // namespace

TEST_CASE("280 tags in one frame: the table keeps its capacity, the rest is counted, nothing crashes",
          "[reliability][tags][capacity]") {
  const cv::Mat frame = twoHundredEightyTags();
  const fovea::GrayView view(frame.data, frame.cols, frame.rows, static_cast<std::ptrdiff_t>(frame.step));
  // bits_corrected 0: a small decode table (the clean render needs no correction), so the test stays quick.
  SECTION("the default capacity (32) drops 248 and says so") {
    auto detector = fovea::tags::TagDetector::create({.bits_corrected = 0});
    REQUIRE(detector.has_value());
    fovea::FixedVector<fovea::tags::TagDetection> table(32);
    fovea::tags::DetectionCounts counts;
    detector->detect(view, nullptr, table, counts);
    CHECK(counts.raw == 280);
    CHECK(counts.kept == 32);
    CHECK(counts.dropped_capacity == 248);
    CHECK(table.size() == 32);
  }
  SECTION("a capacity of 300 keeps every one, each id once") {
    auto detector = fovea::tags::TagDetector::create({.bits_corrected = 0, .capacity = 300});
    REQUIRE(detector.has_value());
    fovea::FixedVector<fovea::tags::TagDetection> table(300);
    fovea::tags::DetectionCounts counts;
    detector->detect(view, nullptr, table, counts);
    CHECK(counts.kept == 280);
    CHECK(counts.dropped_capacity == 0);
    std::vector<int> seen(280, 0);
    for (const auto& d : table) {
      REQUIRE(d.id >= 0);
      REQUIRE(d.id < 280);
      ++seen[static_cast<std::size_t>(d.id)];
    }
    CHECK(std::count(seen.begin(), seen.end(), 1) == 280);
  }
}

TEST_CASE("10 000 blobs in one frame: the note detector labels them all, keeps its table, allocates nothing",
          "[reliability][note][capacity][nomalloc]") {
  // 125 x 80 orange 4 x 4 px dots (HSV hue ~15, inside the default range), 10 and 9 px apart: 10 000 components.
  cv::Mat bgr(720, 1280, CV_8UC3, cv::Scalar(40, 40, 40));
  for (int r = 0; r < 80; ++r) {
    for (int c = 0; c < 125; ++c) bgr(cv::Rect(4 + c * 10, 2 + r * 9, 4, 4)).setTo(cv::Scalar(0, 128, 255));
  }
  const fovea::BgrView view(reinterpret_cast<const fovea::Bgr8*>(bgr.data), bgr.cols, bgr.rows,
                            static_cast<std::ptrdiff_t>(bgr.step));
  SECTION("full resolution, no blur, every dot large enough for the table") {
    fovea::note::Config config;
    config.downsample = 1;
    config.blur = fovea::note::BlurMode::kNone;
    config.min_area_px = 4;
    config.split_min_explained = 0;  // the split pass needs a blur
    auto detector = fovea::note::NoteDetector::make(config);
    REQUIRE(detector.has_value());
    fovea::note::NoteResult result;
    REQUIRE(detector->process(view, result).has_value());  // warm-up
    fovea::test::AllocGuard guard;
    REQUIRE(detector->process(view, result).has_value());
    CHECK(guard.counts().allocations == 0);
    CHECK(result.blobs.components == 10000);
    CHECK(result.blobs.too_small == 0);
    CHECK(result.blobs.dropped_full == 10000 - config.blob_capacity);
    CHECK(result.blobs.dropped_runs == 0);
    CHECK(result.count == 0);  // dots are not rings
  }
  SECTION("the default configuration (half resolution, majority blur)") {
    auto detector = fovea::note::NoteDetector::make({});
    REQUIRE(detector.has_value());
    fovea::note::NoteResult result;
    REQUIRE(detector->process(view, result).has_value());
    CHECK(result.blobs.dropped_runs == 0);
    CHECK(result.count == 0);
  }
}
