// Tests for fovea/algo/sfm/triangulation.hpp, two_view.hpp and pnp.hpp on synthetic scenes with exact truth:
// DLT against the true point, each gate, essential-matrix initialisation (pose, cheirality, degenerate input)
// by every method, PnP with outliers by both solvers.
#include <catch2/catch.hpp>
#include <random>
#include <vector>

#include "algo/sfm/ba_problem.hpp"
#include "fovea/algo/sfm/pnp.hpp"
#include "fovea/algo/sfm/triangulation.hpp"
#include "fovea/algo/sfm/two_view.hpp"

using fovea::geo::Pose3d;
using fovea::sfm::Pinhole;
using fovea::sfm::TriangulationStatus;
using fovea::sfm::TriangulationView;

namespace {

const Pinhole<double> kK{500.0, 500.0, 320.0, 240.0};

Eigen::Vector2d projectPx(const Pose3d& T, const Eigen::Vector3d& p) {
  const Eigen::Vector3d c = T * p;
  return {kK.fx_px * c.x() / c.z() + kK.cx_px, kK.fy_px * c.y() / c.z() + kK.cy_px};
}

}  // namespace

TEST_CASE("multi-view DLT recovers the point and applies its gates", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(5, 50, 0.0, 0.0, 7);
  const fovea::sfm::TriangulationGates<double> gates{};
  for (int p = 0; p < 50; ++p) {
    std::vector<TriangulationView<double>> views;
    for (int c = 0; c < 5; ++c) views.push_back({pb.T_camera_world[c], kK, projectPx(pb.T_camera_world[c], pb.points[p])});
    const auto tp = fovea::sfm::triangulateDlt<double>(views, gates);
    REQUIRE(tp.ok());
    REQUIRE((tp.p_world - pb.points[p]).norm() < 1e-9);
    REQUIRE(tp.max_reprojection_px < 1e-6);
  }
  const Eigen::Vector3d X(0.2, -0.1, 0.3);
  std::vector<TriangulationView<double>> two = {{pb.T_camera_world[0], kK, projectPx(pb.T_camera_world[0], X)},
                                                {pb.T_camera_world[1], kK, projectPx(pb.T_camera_world[1], X)}};
  SECTION("one view is too few") {
    REQUIRE(fovea::sfm::triangulateDlt<double>(std::span(two).first(1), gates).status == TriangulationStatus::kTooFewViews);
  }
  SECTION("a 2 px error in one view fails a 0.5 px gate") {
    two[1].px.y() += 2.0;  // across the epipolar line (along it, depth absorbs the error)
    auto strict = gates;
    strict.max_reprojection_px = 0.5;
    REQUIRE(fovea::sfm::triangulateDlt<double>(two, strict).status == TriangulationStatus::kLargeReprojection);
  }
  SECTION("the same camera twice has no parallax") {
    two[1] = two[0];
    two[1].T_camera_world.t += Eigen::Vector3d(1e-4, 0, 0);  // 0.1 mm baseline at 4 m
    two[1].px = projectPx(two[1].T_camera_world, X);
    const auto s = fovea::sfm::triangulateDlt<double>(two, gates).status;
    REQUIRE((s == TriangulationStatus::kSmallAngle || s == TriangulationStatus::kDegenerate));
  }
  SECTION("a point behind the cameras") {
    // Two cameras looking along +z from x = +-0.5; pixels of a point at z = -5 (in both, behind).
    const Pose3d A(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.5, 0, 0));
    const Pose3d B(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.5, 0, 0));
    const Eigen::Vector3d behind(0, 0, -5);
    const Eigen::Vector3d ca = A * behind, cb = B * behind;
    std::vector<TriangulationView<double>> v = {
        {A, kK, {kK.fx_px * ca.x() / ca.z() + kK.cx_px, kK.fy_px * ca.y() / ca.z() + kK.cy_px}},
        {B, kK, {kK.fx_px * cb.x() / cb.z() + kK.cx_px, kK.fy_px * cb.y() / cb.z() + kK.cy_px}}};
    REQUIRE(fovea::sfm::triangulateDlt<double>(v, gates).status == TriangulationStatus::kBehindCamera);
  }
}

TEST_CASE("two-view initialisation recovers the relative pose and rejects degenerate pairs", "[algo][sfm]") {
  // 300 points, two cameras 10 degrees apart on the 4 m ring (0.7 m baseline), 0.3 px noise, 10 % outliers.
  const auto pb = fovea::test::makeRingProblem(2, 300, 0.3, 0.0, 17, 10.0 * 3.14159265358979 / 180.0);
  std::vector<Eigen::Vector2d> px1, px2;
  std::mt19937 rng(18);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<int> point_of;
  for (int p = 0; p < 300; ++p) {
    Eigen::Vector2d a = projectPx(pb.T_camera_world[0], pb.points[p]);
    Eigen::Vector2d b = projectPx(pb.T_camera_world[1], pb.points[p]);
    if (a.x() < 0 || a.x() > 640 || a.y() < 0 || a.y() > 480 || b.x() < 0 || b.x() > 640 || b.y() < 0 || b.y() > 480) continue;
    if (u(rng) < 0.1) {
      const double ox = u(rng);
      const double oy = u(rng);
      b = Eigen::Vector2d(640 * ox, 480 * oy);
    }
    px1.push_back(a);
    px2.push_back(b);
    point_of.push_back(p);
  }
  std::vector<std::uint8_t> accepted(px1.size());
  std::vector<Eigen::Vector3d> pts(px1.size());
  for (auto method : {fovea::sfm::EssentialMethod::kMagsac, fovea::sfm::EssentialMethod::kAccurate,
                      fovea::sfm::EssentialMethod::kFivePoint}) {
    fovea::sfm::TwoViewOptions options;
    options.method = method;
    const auto r = fovea::sfm::initializeTwoView(px1, px2, kK, options, accepted, pts);
    INFO("method " << static_cast<int>(method));
    REQUIRE(r.has_value());
    const Pose3d T_2_1 = pb.T_camera_world[1] * pb.T_camera_world[0].inverse();
    const double rot_err = fovea::geo::rotationDistanceRad(r->T_2_1, T_2_1);
    const double dir_err = std::acos(std::clamp(r->T_2_1.t.dot(T_2_1.t.normalized()), -1.0, 1.0));
    INFO("rotation error " << rot_err << " rad, direction error " << dir_err << " rad, inliers "
                           << r->essential_inliers << " triangulated " << r->triangulated);
    REQUIRE(rot_err < 2e-3);
    REQUIRE(dir_err < 2e-2);
    REQUIRE(r->triangulated > static_cast<int>(0.7 * px1.size()));
    // The accepted points agree with the truth up to the scale (true baseline over unit baseline).
    const double scale = T_2_1.t.norm();
    int checked = 0;
    for (std::size_t i = 0; i < px1.size(); ++i) {
      if (!accepted[i]) continue;
      const Eigen::Vector3d truth_1 = pb.T_camera_world[0] * pb.points[static_cast<std::size_t>(point_of[i])];
      REQUIRE((pts[i] * scale - truth_1).norm() < 0.05 * truth_1.norm());
      ++checked;
    }
    REQUIRE(checked == r->triangulated);
  }
  SECTION("identical images (no parallax) are not initialised") {
    const auto r = fovea::sfm::initializeTwoView(px1, px1, kK, {}, accepted, pts);
    REQUIRE_FALSE(r.has_value());
    REQUIRE(r.error().code == fovea::Errc::kDegenerate);
  }
  SECTION("too few matches and mismatched lengths") {
    REQUIRE(fovea::sfm::initializeTwoView(std::span(px1).first(10), std::span(px2).first(10), kK, {},
                                          std::span(accepted).first(10), std::span(pts).first(10))
                .error().code == fovea::Errc::kDegenerate);
    REQUIRE(fovea::sfm::initializeTwoView(px1, std::span(px2).first(10), kK, {}, accepted, pts).error().code ==
            fovea::Errc::kInvalidArgument);
  }
}

TEST_CASE("PnP registration with outliers recovers the pose", "[algo][sfm]") {
  const auto pb = fovea::test::makeRingProblem(3, 200, 0.5, 0.0, 27);
  const Pose3d& T = pb.T_camera_world[2];
  std::vector<Eigen::Vector3d> world;
  std::vector<Eigen::Vector2d> px;
  std::mt19937 rng(28);
  std::normal_distribution<double> n(0.0, 0.5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (const auto& p : pb.points) {
    Eigen::Vector2d q = projectPx(T, p);
    const double nx = n(rng);
    const double ny = n(rng);
    q += Eigen::Vector2d(nx, ny);
    if (u(rng) < 0.2) q += Eigen::Vector2d(40 + 100 * u(rng), -30);
    world.push_back(p);
    px.push_back(q);
  }
  std::vector<std::uint8_t> inliers(world.size());
  for (auto solver : {fovea::sfm::PnpSolver::kEpnp, fovea::sfm::PnpSolver::kP3p}) {
    fovea::sfm::PnpOptions options;
    options.solver = solver;
    const auto r = fovea::sfm::registerPnp(world, px, kK, options, inliers);
    REQUIRE(r.has_value());
    INFO("solver " << static_cast<int>(solver) << " inliers " << r->inliers << " rmse " << r->rmse_px);
    REQUIRE(fovea::geo::rotationDistanceRad(r->T_camera_world, T) < 2e-3);
    REQUIRE((r->T_camera_world.t - T.t).norm() < 0.02);
    REQUIRE(r->inliers > 140);
    REQUIRE(r->rmse_px < 1.0);
  }
  SECTION("too few points") {
    REQUIRE(fovea::sfm::registerPnp(std::span(world).first(5), std::span(px).first(5), kK, {},
                                    std::span(inliers).first(5)).error().code == fovea::Errc::kDegenerate);
  }
}
