// fovea's own minimal solvers and their RANSAC loops (five_point.hpp, relative_pose.hpp, p3p.hpp, pnp.hpp's
// kP3p): the true model among the minimal solutions on random exact samples, accuracy against OpenCV's
// estimators on noisy matches with outliers, planar samples, and no heap allocation.
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "fovea/algo/sfm/five_point.hpp"
#include "fovea/algo/sfm/p3p.hpp"
#include "fovea/algo/sfm/pnp.hpp"
#include "fovea/algo/sfm/relative_pose.hpp"
#include "fovea/algo/sfm/two_view.hpp"
#include "support/alloc_counter.hpp"

namespace fovea::sfm {
namespace {

using geo::Pose3d;
constexpr double kDeg = 3.14159265358979323846 / 180.0;
const Pinhole<double> kK{500.0, 500.0, 320.0, 240.0};

double rotationErrorRad(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle();
}

// A random rotation of up to max_deg about a random axis.
Eigen::Matrix3d randomRotation(std::mt19937& rng, double max_deg) {
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  return Eigen::AngleAxisd(max_deg * kDeg * u(rng), axis).toRotationMatrix();
}

// Two views of random points in front of camera 1 (depth 2-10 m, inside a 60 degree cone), camera 2 moved by a
// baseline of 0.3-1 m in a random direction and turned by up to 20 degrees; points behind camera 2 are redrawn.
struct TwoViews {
  Pose3d T_2_1;
  std::vector<Eigen::Vector3d> p1;  // in camera 1's frame
};

TwoViews randomTwoViews(std::mt19937& rng, int points, bool planar = false) {
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  TwoViews v;
  const Eigen::Vector3d dir = Eigen::Vector3d(n(rng), n(rng), 0.3 * n(rng)).normalized();
  v.T_2_1 = Pose3d(randomRotation(rng, 20), (0.3 + 0.7 * u(rng)) * dir);
  // The plane (planar scenes): through (0, 0, 5), its normal tilted up to 40 degrees from the optical axis.
  const Eigen::Vector3d normal = randomRotation(rng, 40) * Eigen::Vector3d::UnitZ();
  while (static_cast<int>(v.p1.size()) < points) {
    const Eigen::Vector3d ray((u(rng) - 0.5) * 1.1, (u(rng) - 0.5) * 0.8, 1.0);
    const double depth = planar ? 5.0 * normal.z() / normal.dot(ray) : 2 + 8 * u(rng);
    const Eigen::Vector3d p = depth * ray;
    if (!(depth > 0.5) || (v.T_2_1 * p).z() < 0.5) continue;
    v.p1.push_back(p);
  }
  return v;
}

Eigen::Vector2d pixelOf(const Eigen::Vector3d& p_cam) {
  return {kK.fx_px * p_cam.x() / p_cam.z() + kK.cx_px, kK.fy_px * p_cam.y() / p_cam.z() + kK.cy_px};
}

// Pixels of both views with Gaussian noise, and a fraction of the second view's replaced by uniform ones.
void pixelsOf(const TwoViews& v, double noise_px, double outliers, std::mt19937& rng, std::vector<Eigen::Vector2d>& px1,
              std::vector<Eigen::Vector2d>& px2) {
  std::normal_distribution<double> n(0, noise_px);
  std::uniform_real_distribution<double> u(0, 1);
  px1.clear();
  px2.clear();
  for (const Eigen::Vector3d& p : v.p1) {
    px1.push_back(pixelOf(p) + Eigen::Vector2d(n(rng), n(rng)));
    Eigen::Vector2d b = pixelOf(v.T_2_1 * p) + Eigen::Vector2d(n(rng), n(rng));
    if (u(rng) < outliers) b = Eigen::Vector2d(640 * u(rng), 480 * u(rng));
    px2.push_back(b);
  }
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

TEST_CASE("the five-point solver has the true essential matrix among its solutions", "[algo][sfm][minimal]") {
  std::mt19937 rng(101);
  int found = 0, trials = 0, solutions = 0;
  for (bool planar : {false, true}) {
    for (int trial = 0; trial < 100; ++trial, ++trials) {
      const TwoViews v = randomTwoViews(rng, 5, planar);
      FivePointSample s;
      for (std::size_t i = 0; i < 5; ++i) {
        s.x1[i] = v.p1[i] / v.p1[i].z();
        const Eigen::Vector3d q = v.T_2_1 * v.p1[i];
        s.x2[i] = q / q.z();
      }
      Eigen::Matrix3d E_true = hat<double>(v.T_2_1.t) * v.T_2_1.R;
      E_true /= E_true.norm();
      std::array<Eigen::Matrix3d, 10> E;
      const int m = solveFivePoint(s, E);
      CHECK(m >= 1);  // the true solution is real
      solutions += m;
      double best = 1e9;
      for (int j = 0; j < m; ++j) {
        const Eigen::Matrix3d& e = E[static_cast<std::size_t>(j)];
        // Every solution satisfies the five constraints and is an essential matrix (singular values 1, 1, 0).
        for (std::size_t i = 0; i < 5; ++i) CHECK(std::abs(s.x2[i].dot(e * s.x1[i])) < 1e-8);
        const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3d>(e).singularValues();
        CHECK(std::abs(sv(0) - sv(1)) < 1e-6);
        CHECK(sv(2) < 1e-6);
        best = std::min({best, (e - E_true).norm(), (e + E_true).norm()});
      }
      found += best < 1e-6 ? 1 : 0;
    }
  }
  INFO("true E found in " << found << " of " << trials << " samples, " << solutions << " solutions");
  CHECK(found >= trials - 2);
}

TEST_CASE("an essential matrix decomposes into the true pose, chosen by cheirality", "[algo][sfm][minimal]") {
  std::mt19937 rng(102);
  for (int trial = 0; trial < 50; ++trial) {
    const TwoViews v = randomTwoViews(rng, 1);
    const Eigen::Matrix3d E = hat<double>(v.T_2_1.t) * v.T_2_1.R;
    const Eigen::Vector3d x1 = v.p1[0] / v.p1[0].z(), q = v.T_2_1 * v.p1[0], x2 = q / q.z();
    int in_front = 0;
    for (const Pose3d& T : decomposeEssential(E)) {
      if (!inFrontOfBoth(T, x1, x2)) continue;
      ++in_front;
      CHECK(rotationErrorRad(T.R, v.T_2_1.R) < 1e-9);
      CHECK((T.t - v.T_2_1.t.normalized()).norm() < 1e-9);
    }
    CHECK(in_front == 1);
  }
}

TEST_CASE("P3P has the true pose among its solutions", "[algo][sfm][minimal]") {
  std::mt19937 rng(103);
  std::uniform_real_distribution<double> u(0, 1);
  int found = 0, trials = 0;
  for (; trials < 300; ++trials) {
    const Pose3d T_camera_world(randomRotation(rng, 180), Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng)));
    std::array<Eigen::Vector3d, 3> world, bearing;
    for (std::size_t i = 0; i < 3; ++i) {
      const Eigen::Vector3d p_cam = (2 + 6 * u(rng)) * Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, 1.0);
      world[i] = T_camera_world.inverse() * p_cam;
      bearing[i] = p_cam.normalized();
    }
    std::array<Pose3d, 4> poses;
    const int m = solveP3p(world, bearing, poses);
    double best = 1e9;
    for (int j = 0; j < m; ++j) {
      const Pose3d& T = poses[static_cast<std::size_t>(j)];
      // Every solution puts the three points on their rays.
      for (std::size_t i = 0; i < 3; ++i) CHECK((T * world[i]).normalized().dot(bearing[i]) > 1 - 1e-9);
      best = std::min(best, rotationErrorRad(T.R, T_camera_world.R) + (T.t - T_camera_world.t).norm());
    }
    found += best < 1e-6 ? 1 : 0;
  }
  INFO("true pose found in " << found << " of " << trials << " samples");
  CHECK(found >= trials - 3);
}

// The point about USAC: plain RANSAC's minimal model is ~3x worse in relative rotation than MAGSAC++;
// the refinement of the MSAC model on its inliers is what has to close that gap. Planar scenes are left to the
// solver test above: two views of a plane fit two essential matrices (the homography's two decompositions), so
// no estimator can be required to pick the true one from them.
TEST_CASE("five-point MSAC with refinement is as accurate as OpenCV's MAGSAC++", "[algo][sfm][minimal]") {
  std::mt19937 rng(104);
  std::vector<double> own_rot, cv_rot, own_dir, cv_dir;
  double min_inlier_ratio = 1e9;
  for (int trial = 0; trial < 20; ++trial) {
    const TwoViews v = randomTwoViews(rng, 300);
    std::vector<Eigen::Vector2d> px1, px2;
    pixelsOf(v, 0.5, 0.25, rng, px1, px2);
    std::vector<std::uint8_t> mask(px1.size());
    const auto own = estimateRelativePose(px1, px2, kK, RelativePoseOptions{}, mask);
    REQUIRE(own);
    const auto cv = opencvRelativePose(px1, px2, kK, TwoViewOptions{}, mask);
    REQUIRE(cv);
    const Eigen::Vector3d dir = v.T_2_1.t.normalized();
    own_rot.push_back(rotationErrorRad(own->T_2_1.R, v.T_2_1.R) / kDeg);
    cv_rot.push_back(rotationErrorRad(cv->T_2_1.R, v.T_2_1.R) / kDeg);
    own_dir.push_back(std::acos(std::clamp(own->T_2_1.t.dot(dir), -1.0, 1.0)) / kDeg);
    cv_dir.push_back(std::acos(std::clamp(cv->T_2_1.t.dot(dir), -1.0, 1.0)) / kDeg);
    // Inliers: nearly as many as the true pose has by the same test (Sampson error within the threshold and in
    // front of both cameras). With 0.5 px noise in both images only ~84 % of the true matches are within 1 px,
    // so a fixed fraction of the matches would be a coin toss (an aarch64 build, whose fused multiply-adds take
    // RANSAC down another path, found 193 where such a bound asked for 196).
    const double thr2 = relative_pose_detail::sampsonThreshold2(kK, RelativePoseOptions{}.threshold_px);
    const Pose3d T_true(v.T_2_1.R, v.T_2_1.t.normalized());
    const Eigen::Matrix3d E_true = hat<double>(T_true.t) * T_true.R;
    int truth_inliers = 0;
    for (std::size_t i = 0; i < px1.size(); ++i) {
      truth_inliers += relative_pose_detail::fitsPose(T_true, E_true, kK.normalised(px1[i]), kK.normalised(px2[i]), thr2, true) ? 1 : 0;
    }
    INFO("scene " << trial << ": " << own->pose_inliers << " pose inliers, the true pose has " << truth_inliers);
    min_inlier_ratio = std::min(min_inlier_ratio, own->pose_inliers / static_cast<double>(truth_inliers));
    CHECK(own->pose_inliers >= 0.95 * truth_inliers);
    CHECK(own->pose_inliers <= own->essential_inliers);
  }
  INFO("median rotation error " << median(own_rot) << " deg (OpenCV MAGSAC++ " << median(cv_rot)
                                << "), translation direction " << median(own_dir) << " deg (" << median(cv_dir)
                                << "); pose inliers at least " << min_inlier_ratio << " x the true pose's");
  CHECK(median(own_rot) < 0.1);
  CHECK(median(own_rot) <= 1.25 * median(cv_rot));
  CHECK(median(own_dir) <= 1.25 * median(cv_dir));
  CHECK(*std::max_element(own_rot.begin(), own_rot.end()) < 0.5);
}

TEST_CASE("the relative pose writes the inlier flags asked for: in front of both cameras, or essential only",
          "[algo][sfm][minimal]") {
  std::mt19937 rng(105);
  const TwoViews v = randomTwoViews(rng, 300);
  std::vector<Eigen::Vector2d> px1, px2;
  pixelsOf(v, 0.5, 0.25, rng, px1, px2);
  // Matches on the epipolar geometry whose point is behind the cameras: the pixels where -p projects in both
  // (camera 1 sees it at p's pixel). Essential inliers, not pose inliers.
  int behind = 0;
  for (std::size_t i = 0; i < v.p1.size() && behind < 20; ++i) {
    const Eigen::Vector3d q = v.T_2_1 * (-v.p1[i]);
    const Eigen::Vector2d b = pixelOf(q);
    if (std::abs(q.z()) < 0.5 || b.x() < 0 || b.x() >= 640 || b.y() < 0 || b.y() >= 480) continue;
    px1.push_back(pixelOf(v.p1[i]));
    px2.push_back(b);
    ++behind;
  }
  REQUIRE(behind == 20);
  std::vector<std::uint8_t> in_front(px1.size()), essential(px1.size());
  RelativePoseOptions options;
  const auto a = estimateRelativePose(px1, px2, kK, options, in_front);
  options.flag_in_front = false;
  const auto b = estimateRelativePose(px1, px2, kK, options, essential);
  REQUIRE(a);
  REQUIRE(b);
  // The same search either way; only the flags written differ.
  CHECK(a->T_2_1.R == b->T_2_1.R);
  CHECK(a->T_2_1.t == b->T_2_1.t);
  CHECK(std::count(in_front.begin(), in_front.end(), 1) == a->pose_inliers);
  CHECK(std::count(essential.begin(), essential.end(), 1) == b->essential_inliers);
  CHECK(b->pose_inliers + behind <= b->essential_inliers);
  const double thr2 = relative_pose_detail::sampsonThreshold2(kK, options.threshold_px);
  const Eigen::Matrix3d E = hat<double>(b->T_2_1.t) * b->T_2_1.R;
  int differ = 0;
  for (std::size_t i = 0; i < px1.size(); ++i) {
    const bool within = relative_pose_detail::sampsonSquared(E, kK.normalised(px1[i]), kK.normalised(px2[i])) <= thr2;
    differ += (essential[i] != 0) != within ? 1 : 0;
    differ += in_front[i] != 0 && essential[i] == 0 ? 1 : 0;  // in front of both implies essential
  }
  CHECK(differ == 0);
}

TEST_CASE("a continued relative-pose search ends where a fresh search of its length does", "[algo][sfm][minimal]") {
  std::mt19937 rng(107);
  const TwoViews v = randomTwoViews(rng, 150);
  std::vector<Eigen::Vector2d> px1, px2;
  // 75 % outliers: the adaptive count stays above every bound below, so each pass runs to its bound.
  pixelsOf(v, 0.5, 0.75, rng, px1, px2);
  std::vector<Eigen::Vector3d> x1, x2;
  for (std::size_t i = 0; i < px1.size(); ++i) {
    x1.push_back(kK.normalised(px1[i]));
    x2.push_back(kK.normalised(px2[i]));
  }
  RelativePoseOptions options;
  options.flag_in_front = false;
  std::vector<std::uint8_t> continued(px1.size()), fresh(px1.size()), from_pixels(px1.size());
  RelativePoseEstimator estimator(x1, x2, kK, options, continued);
  int last_drawn = 0;
  for (const int iterations : {20, 60, 400}) {
    INFO(iterations << " iterations");
    const auto a = estimator.run(iterations);
    RelativePoseEstimator once(x1, x2, kK, options, fresh);
    const auto b = once.run(iterations);
    options.max_iterations = iterations;
    const auto c = estimateRelativePose(px1, px2, kK, options, from_pixels);
    REQUIRE(a);
    REQUIRE(b);
    REQUIRE(c);
    // Against a fresh search of that length, bit for bit: the same samples, the same best, the same refinement.
    CHECK(a->T_2_1.R == b->T_2_1.R);
    CHECK(a->T_2_1.t == b->T_2_1.t);
    CHECK(a->essential_inliers == b->essential_inliers);
    CHECK(continued == fresh);
    CHECK(estimator.drawn() == once.drawn());
    CHECK(estimator.drawn() > last_drawn);
    CHECK(estimator.drawn() <= iterations);
    last_drawn = estimator.drawn();
    // From the pixels, normalised at each use: the same rays, so the same search; to the bit where the compiler
    // fuses no multiply-adds (x86-64's baseline), within rounding where it does (aarch64, armhf).
    CHECK(rotationErrorRad(a->T_2_1.R, c->T_2_1.R) < 1e-9);
    CHECK((a->T_2_1.t - c->T_2_1.t).norm() < 1e-9);
    CHECK(a->essential_inliers == c->essential_inliers);
    CHECK(continued == from_pixels);
  }
  // The longest pass finds the pose (25 % inliers of 150 within 400 samples): within 2 deg, where a model of
  // chance matches is tens of degrees off (x86-64: 0.22 deg, 42 inliers; aarch64, whose rounding takes another
  // route through the same samples: 0.61 deg).
  const auto final_pose = estimator.run(400);
  REQUIRE(final_pose);
  CHECK(estimator.drawn() == last_drawn);  // nothing left to draw at the same bound
  INFO("rotation error " << rotationErrorRad(final_pose->T_2_1.R, v.T_2_1.R) / kDeg << " deg, "
                         << final_pose->essential_inliers << " inliers");
  CHECK(rotationErrorRad(final_pose->T_2_1.R, v.T_2_1.R) < 2.0 * kDeg);
  std::vector<Eigen::Vector3d> short_x2(x2.begin(), x2.begin() + 10);
  RelativePoseEstimator mismatched(x1, short_x2, kK, options, continued);
  CHECK(mismatched.run(100).error().code == Errc::kInvalidArgument);
}

TEST_CASE("fovea's relative pose and P3P registration allocate nothing", "[algo][sfm][minimal][nomalloc]") {
  std::mt19937 rng(105);
  const TwoViews v = randomTwoViews(rng, 200);
  std::vector<Eigen::Vector2d> px1, px2;
  pixelsOf(v, 0.5, 0.2, rng, px1, px2);
  std::vector<std::uint8_t> mask(px1.size());
  std::vector<Eigen::Vector3d> points(px1.size());
  TwoViewOptions two_view;
  two_view.method = EssentialMethod::kFivePoint;
  PnpOptions pnp;
  pnp.solver = PnpSolver::kP3p;
  std::vector<Eigen::Vector3d> world;
  std::vector<Eigen::Vector2d> px;
  for (std::size_t i = 0; i < v.p1.size(); ++i) {
    world.push_back(v.p1[i]);
    px.push_back(px2[i]);  // 20 % outliers
  }
  std::vector<Eigen::Vector3d> x1, x2;
  for (std::size_t i = 0; i < px1.size(); ++i) {
    x1.push_back(kK.normalised(px1[i]));
    x2.push_back(kK.normalised(px2[i]));
  }
  std::vector<std::uint8_t> flags(px1.size());
  test::AllocGuard guard;
  RelativePoseEstimator estimator(x1, x2, kK, {}, flags);
  const auto probe = estimator.run(50);
  const auto continued = estimator.run(500);
  const auto tv = initializeTwoView(px1, px2, kK, two_view, mask, points);
  const auto reg = registerPnp(world, px, kK, pnp, mask);
  const test::AllocCounts counts = guard.counts();
  REQUIRE(probe);
  REQUIRE(continued);
  REQUIRE(tv);
  REQUIRE(reg);
  CHECK(rotationErrorRad(reg->T_camera_world.R, v.T_2_1.R) < 0.1 * kDeg);
  CHECK(counts.allocations == 0);
}

TEST_CASE("fovea's relative pose refuses too few matches, and the same answer comes from the same seed",
          "[algo][sfm][minimal]") {
  std::mt19937 rng(106);
  const TwoViews v = randomTwoViews(rng, 100);
  std::vector<Eigen::Vector2d> px1, px2;
  pixelsOf(v, 0.5, 0.3, rng, px1, px2);
  std::vector<std::uint8_t> mask(px1.size()), mask2(px1.size());
  const auto a = estimateRelativePose(px1, px2, kK, {}, mask);
  const auto b = estimateRelativePose(px1, px2, kK, {}, mask2);
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a->T_2_1.R == b->T_2_1.R);
  CHECK(mask == mask2);
  CHECK(estimateRelativePose(std::span(px1).first(4), std::span(px2).first(4), kK, {}, std::span(mask).first(4))
            .error().code == Errc::kDegenerate);
  CHECK(estimateRelativePose(px1, std::span(px2).first(4), kK, {}, mask).error().code == Errc::kInvalidArgument);
}

}  // namespace fovea::sfm
