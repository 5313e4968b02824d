// Streaming SfM (stream_mapper.hpp) on the synthetic wall-and-floor sequence: initialisation, tracking
// accuracy after Sim(3) alignment, keyframes, bounded pools with retirement, lost tracking, zero allocations.
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <algorithm>
#include <vector>

#include "algo/sfm/stream_scene.hpp"
#include "fovea/algo/sfm/evaluation.hpp"
#include "fovea/algo/sfm/stream/stream_mapper.hpp"
#include "support/alloc_counter.hpp"

namespace fovea::sfm::stream {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

StreamCapacity capacityFor(const test::StreamScene& scene) {
  StreamCapacity cap;
  cap.width_px = scene.width_px;
  cap.height_px = scene.height_px;
  cap.max_keyframes = 32;
  cap.max_landmarks = 4096;
  cap.max_features = 200;
  return cap;
}

// fast: the KLT options for fast, blurred footage (withFastFootageKlt).
StreamOptions optionsFor(bool fast = false) {
  StreamOptions o;
  o.corners.grid_cols = 16;
  o.corners.grid_rows = 12;
  return fast ? withFastFootageKlt(o) : o;
}

GrayView view(const std::vector<std::uint8_t>& gray, const test::StreamScene& scene) {
  return GrayView(gray.data(), scene.width_px, scene.height_px);
}

// Renders frame i and processes it, counting the heap allocations of process() alone.
template <class Mapper>
test::AllocCounts processCounted(Mapper& mapper, const test::StreamScene& scene, int i, std::vector<std::uint8_t>& gray,
                                 StreamFrameResult& r) {
  scene.render(i, gray);
  test::AllocGuard guard;
  REQUIRE(mapper.process(view(gray, scene), i, r));
  return guard.counts();
}

}  // namespace

// Both scalars of the local bundle adjustment: float is what the ARM targets run (StreamBaScalar), double the
// host; the same bounds hold for both.
TEMPLATE_TEST_CASE("streaming SfM initialises, tracks and keyframes a synthetic sequence", "[algo][sfm][stream]", float,
                   double) {
  const test::StreamScene scene;
  const bool fast = GENERATE(false, true);
  INFO((fast ? "fast-footage KLT options" : "default KLT options"));
  auto mapper = BasicStreamMapper<TestType>::create(capacityFor(scene), scene.intrinsics(), optionsFor(fast));
  REQUIRE(mapper);
  std::vector<std::uint8_t> gray;
  std::vector<geo::Pose3d> est, truth;
  int first_tracking = -1, keyframes = 0;
  constexpr int kFrames = 36;
  for (int i = 0; i < kFrames; ++i) {
    scene.render(i, gray);
    StreamFrameResult r;
    REQUIRE(mapper->process(view(gray, scene), i, r));
    CHECK(r.state != TrackingState::kLost);
    if (r.state == TrackingState::kTracking) {
      if (first_tracking < 0) first_tracking = i;
      REQUIRE(r.pose_valid);
      est.push_back(r.T_world_camera);
      truth.push_back(scene.T_world_camera(i));
    } else {
      CHECK_FALSE(r.pose_valid);
    }
    keyframes += r.keyframe ? 1 : 0;
  }
  INFO("first tracking frame " << first_tracking << ", keyframes " << keyframes);
  REQUIRE(first_tracking >= 0);
  CHECK(first_tracking < 20);
  CHECK(keyframes >= 3);
  CHECK(mapper->keyframeCount() == keyframes + 1);  // the initialisation's reference frame is a keyframe too
  CHECK(mapper->landmarkCount() > 100);
  const std::size_t n = est.size();
  std::vector<Eigen::Vector3d> se(n), st(n);
  std::vector<std::uint8_t> reg(n, 1), correct(n, 0);
  RegistrationRule rule;
  auto score = scoreTrajectory(est, truth, reg, rule, se, st, correct);
  REQUIRE(score);
  INFO("ATE " << score->ate_rmse_m << " m over radius " << score->radius_m << " m, rotation mean "
              << score->rotation_mean_rad / kDeg << " deg, correct " << score->correct << "/" << n);
  CHECK(score->correct == static_cast<int>(n));
  CHECK(score->ate_fraction < 0.02);
  // Rotation relative to the first tracked frame, without the alignment (on a nearly straight path the
  // position-only Sim(3) fit leaves the roll about the path poorly determined, which inflates its rotation error).
  double worst = 0;
  for (std::size_t i = 1; i < n; ++i) {
    const Eigen::Matrix3d de = est[0].R.transpose() * est[i].R, dt = truth[0].R.transpose() * truth[i].R;
    worst = std::max(worst, Eigen::AngleAxisd(de * dt.transpose()).angle());
  }
  INFO("worst relative rotation error " << worst / kDeg << " deg");
  CHECK(worst < 0.6 * kDeg);
}

// Every frame is counted, the initialisation's included: since the relative pose and the PnP fallback are
// fovea's own fixed-size solvers, no frame of any kind allocates.
TEMPLATE_TEST_CASE("streaming SfM allocates nothing on any frame after start-up", "[algo][sfm][stream][nomalloc]",
                   float, double) {
  const test::StreamScene scene;
  const bool fast = GENERATE(false, true);
  INFO((fast ? "fast-footage KLT options" : "default KLT options"));
  auto mapper = BasicStreamMapper<TestType>::create(capacityFor(scene), scene.intrinsics(), optionsFor(fast));
  REQUIRE(mapper);
  std::vector<std::uint8_t> gray;
  int initialising = 0, tracked = 0, keyframes = 0;
  for (int i = 0; i < 32; ++i) {
    StreamFrameResult r;
    const bool before_map = mapper->state() != TrackingState::kTracking;
    const test::AllocCounts counts = processCounted(*mapper, scene, i, gray, r);
    INFO("frame " << i << (r.keyframe ? " (keyframe)" : "") << (before_map ? " (initialising)" : ""));
    CHECK(counts.allocations == 0);
    CHECK(r.state != TrackingState::kLost);
    initialising += before_map ? 1 : 0;
    tracked += r.state == TrackingState::kTracking && !before_map ? 1 : 0;
    keyframes += r.keyframe && !before_map ? 1 : 0;
  }
  CHECK(initialising >= 2);  // the reference frame and the one that initialised, at least
  CHECK(tracked > 20);
  CHECK(keyframes >= 2);
  CHECK(tracked - keyframes > 15);
}

namespace {
// Scores `est` against `truth` after one Sim(3) fitted on all of them (frames of one map).
TrajectoryScore scoreAll(const std::vector<geo::Pose3d>& est, const std::vector<geo::Pose3d>& truth,
                         std::vector<std::uint8_t>& correct) {
  const std::size_t n = est.size();
  std::vector<Eigen::Vector3d> se(n), st(n);
  std::vector<std::uint8_t> reg(n, 1);
  correct.assign(n, 0);
  auto score = scoreTrajectory(est, truth, reg, RegistrationRule{}, se, st, correct);
  REQUIRE(score);
  return *score;
}
}  // namespace

TEST_CASE("streaming SfM tracks across a jump, is lost on blank frames and relocalises in its own map, allocating "
          "nothing",
          "[algo][sfm][stream][nomalloc]") {
  const test::StreamScene scene;
  auto mapper = StreamMapper::create(capacityFor(scene), scene.intrinsics(), optionsFor());
  REQUIRE(mapper);
  std::vector<std::uint8_t> gray;
  std::vector<geo::Pose3d> est, truth;
  std::vector<int> frame_of;
  StreamFrameResult r;
  std::uint64_t allocations = 0;
  const auto keep = [&](int i) {
    if (r.state != TrackingState::kTracking || r.map_id != 0) return;
    est.push_back(r.T_world_camera);
    truth.push_back(scene.T_world_camera(i));
    frame_of.push_back(i);
  };
  int i = 0;
  for (; i < 16; ++i) {
    allocations += processCounted(*mapper, scene, i, gray, r).allocations;
    keep(i);
  }
  REQUIRE(r.state == TrackingState::kTracking);
  // Sixteen frames skipped: the constant-velocity prediction is off by 17 frames' motion (0.7 m, ~30 px). The
  // robust refinement from the prediction recovers it here (measured: 122 of 125 inliers), so the P3P fallback
  // does not run on this scene; its solver's accuracy and allocation are checked in minimal_solvers_test.cpp.
  i += 16;
  allocations += processCounted(*mapper, scene, i, gray, r).allocations;
  keep(i++);
  CHECK(r.state == TrackingState::kTracking);
  CHECK(r.inliers > 100);
  // Scored from here: the live poses of the first frames and of the jump are not those the adjusted map
  // would give now (its scale settles over the first keyframes), which says nothing of relocalisation.
  est.clear();
  truth.clear();
  frame_of.clear();
  for (int j = 0; j < 4; ++j, ++i) {
    allocations += processCounted(*mapper, scene, i, gray, r).allocations;
    keep(i);
  }
  CHECK(r.state == TrackingState::kTracking);
  const int keyframes_before = r.keyframes;
  // Three blank frames (a covered lens) while the camera moves on: lost, no pose, the map kept.
  const std::vector<std::uint8_t> blank(gray.size(), 128);
  for (int j = 0; j < 3; ++j, ++i) {
    test::AllocGuard guard;
    REQUIRE(mapper->process(view(blank, scene), i, r));
    allocations += guard.counts().allocations;
    CHECK(r.state == TrackingState::kLost);
    CHECK_FALSE(r.pose_valid);
    CHECK_FALSE(r.relocalised);
    CHECK(r.keyframes == keyframes_before);
    CHECK(r.map_id == 0);
  }
  // The scene again, four frames further on: relocalised in the same map at once, a keyframe, tracking on.
  allocations += processCounted(*mapper, scene, i, gray, r).allocations;
  INFO("relocalisation: " << r.tracked_landmarks << " landmarks tracked from the last keyframe, " << r.inliers
                           << " inliers");
  CHECK(r.relocalised);
  CHECK(r.state == TrackingState::kTracking);
  CHECK(r.pose_valid);
  CHECK(r.keyframe);
  CHECK(r.map_id == 0);
  CHECK(r.inliers >= 30);
  const int relocalised_frame = i;
  keep(i++);
  for (int j = 0; j < 10; ++j, ++i) {
    allocations += processCounted(*mapper, scene, i, gray, r).allocations;
    CHECK(r.state == TrackingState::kTracking);
    keep(i);
  }
  CHECK(r.map_id == 0);
  // One similarity for the four frames before the loss and the eleven after it: the relocalised poses are in
  // the old map's frame and scale, not a new map's.
  std::vector<std::uint8_t> correct;
  const TrajectoryScore score = scoreAll(est, truth, correct);
  INFO("ATE " << score.ate_rmse_m * 1000 << " mm (" << score.ate_fraction * 100 << " % of the radius of these "
              << est.size() << " frames, 0.7 m of path), rotation mean " << score.rotation_mean_rad / kDeg << " deg");
  CHECK(frame_of.front() < relocalised_frame);
  // The camera moves 4 cm a frame: a pose in another frame or scale would be decimetres off.
  CHECK(score.ate_rmse_m < 0.01);
  // Rotation relative to the first frame scored, a frame before the loss, without the alignment (the path is
  // nearly straight: the position-only fit leaves the roll about it poorly determined, as in the first test).
  double worst = 0;
  for (std::size_t k = 1; k < est.size(); ++k) {
    const Eigen::Matrix3d de = est[0].R.transpose() * est[k].R, dt = truth[0].R.transpose() * truth[k].R;
    worst = std::max(worst, Eigen::AngleAxisd(de * dt.transpose()).angle());
  }
  INFO("worst rotation error relative to frame " << frame_of.front() << ": " << worst / kDeg << " deg");
  CHECK(worst < 0.6 * kDeg);
  CHECK(allocations == 0);
}

TEST_CASE("streaming SfM gives up relocalising after relocalise_frames and starts a new map", "[algo][sfm][stream]") {
  const test::StreamScene scene;
  StreamOptions options = optionsFor();
  options.relocalise_frames = 5;
  auto mapper = StreamMapper::create(capacityFor(scene), scene.intrinsics(), options);
  REQUIRE(mapper);
  std::vector<std::uint8_t> gray;
  StreamFrameResult r;
  int i = 0;
  for (; i < 20; ++i) processCounted(*mapper, scene, i, gray, r);
  REQUIRE(r.state == TrackingState::kTracking);
  const std::vector<std::uint8_t> blank(gray.size(), 128);
  // The lost frame is the first attempt; four more keep the map, the fifth gives it up.
  for (int j = 0; j < 5; ++j, ++i) {
    REQUIRE(mapper->process(view(blank, scene), i, r));
    CHECK_FALSE(r.pose_valid);
    if (j < 4) {
      CHECK(r.state == TrackingState::kLost);
      CHECK(r.map_id == 0);
      CHECK(r.keyframes > 0);
    } else {
      CHECK(r.state == TrackingState::kInitialising);
      CHECK(r.map_id == 1);
      CHECK(r.keyframes == 0);
    }
  }
  // No pose until the new map initialises (never the old map's last pose).
  bool tracking_again = false;
  for (int j = 0; j < 20; ++j, ++i) {
    processCounted(*mapper, scene, i, gray, r);
    if (r.state != TrackingState::kTracking) CHECK_FALSE(r.pose_valid);
    CHECK_FALSE(r.relocalised);
    tracking_again = tracking_again || r.state == TrackingState::kTracking;
  }
  CHECK(tracking_again);
  CHECK(r.map_id == 1);

  // relocalise_frames 0: the map goes with the lost frame, as before relocalisation existed.
  options.relocalise_frames = 0;
  auto eager = StreamMapper::create(capacityFor(scene), scene.intrinsics(), options);
  REQUIRE(eager);
  for (i = 0; i < 20; ++i) processCounted(*eager, scene, i, gray, r);
  REQUIRE(r.state == TrackingState::kTracking);
  REQUIRE(eager->process(view(blank, scene), i++, r));
  CHECK(r.state == TrackingState::kLost);
  CHECK(r.map_id == 1);
  CHECK(r.keyframes == 0);
}

TEST_CASE("streaming SfM starts a new map while relocalising when the camera is somewhere its map never saw",
          "[algo][sfm][stream][nomalloc]") {
  // A kidnap: 20 frames, then the camera is 4 m further along the wall (frame 120 on): nothing of the map is in
  // view, so relocalisation cannot succeed; the initialisation tracks started at the loss make a new map, the
  // same one a mapper started afresh at frame 120 makes.
  const test::StreamScene scene;
  std::vector<std::uint8_t> gray;
  StreamFrameResult r;
  auto fresh = StreamMapper::create(capacityFor(scene), scene.intrinsics(), optionsFor());
  REQUIRE(fresh);
  std::vector<int> fresh_frames;
  std::vector<geo::Pose3d> fresh_poses;
  for (int i = 120; i < 160; ++i) {
    processCounted(*fresh, scene, i, gray, r);
    if (r.state != TrackingState::kTracking) continue;
    fresh_frames.push_back(i);
    fresh_poses.push_back(r.T_world_camera);
  }
  REQUIRE(fresh_frames.size() > 25);
  for (const bool while_lost : {true, false}) {
    INFO("initialise_while_lost " << while_lost);
    StreamOptions options = optionsFor();
    options.relocalise_frames = 1000;  // never gives the old map up by count within this test
    options.initialise_while_lost = while_lost;
    auto mapper = StreamMapper::create(capacityFor(scene), scene.intrinsics(), options);
    REQUIRE(mapper);
    for (int i = 0; i < 20; ++i) processCounted(*mapper, scene, i, gray, r);
    REQUIRE(r.state == TrackingState::kTracking);
    std::vector<int> frames;
    std::vector<geo::Pose3d> est, truth;
    int relocalised = 0;
    for (int i = 120; i < 160; ++i) {
      INFO("frame " << i);
      CHECK(processCounted(*mapper, scene, i, gray, r).allocations == 0);  // the new map's start included
      relocalised += r.relocalised ? 1 : 0;
      if (r.state != TrackingState::kTracking) {
        CHECK_FALSE(r.pose_valid);
        continue;
      }
      CHECK(r.map_id == 1);
      frames.push_back(i);
      est.push_back(r.T_world_camera);
      truth.push_back(scene.T_world_camera(i));
    }
    CHECK(relocalised == 0);
    if (!while_lost) {
      CHECK(frames.empty());  // still relocalising into the old map: lost on every frame
      CHECK(r.state == TrackingState::kLost);
      continue;
    }
    REQUIRE(frames == fresh_frames);  // measured: tracking from frame 126, 6 frames after the kidnap
    double worst_m = 0;
    for (std::size_t k = 0; k < est.size(); ++k) worst_m = std::max(worst_m, (est[k].t - fresh_poses[k].t).norm());
    CHECK(worst_m < 1e-9);
    std::vector<std::uint8_t> correct;
    const TrajectoryScore score = scoreAll(est, truth, correct);
    // Measured 29 of 34 correct, ATE 2.25 % of the radius: this stretch of the sequence is harder to start on
    // than frame 0 (the first test's < 2 %), the same for a fresh mapper.
    INFO("new map: ATE " << score.ate_fraction * 100 << " % of the radius, " << score.correct << " of " << est.size() << " correct");
    CHECK(score.correct >= static_cast<int>(est.size()) * 8 / 10);
    CHECK(score.ate_fraction < 0.04);
  }
}

TEST_CASE("streaming SfM stays uninitialised on a pure rotation and on textureless frames, without a pose",
          "[algo][sfm][stream][nomalloc]") {
  // Issue 7's bad input for a monocular map: a camera that only turns gives no parallax, and a blank view no
  // tracks; either way the mapper reports "initialising" with no pose, never a map made of noise.
  test::StreamScene scene;
  scene.rotate_only = true;
  scene.sway_deg = 12;  // +-12 deg of yaw every 60 frames: up to 1.26 deg (~5 px) per frame, 55 px either way
  auto mapper = StreamMapper::create(capacityFor(scene), scene.intrinsics(), optionsFor());
  REQUIRE(mapper);
  std::vector<std::uint8_t> gray;
  std::uint64_t allocations = 0;
  int max_tracks = 0;
  for (int i = 0; i < 120; ++i) {
    StreamFrameResult r;
    allocations += processCounted(*mapper, scene, i, gray, r).allocations;
    INFO("rotation frame " << i);
    CHECK(r.state == TrackingState::kInitialising);
    CHECK_FALSE(r.pose_valid);
    CHECK(r.keyframes == 0);
    CHECK(r.landmarks == 0);
    max_tracks = std::max(max_tracks, r.tracks);
  }
  CHECK(max_tracks > 100);  // the tracker did follow the rotation: it is the geometry that refuses
  const std::vector<std::uint8_t> blank(gray.size(), 128);
  for (int i = 120; i < 140; ++i) {
    StreamFrameResult r;
    test::AllocGuard guard;
    REQUIRE(mapper->process(view(blank, scene), i, r));
    allocations += guard.counts().allocations;
    CHECK(r.state == TrackingState::kInitialising);
    CHECK_FALSE(r.pose_valid);
    CHECK(r.tracks == 0);
  }
  CHECK(allocations == 0);
}

TEST_CASE("streaming SfM triangulates slow-parallax tracks from every keyframe they crossed", "[algo][sfm][stream][nomalloc]") {
  // A slow slide with a keyframe every second frame: consecutive keyframes are under the 1 degree gate, so a
  // new landmark waits and is then triangulated from its birth, the keyframes in between and the newest.
  test::StreamScene scene;
  scene.speed_m = 0.012;
  StreamOptions o = optionsFor();
  o.max_keyframe_interval = 2;
  auto mapper = StreamMapper::create(capacityFor(scene), scene.intrinsics(), o);
  REQUIRE(mapper);
  std::vector<std::uint8_t> gray;
  std::vector<geo::Pose3d> est, truth;
  int multiview = 0, created = 0, counted = 0;
  constexpr int kFrames = 60;
  for (int i = 0; i < kFrames; ++i) {
    StreamFrameResult r;
    const test::AllocCounts counts = processCounted(*mapper, scene, i, gray, r);
    CHECK(r.state != TrackingState::kLost);
    INFO("frame " << i << (r.keyframe ? " (keyframe)" : ""));
    CHECK(counts.allocations == 0);
    ++counted;
    multiview += r.multiview_landmarks;
    created += r.new_landmarks;
    if (r.state == TrackingState::kTracking) {
      est.push_back(r.T_world_camera);
      truth.push_back(scene.T_world_camera(i));
    }
  }
  INFO("landmarks created after initialisation " << created << ", from 3+ keyframes " << multiview);
  CHECK(counted > 30);
  CHECK(multiview > 20);
  const std::size_t n = est.size();
  std::vector<Eigen::Vector3d> se(n), st(n);
  std::vector<std::uint8_t> reg(n, 1), correct(n, 0);
  auto score = scoreTrajectory(est, truth, reg, RegistrationRule{}, se, st, correct);
  REQUIRE(score);
  // The path is 0.6 m long (radius 0.19 m), so the bounds are looser in fractions than above: measured 3.2 %
  // (2.9 % with two-view landmarks), 46 / 49 correct by the 5 %-of-radius rule.
  INFO("ATE " << score->ate_rmse_m << " m over radius " << score->radius_m << " m, correct " << score->correct << "/" << n);
  CHECK(score->correct >= static_cast<int>(0.9 * static_cast<double>(n)));
  CHECK(score->ate_fraction < 0.045);
}

TEST_CASE("streaming SfM retires the oldest keyframes and stays inside its pools", "[algo][sfm][stream]") {
  test::StreamScene scene;
  scene.speed_m = 0.07;
  StreamCapacity cap = capacityFor(scene);
  cap.max_keyframes = 5;
  cap.window_keyframes = 3;
  cap.max_fixed_keyframes = 2;
  cap.max_landmarks = 400;
  cap.max_features = 140;
  StreamOptions options = optionsFor();
  options.max_keyframe_interval = 4;
  auto mapper = StreamMapper::create(cap, scene.intrinsics(), options);
  REQUIRE(mapper);
  const std::size_t arena = mapper->arenaBytes();
  std::vector<std::uint8_t> gray;
  int retired = 0, lost = 0, tracking = 0;
  for (int i = 0; i < 40; ++i) {
    scene.render(i, gray);
    StreamFrameResult r;
    REQUIRE(mapper->process(view(gray, scene), i, r));
    retired += r.retired_keyframes;
    lost += r.state == TrackingState::kLost ? 1 : 0;
    tracking += r.state == TrackingState::kTracking ? 1 : 0;
    REQUIRE(r.keyframes <= cap.max_keyframes);
    REQUIRE(r.landmarks <= cap.max_landmarks);
  }
  INFO("retired " << retired << ", tracking frames " << tracking);
  CHECK(retired > 0);
  CHECK(lost == 0);
  CHECK(tracking > 28);
  CHECK(mapper->state() == TrackingState::kTracking);
  CHECK(mapper->arenaBytes() == arena);
}

TEST_CASE("streaming SfM refuses a frame of the wrong size and bad capacities", "[algo][sfm][stream]") {
  const test::StreamScene scene;
  auto mapper = StreamMapper::create(capacityFor(scene), scene.intrinsics(), optionsFor());
  REQUIRE(mapper);
  std::vector<std::uint8_t> small(100 * 80, 0);
  StreamFrameResult r;
  const auto status = mapper->process(GrayView(small.data(), 100, 80), 0, r);
  REQUIRE_FALSE(status);
  CHECK(status.error().code == Errc::kBadInput);
  StreamCapacity bad = capacityFor(scene);
  bad.window_keyframes = bad.max_keyframes;
  CHECK_FALSE(StreamMapper::create(bad, scene.intrinsics()));
  CHECK_FALSE(StreamMapper::create(capacityFor(scene), geo::CameraIntrinsics{}));
}

TEMPLATE_TEST_CASE("streaming SfM knows its arena before taking it, and fits pools to a budget", "[algo][sfm][stream]",
                   float, double) {
  const test::StreamScene scene;
  StreamCapacity cap = capacityFor(scene);
  for (const int keyframes : {8, 32, 200}) {
    cap.max_keyframes = keyframes;
    cap.max_landmarks = 100 * keyframes;
    // What the allocator hands create() is the arena (arenaBytes() is arenaBytesFor(), not a count of its own),
    // give or take the containers' bookkeeping.
    REQUIRE(test::allocCountingActive());
    test::AllocCounts counts;
    Expected<BasicStreamMapper<TestType>> m;
    {
      test::AllocGuard guard;
      m = BasicStreamMapper<TestType>::create(cap, scene.intrinsics(), optionsFor());
      counts = guard.counts();
    }
    REQUIRE(m);
    const std::size_t arena = BasicStreamMapper<TestType>::arenaBytesFor(cap, optionsFor());
    INFO("keyframes " << keyframes << ": allocated " << counts.bytes << " bytes in " << counts.allocations
                      << " calls, arena " << arena);
    CHECK(m->arenaBytes() == arena);
    CHECK(counts.bytes >= arena);
    CHECK(counts.bytes <= arena + 4096);
  }
  const std::size_t budget = 3u << 20;
  auto sized = capacityForArenaBudget<TestType>(capacityFor(scene), budget, optionsFor());
  REQUIRE(sized);
  INFO("keyframes " << sized->max_keyframes << ", landmarks " << sized->max_landmarks);
  CHECK(sized->max_landmarks == 128 * sized->max_keyframes);
  CHECK(BasicStreamMapper<TestType>::arenaBytesFor(*sized, optionsFor()) <= budget);
  StreamCapacity one_more = *sized;
  ++one_more.max_keyframes;
  one_more.max_landmarks = 128 * one_more.max_keyframes;
  CHECK(BasicStreamMapper<TestType>::arenaBytesFor(one_more, optionsFor()) > budget);
  auto m = BasicStreamMapper<TestType>::create(*sized, scene.intrinsics(), optionsFor());
  REQUIRE(m);
  CHECK(m->arenaBytes() <= budget);
  auto tiny = capacityForArenaBudget<TestType>(capacityFor(scene), 10'000, optionsFor());
  REQUIRE_FALSE(tiny);
  CHECK(tiny.error().code == Errc::kInvalidConfig);
}

// The synthetic camera turns 6 deg a frame for 10 frames, all at once (at 320 px and 70 deg, 24 px a frame
// that the constant-velocity prediction does not expect at the turn's first frame), while it slides on. With
// the rotation between frames given, as the robot's gyro gives it (gyro_prior.hpp), every frame keeps its pose
// in the first map; without, the mapper loses it in the turn (which shows the turn is a hard one). A gyro with
// the wrong sign (its rotation reversed) is caught by the check against the tracked poses at the turn's start,
// left out from there on, and costs no more frames than no gyro at all.
TEMPLATE_TEST_CASE("streaming SfM tracks through a whip turn with the gyro's rotation prior, allocating nothing",
                   "[algo][sfm][stream][nomalloc]", float, double) {
  test::StreamScene scene;
  scene.turn_start = 24;
  scene.turn_frames = 10;
  scene.turn_deg_per_frame = 6;
  const bool fast = GENERATE(false, true);
  INFO((fast ? "fast-footage KLT options" : "default KLT options"));
  constexpr int kFrames = 44;
  enum class Gyro { kNone, kTrue, kReversed };
  struct Outcome {
    int tracked_in_turn = 0, lost = 0, new_maps = 0, used = 0, unchecked = 0, distrusted = 0, first_distrusted = -1;
    std::uint64_t allocations = 0;
    double worst_rotation_deg = 0;  // relative to the first tracked frame, as in the first test
    double worst_check_deg = 0;     // the largest difference the prior's check saw
  };
  auto run = [&](Gyro gyro) {
    auto mapper = BasicStreamMapper<TestType>::create(capacityFor(scene), scene.intrinsics(), optionsFor(fast));
    REQUIRE(mapper);
    std::vector<std::uint8_t> gray;
    Outcome o;
    geo::Pose3d first_est, first_truth;
    bool have_first = false;
    for (int i = 0; i < kFrames; ++i) {
      scene.render(i, gray);
      // A perfect gyro: the true rotation from the previous frame's camera to this one's; or its inverse.
      Eigen::Matrix3d R_cur_prev = scene.T_world_camera(i).R.transpose() * scene.T_world_camera(std::max(0, i - 1)).R;
      if (gyro == Gyro::kReversed) R_cur_prev.transposeInPlace();
      const bool given = gyro != Gyro::kNone && i > 0;
      StreamFrameResult r;
      {
        test::AllocGuard guard;
        REQUIRE(mapper->process(view(gray, scene), i, r, given ? &R_cur_prev : nullptr));
        o.allocations += guard.counts().allocations;
      }
      CHECK((r.rotation_prior_use != PriorUse::kNone) == given);
      o.used += r.rotation_prior_use == PriorUse::kUsed ? 1 : 0;
      o.unchecked += r.rotation_prior_use == PriorUse::kUnchecked ? 1 : 0;
      const bool distrusted = r.rotation_prior_use == PriorUse::kDistrusted;
      o.distrusted += distrusted ? 1 : 0;
      if (distrusted && o.first_distrusted < 0) o.first_distrusted = i;
      if (r.rotation_prior_checked) o.worst_check_deg = std::max(o.worst_check_deg, r.rotation_prior_error_rad / kDeg);
      o.lost += r.state == TrackingState::kLost ? 1 : 0;
      o.new_maps = std::max(o.new_maps, r.map_id);
      if (!r.pose_valid || r.map_id != 0) continue;
      if (!have_first) {
        first_est = r.T_world_camera, first_truth = scene.T_world_camera(i);
        have_first = true;
      }
      const Eigen::Matrix3d de = first_est.R.transpose() * r.T_world_camera.R;
      const Eigen::Matrix3d dt = first_truth.R.transpose() * scene.T_world_camera(i).R;
      o.worst_rotation_deg = std::max(o.worst_rotation_deg, Eigen::AngleAxisd(de * dt.transpose()).angle() / kDeg);
      if (i >= scene.turn_start && i <= scene.turn_start + scene.turn_frames) ++o.tracked_in_turn;
    }
    return o;
  };
  const Outcome with = run(Gyro::kTrue), without = run(Gyro::kNone), reversed = run(Gyro::kReversed);
  INFO("with the prior: " << with.tracked_in_turn << " of 11 turn frames tracked in the first map, " << with.lost
                          << " lost, worst rotation " << with.worst_rotation_deg << " deg, worst check "
                          << with.worst_check_deg << " deg; without: " << without.tracked_in_turn << ", "
                          << without.lost << " lost; reversed: " << reversed.tracked_in_turn << ", " << reversed.lost
                          << " lost, distrusted from frame " << reversed.first_distrusted << " on "
                          << reversed.distrusted << " frames; used / unchecked: with " << with.used << " / "
                          << with.unchecked << ", reversed " << reversed.used << " / " << reversed.unchecked);
  CHECK(with.tracked_in_turn == scene.turn_frames + 1);
  CHECK(with.lost == 0);
  CHECK(with.new_maps == 0);
  CHECK(with.worst_rotation_deg < 1.0);
  CHECK(with.allocations == 0);
  CHECK(with.distrusted == 0);  // the right gyro is never left out ...
  CHECK(with.worst_check_deg < 0.5);
  // ... but no initialisation uses it: no pose has checked it yet (frames 1-4 here).
  CHECK(with.unchecked > 0);
  CHECK(with.used + with.unchecked == kFrames - 1);
  CHECK(without.lost > 0);
  // The reversed gyro: unchecked while initialising, then used while tracking until the turn's first 6 deg
  // (frame 25) show it wrong (before, the sway turns under 0.45 deg a frame, which the check's 1 deg band cannot
  // tell from the mirror image), then left out for good (it never agrees while turning), and no worse than none.
  CHECK(reversed.unchecked == with.unchecked);
  CHECK(reversed.first_distrusted == scene.turn_start + 2);
  CHECK(reversed.unchecked + reversed.used == scene.turn_start + 1);
  CHECK(reversed.lost <= without.lost);
  CHECK(reversed.allocations == 0);
}

}  // namespace fovea::sfm::stream
