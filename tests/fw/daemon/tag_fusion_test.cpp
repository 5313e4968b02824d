// The daemon's multi-camera tag fusion: sets within the window are solved together, one camera alone or a frame
// outside the window is not, the ring keeps what the logger has not taken, and offers allocate nothing.
#include "fovea/fw/daemon/tag_fusion.hpp"

#include <catch2/catch.hpp>
#include <random>
#include <vector>

#include "algo/tags/tag_scene.hpp"
#include "support/alloc_counter.hpp"

using namespace fovea;
using namespace fovea::fw;
using tag_scene::kDeg;

namespace {

struct Rig {
  geo::FieldLayout layout = tag_scene::testLayout();
  geo::CameraIntrinsics k = tag_scene::camera720();
  // Two cameras 40 degrees apart, both seeing the x = 0 wall from a robot facing it.
  geo::Pose3d mounts[2] = {geo::T_robot_cameraFromMount(0.0, 0.3, 0.5, 0.0, -15 * kDeg, 20 * kDeg),
                           geo::T_robot_cameraFromMount(0.0, -0.3, 0.5, 0.0, -15 * kDeg, -20 * kDeg)};
  FixedVector<tags::TagObservation> obs[2] = {FixedVector<tags::TagObservation>(16), FixedVector<tags::TagObservation>(16)};
  geo::Pose3d robot{geo::rotationFromRpy(0.0, 0.0, M_PI), geo::Vec3<double>(3.5, 4.2, 0.0)};

  tags::CameraTags view(int camera, std::int64_t capture_us, double noise_px, std::mt19937& rng) {
    const auto dets = tag_scene::observe(k, robot * mounts[camera], layout, noise_px, rng);
    REQUIRE(!dets.empty());
    tags::solveTagPoses(k, dets, &layout, tag_scene::kSize, obs[camera]);
    return {&k, mounts[camera], capture_us, obs[camera].span()};
  }
};

tags::EstimatorConfig config() {
  tags::EstimatorConfig c;
  c.tag_size_m = tag_scene::kSize;
  return c;
}

}  // namespace

TEST_CASE("Tag fusion solves the cameras within the window together into the true robot pose", "[fw][daemon]") {
  Rig rig;
  std::mt19937 rng(3);
  TagFusion fusion(3, 32, 10000, config());
  // The first camera alone: its own pipeline's pose, nothing fused.
  CHECK(!fusion.offer(0, rig.view(0, 1'000'000, 0.0, rng)).has_value());
  // The second camera 4 ms later completes the set.
  const auto fused = fusion.offer(1, rig.view(1, 1'004'000, 0.0, rng));
  REQUIRE(fused.has_value());
  CHECK(fused->cameras == 2);
  CHECK(fused->camera_mask == 0b11U);
  CHECK(fused->capture_us == 1'004'000);
  CHECK(fused->spread_us == 4000);
  CHECK(fused->tags_used == static_cast<int>(rig.obs[0].size() + rig.obs[1].size()));
  CHECK((fused->T_field_robot.t - rig.robot.t).norm() < 1e-6);
  CHECK(geo::rotationDistanceRad(fused->T_field_robot, rig.robot) < 1e-6);

  // A frame of camera 0 25 ms after camera 1's: outside the window, nothing to fuse with.
  CHECK(!fusion.offer(0, rig.view(0, 1'029'000, 0.0, rng)).has_value());
  // A slower camera's older frame, offered after the newer one, still pairs with it (either side of the window).
  const auto late = fusion.offer(1, rig.view(1, 1'022'000, 0.0, rng));
  REQUIRE(late.has_value());
  CHECK(late->capture_us == 1'029'000);
  CHECK(late->spread_us == 7000);

  std::vector<FusedPose> taken;
  fusion.take(taken);
  CHECK(taken.size() == 2);
  fusion.take(taken);
  CHECK(taken.size() == 2);  // taken once
  const FusionStats stats = fusion.stats();
  CHECK(stats.offers == 4);
  CHECK(stats.solves == 2);
  CHECK(stats.fused == 2);
  CHECK(stats.dropped == 0);
}

TEST_CASE("Tag fusion pairs a camera that lags by frames with the others' frames of the same instant", "[fw][daemon]") {
  Rig rig;
  std::mt19937 rng(5);
  TagFusion fusion(2, 32, 10000, config());
  // Camera 1 keeps up; camera 0 (more pipelines) offers each frame two frames late, so when it offers the frame
  // of t, camera 1's newest is t + 66 ms: only camera 1's earlier frames hold its partner.
  constexpr std::int64_t kPeriod = 33'333;
  int fused = 0;
  for (int k = 0; k < 10; ++k) {
    CHECK(!fusion.offer(1, rig.view(1, 1'000'000 + k * kPeriod + 1'000, 0.0, rng)).has_value());
    if (k < 2) continue;
    const auto f = fusion.offer(0, rig.view(0, 1'000'000 + (k - 2) * kPeriod, 0.0, rng));
    REQUIRE(f.has_value());
    CHECK(f->cameras == 2);
    CHECK(f->spread_us == 1'000);  // camera 1's frame of that instant, not its newest
    CHECK(f->capture_us == 1'000'000 + (k - 2) * kPeriod + 1'000);
    CHECK((f->T_field_robot.t - rig.robot.t).norm() < 1e-6);
    ++fused;
  }
  CHECK(fused == 8);
  // Further behind than the history: nothing within the window is left to pair with.
  CHECK(!fusion.offer(0, rig.view(0, 1'000'000 + 2 * kPeriod, 0.0, rng)).has_value());
}

TEST_CASE("Tag fusion with noisy corners is at least as good as either camera, and allocates nothing", "[fw][daemon]") {
  Rig rig;
  std::mt19937 rng(11);
  TagFusion fusion(2, 32, 10000, config());
  tags::FieldSolver single(32, 1);
  double fused_err = 0, single_err[2] = {0, 0};
  constexpr int kFrames = 100;  // more than the 64-entry ring: the oldest fused poses are dropped, counted
  std::int64_t allocations = 0;
  for (int i = 0; i < kFrames; ++i) {
    const std::int64_t t_us = 1'000'000 + 33'333LL * i;
    const tags::CameraTags v0 = rig.view(0, t_us, 0.8, rng);
    const tags::CameraTags v1 = rig.view(1, t_us + 1000, 0.8, rng);
    for (int c = 0; c < 2; ++c) {
      const auto pose = single.solve(std::span<const tags::CameraTags>(c == 0 ? &v0 : &v1, 1), config(), {});
      REQUIRE(pose.valid);
      single_err[c] += (pose.T_field_robot.t - rig.robot.t).norm() / kFrames;
    }
    std::optional<FusedPose> fused;
    {
      test::AllocGuard guard;
      (void)fusion.offer(0, v0);
      fused = fusion.offer(1, v1);
      allocations += static_cast<std::int64_t>(guard.counts().allocations);
    }
    REQUIRE(fused.has_value());
    fused_err += (fused->T_field_robot.t - rig.robot.t).norm() / kFrames;
  }
  INFO("mean position error: fused " << fused_err * 100 << " cm, cameras " << single_err[0] * 100 << " and "
                                     << single_err[1] * 100 << " cm");
  CHECK(allocations == 0);
  CHECK(fused_err <= std::min(single_err[0], single_err[1]));
  CHECK(fusion.stats().dropped == kFrames - 64);
}
