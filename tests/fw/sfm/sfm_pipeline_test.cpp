// The "sfm" FramePipeline: results field, options, refusal without intrinsics, and the --sfm-out export.
#include "pipelines/sfm_pipeline.hpp"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cstddef>
#include <filesystem>
#include <initializer_list>
#include <numbers>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "algo/sfm/stream_scene.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/sfm/stream/stream_mapper.hpp"
#include "fovea/hal/sfm_io.hpp"
#include "support/alloc_counter.hpp"
#include "support/pipeline_frames.hpp"

namespace fovea::fw {
namespace {

namespace fs = std::filesystem;

using test::grayFrame;
using test::processCounted;

PipelineSetup setupFor(const test::StreamScene& scene) {
  PipelineSetup setup;
  setup.camera_name = "front";
  setup.intrinsics = scene.intrinsics();
  setup.options = {{"max_features", "200"}, {"grid_cols", "16"}, {"grid_rows", "12"}, {"record_frames", "100"}};
  return setup;
}

}  // namespace

TEST_CASE("sfm pipeline reports state, pose and scale and writes its model", "[fw][sfm][nomalloc]") {
  const test::StreamScene scene;
  auto pipeline = makePipeline("sfm", setupFor(scene));
  REQUIRE(pipeline);
  FramePipeline& p = **pipeline;
  CHECK(p.name() == "sfm");
  nlohmann::json config;
  p.configJson(config);
  CHECK(config["arena_bytes"].get<std::size_t>() > 0);
  CHECK(config["max_features"] == 200);
  std::vector<std::uint8_t> gray;
  bool saw_initialising = false, saw_tracking = false, saw_keyframe = false;
  for (int i = 0; i < 24; ++i) {
    scene.render(i, gray);
    const test::AllocCounts counts = processCounted(p, {}, grayFrame(gray, scene.width_px, scene.height_px, i));
    // process() allocates nothing on any frame, initialisation included (the trajectory buffer was reserved
    // at start-up; the relative pose is fovea's fixed-size five-point).
    INFO("frame " << i);
    CHECK(counts.allocations == 0);
    nlohmann::json r;
    p.resultJson(r);
    CHECK(r["scale"] == "arbitrary");
    if (r["state"] == "initialising") {
      saw_initialising = true;
      CHECK(r["T_map_camera"].is_null());
    }
    if (r["state"] == "tracking") {
      saw_tracking = true;
      CHECK(r["T_map_camera"].contains("t"));
      CHECK(r["keyframes"].get<int>() >= 2);
    }
    saw_keyframe = saw_keyframe || r["keyframe"].get<bool>();
    // What the daemon publishes over NT4 (sfm_state, sfm_map_points) says the same as the result.
    nt4::CameraSnapshot published;
    p.fillPublished(published);
    CHECK(published.sfm_state == (r["state"] == "initialising" ? 0 : r["state"] == "tracking" ? 1 : 2));
    CHECK(published.sfm_map_points == r["landmarks"].get<std::int64_t>());
    if (r["state"] == "tracking") CHECK(published.sfm_map_points > 0);
    // The daemon's path: a byte snapshot read back gives the same JSON.
    std::vector<std::max_align_t> slot(p.snapshotBytes() / sizeof(std::max_align_t) + 1);
    p.snapshot(slot.data());
    nlohmann::json from_snapshot;
    p.snapshotJson(slot.data(), from_snapshot);
    CHECK(from_snapshot == r);
  }
  CHECK(saw_initialising);
  CHECK(saw_tracking);
  CHECK(saw_keyframe);

  const fs::path dir = fs::temp_directory_path() / ("fovea_sfm_stream_" + std::to_string(std::random_device{}()));
  REQUIRE(writeSfmOutputs(p, dir, [](std::int64_t i) { return "img" + std::to_string(i) + ".png"; }));
  for (const char* file : {"cameras.txt", "images.txt", "points3D.txt", "points.ply", "trajectory.tum"}) {
    CHECK(fs::exists(dir / file));
  }
  auto model = hal::readColmapText(dir);
  REQUIRE(model);
  CHECK(model->images.size() >= 3);
  CHECK(model->points.size() > 50);
  CHECK(model->images.front().name == "img0.png");
  auto tum = hal::readTum(dir / "trajectory.tum");
  REQUIRE(tum);
  CHECK(tum->size() > 10);
  fs::remove_all(dir);
}

TEST_CASE("sfm pipeline counts a live camera's frames itself: the same results as a recording's indices",
          "[fw][sfm]") {
  // A live camera (V4L2, libcamera) stamps every frame source_index -1; the mapper's keyframe interval and its
  // initialisation retries count frames by the index it is given, so the pipeline counts them itself.
  const test::StreamScene scene;
  auto indexed = makePipeline("sfm", setupFor(scene));
  auto live = makePipeline("sfm", setupFor(scene));
  REQUIRE(indexed);
  REQUIRE(live);
  std::vector<std::uint8_t> gray;
  int keyframes = 0, tracking = 0;
  for (int i = 0; i < 40; ++i) {
    scene.render(i, gray);
    REQUIRE((*indexed)->process(grayFrame(gray, scene.width_px, scene.height_px, i)));
    REQUIRE((*live)->process(grayFrame(gray, scene.width_px, scene.height_px, -1)));
    nlohmann::json a, b;
    (*indexed)->resultJson(a);
    (*live)->resultJson(b);
    INFO("frame " << i);
    CHECK(a == b);
    keyframes += a["keyframe"].get<bool>() ? 1 : 0;
    tracking += a["state"] == "tracking" ? 1 : 0;
  }
  CHECK(tracking > 30);
  CHECK(keyframes >= 3);
}

TEST_CASE("sfm pipeline refuses a setup without intrinsics and unknown options", "[fw][sfm]") {
  const test::StreamScene scene;
  PipelineSetup setup = setupFor(scene);
  setup.intrinsics.fx = setup.intrinsics.fy = 0;
  auto none = makePipeline("sfm", setup);
  REQUIRE_FALSE(none);
  CHECK(none.error().code == Errc::kInvalidConfig);
  setup.options.emplace_back("hfov_deg", "70");
  CHECK(makePipeline("sfm", setup));
  setup = setupFor(scene);
  setup.options.emplace_back("no_such_key", "1");
  auto unknown = makePipeline("sfm", setup);
  REQUIRE_FALSE(unknown);
  CHECK(std::string(unknown.error().message).find("unknown sfm option") != std::string::npos);
  setup = setupFor(scene);
  setup.options.emplace_back("max_keyframes", "many");
  CHECK_FALSE(makePipeline("sfm", setup));
  // relocalise_frames: echoed in the header when given; a negative count is refused, naming the option.
  setup = setupFor(scene);
  setup.options.emplace_back("relocalise_frames", "12");
  auto relocalising = makePipeline("sfm", setup);
  REQUIRE(relocalising);
  nlohmann::json config;
  (*relocalising)->configJson(config);
  CHECK(config["relocalise_frames"] == 12);
  setup = setupFor(scene);
  setup.options.emplace_back("relocalise_frames", "-1");
  auto negative = makePipeline("sfm", setup);
  REQUIRE_FALSE(negative);
  CHECK(negative.error().code == Errc::kInvalidConfig);
  CHECK(std::string(negative.error().message).find("relocalise_frames") != std::string::npos);
  // The KLT's fast-footage options and initialise_while_lost: echoed when given (defaults otherwise);
  // out-of-range values refused by name.
  auto expectEchoed = [&](const PipelineSetup& given, double fb_px, bool skip, double min_eigen, bool while_lost) {
    auto pipeline = makePipeline("sfm", given);
    REQUIRE(pipeline);
    (*pipeline)->configJson(config);
    CHECK(config["klt_fb_px"] == fb_px);
    CHECK(config["klt_skip_flat_coarse"] == skip);
    CHECK(config["klt_min_eigen"].get<double>() == Approx(min_eigen));
    CHECK(config["initialise_while_lost"] == while_lost);
  };
  setup = setupFor(scene);
  expectEchoed(setup, 0.0, false, 1e-4, true);
  setup.options.emplace_back("klt_min_eigen", "1e-5");
  setup.options.emplace_back("klt_skip_flat_coarse", "true");
  setup.options.emplace_back("klt_fb_px", "0.5");
  setup.options.emplace_back("initialise_while_lost", "false");
  expectEchoed(setup, 0.5, true, 1e-5, false);
  for (const auto& [key, value] : {std::pair{"klt_min_eigen", "0"}, std::pair{"klt_fb_px", "-1"},
                                   std::pair{"klt_skip_flat_coarse", "yes"}, std::pair{"initialise_while_lost", "maybe"}}) {
    setup = setupFor(scene);
    setup.options.emplace_back(key, value);
    auto bad = makePipeline("sfm", setup);
    INFO(key << "=" << value);
    REQUIRE_FALSE(bad);
    CHECK(bad.error().contextView().find(key) != std::string_view::npos);
  }
}

TEST_CASE("sfm pipeline sizes its pools from an arena budget", "[fw][sfm]") {
  const test::StreamScene scene;
  const auto with = [&](std::initializer_list<std::pair<const char*, const char*>> extra) {
    PipelineSetup setup = setupFor(scene);
    for (const auto& [key, value] : extra) setup.options.emplace_back(key, value);
    return makePipeline("sfm", setup);
  };
  auto pipeline = with({{"arena_budget_mb", "2"}});
  REQUIRE(pipeline);
  nlohmann::json config;
  (*pipeline)->configJson(config);
  INFO(config.dump());
  const int keyframes = config["max_keyframes"].get<int>();
  CHECK(keyframes > 8);
  CHECK(config["max_landmarks"].get<int>() == 128 * keyframes);
  // The field fitter's ring is outside the mapper's budget and small.
  CHECK(config["arena_bytes"].get<std::size_t>() <= 2u * 1024 * 1024 + 64 * 1024);
  CHECK(config["ba_scalar"] == (std::is_same_v<::fovea::sfm::stream::StreamBaScalar, float> ? "float" : "double"));
  // Twice the budget, about twice the keyframes.
  auto bigger = with({{"arena_budget_mb", "4"}});
  REQUIRE(bigger);
  (*bigger)->configJson(config);
  CHECK(config["max_keyframes"].get<int>() > 2 * keyframes - 8);

  auto tiny = with({{"arena_budget_mb", "0.05"}});
  REQUIRE_FALSE(tiny);
  CHECK(std::string(tiny.error().message).find("budget too small") != std::string::npos);
  auto both = with({{"arena_budget_mb", "2"}, {"max_keyframes", "20"}});
  REQUIRE_FALSE(both);
  CHECK(std::string(both.error().message).find("not both") != std::string::npos);
  CHECK_FALSE(with({{"arena_budget_mb", "-1"}}));
}

TEST_CASE("sfm pipeline without a map refuses to write one", "[fw][sfm]") {
  const test::StreamScene scene;
  auto pipeline = makePipeline("sfm", setupFor(scene));
  REQUIRE(pipeline);
  const std::vector<std::uint8_t> blank(static_cast<std::size_t>(scene.width_px * scene.height_px), 90);
  for (int i = 0; i < 3; ++i) REQUIRE((*pipeline)->process(grayFrame(blank, scene.width_px, scene.height_px, i)));
  nlohmann::json r;
  (*pipeline)->resultJson(r);
  CHECK(r["state"] == "initialising");
  const fs::path dir = fs::temp_directory_path() / ("fovea_sfm_stream_none_" + std::to_string(std::random_device{}()));
  const auto status = writeSfmOutputs(**pipeline, dir, [](std::int64_t i) { return std::to_string(i); });
  REQUIRE_FALSE(status);
  CHECK(status.error().code == Errc::kDegenerate);
  CHECK_FALSE(fs::exists(dir / "images.txt"));
}

}  // namespace fovea::fw

namespace fovea::fw {

// The robot's gyro through the pipeline: RobotInputs' heading, the mounting, GyroTurns, the mapper's prior. The
// synthetic camera looks along the robot's x (the zero mounting), so its yaw about the image's down axis is
// minus the robot's heading.
TEST_CASE("sfm pipeline takes the robot's gyro heading as the mapper's rotation prior", "[fw][sfm][nomalloc]") {
  test::StreamScene scene;
  scene.turn_start = 24;
  scene.turn_frames = 10;
  scene.turn_deg_per_frame = 6;  // the whip turn of stream_mapper_test.cpp
  PipelineSetup setup = setupFor(scene);
  setup.T_robot_camera = geo::T_robot_cameraFromMount(0.0, 0.0, 0.5, 0.0, 0.0, 0.0);
  const bool gyro_on = GENERATE(true, false);
  if (!gyro_on) setup.options.emplace_back("sfm.gyro", "false");
  auto pipeline = makePipeline("sfm", setup);
  REQUIRE(pipeline);
  FramePipeline& p = **pipeline;
  std::vector<std::uint8_t> gray;
  int lost = 0, with_prior = 0, unchecked = 0;
  for (int i = 0; i < 44; ++i) {
    scene.render(i, gray);
    const hal::Frame frame = grayFrame(gray, scene.width_px, scene.height_px, i, 1'000'000 + i * 33'333);
    const Eigen::Matrix3d R = scene.T_world_camera(i).R;
    RobotInputs inputs;
    inputs.has_yaw = true;
    inputs.yaw_rad = -std::atan2(R(0, 2), R(2, 2));
    inputs.yaw_sample_us = frame.info.capture_us - 5'000;  // 5 ms before the capture: carried at the rate
    inputs.yaw_time_known = true;
    const test::AllocCounts counts = processCounted(p, inputs, frame);
    INFO("frame " << i);
    CHECK(counts.allocations == 0);
    nlohmann::json r;
    p.resultJson(r);
    // Every frame after the first has the gyro's turn; the initialisation's leave it unchecked (nothing there
    // could check it), every later one uses it.
    const std::string state = r["gyro_state"];
    if (!gyro_on || i == 0) {
      CHECK(state == "none");
    } else {
      CHECK((state == "used" || state == "unchecked"));
    }
    CHECK(r["gyro"] == (state == "used"));
    with_prior += r["gyro"].get<bool>() ? 1 : 0;
    unchecked += state == "unchecked" ? 1 : 0;
    if (state == "used") CHECK(unchecked > 0);
    lost += r["state"] == "lost" ? 1 : 0;
  }
  INFO((gyro_on ? "gyro on" : "sfm.gyro=false") << ": " << lost << " lost frames");
  if (gyro_on) {
    CHECK(unchecked > 0);
    CHECK(with_prior + unchecked == 43);
    CHECK(lost == 0);
  } else {
    CHECK(lost > 0);
  }
  nlohmann::json config;
  p.configJson(config);
  CHECK(config["gyro"] == gyro_on);
  CHECK(config["gyro_max_age_ms"] == 100.0);
  CHECK(config["gyro_max_rate_deg_s"] == Approx(1000.0));
  CHECK(config["gyro_check_deg"] == 1.0);
  CHECK(config["gyro_check_fraction"] == 0.1);
  CHECK(config["gyro_retrust_checks"] == 5);
  CHECK(config["gyro_retrust_min_turn_deg"] == 1.0);
}

// A gyro that is wrong as robot code gets it wrong: the heading's sign flipped (clockwise positive, as some
// gyros report it), and, separately, re-zeroed mid-run (the heading jumps 90 deg). The flipped one is used until
// the turn's first frame shows it wrong and left out after, each frame saying so; the jump is no turn at all (a
// robot does not turn 2700 deg/s) and the heading after it is used again.
TEST_CASE("sfm pipeline leaves out a gyro heading that the tracking shows wrong, or that jumps", "[fw][sfm]") {
  test::StreamScene scene;
  scene.turn_start = 24;
  scene.turn_frames = 10;
  scene.turn_deg_per_frame = 6;
  PipelineSetup setup = setupFor(scene);
  setup.T_robot_camera = geo::T_robot_cameraFromMount(0.0, 0.0, 0.5, 0.0, 0.0, 0.0);
  const bool flipped = GENERATE(true, false);
  INFO((flipped ? "heading with the wrong sign" : "heading re-zeroed at frame 12"));
  auto pipeline = makePipeline("sfm", setup);
  REQUIRE(pipeline);
  FramePipeline& p = **pipeline;
  std::vector<std::uint8_t> gray;
  int distrusted = 0, first_distrusted = -1, checked = 0;
  bool was_tracking = false;
  double worst_check_deg = 0;
  for (int i = 0; i < 44; ++i) {
    scene.render(i, gray);
    const hal::Frame frame = grayFrame(gray, scene.width_px, scene.height_px, i, 1'000'000 + i * 33'333);
    const Eigen::Matrix3d R = scene.T_world_camera(i).R;
    const double yaw_rad = -std::atan2(R(0, 2), R(2, 2));
    RobotInputs inputs;
    inputs.has_yaw = true;
    inputs.yaw_rad = flipped ? -yaw_rad : yaw_rad + (i >= 12 ? std::numbers::pi / 2 : 0.0);
    inputs.yaw_sample_us = frame.info.capture_us;
    inputs.yaw_time_known = true;
    p.setRobotInputs(inputs);
    REQUIRE(p.process(frame));
    nlohmann::json r;
    p.resultJson(r);
    INFO("frame " << i << ": " << r.dump());
    const bool used = r["gyro"].get<bool>(), left_out = r["gyro_state"] == "distrusted";
    CHECK(used == (r["gyro_state"] == "used"));
    if (left_out && first_distrusted < 0) first_distrusted = i;
    distrusted += left_out ? 1 : 0;
    if (!r["gyro_error_deg"].is_null()) {
      ++checked;
      worst_check_deg = std::max(worst_check_deg, r["gyro_error_deg"].get<double>());
    }
    // Used on every frame after one that tracked (the initialisation's have it unchecked), except at the jump.
    if (!flipped && i > 0) CHECK(used == (was_tracking && i != 12));
    was_tracking = r["state"] == "tracking";
  }
  CHECK(checked > 20);
  INFO("the largest difference a check saw: " << worst_check_deg << " deg");
  if (flipped) {
    CHECK(worst_check_deg > 1.0);  // the turn's first 6 deg, seen as a 12 deg difference
    CHECK(first_distrusted == scene.turn_start + 2);
    CHECK(distrusted == 44 - first_distrusted);
    CHECK(sfmSummary(p).find("(not on " + std::to_string(distrusted) + " distrusted, ") != std::string::npos);
  } else {
    CHECK(distrusted == 0);
    CHECK(worst_check_deg < 0.5);  // every check saw the right heading (the jump frame's turn is none)
  }
}

TEST_CASE("sfm pipeline takes no gyro turn from headings without a time or too old", "[fw][sfm]") {
  const test::StreamScene scene;
  auto pipeline = makePipeline("sfm", setupFor(scene));
  REQUIRE(pipeline);
  std::vector<std::uint8_t> gray;
  for (int i = 0; i < 6; ++i) {
    scene.render(i, gray);
    const hal::Frame frame = grayFrame(gray, scene.width_px, scene.height_px, i, 1'000'000 + i * 33'333);
    RobotInputs inputs;
    inputs.has_yaw = true;
    inputs.yaw_rad = 0.1 * i;
    // Frames 0-2: stamped at the capture but without a server time (an NT4 value stamped 0), so only that rule
    // keeps them out; 3-5: with a time, 150 ms old (limit 100).
    inputs.yaw_time_known = i >= 3;
    inputs.yaw_sample_us = frame.info.capture_us - (i >= 3 ? 150'000 : 0);
    (*pipeline)->setRobotInputs(inputs);
    REQUIRE((*pipeline)->process(frame));
    nlohmann::json r;
    (*pipeline)->resultJson(r);
    INFO("frame " << i);
    CHECK(r["gyro"] == false);
  }
}

TEST_CASE("sfm pipeline refuses bad gyro options", "[fw][sfm]") {
  const test::StreamScene scene;
  for (const auto& [key, value] :
       {std::pair{"sfm.gyro", "maybe"}, std::pair{"sfm.gyro_max_age_ms", "-5"}, std::pair{"sfm.gyro_max_age_ms", "1e9"},
        std::pair{"sfm.gyro_max_rate_deg_s", "0"}, std::pair{"sfm.gyro_check_deg", "-1"},
        std::pair{"sfm.gyro_check_fraction", "x"}, std::pair{"sfm.gyro_retrust_checks", "-1"},
        std::pair{"sfm.gyro_retrust_min_turn_deg", "-0.5"}}) {
    PipelineSetup setup = setupFor(scene);
    setup.options.emplace_back(key, value);
    auto pipeline = makePipeline("sfm", setup);
    CAPTURE(key, value);
    REQUIRE_FALSE(pipeline);
    CHECK(std::string(pipeline.error().contextView()).find(key) != std::string::npos);
  }
}

}  // namespace fovea::fw
