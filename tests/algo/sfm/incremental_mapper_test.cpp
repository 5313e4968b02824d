// Tests for fovea/algo/sfm/incremental_mapper.hpp on synthetic projections with exact truth (a ring of cameras
// around a point cloud, pixel noise, outlier observations and wrong matches): every image registers, the poses
// match the truth after Sim(3) alignment, and the degenerate inputs (one image, no overlap, identical views)
// end in a clear kDegenerate.
#include "fovea/algo/sfm/incremental_mapper.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <opencv2/core/utility.hpp>
#include <random>
#include <vector>

#include "algo/sfm/mapper_input.hpp"
#include "fovea/algo/sfm/evaluation.hpp"

using fovea::sfm::EssentialMethod;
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
  // Either pair estimator: fovea's five-point LO-MSAC (the default) or OpenCV's MAGSAC++.
  for (const EssentialMethod method : {EssentialMethod::kMagsac, EssentialMethod::kFivePoint}) {
    INFO("verify_method " << static_cast<int>(method));
    MapperOptions options;
    options.verify_method = method;
    IncrementalMapper mapper(in, options);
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
}

TEST_CASE("the mapper's model is the same bits with one worker thread and with two", "[algo][sfm]") {
  // Large enough (~6000 observations) that the bundle adjustments run their jobs on OpenCV's workers.
  const int n = 12;
  const auto pb = fovea::test::makeRingProblem(n, 700, 0.5, 0.02, 17, 2.4);
  const MapperInput in = inputFrom(pb, 0.05, 5);
  INFO("observations " << pb.observations.size());
  REQUIRE(pb.observations.size() > 5000);  // the global adjustments hold most of them: above the runner's 4096
  const int threads_before = cv::getNumThreads();
  auto reconstructWith = [&](int threads) {
    cv::setNumThreads(threads);
    auto rec = IncrementalMapper(in, MapperOptions{}).reconstruct();
    cv::setNumThreads(threads_before);
    REQUIRE(rec.has_value());
    return std::move(*rec);
  };
  const auto one = reconstructWith(1);
  const auto two = reconstructWith(2);
  REQUIRE(one.registeredCount() == n);
  REQUIRE(two.registered == one.registered);
  for (int c = 0; c < n; ++c) {
    REQUIRE(two.T_camera_world[static_cast<std::size_t>(c)].R == one.T_camera_world[static_cast<std::size_t>(c)].R);
    REQUIRE(two.T_camera_world[static_cast<std::size_t>(c)].t == one.T_camera_world[static_cast<std::size_t>(c)].t);
  }
  REQUIRE(two.has_point == one.has_point);
  for (std::size_t t = 0; t < one.points.size(); ++t) {
    if (one.has_point[t]) REQUIRE(two.points[t] == one.points[t]);
  }
}

TEST_CASE("incremental mapper refuses a pair estimator it does not run", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(3, 60, 0.0, 0.0, 3);
  MapperOptions options;
  options.verify_method = EssentialMethod::kAccurate;
  auto rec = IncrementalMapper(inputFrom(pb, 0.0, 1), options).reconstruct();
  REQUIRE_FALSE(rec.has_value());
  CHECK(rec.error().code == fovea::Errc::kInvalidArgument);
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
  SECTION("bundle adjustment jobs out of range are an invalid argument") {
    auto pb = fovea::test::makeRingProblem(3, 60, 0.0, 0.0, 3);
    const MapperInput in = inputFrom(pb, 0.0, 1);
    for (const int jobs : {0, 17}) {
      MapperOptions o;
      o.ba_jobs = jobs;
      auto rec = IncrementalMapper(in, o).reconstruct();
      REQUIRE_FALSE(rec.has_value());
      CHECK(rec.error().code == fovea::Errc::kInvalidArgument);
      CHECK(std::strstr(rec.error().message, "jobs") != nullptr);
    }
  }
  SECTION("a negative or non-finite interim tolerance is an invalid argument") {
    auto pb = fovea::test::makeRingProblem(3, 60, 0.0, 0.0, 3);
    const MapperInput in = inputFrom(pb, 0.0, 1);
    for (const double tol : {-1e-5, std::nan("")}) {
      MapperOptions o;
      o.interim_function_tolerance = tol;
      auto rec = IncrementalMapper(in, o).reconstruct();
      REQUIRE_FALSE(rec.has_value());
      CHECK(rec.error().code == fovea::Errc::kInvalidArgument);
    }
  }
}

TEST_CASE("the verification probe drops a pair of chance matches early and changes no model", "[algo][sfm]") {
  const int n = 8;
  const auto pb = fovea::test::makeRingProblem(n, 200, 0.5, 0.03, 11, 2.0);
  MapperInput in = inputFrom(pb, 0.05, 5);
  // Pair 0-4 becomes 80 chance matches: what two views without overlap give after the ratio test.
  std::mt19937 rng(3);
  for (ImagePair& p : in.pairs) {
    if (p.i != 0 || p.j != 4) continue;
    std::uniform_int_distribution<int> fa(0, static_cast<int>(in.keypoints_px[0].size()) - 1);
    std::uniform_int_distribution<int> fb(0, static_cast<int>(in.keypoints_px[4].size()) - 1);
    p.matches.clear();
    for (int k = 0; k < 80; ++k) p.matches.push_back({fa(rng), fb(rng)});
  }
  for (const EssentialMethod method : {EssentialMethod::kMagsac, EssentialMethod::kFivePoint}) {
    INFO("verify_method " << static_cast<int>(method));
    MapperOptions probe_on, probe_off;
    probe_on.verify_method = probe_off.verify_method = method;
    probe_off.verify_probe_iterations = 0;
    auto with = IncrementalMapper(in, probe_on).reconstruct();
    auto without = IncrementalMapper(in, probe_off).reconstruct();
    REQUIRE(with.has_value());
    REQUIRE(without.has_value());
    CHECK(with->verified_pairs == without->verified_pairs);
    int chance_inliers = -1;
    for (const auto& ps : with->pair_stats) {
      if (ps.i == 0 && ps.j == 4) chance_inliers = ps.inliers;
    }
    CHECK(chance_inliers >= 0);
    if (method == EssentialMethod::kMagsac) {
      CHECK(chance_inliers < MapperOptions{}.verify_probe_min_inliers);  // dropped by the probe
    } else {
      // The five-point LO-MSAC's refined model gathers more chance inliers (12 of the 80 here, the probe's bar):
      // the pair goes on to the first pass, which drops it.
      CHECK(chance_inliers < MapperOptions{}.min_verified_matches);
    }
    // The pairs the probe keeps are verified as without it: the same model, exactly.
    int differ = 0;
    for (int c = 0; c < n; ++c) {
      const auto& a = with->T_camera_world[static_cast<std::size_t>(c)];
      const auto& b = without->T_camera_world[static_cast<std::size_t>(c)];
      differ += (a.R != b.R || a.t != b.t) ? 1 : 0;
    }
    CHECK(differ == 0);
    CHECK(with->points.size() == without->points.size());
  }
}
