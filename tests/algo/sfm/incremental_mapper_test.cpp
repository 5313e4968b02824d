// Tests for fovea/algo/sfm/incremental_mapper.hpp on synthetic projections with exact truth (a ring of cameras
// around a point cloud, pixel noise, outlier observations and wrong matches): every image registers, the poses
// match the truth after Sim(3) alignment, and the degenerate inputs (one image, no overlap, identical views)
// end in a clear kDegenerate.
#include <catch2/catch.hpp>
#include <cstring>
#include <random>
#include <vector>

#include "algo/sfm/mapper_input.hpp"
#include "fovea/algo/sfm/evaluation.hpp"
#include "fovea/algo/sfm/incremental_mapper.hpp"

using fovea::sfm::FeatureMatch;
using fovea::sfm::ImagePair;
using fovea::sfm::IncrementalMapper;
using fovea::sfm::MapperInput;
using fovea::sfm::MapperOptions;

namespace {

using fovea::test::inputFrom;

}  // namespace

TEST_CASE("incremental mapper recovers a ring of cameras from noisy projections", "[algo][sfm]") {
  const int n = 8;
  const auto pb = fovea::test::makeRingProblem(n, 200, 0.5, 0.03, 11, 2.0);
  const MapperInput in = inputFrom(pb, 0.05, 5);
  IncrementalMapper mapper(in, MapperOptions{});
  auto rec = mapper.reconstruct();
  REQUIRE(rec.has_value());
  CHECK(rec->registeredCount() == n);
  const auto stats = fovea::sfm::reconstructionStats(*rec, in);
  CHECK(stats.points > 160);
  CHECK(stats.rmse_px < 0.8);
  CHECK(stats.mean_track_length > 5);
  std::vector<fovea::geo::Pose3d> est, truth;
  for (int c = 0; c < n; ++c) {
    est.push_back(rec->T_camera_world[static_cast<std::size_t>(c)].inverse());
    truth.push_back(pb.T_camera_world[static_cast<std::size_t>(c)].inverse());
  }
  std::vector<std::uint8_t> reg(rec->registered.begin(), rec->registered.end()), correct(n, 0);
  std::vector<Eigen::Vector3d> s1(n), s2(n);
  auto score = fovea::sfm::scoreTrajectory(est, truth, reg, {}, s1, s2, correct);
  REQUIRE(score.has_value());
  CHECK(score->correct == n);
  // 0.5 px noise at f = 500 px, 4 m away: the centres to ~1 cm, the rotations to a few hundredths of a degree.
  CHECK(score->ate_fraction < 0.005);
  CHECK(score->rotation_mean_rad < 0.1 * 3.14159265358979323846 / 180);
}

TEST_CASE("incremental mapper refuses one image, no overlap and identical views with a reason", "[algo][sfm]") {
  SECTION("one image") {
    const auto pb = fovea::test::makeRingProblem(1, 50, 0.0, 0.0, 3);
    const MapperInput in = inputFrom(pb, 0.0, 1);
    auto rec = IncrementalMapper(in, MapperOptions{}).reconstruct();
    REQUIRE_FALSE(rec.has_value());
    CHECK(rec.error().code == fovea::Errc::kDegenerate);
    CHECK(std::strstr(rec.error().message, "one image") != nullptr);
  }
  SECTION("no overlap: no matches between the images") {
    auto pb = fovea::test::makeRingProblem(4, 100, 0.5, 0.0, 3);
    MapperInput in = inputFrom(pb, 0.0, 1);
    in.pairs.clear();
    auto rec = IncrementalMapper(in, MapperOptions{}).reconstruct();
    REQUIRE_FALSE(rec.has_value());
    CHECK(rec.error().code == fovea::Errc::kDegenerate);
    CHECK(std::strstr(rec.error().message, "no overlap") != nullptr);
  }
  SECTION("identical views: every camera at one pose") {
    auto pb = fovea::test::makeRingProblem(4, 150, 0.3, 0.0, 3, 0.0);
    const MapperInput in = inputFrom(pb, 0.0, 1);
    auto rec = IncrementalMapper(in, MapperOptions{}).reconstruct();
    REQUIRE_FALSE(rec.has_value());
    CHECK(rec.error().code == fovea::Errc::kDegenerate);
  }
  SECTION("a match outside the features is an invalid argument") {
    auto pb = fovea::test::makeRingProblem(3, 60, 0.0, 0.0, 3);
    MapperInput in = inputFrom(pb, 0.0, 1);
    in.pairs[0].matches.push_back({100000, 0});
    auto rec = IncrementalMapper(in, MapperOptions{}).reconstruct();
    REQUIRE_FALSE(rec.has_value());
    CHECK(rec.error().code == fovea::Errc::kInvalidArgument);
  }
}
