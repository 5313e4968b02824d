// Tests for firmware/src/pipelines/tag_pipeline.cpp: bad options and calibrations refused with clear messages,
// the result JSON contract, and allocations per frame equal to libapriltag's own (1000 frames), flat over 10 000.
#include "pipelines/tag_pipeline.hpp"

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <array>
#include <cstdio>

#include "algo/tags/tag_render.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "support/alloc_counter.hpp"
#include "support/data.hpp"

using namespace fovea;

namespace {

std::string errorOf(const fw::PipelineSetup& setup) {
  auto p = fw::makeTagPipeline(setup);
  if (p) return "ok";
  return std::string(p.error().message) + " | " + std::string(p.error().contextView());
}

}  // namespace

TEST_CASE("The tags pipeline refuses bad options with the key named", "[fw][tags]") {
  fw::PipelineSetup setup;
  setup.camera_name = "front";
  CHECK(errorOf(setup) == "ok");
  setup.options = {{"tag_size_m", "0"}};
  CHECK(errorOf(setup).find("tag_size_m must be > 0") != std::string::npos);
  setup.options = {{"tag_size_m", "-0.2"}};
  CHECK(errorOf(setup).find("tag_size_m") != std::string::npos);
  setup.options = {{"family", "25h9"}};
  CHECK(errorOf(setup).find("tags.family=25h9") != std::string::npos);
  setup.options = {{"bits_corrected", "4"}};
  CHECK(errorOf(setup).find("bits_corrected") != std::string::npos);
  setup.options = {{"decimate", "fast"}};
  CHECK(errorOf(setup).find("tags.decimate=fast") != std::string::npos);
  setup.options = {{"gyro_max_disagreement_deg", "0"}};
  CHECK(errorOf(setup).find("tags.gyro_max_disagreement_deg=0") != std::string::npos);
  setup.options = {{"gyro_max_disagreement_deg", "181"}};
  CHECK(errorOf(setup).find("tags.gyro_max_disagreement_deg=181") != std::string::npos);
  setup.options = {{"gyro_constrained", "maybe"}};
  CHECK(errorOf(setup).find("tags.gyro_constrained=maybe") != std::string::npos);
  setup.options = {{"gyro_constrained_max_rms_px", "0"}};
  CHECK(errorOf(setup).find("tags.gyro_constrained_max_rms_px=0") != std::string::npos);
  setup.options = {{"gyro_constrained", "true"}, {"gyro_constrained_max_rms_px", "1.5"}};
  CHECK(errorOf(setup) == "ok");
  setup.options = {{"no_such_key", "1"}};
  CHECK(errorOf(setup).find("unknown tags option") != std::string::npos);
  geo::FieldLayout odd;
  odd.name = "odd.json";
  odd.family = "25h9";
  odd.tag_size_m = 0.1;
  setup.options = {};
  setup.layout = &odd;
  CHECK(errorOf(setup).find("unknown tag family") != std::string::npos);
}

TEST_CASE("A calibration for another resolution is refused per frame with both sizes", "[fw][tags]") {
  fw::PipelineSetup setup;
  setup.camera_name = "front";
  setup.intrinsics = geo::intrinsicsFromHfov(640, 480, 1.2);
  auto p = fw::makeTagPipeline(setup);
  REQUIRE(p.has_value());
  std::vector<std::uint8_t> pixels(1280 * 720, 128);
  hal::Frame frame;
  frame.planes = grayPlanes(GrayView(pixels.data(), 1280, 720));
  auto s = (*p)->process(frame);
  REQUIRE_FALSE(s.has_value());
  const std::string context(s.error().contextView());
  CHECK(context.find("frame 1280x720, calibration 640x480") != std::string::npos);
  CHECK(context.find("front") != std::string::npos);
}

TEST_CASE("The tags result JSON follows the contract and fovea adds no allocation", "[fw][tags][data][nomalloc]") {
  FOVEA_REQUIRE_DATA(image, "pv-2024-field/SpeakerCenter_63in.jpg");
  const cv::Mat gray = cv::imread(image.string(), cv::IMREAD_GRAYSCALE);
  REQUIRE(gray.cols == 1280);
  auto layout = hal::builtinFieldLayout("2024-crescendo");
  REQUIRE(layout.has_value());
  fw::PipelineSetup setup;
  setup.camera_name = "front";
  setup.intrinsics = geo::intrinsicsFromHfov(1280, 720, 1.019);  // fx ~ 1144 like the LifeCam
  setup.T_robot_camera = geo::T_robot_cameraFromMount(0.0, 0.0, 0.756, 0.0, -0.349, 0.0);
  setup.layout = &*layout;
  auto p = fw::makeTagPipeline(setup);
  REQUIRE(p.has_value());
  hal::Frame frame;
  frame.planes = grayPlanes(GrayView(gray.ptr<std::uint8_t>(), gray.cols, gray.rows, static_cast<std::ptrdiff_t>(gray.step)));
  REQUIRE((*p)->process(frame).has_value());
  nlohmann::json out;
  (*p)->resultJson(out);
  REQUIRE(out["detections"].size() == 2);
  for (const auto& d : out["detections"]) {
    CHECK(d["id"].is_number_integer());
    CHECK(d["hamming"] == 0);
    CHECK(d["corners_px"].size() == 4);
    CHECK(d["corners_px"][0].size() == 2);
    CHECK(d["T_camera_tag"]["t"].size() == 3);
    CHECK(d["T_camera_tag"]["q"].size() == 4);
    CHECK(d["ambiguity"].is_number());
  }
  REQUIRE(out["field_pose"].is_object());
  CHECK(out["field_pose"]["T_field_camera"]["t"].size() == 3);
  CHECK(out["field_pose"]["T_field_robot"]["q"].size() == 4);
  CHECK(out["field_pose"]["tags_used"].size() == 2);
  CHECK(out["aim"].size() == 2);
  nlohmann::json config;
  (*p)->configJson(config);
  CHECK(config["decode_table_mib"].get<double>() == Approx(34.85).margin(0.1));

  // Allocations per frame of the whole pipeline equal libapriltag's alone on the same frame.
  auto bare = tags::TagDetector::create({});
  REQUIRE(bare.has_value());
  std::uint64_t bare_allocs = 0, pipeline_allocs = 0, first_pipeline_allocs = 0;
  for (int i = 0; i < 5; ++i) {
    {
      test::AllocGuard guard;
      zarray_t* raw = bare->detectRaw(frame.planes.luma());
      bare_allocs = guard.counts().allocations;
      tags::TagDetector::release(raw);
    }
    bool ok = false;
    {
      test::AllocGuard guard;
      ok = (*p)->process(frame).has_value();
      pipeline_allocs = guard.counts().allocations;
    }
    REQUIRE(ok);
    if (i == 1) first_pipeline_allocs = pipeline_allocs;
  }
  // The same with the pipeline's own detector, counted around detectRaw alone.
  std::uint64_t second_bare = 0;
  {
    auto again = tags::TagDetector::create({});
    for (int i = 0; i < 3; ++i) {
      test::AllocGuard guard;
      zarray_t* raw = again->detectRaw(frame.planes.luma());
      second_bare = guard.counts().allocations;
      tags::TagDetector::release(raw);
    }
  }
  std::uint64_t uncal_allocs = 0;
  {
    fw::PipelineSetup u = setup;
    u.intrinsics = {};
    auto q = fw::makeTagPipeline(u);
    REQUIRE(q.has_value());
    for (int i = 0; i < 3; ++i) {
      bool ok = false;
      {
        test::AllocGuard guard;
        ok = (*q)->process(frame).has_value();
        uncal_allocs = guard.counts().allocations;
      }
      REQUIRE(ok);
    }
  }
  INFO("uncalibrated pipeline " << uncal_allocs);
  INFO("per frame: libapriltag " << bare_allocs << " (another detector " << second_bare << "), whole pipeline " << pipeline_allocs);
  CHECK(bare_allocs > 0);
  CHECK(second_bare == bare_allocs);
  // Every allocation of a frame is libapriltag's. (The 3 per frame this test used to see were Catch2's: a
  // REQUIRE inside the counting scope allocates; the assertions now sit outside it.)
  CHECK(pipeline_allocs == first_pipeline_allocs);
  CHECK(pipeline_allocs == bare_allocs);
  CHECK(uncal_allocs == bare_allocs);
}

namespace {

/// A 640x360 frame with tags 7 and 8 of the 2024 layout seen obliquely from 2.5 m, and the pipeline for it.
struct SmallScene {
  geo::FieldLayout layout;
  fw::PipelineSetup setup;
  cv::Mat gray;

  SmallScene() {
    auto l = hal::builtinFieldLayout("2024-crescendo");
    REQUIRE(l.has_value());
    layout = *l;
    setup.camera_name = "front";
    setup.intrinsics = geo::intrinsicsFromHfov(640, 360, 1.2217);
    const geo::Vec3<double> mid = 0.5 * (layout.find(7)->T_field_tag.t + layout.find(8)->T_field_tag.t);
    const geo::Vec3<double> eye = mid + geo::Vec3<double>(2.0, 1.4, 0.0);
    const geo::Pose3d T_field_camera = test::lookingAt(eye, mid);
    setup.T_robot_camera = geo::T_robot_cameraFromMount(0.2, 0.0, eye.z(), 0.0, 0.0, 0.0);
    setup.layout = &layout;
    gray = cv::Mat(360, 640, CV_8UC1, cv::Scalar(90));
    const test::TagImages images;
    for (int id : {7, 8}) {
      const geo::Pose3d T_camera_tag = T_field_camera.inverse() * layout.find(id)->T_field_tag;
      test::drawTag(gray, images.image(id), images.borderOffset(), test::projectTag(setup.intrinsics, T_camera_tag, 0.1651));
    }
  }

  [[nodiscard]] hal::Frame frame(std::int64_t capture_us) const {
    hal::Frame f;
    f.planes = grayPlanes(GrayView(gray.ptr<std::uint8_t>(), gray.cols, gray.rows, static_cast<std::ptrdiff_t>(gray.step)));
    f.info.capture_us = capture_us;
    return f;
  }
};

}  // namespace

TEST_CASE("Over 1000 frames the tags pipeline allocates exactly what bare libapriltag does", "[fw][tags][nomalloc]") {
  const SmallScene scene;
  auto p = fw::makeTagPipeline(scene.setup);
  REQUIRE(p.has_value());
  auto bare = tags::TagDetector::create({});
  REQUIRE(bare.has_value());
  const hal::Frame warm = scene.frame(0);
  REQUIRE((*p)->process(warm).has_value());
  tags::TagDetector::release(bare->detectRaw(warm.planes.luma()));
  nlohmann::json out;
  (*p)->resultJson(out);
  REQUIRE(out["field_pose"].is_object());
  REQUIRE(out["field_pose"]["tag_count"] == 2);  // the whole path runs: detection, IPPE, the multi-tag solve, aiming

  constexpr int kFrames = 1000;
  std::uint64_t pipeline_total = 0, bare_total = 0, pipeline_bytes = 0, bare_bytes = 0;
  int failures = 0;
  for (int i = 1; i <= kFrames; ++i) {
    const hal::Frame frame = scene.frame(i * 33'333);
    {
      test::AllocGuard guard;
      zarray_t* raw = bare->detectRaw(frame.planes.luma());
      bare_total += guard.counts().allocations;
      bare_bytes += guard.counts().bytes;
      tags::TagDetector::release(raw);
    }
    bool ok = false;
    {
      test::AllocGuard guard;
      ok = (*p)->process(frame).has_value();
      pipeline_total += guard.counts().allocations;
      pipeline_bytes += guard.counts().bytes;
    }
    if (!ok) ++failures;
  }
  CHECK(failures == 0);
  INFO("libapriltag per frame: " << bare_total / kFrames << " allocations, " << bare_bytes / kFrames << " bytes");
  CHECK(bare_total > 0);
  // fovea's own code (conversion, filters, IPPE, field solve, aiming, the prior): zero allocations.
  CHECK(pipeline_total == bare_total);
  CHECK(pipeline_bytes == bare_bytes);
}

TEST_CASE("libapriltag's allocations per frame stay flat over 10000 frames", "[fw][tags][nomalloc]") {
  const SmallScene scene;
  auto p = fw::makeTagPipeline(scene.setup);
  REQUIRE(p.has_value());
  REQUIRE((*p)->process(scene.frame(0)).has_value());
  constexpr int kFrames = 10000;
  std::uint64_t min_allocs = ~0ULL, max_allocs = 0, min_bytes = ~0ULL, max_bytes = 0;
  std::uint64_t first_half = 0, second_half = 0;
  for (int i = 1; i <= kFrames; ++i) {
    const hal::Frame frame = scene.frame(i * 33'333);
    test::AllocCounts c;
    {
      test::AllocGuard guard;
      (void)(*p)->process(frame);
      c = guard.counts();
    }
    min_allocs = std::min(min_allocs, c.allocations);
    max_allocs = std::max(max_allocs, c.allocations);
    min_bytes = std::min(min_bytes, c.bytes);
    max_bytes = std::max(max_bytes, c.bytes);
    (i <= kFrames / 2 ? first_half : second_half) += c.bytes;
  }
  std::printf("tags pipeline, 640x360 two-tag frame, %d frames: libapriltag %llu..%llu allocations, %llu..%llu bytes per frame\n",
              kFrames, static_cast<unsigned long long>(min_allocs), static_cast<unsigned long long>(max_allocs),
              static_cast<unsigned long long>(min_bytes), static_cast<unsigned long long>(max_bytes));
  CHECK(min_allocs == max_allocs);
  CHECK(min_bytes == max_bytes);
  CHECK(first_half == second_half);
}

TEST_CASE("ROI mode searches only the predicted regions, finds the same tags, and scans fully every N frames",
          "[fw][tags]") {
  SmallScene scene;
  scene.setup.options = {{"roi", "true"}, {"roi_full_every", "4"}};
  auto roi = fw::makeTagPipeline(scene.setup);
  REQUIRE(roi.has_value());
  fw::PipelineSetup full_setup = scene.setup;
  full_setup.options = {};
  auto full = fw::makeTagPipeline(full_setup);
  REQUIRE(full.has_value());
  std::vector<int> regions;
  for (int i = 0; i < 9; ++i) {
    const hal::Frame frame = scene.frame(i * 33'333);
    REQUIRE((*roi)->process(frame).has_value());
    REQUIRE((*full)->process(frame).has_value());
    nlohmann::json a, b;
    (*roi)->resultJson(a);
    (*full)->resultJson(b);
    regions.push_back(a["counts"]["regions"].get<int>());
    REQUIRE(a["detections"].size() == b["detections"].size());
    for (std::size_t d = 0; d < a["detections"].size(); ++d) {
      CHECK(a["detections"][d]["id"] == b["detections"][d]["id"]);
    }
    REQUIRE(a["field_pose"].is_object());
    // Full resolution in the regions (decimate 1) vs decimate 2: corners agree to a fraction of a pixel.
    for (std::size_t d = 0; d < a["detections"].size(); ++d) {
      for (std::size_t c = 0; c < 4; ++c) {
        for (std::size_t xy = 0; xy < 2; ++xy) {
          CHECK(a["detections"][d]["corners_px"][c][xy].get<double>() ==
                Approx(b["detections"][d]["corners_px"][c][xy].get<double>()).margin(0.5));
        }
      }
    }
  }
  // Frame 0: no pose yet, full scan; then regions (both tags merge into one box here, or two), a full scan
  // every 4th frame.
  CHECK(regions[0] == 0);
  for (int i : {1, 2, 3, 5, 6, 7}) CHECK(regions[static_cast<std::size_t>(i)] >= 1);
  CHECK(regions[4] == 0);
  CHECK(regions[8] == 0);
  nlohmann::json config;
  (*roi)->configJson(config);
  CHECK(config["roi"] == true);
  CHECK(config["roi_full_every"] == 4);
  scene.setup.options = {{"roi_full_every", "0"}};
  CHECK(errorOf(scene.setup).find("roi_full_every") != std::string::npos);
  scene.setup.options = {{"roi_decimate", "0.5"}};
  CHECK(errorOf(scene.setup).find("roi_decimate") != std::string::npos);
  scene.setup.options = {{"roi", "maybe"}};
  CHECK(errorOf(scene.setup).find("tags.roi=maybe") != std::string::npos);
}

TEST_CASE("ROI mode allocates only what libapriltag does on the regions", "[fw][tags][nomalloc]") {
  SmallScene scene;
  scene.setup.options = {{"roi", "true"}, {"roi_full_every", "1000"}};
  auto p = fw::makeTagPipeline(scene.setup);
  REQUIRE(p.has_value());
  REQUIRE((*p)->process(scene.frame(0)).has_value());
  auto bare = tags::TagDetector::create({});
  REQUIRE(bare.has_value());
  tags::TagDetector::release(bare->detectRaw(scene.frame(0).planes.luma()));  // its first call sets up a worker pool
  FixedVector<PixelRect> regions(8);
  int failures = 0, mismatches = 0, roi_frames = 0;
  std::uint64_t pipeline_allocs = 0, region_allocs = 0;
  for (int i = 1; i <= 100; ++i) {
    // The regions the pipeline will search: predicted from its last pose (its result JSON's).
    nlohmann::json last;
    (*p)->resultJson(last);
    REQUIRE(last["field_pose"].is_object());
    const auto& Tj = last["field_pose"]["T_field_robot"];
    const geo::Pose3d T_field_robot = geo::Pose3d::fromQuaternion(
        Tj["q"][0].get<double>(), Tj["q"][1].get<double>(), Tj["q"][2].get<double>(), Tj["q"][3].get<double>(),
        geo::Vec3<double>(Tj["t"][0].get<double>(), Tj["t"][1].get<double>(), Tj["t"][2].get<double>()));
    REQUIRE(tags::predictTagRegions(scene.setup.intrinsics, T_field_robot * scene.setup.T_robot_camera, scene.layout,
                                    0.1651, 640, 360, tags::RoiConfig{}, regions));
    const hal::Frame frame = scene.frame(i * 33'333);
    std::uint64_t expected = 0;
    for (const PixelRect& r : regions) {
      test::AllocGuard guard;
      zarray_t* raw = bare->detectRaw(frame.planes.luma().sub(r), 1.0F);
      expected += guard.counts().allocations;
      tags::TagDetector::release(raw);
    }
    bool ok = false;
    std::uint64_t got = 0;
    {
      test::AllocGuard guard;
      ok = (*p)->process(frame).has_value();
      got = guard.counts().allocations;
    }
    if (!ok) ++failures;
    nlohmann::json out;
    (*p)->resultJson(out);
    if (out["counts"]["regions"].get<int>() > 0) ++roi_frames;
    if (got != expected) ++mismatches;
    pipeline_allocs += got;
    region_allocs += expected;
  }
  // More than a full decimated scan's 213: libapriltag allocates per segment and quad, and there are more of
  // them at full resolution; it is libapriltag's count, not fovea's.
  INFO("ROI frames: " << pipeline_allocs / 100 << " allocations per frame");
  CHECK(failures == 0);
  CHECK(roi_frames == 100);
  CHECK(mismatches == 0);
  CHECK(pipeline_allocs == region_allocs);
}

namespace {

std::string searchOf(fw::FramePipeline& p) {
  nlohmann::json out;
  p.resultJson(out);
  return out["counts"]["search"].get<std::string>();
}

std::string reasonOf(fw::FramePipeline& p) {
  nlohmann::json out;
  p.resultJson(out);
  return out["counts"]["search_reason"].get<std::string>();
}

std::size_t detectionsOf(fw::FramePipeline& p) {
  nlohmann::json out;
  p.resultJson(out);
  return out["detections"].size();
}

/// The image boxes of SmallScene's tags 7 and 8.
std::array<cv::Rect, 2> tagBoxes(const SmallScene& scene) {
  const geo::Vec3<double> mid = 0.5 * (scene.layout.find(7)->T_field_tag.t + scene.layout.find(8)->T_field_tag.t);
  const geo::Pose3d T_field_camera = test::lookingAt(mid + geo::Vec3<double>(2.0, 1.4, 0.0), mid);
  std::array<cv::Rect, 2> boxes;
  for (int i = 0; i < 2; ++i) {
    const auto corners = test::projectTag(scene.setup.intrinsics,
                                          T_field_camera.inverse() * scene.layout.find(7 + i)->T_field_tag, 0.1651);
    std::vector<cv::Point2f> pts;
    for (const auto& c : corners) pts.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()));
    boxes[static_cast<std::size_t>(i)] = cv::boundingRect(pts);
  }
  return boxes;
}

/// The scene's image moved right by dx_px (left when negative), the background filling in.
cv::Mat shiftedImage(const cv::Mat& gray, int dx_px) {
  const cv::Mat move = (cv::Mat_<double>(2, 3) << 1, 0, dx_px, 0, 1, 0);
  cv::Mat out;
  cv::warpAffine(gray, out, move, gray.size(), cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(90));
  return out;
}

hal::Frame frameOf(const cv::Mat& m, std::int64_t capture_us) {
  hal::Frame f;
  f.planes = grayPlanes(GrayView(m.ptr<std::uint8_t>(), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)));
  f.info.capture_us = capture_us;
  return f;
}

}  // namespace

TEST_CASE("ROI mode skips frames a fresh shared robot pose puts no tag in view, and still scans fully every N frames",
          "[fw][tags]") {
  SmallScene scene;
  scene.setup.options = {{"roi", "true"}, {"roi_full_every", "4"}};
  // A robot outside the blue wall facing away from the field: every tag is behind its camera.
  const geo::Pose3d T_field_robot_away = geo::Pose3d::fromRotationVector({0, 0, 3.14159265358979}, {-5.0, 4.0, 0.0});

  SECTION("a fresh pose with no tag in view: not searched, except the full scan every 4th frame") {
    auto p = fw::makeTagPipeline(scene.setup);
    REQUIRE(p.has_value());
    std::vector<std::string> searches, reasons;
    std::vector<std::size_t> found;
    for (int i = 0; i < 4; ++i) {
      const std::int64_t t_us = i * 33'333;
      fw::RobotInputs inputs;
      inputs.has_pose = true;
      inputs.T_field_robot = T_field_robot_away;
      inputs.pose_capture_us = t_us - 20'000;  // another camera's frame, 20 ms ago
      (*p)->setRobotInputs(inputs);
      REQUIRE((*p)->process(scene.frame(t_us)).has_value());
      searches.push_back(searchOf(**p));
      reasons.push_back(reasonOf(**p));
      found.push_back(detectionsOf(**p));
    }
    CHECK(searches == std::vector<std::string>{"none", "none", "none", "full"});
    CHECK(reasons == std::vector<std::string>{"no-tag-in-view", "no-tag-in-view", "no-tag-in-view", "periodic"});
    // The tags really are in the image: the full scan finds both, the skipped frames report none.
    CHECK(found == std::vector<std::size_t>{0, 0, 0, 2});
    // Its own pose now says where the tags are: regions, whatever the shared pose says.
    REQUIRE((*p)->process(scene.frame(4 * 33'333)).has_value());
    CHECK(searchOf(**p) == "regions");
    CHECK(reasonOf(**p) == "own-pose");
    CHECK(detectionsOf(**p) == 2);
  }

  SECTION("a stale shared pose or sharing off: full scans; a shared pose with tags in view: its regions") {
    struct Case {
      const char* what;
      std::int64_t age_us;
      bool shared;
      bool away;
      const char* search;
      const char* reason;
    };
    for (const Case c : {Case{"stale (0.2 s > roi_skip_max_age_s 0.1)", 200'000, true, true, "full", "no-pose"},
                         Case{"roi_shared_pose=false", 20'000, false, true, "full", "no-pose"},
                         Case{"tags in view", 20'000, true, false, "regions", "shared-pose"}}) {
      INFO(c.what);
      fw::PipelineSetup setup = scene.setup;
      if (!c.shared) setup.options.emplace_back("roi_shared_pose", "false");
      auto p = fw::makeTagPipeline(setup);
      REQUIRE(p.has_value());
      fw::RobotInputs inputs;
      inputs.has_pose = true;
      // The true pose: the scene's camera pose through its mounting.
      const geo::Vec3<double> mid = 0.5 * (scene.layout.find(7)->T_field_tag.t + scene.layout.find(8)->T_field_tag.t);
      const geo::Pose3d T_field_camera = test::lookingAt(mid + geo::Vec3<double>(2.0, 1.4, 0.0), mid);
      inputs.T_field_robot = c.away ? T_field_robot_away : T_field_camera * scene.setup.T_robot_camera.inverse();
      inputs.pose_capture_us = 1'000'000 - c.age_us;
      (*p)->setRobotInputs(inputs);
      REQUIRE((*p)->process(scene.frame(1'000'000)).has_value());
      CHECK(searchOf(**p) == c.search);
      CHECK(reasonOf(**p) == c.reason);
      CHECK(detectionsOf(**p) == 2);
    }
  }

  SECTION("the options are checked") {
    for (const auto& [key, value] : std::vector<std::pair<std::string, std::string>>{
             {"roi_skip_max_age_s", "-1"}, {"roi_min_tag_px", "-3"}, {"roi_shared_pose", "perhaps"}}) {
      scene.setup.options = {{key, value}};
      CHECK(errorOf(scene.setup).find(key) != std::string::npos);
    }
  }
}

TEST_CASE("ROI mode falls back to a full scan when the regions find fewer tags, and reports it as one",
          "[fw][tags]") {
  SmallScene scene;
  scene.setup.options = {{"roi", "true"}, {"roi_full_every", "100"}};
  auto p = fw::makeTagPipeline(scene.setup);
  REQUIRE(p.has_value());
  REQUIRE((*p)->process(scene.frame(0)).has_value());
  REQUIRE(detectionsOf(**p) == 2);
  REQUIRE((*p)->process(scene.frame(33'333)).has_value());
  CHECK(searchOf(**p) == "regions");
  // The tags vanish: the regions find none, so the whole frame is scanned, and the result says a full scan.
  const cv::Mat blank(scene.gray.rows, scene.gray.cols, CV_8UC1, cv::Scalar(90));
  hal::Frame frame;
  frame.planes =
      grayPlanes(GrayView(blank.ptr<std::uint8_t>(), blank.cols, blank.rows, static_cast<std::ptrdiff_t>(blank.step)));
  frame.info.capture_us = 66'666;
  REQUIRE((*p)->process(frame).has_value());
  nlohmann::json out;
  (*p)->resultJson(out);
  CHECK(out["counts"]["search"] == "full");
  CHECK(out["counts"]["search_reason"] == "fewer-tags");
  CHECK(out["counts"]["regions"] == 0);
  CHECK(out["detections"].empty());
}

TEST_CASE("ROI mode gives up a shared pose's regions after two frames that find nothing there", "[fw][tags]") {
  SmallScene scene;
  scene.setup.options = {{"roi", "true"}, {"roi_full_every", "100"}};
  auto p = fw::makeTagPipeline(scene.setup);
  REQUIRE(p.has_value());
  // Another camera's pose puts tags 7 and 8 in view, but the frames are blank: the regions find nothing.
  const geo::Vec3<double> mid = 0.5 * (scene.layout.find(7)->T_field_tag.t + scene.layout.find(8)->T_field_tag.t);
  const geo::Pose3d T_field_camera = test::lookingAt(mid + geo::Vec3<double>(2.0, 1.4, 0.0), mid);
  const cv::Mat blank(scene.gray.rows, scene.gray.cols, CV_8UC1, cv::Scalar(90));
  std::vector<std::string> searches, reasons;
  std::vector<std::size_t> found;
  for (int i = 0; i < 8; ++i) {
    const std::int64_t t_us = 1'000'000 + i * 33'333;
    fw::RobotInputs inputs;
    inputs.has_pose = true;
    inputs.T_field_robot = T_field_camera * scene.setup.T_robot_camera.inverse();
    inputs.pose_capture_us = t_us - 10'000;
    (*p)->setRobotInputs(inputs);
    hal::Frame frame = scene.frame(t_us);
    if (i < 6) {
      frame.planes = grayPlanes(
          GrayView(blank.ptr<std::uint8_t>(), blank.cols, blank.rows, static_cast<std::ptrdiff_t>(blank.step)));
    }
    REQUIRE((*p)->process(frame).has_value());
    searches.push_back(searchOf(**p));
    reasons.push_back(reasonOf(**p));
    found.push_back(detectionsOf(**p));
  }
  // Two misses, then full scans (a wrong pose or mounting must not hide tags), idle after two empty ones as
  // with no pose (roi_idle_every 3), until this camera sees the tags itself; its own pose then gives the regions.
  CHECK(searches == std::vector<std::string>{"regions", "regions", "full", "full", "none", "none", "full", "regions"});
  CHECK(reasons == std::vector<std::string>{"shared-pose", "shared-pose", "shared-pose-missed", "shared-pose-missed",
                                            "idle", "idle", "shared-pose-missed", "own-pose"});
  CHECK(found == std::vector<std::size_t>{0, 0, 0, 0, 0, 0, 2, 2});
}

TEST_CASE("ROI mode does not scan the whole frame for a tag its velocity took out of the frame", "[fw][tags]") {
  SmallScene scene;
  scene.setup.options = {{"roi", "true"}, {"roi_full_every", "100"}};
  // The image shifted so that the right tag nearly touches the right edge.
  const std::array<cv::Rect, 2> boxes = tagBoxes(scene);
  const std::size_t right = boxes[0].x > boxes[1].x ? 0 : 1;
  const int shift_px = scene.gray.cols - 6 - (boxes[right].x + boxes[right].width);
  REQUIRE(shift_px > 0);
  REQUIRE(boxes[1 - right].x + boxes[1 - right].width < boxes[right].x - 30);
  const cv::Mat at_edge = shiftedImage(scene.gray, shift_px);
  cv::Mat gone = at_edge.clone();
  const cv::Rect right_box(boxes[right].x + shift_px - 12, 0, scene.gray.cols, scene.gray.rows);
  gone(right_box & cv::Rect(0, 0, gone.cols, gone.rows)).setTo(cv::Scalar(90));
  auto p = fw::makeTagPipeline(scene.setup);
  REQUIRE(p.has_value());
  // Moving right at 30 px a frame, the right tag reaches the edge; next frame it is gone.
  REQUIRE((*p)->process(frameOf(shiftedImage(scene.gray, shift_px - 30), 0)).has_value());
  REQUIRE(detectionsOf(**p) == 2);
  REQUIRE((*p)->process(frameOf(at_edge, 33'333)).has_value());
  REQUIRE(detectionsOf(**p) == 2);
  // Its velocity takes it over the edge: the regions find the other one, and that is all.
  REQUIRE((*p)->process(frameOf(gone, 66'666)).has_value());
  CHECK(searchOf(**p) == "regions");
  CHECK(detectionsOf(**p) == 1);
  // The left one, well inside the frame, vanishing too is a miss: the whole frame is scanned.
  const cv::Mat blank(scene.gray.rows, scene.gray.cols, CV_8UC1, cv::Scalar(90));
  REQUIRE((*p)->process(frameOf(blank, 99'999)).has_value());
  CHECK(searchOf(**p) == "full");
  CHECK(reasonOf(**p) == "fewer-tags");
}

TEST_CASE("ROI mode follows tags that move across the image at their last velocity", "[fw][tags]") {
  SmallScene scene;
  scene.setup.options = {{"roi", "true"}, {"roi_full_every", "100"}};
  const std::array<cv::Rect, 2> boxes = tagBoxes(scene);
  const int left_px = std::min(boxes[0].x, boxes[1].x);
  const int right_px = scene.gray.cols - std::max(boxes[0].x + boxes[0].width, boxes[1].x + boxes[1].width);
  // 45 px per frame, more than the ~24 px margins: toward the side with room for four steps.
  const int step_px = right_px > left_px ? 45 : -45;
  REQUIRE(std::max(left_px, right_px) > 4 * 45 + 4);
  auto p = fw::makeTagPipeline(scene.setup);
  REQUIRE(p.has_value());
  std::vector<std::string> plan;
  std::vector<std::size_t> found;
  for (int i = 0; i < 5; ++i) {
    const cv::Mat image = shiftedImage(scene.gray, i * step_px);
    REQUIRE((*p)->process(frameOf(image, i * 33'333)).has_value());
    plan.push_back(searchOf(**p) + "/" + reasonOf(**p));
    found.push_back(detectionsOf(**p));
  }
  // Frame 1: the tags moved past their regions, found by the fallback scan; from frame 2 on their velocity
  // (45 px a frame) takes the regions to them.
  CHECK(plan == std::vector<std::string>{"full/no-pose", "full/fewer-tags", "regions/own-pose", "regions/own-pose",
                                         "regions/own-pose"});
  CHECK(found == std::vector<std::size_t>{2, 2, 2, 2, 2});
}

TEST_CASE("Seen tags carry their image velocity into the next frame's regions", "[fw][tags]") {
  // Tag 7 as a 40 px square at x 100, then at x 130 (corners in any order: the box is their extent).
  const auto square = [](double x0_px) {
    tags::TagDetection d;
    d.id = 7;
    d.corners_px = {geo::Vec2<double>(x0_px, 90), geo::Vec2<double>(x0_px + 40, 90), geo::Vec2<double>(x0_px + 40, 50),
                    geo::Vec2<double>(x0_px, 50)};
    return d;
  };
  const tags::TagDetection before_tag = square(100), now_tag = square(130);
  FixedVector<tags::SeenTag> before(4), now(4);
  tags::trackSeenTags(std::span(&before_tag, 1), {}, 0.0, 0.2, before);
  REQUIRE(before.size() == 1);
  CHECK(before[0].vx_px_per_s == 0);
  // 30 px in 1/30 s: 900 px/s to the right.
  tags::trackSeenTags(std::span(&now_tag, 1), before.span(), 1.0 / 30, 0.2, now);
  REQUIRE(now.size() == 1);
  CHECK(now[0].x0_px == 130);
  CHECK(now[0].x1_px == 170);
  CHECK(now[0].y0_px == 50);
  CHECK(now[0].y1_px == 90);
  CHECK(now[0].vx_px_per_s == Approx(900));
  CHECK(now[0].vy_px_per_s == Approx(0).margin(1e-9));
  CHECK(tags::extrapolated(now[0], 1.0 / 30).x0_px == Approx(160));
  // The region covers where it was and where it goes, grown by the margins (24 px here).
  tags::RoiConfig config;
  config.margin = 0;
  config.min_margin_px = 24;
  FixedVector<PixelRect> regions(4);
  REQUIRE(tags::addSeenTagRegions(now.span(), 1.0 / 30, 640, 480, config, regions));
  REQUIRE(regions.size() == 1);
  CHECK(regions[0].x == 130 - 24);
  CHECK(regions[0].x + regions[0].width == 200 + 24 + 1);
  // A velocity from frames too far apart (a stall) is not kept.
  tags::trackSeenTags(std::span(&now_tag, 1), before.span(), 0.5, 0.2, now);
  CHECK(now[0].vx_px_per_s == 0);
}

TEST_CASE("ROI mode searches where tags were last frame when no fresh pose says where they are", "[fw][tags]") {
  SmallScene scene;
  scene.setup.options = {{"roi", "true"}, {"roi_full_every", "100"}};
  auto p = fw::makeTagPipeline(scene.setup);
  REQUIRE(p.has_value());
  REQUIRE((*p)->process(scene.frame(0)).has_value());
  CHECK(reasonOf(**p) == "no-pose");
  REQUIRE(detectionsOf(**p) == 2);
  // Two seconds later its own pose is too old to predict from (prior_max_age_s), but the tags seen last frame
  // are searched where they were, and found there.
  REQUIRE((*p)->process(scene.frame(2'000'000)).has_value());
  CHECK(searchOf(**p) == "regions");
  CHECK(reasonOf(**p) == "seen-tags");
  CHECK(detectionsOf(**p) == 2);
}

TEST_CASE("ROI mode with nothing in view and no pose scans every roi_idle_every frames", "[fw][tags]") {
  SmallScene scene;
  const cv::Mat blank(scene.gray.rows, scene.gray.cols, CV_8UC1, cv::Scalar(90));
  auto run = [&](const char* idle_every) {
    scene.setup.options = {{"roi", "true"}, {"roi_idle_every", idle_every}};
    auto p = fw::makeTagPipeline(scene.setup);
    REQUIRE(p.has_value());
    std::vector<std::string> reasons;
    for (int i = 0; i < 8; ++i) {
      hal::Frame frame;
      frame.planes = grayPlanes(
          GrayView(blank.ptr<std::uint8_t>(), blank.cols, blank.rows, static_cast<std::ptrdiff_t>(blank.step)));
      frame.info.capture_us = i * 33'333;
      REQUIRE((*p)->process(frame).has_value());
      reasons.push_back(searchOf(**p) + "/" + reasonOf(**p));
    }
    return reasons;
  };
  // Two empty full scans, then one frame in three.
  CHECK(run("3") == std::vector<std::string>{"full/no-pose", "full/no-pose", "none/idle", "none/idle", "full/no-pose",
                                             "none/idle", "none/idle", "full/no-pose"});
  CHECK(run("1") == std::vector<std::string>(8, "full/no-pose"));
  scene.setup.options = {{"roi_idle_every", "0"}};
  CHECK(errorOf(scene.setup).find("roi_idle_every") != std::string::npos);
}

TEST_CASE("Tags predicted smaller than roi_min_tag_px are not predicted", "[fw][tags]") {
  SmallScene scene;
  const geo::Vec3<double> mid = 0.5 * (scene.layout.find(7)->T_field_tag.t + scene.layout.find(8)->T_field_tag.t);
  const geo::Pose3d T_field_camera = test::lookingAt(mid + geo::Vec3<double>(2.0, 1.4, 0.0), mid);
  FixedVector<PixelRect> regions(8);
  tags::RoiConfig config;
  config.min_tag_px = 0;
  REQUIRE(tags::predictTagRegions(scene.setup.intrinsics, T_field_camera, scene.layout, 0.1651, 640, 360, config, regions));
  REQUIRE(!regions.empty());
  // At 2.4 m with a 640 px wide camera the tags are ~40 px: a 100 px minimum drops them.
  config.min_tag_px = 100;
  REQUIRE(tags::predictTagRegions(scene.setup.intrinsics, T_field_camera, scene.layout, 0.1651, 640, 360, config, regions));
  CHECK(regions.empty());
}
