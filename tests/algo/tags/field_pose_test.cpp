// Tests for fovea/algo/tags/field_pose.hpp, pose_solver.hpp and aiming.hpp on simulated cameras: projected
// layout corners with noise, so the truth is exact.
#include "fovea/algo/tags/field_pose.hpp"

#include <algorithm>
#include <catch2/catch.hpp>
#include <random>
#include <vector>

#include "algo/tags/tag_render.hpp"
#include "algo/tags/tag_scene.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/tags/aiming.hpp"
#include "support/alloc_counter.hpp"

using namespace fovea;
using fovea::geo::Pose3d;
using fovea::geo::Vec2;
using fovea::geo::Vec3;

namespace {

using tag_scene::camera720;
using tag_scene::kSize;
using tag_scene::observe;
using tag_scene::testLayout;
constexpr double kDeg = tag_scene::kDeg;

const Pose3d kRobotCamera = geo::T_robot_cameraFromMount(0.3, 0.0, 0.5, 0.0, -15 * kDeg, 0.0);

/// A robot 1.5..5 m in front of the x = 0 wall, roughly facing it.
Pose3d randomRobot(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  return Pose3d(geo::rotationFromRpy(0.0, 0.0, M_PI + 0.35 * u(rng)),
                Vec3<double>(3.25 + 1.75 * u(rng), 4.2 + 1.5 * u(rng), 0.0));
}

struct Solve {
  FixedVector<tags::TagObservation> obs{32};
  tags::FieldSolver solver{32, 4};
};

tags::FieldPose solveOne(Solve& s, const geo::CameraIntrinsics& k, const std::vector<tags::TagDetection>& dets,
                         const geo::FieldLayout& layout, const tags::PosePrior& prior = {}) {
  tags::solveTagPoses(k, dets, &layout, kSize, s.obs);
  const tags::CameraTags view{&k, kRobotCamera, 0, s.obs.span()};
  return s.solver.solve(std::span<const tags::CameraTags>(&view, 1), tags::EstimatorConfig{}, prior);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

}  // namespace

TEST_CASE("The solver's projection Jacobian matches finite differences", "[algo][tags]") {
  const auto k = camera720();
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 50; ++i) {
    const Vec3<double> p(0.8 * u(rng), 0.5 * u(rng), 2 + u(rng));
    Vec2<double> px;
    Eigen::Matrix<double, 2, 3> J;
    REQUIRE(tags::detail::projectWithJacobian(k, p, px, J));
    for (int c = 0; c < 3; ++c) {
      Vec3<double> a = p, b = p;
      a(c) += 1e-6;
      b(c) -= 1e-6;
      const Vec2<double> num = (geo::project<double>(k, a) - geo::project<double>(k, b)) / 2e-6;
      CHECK((num - J.col(c)).norm() < 1e-3 * (1 + num.norm()));
    }
  }
}

TEST_CASE("Multi-tag field pose is exact without noise and accurate with it", "[algo][tags]") {
  const auto layout = testLayout();
  const auto k = camera720();
  std::mt19937 rng(21);
  Solve s;
  std::vector<double> err_m, err_deg;
  int multi = 0;
  for (int trial = 0; trial < 150; ++trial) {
    const Pose3d T_field_robot = randomRobot(rng);
    const Pose3d T_field_camera = T_field_robot * kRobotCamera;
    const double noise = trial < 20 ? 0.0 : 0.5;
    const auto dets = observe(k, T_field_camera, layout, noise, rng);
    if (dets.size() < 2) continue;
    const auto pose = solveOne(s, k, dets, layout);
    REQUIRE(pose.valid);
    CHECK(pose.choice == tags::PoseChoice::kMultiTag);
    CHECK(pose.tags_used == int(dets.size()));
    if (noise == 0.0) {
      CHECK((pose.T_field_robot.t - T_field_robot.t).norm() < 1e-6);
      CHECK(geo::rotationDistanceRad(pose.T_field_robot, T_field_robot) < 1e-6);
      CHECK((pose.T_field_camera.t - T_field_camera.t).norm() < 1e-6);
      continue;
    }
    ++multi;
    err_m.push_back((pose.T_field_robot.t - T_field_robot.t).norm());
    err_deg.push_back(geo::rotationDistanceRad(pose.T_field_robot, T_field_robot) / kDeg);
  }
  INFO("multi-tag (0.5 px noise, 1280x720, 1.5-5 m): " << multi << " solves, median error " << median(err_m) * 100
                                                       << " cm, " << median(err_deg) << " deg");
  CHECK(multi > 60);
  CHECK(median(err_m) <= 0.03);
  CHECK(median(err_deg) <= 1.0);
}

TEST_CASE("A single tag gives both solutions and a prior picks one", "[algo][tags]") {
  const auto layout = testLayout();
  const auto k = camera720();
  std::mt19937 rng(5);
  Solve s;
  std::vector<double> rel_err;
  int ambiguous = 0, floor_right = 0, gyro_right = 0, best_error_right = 0, wrong_gyros = 0, wrong_rejected = 0;
  geo::FieldLayout lone = layout;
  lone.tags = {layout.tags[2]};  // tag 3 at (0, 4.2, 0.6)
  for (int trial = 0; trial < 150; ++trial) {
    const Pose3d T_field_robot = randomRobot(rng);
    const auto dets = observe(k, T_field_robot * kRobotCamera, lone, 0.5, rng);
    if (dets.size() != 1) continue;
    const auto pose = solveOne(s, k, dets, lone);
    REQUIRE(pose.valid);
    CHECK(pose.has_alternative);
    const double distance = (lone.tags[0].T_field_tag.t - (T_field_robot * kRobotCamera).t).norm();
    rel_err.push_back((s.obs[0].T_camera_tag.t - ((T_field_robot * kRobotCamera).inverse() * lone.tags[0].T_field_tag).t).norm() /
                      distance);
    if (pose.ambiguity > 0.2) {
      ++ambiguous;
      CHECK(pose.choice == tags::PoseChoice::kFloor);
      // "Right" = the chosen flip is the nearer of the two to the truth (both may be off under noise).
      auto right = [&](const Pose3d& chosen, const Pose3d& other) {
        return geo::rotationDistanceRad(chosen, T_field_robot) <= geo::rotationDistanceRad(other, T_field_robot);
      };
      floor_right += right(pose.T_field_robot, pose.T_field_robot_alt) ? 1 : 0;
      // The raw best-error choice, for comparison.
      const Pose3d best_raw = lone.tags[0].T_field_tag * s.obs[0].T_camera_tag.inverse() * kRobotCamera.inverse();
      const Pose3d alt_raw = lone.tags[0].T_field_tag * s.obs[0].T_camera_tag_alt.inverse() * kRobotCamera.inverse();
      best_error_right += right(best_raw, alt_raw) ? 1 : 0;
      tags::PosePrior gyro;
      gyro.has_gyro_yaw = true;
      gyro.gyro_yaw_rad = geo::toPose2(T_field_robot).theta_rad;
      const auto with_gyro = solveOne(s, k, dets, lone, gyro);
      CHECK(with_gyro.choice == tags::PoseChoice::kGyroYaw);
      CHECK_FALSE(with_gyro.gyro_rejected);
      gyro_right += right(with_gyro.T_field_robot, with_gyro.T_field_robot_alt) ? 1 : 0;
      // A gyro not aligned to the field (zeroed facing the other way, or a quarter turn off) agrees with
      // neither flip, as a rule: it is left out, and the floor prior decides as without it. (A flip can itself
      // be a quarter turn off the truth: then the wrong gyro matches it, and is used.)
      for (const double off_deg : {90.0, 180.0, -135.0}) {
        CAPTURE(off_deg);
        tags::PosePrior wrong = gyro;
        wrong.gyro_yaw_rad += off_deg * kDeg;
        const auto with_wrong = solveOne(s, k, dets, lone, wrong);
        ++wrong_gyros;
        if (!with_wrong.gyro_rejected) {
          CHECK(with_wrong.choice == tags::PoseChoice::kGyroYaw);
          continue;
        }
        ++wrong_rejected;
        CHECK(with_wrong.choice == tags::PoseChoice::kFloor);
        CHECK(geo::rotationDistanceRad(with_wrong.T_field_robot, pose.T_field_robot) < 1e-6);  // the same flip
      }
    }
  }
  INFO("single tag: " << rel_err.size() << " solves, median translation error " << median(rel_err) * 100
                      << " % of distance; ambiguous " << ambiguous << ", right flip: floor prior " << floor_right
                      << ", gyro prior " << gyro_right << ", best error alone " << best_error_right
                      << "; gyros 90, 180, 135 deg off: " << wrong_rejected << " of " << wrong_gyros << " rejected");
  CHECK(rel_err.size() > 50);
  CHECK(median(rel_err) <= 0.02);
  CHECK(ambiguous > 5);  // frontal single tags are flagged
  CHECK(floor_right >= best_error_right);
  CHECK(floor_right > best_error_right);
  CHECK(gyro_right >= floor_right);
  CHECK(gyro_right >= ambiguous * 9 / 10);
  CHECK(wrong_rejected >= wrong_gyros * 9 / 10);
}

// MegaTag2's solve (EstimatorConfig::gyro_constrained): a lone tag 7-9 m away, where its rotation is poorly seen,
// with the robot's true heading: the pose is level at that heading, on the floor, and its x, y much closer to
// the truth than the free 6-DOF solve's. A heading 40 deg off is rejected as a rule (it agrees with no flip, or
// the corners do not fit it), but not always: at this range one tag cannot always tell, which is why the option
// is for a gyro aligned to the field, and off by default.
TEST_CASE("A lone far tag with the gyro's heading solves x and y only, and far more precisely", "[algo][tags]") {
  const auto layout = testLayout();
  const auto k = camera720();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  Solve s;
  geo::FieldLayout lone = layout;
  lone.tags = {layout.tags[2]};  // tag 3 at (0, 4.2, 0.6)
  tags::EstimatorConfig constrained;
  constrained.gyro_constrained = true;
  auto solveWith = [&](const std::vector<tags::TagDetection>& dets, const tags::EstimatorConfig& config,
                       const tags::PosePrior& prior) {
    tags::solveTagPoses(k, dets, &lone, kSize, s.obs);
    const tags::CameraTags view{&k, kRobotCamera, 0, s.obs.span()};
    return s.solver.solve(std::span<const tags::CameraTags>(&view, 1), config, prior);
  };
  std::vector<double> free_err, constrained_err;
  int rejected = 0, off_trials = 0, used = 0;
  for (int trial = 0; trial < 80; ++trial) {
    const Pose3d T_field_robot(geo::rotationFromRpy(0.0, 0.0, M_PI + 0.2 * u(rng)),
                               Vec3<double>(8.0 + u(rng), 4.2 + 0.8 * u(rng), 0.0));
    const auto dets = observe(k, T_field_robot * kRobotCamera, lone, 0.5, rng);
    if (dets.size() != 1) continue;
    tags::PosePrior gyro;
    gyro.has_gyro_yaw = true;
    gyro.gyro_yaw_rad = geo::toPose2(T_field_robot).theta_rad;
    const auto free = solveWith(dets, tags::EstimatorConfig{}, gyro);
    const auto pose = solveWith(dets, constrained, gyro);
    REQUIRE(free.valid);
    REQUIRE(pose.valid);
    auto xy_err = [&](const tags::FieldPose& p) { return (p.T_field_robot.t - T_field_robot.t).head<2>().norm(); };
    free_err.push_back(xy_err(free));
    constrained_err.push_back(xy_err(pose));
    CHECK(pose.gyro_rejected == (pose.choice != tags::PoseChoice::kGyroConstrained));
    if (pose.gyro_rejected) continue;  // (both flips more than 20 deg off the truth: the free solve, as before)
    ++used;
    // Level, on the floor, at the gyro's heading exactly; only x and y have an uncertainty.
    const Vec3<double> rpy = geo::rpyFromRotation<double>(pose.T_field_robot.R);
    CHECK(std::abs(rpy.x()) < 1e-9);
    CHECK(std::abs(rpy.y()) < 1e-9);
    CHECK(std::abs(geo::wrapAngleRad(rpy.z() - gyro.gyro_yaw_rad)) < 1e-9);
    CHECK(std::abs(pose.T_field_robot.t.z()) < 1e-9);
    CHECK(pose.std_devs.x_m > 0);
    CHECK(pose.std_devs.y_m > 0);
    CHECK(pose.std_devs.x_m < 1);
    CHECK(pose.std_devs.z_m == tags::kHeldStdDev);  // held, not measured
    CHECK(pose.std_devs.roll_rad == tags::kHeldStdDev);
    CHECK(pose.std_devs.yaw_rad == tags::kHeldStdDev);
    // A heading 40 deg off (a gyro not aligned to the field) agrees with no flip: not used.
    tags::PosePrior off = gyro;
    off.gyro_yaw_rad += 40 * kDeg;
    const auto with_off = solveWith(dets, constrained, off);
    ++off_trials;
    if (with_off.gyro_rejected) {
      ++rejected;
      CHECK(with_off.choice != tags::PoseChoice::kGyroConstrained);
    }
  }
  INFO("lone tag 7-9 m away: " << free_err.size() << " solves, the true heading used on " << used
                               << ", median xy error free " << median(free_err) << " m, with the option "
                               << median(constrained_err) << " m; a 40 deg off gyro rejected " << rejected << " of "
                               << off_trials);
  REQUIRE(free_err.size() > 40);
  CHECK(used >= static_cast<int>(free_err.size()) * 9 / 10);
  CHECK(median(constrained_err) < 0.25 * median(free_err));
  CHECK(rejected >= off_trials * 8 / 10);
  // Without the option the gyro only picks a flip, as before.
  CHECK(tags::EstimatorConfig{}.gyro_constrained == false);
}

TEST_CASE("An outlier tag is dropped and the solve repeated", "[algo][tags]") {
  const auto layout = testLayout();
  const auto k = camera720();
  std::mt19937 rng(9);
  Solve s;
  int checked = 0;
  for (int trial = 0; trial < 40 && checked < 10; ++trial) {
    const Pose3d T_field_robot = randomRobot(rng);
    auto dets = observe(k, T_field_robot * kRobotCamera, layout, 0.3, rng);
    if (dets.size() < 4) continue;
    for (auto& c : dets[1].corners_px) c += Vec2<double>(25.0, -12.0);  // a wrongly placed tag
    const auto pose = solveOne(s, k, dets, layout);
    REQUIRE(pose.valid);
    CHECK(pose.tags_dropped == 1);
    CHECK_FALSE(s.obs[1].used);
    CHECK(pose.tags_used == int(dets.size()) - 1);
    // The same as a solve that never saw the bad tag.
    auto clean = dets;
    clean.erase(clean.begin() + 1);
    Solve s2;
    const auto reference = solveOne(s2, k, clean, layout);
    REQUIRE(reference.valid);
    CHECK((pose.T_field_robot.t - reference.T_field_robot.t).norm() < 1e-3);
    ++checked;
  }
  CHECK(checked >= 5);
}

TEST_CASE("Std-devs grow with distance and shrink with more tags", "[algo][tags]") {
  const auto layout = testLayout();
  const auto k = camera720();
  std::mt19937 rng(4);
  Solve s;
  auto sigmaAt = [&](double x_m, const geo::FieldLayout& l) {
    const Pose3d robot(geo::rotationFromRpy(0.0, 0.0, M_PI), Vec3<double>(x_m, 4.2, 0));
    const auto pose = solveOne(s, k, observe(k, robot * kRobotCamera, l, 0.0, rng), l);
    REQUIRE(pose.valid);
    return std::hypot(pose.std_devs.x_m, pose.std_devs.y_m);
  };
  geo::FieldLayout two = layout;
  two.tags = {layout.tags[2], layout.tags[3]};
  CHECK(sigmaAt(2.0, two) < sigmaAt(4.0, two));
  CHECK(sigmaAt(3.0, layout) < sigmaAt(3.0, two));
  geo::FieldLayout one = layout;
  one.tags = {layout.tags[2]};
  CHECK(sigmaAt(3.0, two) < sigmaAt(3.0, one));
}

TEST_CASE("The multi-camera solve is at least as accurate as the best single camera", "[algo][tags]") {
  const auto layout = testLayout();
  const auto k = camera720();
  std::mt19937 rng(17);
  const Pose3d mounts[3] = {geo::T_robot_cameraFromMount(0.3, 0.0, 0.5, 0.0, -15 * kDeg, 0.0),
                            geo::T_robot_cameraFromMount(0.0, 0.3, 0.5, 0.0, -15 * kDeg, 40 * kDeg),
                            geo::T_robot_cameraFromMount(0.0, -0.3, 0.5, 0.0, -15 * kDeg, -40 * kDeg)};
  FixedVector<tags::TagObservation> obs[3] = {FixedVector<tags::TagObservation>(16), FixedVector<tags::TagObservation>(16),
                                              FixedVector<tags::TagObservation>(16)};
  tags::FieldSolver solver(48, 3);
  std::vector<double> multi_err, single_err[3];
  for (int trial = 0; trial < 40; ++trial) {
    std::uniform_real_distribution<double> u(-1, 1);
    const Pose3d robot(geo::rotationFromRpy(0.0, 0.0, M_PI * 0.85 + 0.3 * u(rng)),
                       Vec3<double>(4.0 + 0.8 * u(rng), 5.0 + 1.5 * u(rng), 0.0));
    tags::CameraTags views[3];
    bool all_see = true;
    for (int c = 0; c < 3; ++c) {
      const auto dets = observe(k, robot * mounts[c], layout, 0.7, rng);
      all_see = all_see && dets.size() >= 1;
      tags::solveTagPoses(k, dets, &layout, kSize, obs[c]);
      views[c] = {&k, mounts[c], 1000 * c, obs[c].span()};
    }
    if (!all_see) continue;
    const auto multi = solver.solve(views, {}, {}, 5000);
    REQUIRE(multi.valid);
    CHECK(multi.cameras_used == 3);
    multi_err.push_back((multi.T_field_robot.t - robot.t).norm());
    for (int c = 0; c < 3; ++c) {
      const auto single = solver.solve(std::span<const tags::CameraTags>(&views[c], 1), {}, {});
      REQUIRE(single.valid);
      single_err[c].push_back((single.T_field_robot.t - robot.t).norm());
    }
    // A camera outside the time window is left out.
    const auto windowed = solver.solve(views, {}, {}, 1500);
    CHECK(windowed.cameras_used == 2);
  }
  const double best_single = std::min({median(single_err[0]), median(single_err[1]), median(single_err[2])});
  INFO("multi-camera: " << multi_err.size() << " frames, median " << median(multi_err) * 100 << " cm; single cameras "
                        << median(single_err[0]) * 100 << ", " << median(single_err[1]) * 100 << ", "
                        << median(single_err[2]) * 100 << " cm");
  CHECK(multi_err.size() > 10);
  CHECK(median(multi_err) <= best_single);
}

TEST_CASE("Aiming from the field pose and from one tag agree", "[algo][tags]") {
  const auto layout = testLayout();
  tags::AimTarget target;
  target.name = "test";
  target.p_field = Vec3<double>(0.25, 4.2, 2.0);
  target.tag_ids = {3, 4, -1, -1};
  // Robot 3 m out, facing the wall: target straight ahead.
  const Pose3d robot(geo::rotationFromRpy(0.0, 0.0, M_PI), Vec3<double>(3.25, 4.2, 0));
  const auto a = tags::aimFromFieldPose(robot, target);
  CHECK(a.yaw_error_rad == Approx(0).margin(1e-12));
  CHECK(a.distance_m == Approx(3.0));
  CHECK(a.height_m == Approx(2.0));
  // Turned 10 degrees to the right (clockwise): the target is 10 degrees to the left (positive).
  const Pose3d turned(geo::rotationFromRpy(0.0, 0.0, M_PI - 10 * kDeg), robot.t);
  CHECK(tags::aimFromFieldPose(turned, target).yaw_error_rad == Approx(10 * kDeg));
  const auto& tag = *layout.find(3);
  const Pose3d T_camera_tag = (turned * kRobotCamera).inverse() * tag.T_field_tag;
  const auto b = tags::aimFromTag(kRobotCamera, T_camera_tag, tag, target);
  CHECK(b.source == tags::AimSource::kTagRelative);
  CHECK(b.yaw_error_rad == Approx(10 * kDeg));
  CHECK(b.distance_m == Approx(3.0));
  CHECK(tags::targetHasTag(target, 4));
  CHECK_FALSE(tags::targetHasTag(target, 5));
  const auto blue = tags::speaker2024(false);
  CHECK(blue.p_field.z() == Approx(2.045));
}

TEST_CASE("Per-tag poses and the field solve do not allocate", "[algo][tags][nomalloc]") {
  const auto layout = testLayout();
  const auto k = camera720();
  std::mt19937 rng(1);
  const Pose3d robot(geo::rotationFromRpy(0.0, 0.0, M_PI + 0.1), Vec3<double>(3.0, 4.0, 0));
  const auto all = observe(k, robot * kRobotCamera, layout, 0.5, rng);
  REQUIRE(all.size() >= 3);
  // 1000 frames: a lone tag (the prior choice), then two tags (the multi-tag seed and refinement), then the full
  // set (the outlier pass needs three). Debug builds run Eigen slowly, so the mix is weighted for speed.
  const std::vector<tags::TagDetection> one(all.begin(), all.begin() + 1);
  const std::vector<tags::TagDetection> two(all.begin(), all.begin() + 2);
  Solve s;
  double sum = 0;
  int frames = 0;
  test::AllocGuard guard;
  for (int frame = 0; frame < 1000; ++frame) {
    const auto& dets = frame < 850 ? one : frame < 950 ? two : all;
    tags::solveTagPoses(k, dets, &layout, kSize, s.obs);
    const tags::CameraTags view{&k, kRobotCamera, 0, s.obs.span()};
    sum += s.solver.solve(std::span<const tags::CameraTags>(&view, 1), {}, {}).T_field_robot.t.x();
    ++frames;
  }
  CHECK(guard.counts().allocations == 0);
  // A sanity bound on the solves themselves (mostly single-tag at 0.5 px noise, which biases x by ~8 cm here):
  // it catches garbage results, not accuracy, which the tests above measure.
  CHECK(sum / frames == Approx(3.0).margin(0.15));
}
