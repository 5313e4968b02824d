// The map -> field similarity (stream/field_fit.hpp) on synthetic pose pairs: a known scale, rotation and
// translation recovered from noisy pairs, a wrong lone-tag pose rejected, a straight drive still fixing the
// rotation, and "arbitrary" with too few pairs, no baseline, or pairs that disagree. No allocation in add/fit.
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "fovea/algo/sfm/stream/field_fit.hpp"
#include "support/alloc_counter.hpp"

namespace fovea::sfm::stream {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// The true map -> field similarity: scale 2.5 (the map's unit is 0.4 m), a turn of 40 deg about a tilted axis.
Sim3 truthSim() {
  Sim3 s;
  s.scale = 2.5;
  s.R = Eigen::AngleAxisd(40 * kDeg, Eigen::Vector3d(0.2, -0.3, 1.0).normalized()).toRotationMatrix();
  s.t = Eigen::Vector3d(4.0, 2.2, 0.5);
  return s;
}

// Camera i of a drive in field coordinates: along x (straight when `straight`, else a gentle arc), yawing.
geo::Pose3d fieldCamera(int i, bool straight) {
  const double x = 1.0 + 0.1 * i, y = straight ? 2.0 : 2.0 + 0.002 * i * i;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.01 * i, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                            Eigen::AngleAxisd(-90 * kDeg, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return geo::Pose3d(R, Eigen::Vector3d(x, y, 0.5));
}

// The map pose that maps to `field` under `s`.
geo::Pose3d mapCamera(const geo::Pose3d& field, const Sim3& s) {
  return geo::Pose3d(s.R.transpose() * field.R, s.R.transpose() * (field.t - s.t) / s.scale);
}

// Tag-pose noise: `sigma_m` on the centre, `sigma_deg` on the rotation.
geo::Pose3d noisy(const geo::Pose3d& p, std::mt19937& rng, double sigma_m, double sigma_deg) {
  std::normal_distribution<double> n(0, 1);
  const Eigen::Vector3d w(n(rng), n(rng), n(rng));
  const Eigen::Vector3d dt(n(rng), n(rng), n(rng));
  return geo::Pose3d(geo::Pose3d::fromRotationVector(w * sigma_deg * kDeg, Eigen::Vector3d::Zero()).R * p.R,
                     p.t + dt * sigma_m);
}

FieldFitter fitter(FieldFitOptions o = {}) {
  auto f = FieldFitter::create(o);
  REQUIRE(f);
  return std::move(*f);
}

}  // namespace

TEST_CASE("field fit recovers a known similarity from noisy pairs and rejects an outlier", "[algo][sfm][field_fit][nomalloc]") {
  const Sim3 truth = truthSim();
  std::mt19937 rng(3);
  FieldFitter f = fitter();
  const bool straight = GENERATE(false, true);
  INFO("straight drive: " << straight);
  for (int i = 0; i < 30; ++i) {
    const geo::Pose3d field = fieldCamera(i, straight);
    f.add(mapCamera(field, truth), noisy(field, rng, 0.02, 0.5));
  }
  // A lone tag solved on its wrong flip: 0.9 m off and turned 30 deg.
  const geo::Pose3d bad_field = fieldCamera(15, straight);
  f.add(mapCamera(bad_field, truth),
        geo::Pose3d(Eigen::AngleAxisd(30 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix() * bad_field.R,
                    bad_field.t + Eigen::Vector3d(0.3, 0.85, 0.0)));
  FieldFit fit;
  test::AllocCounts counts;
  {
    test::AllocGuard guard;
    fit = f.fit();
    counts = guard.counts();
  }
  CHECK(counts.allocations == 0);
  REQUIRE(fit.metric);
  CHECK(fit.pairs == 31);
  CHECK(fit.inliers == 30);  // the bad pair is out
  CHECK(fit.map_to_field.scale == Approx(truth.scale).epsilon(0.01));
  CHECK(geo::rotationAngleRad<double>(fit.map_to_field.R.transpose() * truth.R) < 0.5 * kDeg);
  CHECK(fit.residual_m < 0.05);
  CHECK(fit.residual_deg < 1.5);
  // A map pose lands on its field pose (the whole transform, translation included).
  const geo::Pose3d field = fieldCamera(7, straight);
  const geo::Pose3d mapped = fit.apply(mapCamera(field, truth));
  CHECK((mapped.t - field.t).norm() < 0.03);
  CHECK(geo::rotationAngleRad<double>(mapped.R.transpose() * field.R) < 0.5 * kDeg);
}

TEST_CASE("field fit is exact on exact pairs and the ring keeps the newest", "[algo][sfm][field_fit]") {
  const Sim3 truth = truthSim();
  FieldFitOptions o;
  o.max_pairs = 10;
  FieldFitter f = fitter(o);
  // Ten pairs from an unrelated (wrong) similarity first: the ring must forget them.
  Sim3 wrong = truth;
  wrong.scale = 1.0;
  for (int i = 0; i < 10; ++i) f.add(mapCamera(fieldCamera(3 * i, false), wrong), fieldCamera(3 * i, false));
  for (int i = 0; i < 10; ++i) f.add(mapCamera(fieldCamera(3 * i, false), truth), fieldCamera(3 * i, false));
  const FieldFit fit = f.fit();
  REQUIRE(fit.metric);
  CHECK(fit.pairs == 10);
  CHECK(fit.map_to_field.scale == Approx(truth.scale).epsilon(1e-9));
  CHECK((fit.map_to_field.t - truth.t).norm() < 1e-9);
  CHECK(fit.residual_m < 1e-9);
  f.clear();
  CHECK(f.pairs() == 0);
  CHECK_FALSE(f.fit().metric);
}

TEST_CASE("field fit stays arbitrary with too few, degenerate or inconsistent pairs", "[algo][sfm][field_fit]") {
  const Sim3 truth = truthSim();
  FieldFitter f = fitter();
  SECTION("too few pairs") {
    for (int i = 0; i < 5; ++i) f.add(mapCamera(fieldCamera(3 * i, false), truth), fieldCamera(3 * i, false));
    const FieldFit fit = f.fit();
    CHECK_FALSE(fit.metric);
    CHECK(fit.inliers == 5);  // a good fit, but under min_inliers
  }
  SECTION("no baseline: the robot stands still") {
    std::mt19937 rng(5);
    for (int i = 0; i < 20; ++i) f.add(mapCamera(fieldCamera(0, false), truth), noisy(fieldCamera(0, false), rng, 0.01, 0.3));
    CHECK_FALSE(f.fit().metric);
  }
  SECTION("a short baseline against the noise") {
    std::mt19937 rng(6);
    for (int i = 0; i < 20; ++i) {
      const geo::Pose3d field(fieldCamera(0, false).R, Eigen::Vector3d(1.0 + 0.01 * i, 2.0, 0.5));
      f.add(mapCamera(field, truth), noisy(field, rng, 0.03, 0.5));
    }
    CHECK_FALSE(f.fit().metric);  // spread ~6 cm: under min_spread_m
  }
  SECTION("tag poses that agree with no similarity") {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-2, 2);
    for (int i = 0; i < 20; ++i) {
      const geo::Pose3d field = fieldCamera(i, false);
      f.add(mapCamera(field, truth), geo::Pose3d(field.R, field.t + Eigen::Vector3d(u(rng), u(rng), 0)));
    }
    const FieldFit fit = f.fit();
    CHECK_FALSE(fit.metric);
  }
  SECTION("bad options") {
    FieldFitOptions o;
    o.max_pairs = 2;
    CHECK_FALSE(FieldFitter::create(o));
  }
}

}  // namespace fovea::sfm::stream
