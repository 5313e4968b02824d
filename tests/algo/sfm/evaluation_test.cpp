// Tests for fovea/algo/sfm/evaluation.hpp: Umeyama recovers a known similarity, the two-round registration rule
// drops a lost camera without bending the others, ATE/RPE/rotation errors of a perturbed trajectory.
#include "fovea/algo/sfm/evaluation.hpp"

#include <catch2/catch.hpp>
#include <random>
#include <vector>

#include "fovea/algo/sfm/lie.hpp"

using fovea::geo::Pose3d;

TEST_CASE("umeyama recovers a similarity and refuses degenerate input", "[algo][sfm]") {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<Eigen::Vector3d> src, dst;
  const Eigen::Matrix3d R = fovea::sfm::so3Exp<double>(Eigen::Vector3d(0.3, -1.2, 0.5));
  const Eigen::Vector3d t(1.0, -2.0, 0.5);
  for (int i = 0; i < 20; ++i) {
    const double x = n(rng);
    const double y = n(rng);
    const double z = n(rng);
    src.emplace_back(x, y, z);
    dst.push_back(2.5 * (R * src.back()) + t);
  }
  const auto sim = fovea::sfm::umeyama(src, dst, {}, true);
  REQUIRE(sim.has_value());
  REQUIRE(sim->scale == Approx(2.5).epsilon(1e-12));
  REQUIRE((sim->R - R).norm() < 1e-12);
  REQUIRE((sim->t - t).norm() < 1e-12);
  const auto rigid = fovea::sfm::umeyama(src, dst, {}, false);
  REQUIRE(rigid->scale == 1.0);
  REQUIRE((rigid->R - R).norm() < 1e-12);  // the rotation does not depend on the scale
  REQUIRE(fovea::sfm::umeyama(std::span(src).first(2), std::span(dst).first(2), {}, true).error().code ==
          fovea::Errc::kDegenerate);
  std::vector<Eigen::Vector3d> same(5, Eigen::Vector3d(1, 1, 1));
  REQUIRE(fovea::sfm::umeyama(same, same, {}, true).error().code == fovea::Errc::kDegenerate);
}

TEST_CASE("trajectory score aligns, applies the registration rule and measures ATE", "[algo][sfm]") {
  // Truth: 12 cameras on a 2 m circle. Estimate: the truth in another similarity frame (scale 0.3), with 1 cm
  // of position noise and 0.1 degree of rotation noise, one camera lost far away and one not registered.
  const int n = 12;
  std::vector<Pose3d> truth, est;
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  const Eigen::Matrix3d Rs = fovea::sfm::so3Exp<double>(Eigen::Vector3d(0.1, 0.2, -0.4));
  const Eigen::Vector3d ts(3, 1, -2);
  const double s = 0.3;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * 3.14159265358979 * i / n;
    const Pose3d T_w_c(fovea::sfm::so3Exp<double>(Eigen::Vector3d(0, 0, a)), Eigen::Vector3d(2 * std::cos(a), 2 * std::sin(a), 0));
    truth.push_back(T_w_c);
    double e[6];
    for (double& v : e) v = g(rng);
    // est = Sim^-1 applied to the truth: R_est = Rs^T R_truth, c_est = Rs^T (c_truth - ts) / s.
    Pose3d E;
    E.R = Rs.transpose() * fovea::sfm::so3Exp<double>(Eigen::Vector3d(e[0], e[1], e[2]) * (0.1 * 3.14159265 / 180)) * T_w_c.R;
    E.t = Rs.transpose() * (T_w_c.t + 0.01 * Eigen::Vector3d(e[3], e[4], e[5]) - ts) / s;
    est.push_back(E);
  }
  est[4].t += Eigen::Vector3d(5, 5, 5);  // lost
  std::vector<std::uint8_t> registered(n, 1);
  registered[7] = 0;
  std::vector<Eigen::Vector3d> a(n), b(n);
  std::vector<std::uint8_t> correct(n);
  const auto score = fovea::sfm::scoreTrajectory(est, truth, registered, {}, a, b, correct);
  REQUIRE(score.has_value());
  REQUIRE(score->images == 12);
  REQUIRE(score->registered == 11);
  REQUIRE(score->correct == 10);
  REQUIRE_FALSE(correct[4]);
  REQUIRE_FALSE(correct[7]);
  REQUIRE(score->radius_m == Approx(2.0).epsilon(1e-9));
  REQUIRE(score->alignment.scale == Approx(s).epsilon(0.01));
  // 1 cm per axis of noise: ~1.7 cm RMS in 3D, less what the alignment absorbs.
  REQUIRE(score->ate_rmse_m > 0.005);
  REQUIRE(score->ate_rmse_m < 0.03);
  REQUIRE(score->rotation_mean_rad < 0.3 * 3.14159265 / 180);
  REQUIRE(score->rotation_mean_rad > 0.02 * 3.14159265 / 180);
  REQUIRE(score->rpe_pairs == 9);  // consecutive correct images: 0-1-2-3, 3-5 (4 lost), 5-6, 6-8, 8-9-10-11
  REQUIRE(score->rpe_translation_rmse_m < 0.05);
}

TEST_CASE("rotation error with the rotations aligned alone leaves out the centre fit's tilt", "[algo][sfm]") {
  // Truth: 16 cameras on a 1 m circle in the z = 0 plane. Estimate: exact rotations, centres with a 5 mm height
  // error that varies as cos(angle), i.e. a plane tilted by atan(0.005) = 0.286 deg. The centre alignment takes
  // that tilt and puts it on every camera's rotation; the rotations-only alignment does not.
  const int n = 16;
  std::vector<Pose3d> truth, est;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * 3.14159265358979 * i / n;
    const Pose3d T_w_c(fovea::sfm::so3Exp<double>(Eigen::Vector3d(0.3, 0, a)), Eigen::Vector3d(std::cos(a), std::sin(a), 0));
    truth.push_back(T_w_c);
    Pose3d E = T_w_c;
    E.t.z() += 0.005 * std::cos(a);
    est.push_back(E);
  }
  std::vector<std::uint8_t> registered(n, 1), correct(n);
  std::vector<Eigen::Vector3d> a(n), b(n);
  const auto score = fovea::sfm::scoreTrajectory(est, truth, registered, {}, a, b, correct);
  REQUIRE(score.has_value());
  REQUIRE(score->correct == n);
  const double deg = 3.14159265358979 / 180;
  REQUIRE(score->rotation_mean_rad == Approx(0.286 * deg).epsilon(0.02));
  REQUIRE(score->rotation_mean_rotations_aligned_rad < 1e-7);  // acos near 1: ~1e-8 of rounding
  REQUIRE(score->ate_rmse_m < 2e-5);  // the tilted fit puts the centres back on the circle (5 mm -> 6 um)
}
