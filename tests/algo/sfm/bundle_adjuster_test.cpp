// Tests for fovea/algo/sfm/bundle_adjuster.hpp: convergence to the truth on synthetic rings, robust losses
// against outliers, fixed cameras, float against double, capacity and bad-input errors, and no allocation in
// solve(). The comparison with Ceres is a separate binary (tests/ceres/), built where Ceres is installed.
#include "fovea/algo/sfm/bundle_adjuster.hpp"

#include <catch2/catch.hpp>
#include <thread>
#include <vector>

#include "algo/sfm/ba_problem.hpp"
#include "support/alloc_counter.hpp"

using fovea::sfm::BaOptions;
using fovea::sfm::BundleAdjuster;
using fovea::sfm::BundleAdjusterCapacity;
using fovea::sfm::LossKind;

namespace {

constexpr BundleAdjusterCapacity kCapacity{.max_cameras = 16, .max_points = 400, .max_observations = 6400};

BundleAdjuster<double> makeAdjuster() {
  auto ba = BundleAdjuster<double>::create(kCapacity);
  REQUIRE(ba.has_value());
  return std::move(*ba);
}

struct PoseErrors {
  double max_rotation_rad = 0;
  double max_translation_m = 0;
};

template <class S>
PoseErrors poseErrors(const BundleAdjuster<S>& ba, const fovea::test::BaProblem& pb) {
  PoseErrors e;
  for (int c = 0; c < ba.cameraCount(); ++c) {
    const fovea::geo::Pose3d T = ba.pose(c).template cast<double>();
    // The log map, not acos of the trace: acos loses half the digits near zero (1e-8 rad at rounding level).
    const double angle = fovea::sfm::so3Log<double>(T.R.transpose() * pb.T_camera_world[c].R).norm();
    e.max_rotation_rad = std::max(e.max_rotation_rad, angle);
    e.max_translation_m = std::max(e.max_translation_m, (T.t - pb.T_camera_world[c].t).norm());
  }
  return e;
}

}  // namespace

TEST_CASE("bundle adjustment recovers exact poses and points from noise-free observations", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(8, 150, 0.0, 0.0, 21);
  const auto start = fovea::test::perturb(pb, 2, 0.02, 0.05, 0.05, 22);
  auto ba = makeAdjuster();
  // Two fixed cameras fix the whole gauge, scale included, so the truth is the unique minimum.
  REQUIRE(fovea::test::load(ba, pb, start, 2));
  BaOptions<double> options;
  options.function_tolerance = 1e-14;
  options.parameter_tolerance = 1e-14;
  options.gradient_tolerance = 1e-16;
  options.max_iterations = 100;
  const auto summary = ba.solve(options);
  REQUIRE(summary.has_value());
  INFO("initial " << summary->initial_cost << " final " << summary->final_cost << " iterations "
                  << summary->iterations << " " << fovea::sfm::baTerminationName(summary->termination));
  REQUIRE(summary->initial_cost > 100.0);
  REQUIRE(summary->final_cost < 1e-12);
  REQUIRE(summary->converged());
  REQUIRE(summary->variable_cameras == 6);
  REQUIRE(summary->variable_points == 150);
  const PoseErrors e = poseErrors(ba, pb);
  REQUIRE(e.max_rotation_rad < 1e-8);
  REQUIRE(e.max_translation_m < 1e-8);
  for (int p = 0; p < ba.pointCount(); ++p) REQUIRE((ba.point(p) - pb.points[p]).norm() < 1e-7);
}

TEST_CASE("bundle adjustment with pixel noise ends at or below the cost of the truth", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(8, 150, 0.7, 0.0, 31);
  auto ba = makeAdjuster();
  // The cost at the true poses and points: the least-squares optimum can only be lower.
  REQUIRE(fovea::test::load(ba, pb, fovea::test::perturb(pb, 10, 0, 0, 0, 1), 2));
  const double truth_cost = ba.cost({});
  REQUIRE(fovea::test::load(ba, pb, fovea::test::perturb(pb, 2, 0.02, 0.05, 0.05, 32), 2));
  const auto summary = ba.solve({});
  REQUIRE(summary.has_value());
  INFO("truth " << truth_cost << " final " << summary->final_cost);
  REQUIRE(summary->converged());
  REQUIRE(summary->final_cost <= truth_cost);
  // The fitted noise: with ~4 observations per point and 3 point parameters, about 1 - 3/8 of the noise power
  // stays in the residuals, so the cost is ~ (N * 2 * 0.7^2 / 2) * 0.6 and certainly above a third of that.
  REQUIRE(summary->final_cost > truth_cost / 3.0);
  const PoseErrors e = poseErrors(ba, pb);
  // 0.7 px at f = 500 px is 1.4 mrad per observation; the far end of the ring, furthest from the fixed pair,
  // carries a few times that.
  REQUIRE(e.max_rotation_rad < 5e-3);
  REQUIRE(e.max_translation_m < 2e-2);
}

TEST_CASE("fixed cameras and fixed points do not move", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(6, 100, 0.5, 0.0, 41);
  const auto start = fovea::test::perturb(pb, 3, 0.01, 0.02, 0.02, 42);
  auto ba = makeAdjuster();
  REQUIRE(fovea::test::load(ba, pb, start, 3));
  ba.setPointFixed(5, true);
  const auto summary = ba.solve({});
  REQUIRE(summary.has_value());
  REQUIRE(summary->variable_cameras == 3);
  REQUIRE(summary->variable_points == 99);
  for (int c = 0; c < 3; ++c) {
    REQUIRE(ba.pose(c).R == start.T_camera_world[c].R);
    REQUIRE(ba.pose(c).t == start.T_camera_world[c].t);
  }
  REQUIRE(ba.point(5) == start.points[5]);
  REQUIRE(summary->final_cost < summary->initial_cost);
}

TEST_CASE("motion-only and structure-only adjustment", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(6, 120, 0.3, 0.0, 51);
  auto ba = makeAdjuster();
  SECTION("all points fixed at the truth: camera poses converge to the truth") {
    auto start = fovea::test::perturb(pb, 0, 0.03, 0.1, 0.0, 52);
    start.points = pb.points;
    REQUIRE(fovea::test::load(ba, pb, start, 0));
    for (int p = 0; p < ba.pointCount(); ++p) ba.setPointFixed(p, true);
    const auto summary = ba.solve({});
    REQUIRE(summary.has_value());
    REQUIRE(summary->variable_points == 0);
    REQUIRE(poseErrors(ba, pb).max_rotation_rad < 1e-3);
  }
  SECTION("all cameras fixed at the truth: points converge to the truth") {
    const auto start = fovea::test::perturb(pb, 6, 0.0, 0.0, 0.1, 53);
    REQUIRE(fovea::test::load(ba, pb, start, 6));
    const auto summary = ba.solve({});
    REQUIRE(summary.has_value());
    REQUIRE(summary->variable_cameras == 0);
    double max_err = 0;
    for (int p = 0; p < ba.pointCount(); ++p) max_err = std::max(max_err, (ba.point(p) - pb.points[p]).norm());
    REQUIRE(max_err < 0.02);
  }
  SECTION("everything fixed: nothing to do") {
    REQUIRE(fovea::test::load(ba, pb, fovea::test::perturb(pb, 6, 0, 0, 0, 1), 6));
    for (int p = 0; p < ba.pointCount(); ++p) ba.setPointFixed(p, true);
    const auto summary = ba.solve({});
    REQUIRE(summary.has_value());
    REQUIRE(summary->termination == fovea::sfm::BaTermination::kNoVariables);
  }
}

TEST_CASE("robust losses hold the poses against 10 percent outliers", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(8, 120, 0.5, 0.10, 61);
  const auto start = fovea::test::perturb(pb, 2, 0.01, 0.03, 0.03, 62);
  auto ba = makeAdjuster();
  double rot_err[3] = {};
  const LossKind kinds[3] = {LossKind::kTrivial, LossKind::kHuber, LossKind::kCauchy};
  for (int k = 0; k < 3; ++k) {
    REQUIRE(fovea::test::load(ba, pb, start, 2));
    BaOptions<double> options;
    options.loss = {kinds[k], 2.0};
    options.max_iterations = 100;
    const auto summary = ba.solve(options);
    REQUIRE(summary.has_value());
    rot_err[k] = poseErrors(ba, pb).max_rotation_rad;
  }
  INFO("max rotation error (rad): trivial " << rot_err[0] << " huber " << rot_err[1] << " cauchy " << rot_err[2]);
  // Outliers spread over the image drag least squares far away (tenths of a radian); Huber and Cauchy
  // (a = 2 px) stay within a few times the noise's angular size (0.5 px / 500 px = 1 mrad per observation).
  REQUIRE(rot_err[1] < 0.05 * rot_err[0]);
  REQUIRE(rot_err[2] < 0.05 * rot_err[0]);
  REQUIRE(rot_err[1] < 5e-3);
  REQUIRE(rot_err[2] < 5e-3);
}

TEST_CASE("float bundle adjustment agrees with double", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(6, 100, 0.5, 0.0, 71);
  const auto start = fovea::test::perturb(pb, 2, 0.01, 0.03, 0.03, 72);
  auto ba = makeAdjuster();
  REQUIRE(fovea::test::load(ba, pb, start, 2));
  const auto sd = ba.solve({});
  REQUIRE(sd.has_value());
  auto baf = BundleAdjuster<float>::create(kCapacity);
  REQUIRE(baf.has_value());
  REQUIRE(fovea::test::load(*baf, pb, start, 2));
  const auto sf = baf->solve({});
  REQUIRE(sf.has_value());
  INFO("double " << sd->final_cost << " float " << sf->final_cost);
  // Float keeps ~7 digits; summing ~1000 residuals loses about two: 1e-3 relative is a safe bound.
  REQUIRE(std::abs(static_cast<double>(sf->final_cost) - sd->final_cost) < 1e-3 * sd->final_cost);
  // Both stop on the relative cost decrease (1e-6) inside a shallow valley, so the poses agree only to well
  // under the noise's angular size (0.5 px / 500 px = 1 mrad per observation).
  for (int c = 0; c < ba.cameraCount(); ++c) {
    REQUIRE(fovea::geo::rotationDistanceRad(baf->pose(c).cast<double>(), ba.pose(c)) < 1e-3);
  }
}

TEST_CASE("observations behind their camera or disabled are skipped", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(6, 80, 0.3, 0.0, 81);
  auto ba = makeAdjuster();
  REQUIRE(fovea::test::load(ba, pb, fovea::test::perturb(pb, 2, 0.005, 0.01, 0.01, 82), 2));
  const int extra_point = *ba.addPoint(Eigen::Vector3d(0, 0, 0));
  // Observed by camera 0 but placed 10 m behind it: skipped, and the point does not become a variable.
  ba.setPoint(extra_point, ba.pose(0).inverse() * Eigen::Vector3d(0, 0, -10));
  REQUIRE(ba.addObservation(0, extra_point, Eigen::Vector2d(320, 240)).has_value());
  ba.setObservationEnabled(0, false);
  const auto summary = ba.solve({});
  REQUIRE(summary.has_value());
  REQUIRE(summary->skipped_observations == 2);
  REQUIRE(summary->used_observations == ba.observationCount() - 2);
  REQUIRE(summary->variable_points == 80);
}

TEST_CASE("bundle adjuster reports capacity and bad input", "[algo][sfm]") {
  REQUIRE(BundleAdjuster<double>::create({.max_cameras = 0}).error().code == fovea::Errc::kInvalidConfig);
  REQUIRE(BundleAdjuster<double>::create({.max_cameras = 100000}).error().code == fovea::Errc::kInvalidConfig);
  REQUIRE(BundleAdjuster<double>::create({.jobs = 0}).error().code == fovea::Errc::kInvalidConfig);
  REQUIRE(BundleAdjuster<double>::create({.jobs = BundleAdjuster<double>::kMaxJobs + 1}).error().code ==
          fovea::Errc::kInvalidConfig);
  auto ba = BundleAdjuster<double>::create({.max_cameras = 2, .max_points = 2, .max_observations = 3});
  REQUIRE(ba.has_value());
  const fovea::sfm::Pinhole<double> K{500, 500, 320, 240};
  REQUIRE(ba->addCamera({}, K).has_value());
  REQUIRE(ba->addCamera({}, K).has_value());
  REQUIRE(ba->addCamera({}, K).error().code == fovea::Errc::kCapacity);
  REQUIRE(ba->addPoint({0, 0, 1}).has_value());
  REQUIRE(ba->addObservation(0, 1, {1, 1}).error().code == fovea::Errc::kInvalidArgument);
  REQUIRE(ba->addObservation(2, 0, {1, 1}).error().code == fovea::Errc::kInvalidArgument);
  REQUIRE(ba->addObservation(0, 0, {std::nan(""), 1}).error().code == fovea::Errc::kInvalidArgument);
  REQUIRE(ba->addObservation(0, 0, {320, 240}).has_value());
  REQUIRE(ba->addObservation(1, 0, {320, 240}).has_value());
  REQUIRE(ba->addObservation(1, 0, {321, 240}).has_value());
  REQUIRE(ba->addObservation(1, 0, {322, 240}).error().code == fovea::Errc::kCapacity);
  // A non-finite intrinsic makes the cost non-finite: an error, not a silent answer.
  ba->clear();
  REQUIRE(ba->addCamera({}, {std::nan(""), 500, 320, 240}, false).has_value());
  REQUIRE(ba->addPoint({0, 0, 1}).has_value());
  REQUIRE(ba->addObservation(0, 0, {320, 240}).has_value());
  REQUIRE(ba->solve({}).error().code == fovea::Errc::kBadInput);
  REQUIRE(ba->arenaBytes() > 0);
}

namespace {

// A runner on real threads, one per job (the mapper's runs over cv::parallel_for_).
void runOnThreads(int jobs, void* context, void (*job)(void*, int)) {
  std::vector<std::thread> threads;
  for (int k = 0; k < jobs; ++k) threads.emplace_back(job, context, k);
  for (std::thread& t : threads) t.join();
}

}  // namespace

TEST_CASE("bundle adjustment cut into jobs: the same minimum, and the same bits on any runner", "[algo][sfm]") {
  // 12 cameras over a wide arc, ~6000 observations: above the size where the runner is used at all.
  const auto pb = fovea::test::makeRingProblem(12, 1200, 0.5, 0.03, 61, 2.4);
  const auto start = fovea::test::perturb(pb, 1, 0.01, 0.03, 0.03, 62);
  REQUIRE(pb.observations.size() > 4096);
  struct Run {
    fovea::sfm::BaSummary<double> summary;
    std::vector<fovea::geo::Pose3d> poses;
    std::vector<Eigen::Vector3d> points;
  };
  auto run = [&](int jobs, fovea::sfm::BaRunJobs runner) {
    auto ba = BundleAdjuster<double>::create(
        {.max_cameras = 12, .max_points = 1200, .max_observations = 16000, .jobs = jobs});
    REQUIRE(ba.has_value());
    REQUIRE(fovea::test::load(*ba, pb, start, 1));
    BaOptions<double> options;
    options.loss = {LossKind::kHuber, 1.0};
    options.run_jobs = runner;
    const auto summary = ba->solve(options);
    REQUIRE(summary.has_value());
    Run r{*summary, {}, {}};
    for (int c = 0; c < ba->cameraCount(); ++c) r.poses.push_back(ba->pose(c));
    for (int p = 0; p < ba->pointCount(); ++p) r.points.push_back(ba->point(p));
    return r;
  };
  const Run one = run(1, nullptr);
  const Run five_here = run(5, nullptr);
  const Run five_threads = run(5, runOnThreads);
  REQUIRE(one.summary.converged());
  REQUIRE(one.summary.successful_steps > 2);
  // Jobs change only the order of sums: the same minimum to rounding.
  INFO("final cost, 1 job " << one.summary.final_cost << ", 5 jobs " << five_here.summary.final_cost);
  REQUIRE(std::abs(five_here.summary.final_cost - one.summary.final_cost) <= 1e-9 * one.summary.final_cost);
  for (std::size_t c = 0; c < one.poses.size(); ++c) {
    REQUIRE((five_here.poses[c].t - one.poses[c].t).norm() < 1e-9);
  }
  // The runner changes nothing at all: the same iterations, cost and estimate, bit for bit.
  REQUIRE(five_threads.summary.iterations == five_here.summary.iterations);
  REQUIRE(five_threads.summary.final_cost == five_here.summary.final_cost);
  for (std::size_t c = 0; c < one.poses.size(); ++c) {
    REQUIRE(five_threads.poses[c].t == five_here.poses[c].t);
    REQUIRE(five_threads.poses[c].R == five_here.poses[c].R);
  }
  for (std::size_t p = 0; p < one.points.size(); ++p) REQUIRE(five_threads.points[p] == five_here.points[p]);
  // And the storage per extra job is counted in the arena.
  REQUIRE(BundleAdjuster<double>::arenaBytesFor({.jobs = 5}) > BundleAdjuster<double>::arenaBytesFor({.jobs = 1}));
}

TEST_CASE("bundle adjustment solve allocates nothing", "[algo][sfm][nomalloc]") {
  const auto pb = fovea::test::makeRingProblem(6, 80, 0.5, 0.05, 91);
  const auto start = fovea::test::perturb(pb, 1, 0.01, 0.03, 0.03, 92);
  auto ba = makeAdjuster();
  auto baf = BundleAdjuster<float>::create(kCapacity);
  REQUIRE(baf.has_value());
  BundleAdjusterCapacity cut = kCapacity;
  cut.jobs = 3;
  auto ba3 = BundleAdjuster<double>::create(cut);
  REQUIRE(ba3.has_value());
  REQUIRE(fovea::test::allocCountingActive());
  for (int round = 0; round < 2; ++round) {
    REQUIRE(fovea::test::load(ba, pb, start, 1));
    REQUIRE(fovea::test::load(*baf, pb, start, 1));
    REQUIRE(fovea::test::load(*ba3, pb, start, 1));
    BaOptions<double> options;
    options.loss = {LossKind::kCauchy, 2.0};
    fovea::test::AllocGuard guard;
    const auto sd = ba.solve(options);
    const auto sf = baf->solve({.loss = {LossKind::kHuber, 2.0f}});
    const auto s3 = ba3->solve(options);  // jobs, run here: no runner, nothing allocated either
    const auto counts = guard.counts();
    REQUIRE(sd.has_value());
    REQUIRE(sf.has_value());
    REQUIRE(s3.has_value());
    REQUIRE(sd->successful_steps > 0);
    REQUIRE(counts.allocations == 0);
  }
}

TEST_CASE("the Ceres comparison of the bundle adjuster is built or says why not", "[algo][sfm]") {
#if defined(FOVEA_CERES_TESTS_BUILT)
  SUCCEED("fovea_sfm_ceres_tests is built in this configuration: run it for the Ceres comparison");
#else
  WARN("SKIPPED: Ceres (libceres-dev, test-only) not found in this configuration; fovea_sfm_ceres_tests, the "
       "comparison of the bundle adjuster with Ceres, is not built");
#endif
}
