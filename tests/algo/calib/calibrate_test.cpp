// Tests for fovea/algo/calib: robust calibration on synthetic views of a known distorted camera, coverage
// warnings, and the live capture policy.
#include "fovea/algo/calib/calibrate.hpp"

#include <catch2/catch.hpp>
#include <random>

#include "fovea/algo/calib/capture_policy.hpp"
#include "fovea/algo/calib/coverage.hpp"

using fovea::calib::ViewObservation;
using fovea::geo::CameraIntrinsics;

namespace {

CameraIntrinsics trueCamera() {
  CameraIntrinsics k;
  k.width_px = 640;
  k.height_px = 480;
  k.fx = 610;
  k.fy = 605;
  k.cx = 322;
  k.cy = 236;
  k.model = fovea::geo::DistortionModel::kRadTan5;
  k.dist = {0.12, -0.25, 0.001, -0.0015, 0.08};
  return k;
}

// 12 views of a 9x6 board (3 cm squares) from varied poses, corners projected through `k` with Gaussian noise
// of `noise_px`; view `bad` gets `bad_noise_px` instead.
std::vector<ViewObservation> syntheticViews(const CameraIntrinsics& k, double noise_px, int bad, double bad_noise_px) {
  std::mt19937 rng(42);
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<ViewObservation> views;
  for (int v = 0; v < 12; ++v) {
    const cv::Vec3d rvec(0.5 * u(rng), 0.5 * u(rng), 0.3 * u(rng));
    const cv::Vec3d tvec(-0.12 + 0.12 * u(rng), -0.08 + 0.08 * u(rng), 0.55 + 0.15 * u(rng));
    cv::Matx33d R;
    cv::Rodrigues(rvec, R);
    ViewObservation obs;
    const double sigma = v == bad ? bad_noise_px : noise_px;
    for (int r = 0; r < 6; ++r) {
      for (int c = 0; c < 9; ++c) {
        const cv::Point3f P(static_cast<float>(0.03 * c), static_cast<float>(0.03 * r), 0.0F);
        const cv::Vec3d p = R * cv::Vec3d(P.x, P.y, P.z) + tvec;
        const auto px = fovea::geo::project<double>(k, fovea::geo::Vec3<double>(p[0], p[1], p[2]));
        obs.object.push_back(P);
        obs.image.emplace_back(static_cast<float>(px.x() + sigma * n(rng)), static_cast<float>(px.y() + sigma * n(rng)));
      }
    }
    views.push_back(std::move(obs));
  }
  return views;
}

}  // namespace

TEST_CASE("Calibration recovers a known camera and drops the outlier view", "[algo][calib]") {
  const CameraIntrinsics truth = trueCamera();
  const auto views = syntheticViews(truth, 0.1, 4, 3.0);
  fovea::calib::CalibrationOptions options;
  auto result = fovea::calib::calibrateViews(views, 640, 480, options);
  if (!result) FAIL(result.error().message << " " << result.error().contextView());
  // The 3 px view is > 3x the ~0.1 px median and > 1 px: dropped after round 1, then re-calibrated.
  CHECK_FALSE(result->views[4].used);
  CHECK(result->views[4].dropped_in_round == 1);
  CHECK(result->used_views == 11);
  CHECK(result->rounds == 2);
  CHECK(result->rms_px < 0.15);  // the noise is 0.1 px per axis: RMS of the 2D error ~0.14, less the fit's dof
  // With 11 views of 0.1 px noise, the focal lengths come back within 0.5 %, the principal point within 3 px.
  CHECK(std::abs(result->intrinsics.fx - truth.fx) < 0.005 * truth.fx);
  CHECK(std::abs(result->intrinsics.fy - truth.fy) < 0.005 * truth.fy);
  CHECK(std::abs(result->intrinsics.cx - truth.cx) < 3);
  CHECK(std::abs(result->intrinsics.cy - truth.cy) < 3);
  CHECK(std::abs(result->intrinsics.dist[0] - truth.dist[0]) < 0.05);
  // The dropped view still gets a residual table under the final model, and it is large.
  CHECK(result->views[4].rms_px > 2.0);
  CHECK(result->views[4].residual_px.size() == 54);
}

TEST_CASE("Calibration options fix the principal point and the aspect ratio", "[algo][calib]") {
  CameraIntrinsics truth = trueCamera();
  truth.fy = truth.fx;
  const auto views = syntheticViews(truth, 0.05, -1, 0);
  fovea::calib::CalibrationOptions options;
  options.fix_aspect_ratio = true;
  options.fix_principal_point = true;
  auto result = fovea::calib::calibrateViews(views, 640, 480, options);
  REQUIRE(result.has_value());
  CHECK(result->intrinsics.fx == result->intrinsics.fy);
  // OpenCV keeps the principal point at its initial estimate, the image centre.
  CHECK(result->intrinsics.cx == Approx(320).margin(0.5));
  CHECK(result->intrinsics.cy == Approx(240).margin(0.5));
  options = {};
  options.model = fovea::geo::DistortionModel::kRational8;
  auto rational = fovea::calib::calibrateViews(views, 640, 480, options);
  REQUIRE(rational.has_value());
  CHECK(rational->intrinsics.model == fovea::geo::DistortionModel::kRational8);
  CHECK(rational->rms_px < 0.1);
}

TEST_CASE("Calibration refuses too few views and malformed views", "[algo][calib]") {
  auto views = syntheticViews(trueCamera(), 0.1, -1, 0);
  views.resize(5);
  auto few = fovea::calib::calibrateViews(views, 640, 480, {});
  REQUIRE_FALSE(few.has_value());
  CHECK(few.error().code == fovea::Errc::kDegenerate);
  views = syntheticViews(trueCamera(), 0.1, -1, 0);
  views[2].image.pop_back();
  auto bad = fovea::calib::calibrateViews(views, 640, 480, {});
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().code == fovea::Errc::kInvalidArgument);
}

TEST_CASE("Coverage warns about empty edges and corners", "[algo][calib]") {
  std::vector<std::vector<cv::Point2f>> centre = {{{300, 200}, {340, 200}, {300, 260}, {340, 260}}};
  auto r = fovea::calib::measureCoverage(centre, 640, 480);
  CHECK(r.edge_corners[fovea::calib::kLeft] == 0);
  CHECK(r.empty_corner_cells == 4);
  CHECK(r.warnings.size() == 6);  // four edges, the corners, the covered share
  // A grid of corners over the whole image: no warnings.
  std::vector<cv::Point2f> all;
  for (int y = 5; y < 480; y += 20) {
    for (int x = 5; x < 640; x += 20) all.emplace_back(static_cast<float>(x), static_cast<float>(y));
  }
  auto full = fovea::calib::measureCoverage({all}, 640, 480);
  CHECK(full.warnings.empty());
  CHECK(full.covered_fraction == 1.0);
  CHECK(full.count(0, 0) > 0);
}

TEST_CASE("The capture policy waits for a steady board in a new place", "[algo][calib]") {
  fovea::calib::CapturePolicyConfig config;
  config.steady_frames = 3;
  fovea::calib::CapturePolicy policy(640, 480, config);
  auto board = [](float x0, float y0, float step) {
    std::vector<cv::Point2f> c;
    for (int r = 0; r < 4; ++r) {
      for (int k = 0; k < 5; ++k) c.emplace_back(x0 + step * k, y0 + step * r);
    }
    return c;
  };
  using D = fovea::calib::CaptureDecision;
  CHECK(policy.update({}) == D::kNoBoard);
  CHECK(policy.update(board(100, 100, 30)) == D::kMoving);  // first sight: no motion estimate yet
  CHECK(policy.update(board(110, 100, 30)) == D::kMoving);  // moved 10 px
  CHECK(policy.update(board(110.2F, 100, 30)) == D::kMoving);
  CHECK(policy.update(board(110.2F, 100.3F, 30)) == D::kMoving);
  CHECK(policy.update(board(110.1F, 100.3F, 30)) == D::kCapture);  // third still frame
  policy.accept(board(110.1F, 100.3F, 30));
  CHECK(policy.taken() == 1);
  // Still in the same place: seen before.
  for (int i = 0; i < 3; ++i) policy.update(board(110, 100, 30));
  CHECK(policy.update(board(110, 100, 30)) == D::kSeenBefore);
  // Same place, much closer (larger): new.
  policy.update(board(90, 90, 45));
  for (int i = 0; i < 2; ++i) policy.update(board(90, 90, 45));
  CHECK(policy.update(board(90, 90, 45)) == D::kCapture);
  // Somewhere else entirely: new.
  policy.accept(board(90, 90, 45));
  policy.update(board(400, 300, 30));
  for (int i = 0; i < 2; ++i) policy.update(board(400, 300, 30));
  CHECK(policy.update(board(400, 300, 30)) == D::kCapture);
}
