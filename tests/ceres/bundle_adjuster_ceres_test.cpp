// fovea's bundle adjuster against Ceres on the same problems: the same final cost within 1e-6 relative (random
// rings with noise, outliers, Huber and Cauchy losses, fixed cameras). Host only: Ceres is a test dependency.
#include <catch2/catch.hpp>

#include "ceres_reference.hpp"

using fovea::sfm::BundleAdjuster;
using fovea::sfm::LossKind;

namespace {

struct Case {
  const char* name;
  int cameras, points;
  double noise_px, outliers;
  int fixed;
  LossKind loss;
  double scale_px;
  std::uint32_t seed;
};

// Solves one case with both and requires the same final cost (1e-6 relative) and, when the gauge is fixed,
// the same poses.
void compareWithCeres(const Case& c) {
  INFO(c.name);
  auto ba = BundleAdjuster<double>::create({.max_cameras = 24, .max_points = 400, .max_observations = 8000});
  REQUIRE(ba.has_value());
  const auto pb = fovea::test::makeRingProblem(c.cameras, c.points, c.noise_px, c.outliers, c.seed,
                                               c.cameras >= 16 ? 3.0 : 1.6);
  const auto start = fovea::test::perturb(pb, c.fixed, 0.01, 0.03, 0.03, c.seed + 1000);
  REQUIRE(fovea::test::load(*ba, pb, start, c.fixed));
  const auto ours = ba->solve(fovea::test::matchingOptions(c.loss, c.scale_px, 500, 1e-15));
  REQUIRE(ours.has_value());
  const fovea::test::CeresResult ref =
      fovea::test::solveWithCeres(pb, start, c.fixed, c.loss, c.scale_px, 500, 1e-15);
  REQUIRE(ref.usable);
  const double rel = std::abs(ours->final_cost - ref.final_cost) / ref.final_cost;
  WARN(c.name << ": " << pb.observations.size() << " observations, fovea " << ours->final_cost << " ("
              << ours->iterations << " iterations, " << fovea::sfm::baTerminationName(ours->termination)
              << ") ceres " << ref.final_cost << ", relative difference " << rel);
  // Same loss definitions, so the initial costs agree to rounding.
  REQUIRE(std::abs(ours->initial_cost - ref.initial_cost) <= 1e-9 * ref.initial_cost);
  REQUIRE(rel < 1e-6);
  if (c.fixed >= 2) {
    // With two cameras fixed the gauge is fixed too, so the poses themselves agree.
    for (int k = 0; k < c.cameras; ++k) {
      REQUIRE(fovea::geo::rotationDistanceRad(ba->pose(k), ref.poses[static_cast<std::size_t>(k)]) < 1e-6);
      REQUIRE((ba->pose(k).t - ref.poses[static_cast<std::size_t>(k)].t).norm() < 1e-6);
    }
  }
}

}  // namespace

TEST_CASE("bundle adjuster matches Ceres on least-squares rings", "[ceres][sfm]") {
  compareWithCeres({"least squares, 2 fixed", 8, 150, 0.5, 0.0, 2, LossKind::kTrivial, 1.0, 101});
  compareWithCeres({"least squares, 1 fixed", 12, 200, 1.0, 0.0, 1, LossKind::kTrivial, 1.0, 102});
}

TEST_CASE("bundle adjuster matches Ceres with the Huber loss", "[ceres][sfm]") {
  compareWithCeres({"huber with outliers", 10, 200, 0.5, 0.08, 2, LossKind::kHuber, 2.0, 103});
  compareWithCeres({"huber, 20 cameras", 20, 200, 0.6, 0.05, 2, LossKind::kHuber, 1.0, 106});
}

TEST_CASE("bundle adjuster matches Ceres with the Cauchy loss", "[ceres][sfm]") {
  compareWithCeres({"cauchy with outliers", 10, 200, 0.5, 0.08, 2, LossKind::kCauchy, 2.0, 104});
  compareWithCeres({"cauchy, wide ring, half fixed", 16, 200, 0.8, 0.03, 8, LossKind::kCauchy, 1.5, 105});
}
