// Tests for fovea/algo/geometry/camera_model.hpp: projection and undistortion against OpenCV for the 5, 8, 12
// and 14 coefficient models, Jacobians by finite differences, scaling and validation.
#include "fovea/algo/geometry/camera_model.hpp"

#include <catch2/catch.hpp>
#include <opencv2/calib3d.hpp>
#include <random>
#include <vector>

using fovea::geo::CameraIntrinsics;
using fovea::geo::DistortionModel;
using fovea::geo::Vec2;
using fovea::geo::Vec3;

namespace {

constexpr DistortionModel kModels[] = {DistortionModel::kRadTan5, DistortionModel::kRational8,
                                       DistortionModel::kThinPrism12, DistortionModel::kTilted14};

// A 640x480 camera with random but moderate coefficients of `model` (lens-like magnitudes, so the model does
// not fold inside the image and OpenCV's iterative undistortion converges).
CameraIntrinsics randomCamera(DistortionModel model, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  CameraIntrinsics k;
  k.width_px = 640;
  k.height_px = 480;
  k.fx = 600 + 50 * u(rng);
  k.fy = k.fx * (1 + 0.02 * u(rng));
  k.cx = 320 + 15 * u(rng);
  k.cy = 240 + 15 * u(rng);
  k.model = model;
  const double scale[14] = {0.2, 0.08, 0.005, 0.005, 0.03, 0.05, 0.02, 0.01, 0.004, 0.002, 0.004, 0.002, 0.02, 0.02};
  for (int i = 0; i < fovea::geo::coefficientCount(model); ++i) k.dist[i] = scale[i] * u(rng);
  return k;
}

cv::Matx33d cameraMatrix(const CameraIntrinsics& k) { return {k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1}; }

std::vector<double> distVector(const CameraIntrinsics& k) {
  return {k.dist.begin(), k.dist.begin() + fovea::geo::coefficientCount(k.model)};
}

// Pixels to test at: the four corners, the edge midpoints and random points inside the image.
std::vector<cv::Point2d> testPixels(const CameraIntrinsics& k, std::mt19937& rng) {
  const double w = k.width_px - 1, h = k.height_px - 1;
  std::vector<cv::Point2d> px = {{0, 0}, {w, 0}, {0, h}, {w, h}, {w / 2, 0}, {0, h / 2}, {w, h / 2}, {w / 2, h}};
  std::uniform_real_distribution<double> ux(0, w), uy(0, h);
  for (int i = 0; i < 40; ++i) px.emplace_back(ux(rng), uy(rng));
  return px;
}

}  // namespace

TEST_CASE("project agrees with cv::projectPoints for every model", "[algo][geometry]") {
  std::mt19937 rng(3);
  for (DistortionModel model : kModels) {
    for (int trial = 0; trial < 5; ++trial) {
      const CameraIntrinsics k = randomCamera(model, rng);
      INFO("model " << fovea::geo::modelName(model) << " trial " << trial);
      // Random points in front of the camera spanning a bit more than the image (|x/z| up to 0.65).
      std::uniform_real_distribution<double> uxy(-0.65, 0.65), uz(0.5, 5.0);
      std::vector<cv::Point3d> pts;
      for (int i = 0; i < 50; ++i) {
        const double z = uz(rng);
        pts.emplace_back(uxy(rng) * z, uxy(rng) * z, z);
      }
      std::vector<cv::Point2d> ref;
      cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cameraMatrix(k), distVector(k), ref);
      for (std::size_t i = 0; i < pts.size(); ++i) {
        const Vec2<double> p = fovea::geo::project<double>(k, Vec3<double>(pts[i].x, pts[i].y, pts[i].z));
        // OpenCV evaluates the same formula in double; only rounding differs.
        REQUIRE(std::abs(p.x() - ref[i].x) < 1e-8);
        REQUIRE(std::abs(p.y() - ref[i].y) < 1e-8);
      }
    }
  }
}

TEST_CASE("undistortNormalized agrees with cv::undistortPoints at corners and random pixels", "[algo][geometry]") {
  std::mt19937 rng(5);
  for (DistortionModel model : kModels) {
    for (int trial = 0; trial < 5; ++trial) {
      const CameraIntrinsics k = randomCamera(model, rng);
      INFO("model " << fovea::geo::modelName(model) << " trial " << trial);
      const auto pixels = testPixels(k, rng);
      std::vector<cv::Point2d> ref;
      // OpenCV's default is 5 fixed-point steps; ask for enough to be a converged reference.
      cv::undistortPoints(pixels, ref, cameraMatrix(k), distVector(k), cv::noArray(), cv::noArray(),
                          cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-15));
      for (std::size_t i = 0; i < pixels.size(); ++i) {
        auto xy = fovea::geo::undistortNormalized<double>(k, Vec2<double>(pixels[i].x, pixels[i].y));
        REQUIRE(xy.has_value());
        // Tolerance 1e-6 px (in normalised units times f): both are converged iterations of the same model.
        CHECK(std::abs(xy->x() - ref[i].x) * k.fx < 1e-6);
        CHECK(std::abs(xy->y() - ref[i].y) * k.fy < 1e-6);
        // And it inverts our own projection to 1e-6 px.
        const Vec2<double> back = fovea::geo::project<double>(k, Vec3<double>(xy->x(), xy->y(), 1.0));
        CHECK((back - Vec2<double>(pixels[i].x, pixels[i].y)).norm() < 1e-6);
      }
    }
  }
}

TEST_CASE("The tilted model matches OpenCV with a large tilt", "[algo][geometry]") {
  CameraIntrinsics k;
  k.width_px = 640;
  k.height_px = 480;
  k.fx = 500;
  k.fy = 505;
  k.cx = 330;
  k.cy = 235;
  k.model = DistortionModel::kTilted14;
  k.dist = {-0.1, 0.02, 0.001, -0.002, 0, 0, 0, 0, 0, 0, 0, 0, 0.15, -0.1};
  std::vector<cv::Point3d> pts = {{0.3, -0.2, 1.0}, {-0.5, 0.4, 1.0}, {0.1, 0.6, 2.0}};
  std::vector<cv::Point2d> ref;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cameraMatrix(k), distVector(k), ref);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Vec2<double> p = fovea::geo::project<double>(k, Vec3<double>(pts[i].x, pts[i].y, pts[i].z));
    CHECK((p - Vec2<double>(ref[i].x, ref[i].y)).norm() < 1e-8);
    auto xy = fovea::geo::undistortNormalized<double>(k, p);
    REQUIRE(xy.has_value());
    CHECK(std::abs(xy->x() - pts[i].x / pts[i].z) < 1e-9);
    CHECK(std::abs(xy->y() - pts[i].y / pts[i].z) < 1e-9);
  }
}

TEST_CASE("Projection Jacobians match central finite differences", "[algo][geometry]") {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> uxy(-0.6, 0.6), uz(0.5, 4.0);
  for (DistortionModel model : kModels) {
    const CameraIntrinsics k = randomCamera(model, rng);
    INFO("model " << fovea::geo::modelName(model));
    for (int i = 0; i < 20; ++i) {
      const double z = uz(rng);
      const Vec3<double> p(uxy(rng) * z, uxy(rng) * z, z);
      Eigen::Matrix<double, 2, 3> J;
      Eigen::Matrix<double, 2, 4> Jk;
      fovea::geo::project<double>(k, p, &J, &Jk);
      const double h = 1e-6;  // metres; central differences are accurate to ~h^2 * f''', far below 1e-4
      for (int c = 0; c < 3; ++c) {
        Vec3<double> dp = Vec3<double>::Zero();
        dp[c] = h;
        const Vec2<double> fd = (fovea::geo::project<double>(k, Vec3<double>(p + dp)) -
                                 fovea::geo::project<double>(k, Vec3<double>(p - dp))) /
                                (2 * h);
        CHECK((fd - J.col(c)).norm() < 1e-4 * (1 + J.col(c).norm()));
      }
      // Intrinsics: perturb fx, fy, cx, cy in turn.
      for (int c = 0; c < 4; ++c) {
        CameraIntrinsics kp = k, km = k;
        double* fields_p[4] = {&kp.fx, &kp.fy, &kp.cx, &kp.cy};
        double* fields_m[4] = {&km.fx, &km.fy, &km.cx, &km.cy};
        *fields_p[c] += 1e-3;
        *fields_m[c] -= 1e-3;
        const Vec2<double> fd =
            (fovea::geo::project<double>(kp, p) - fovea::geo::project<double>(km, p)) / 2e-3;
        CHECK((fd - Jk.col(c)).norm() < 1e-6);
      }
      // The distortion Jacobian alone, in normalised coordinates.
      const Vec2<double> xy(p.x() / p.z(), p.y() / p.z());
      Eigen::Matrix2d Jd;
      fovea::geo::distortNormalized<double>(k, xy, &Jd);
      for (int c = 0; c < 2; ++c) {
        Vec2<double> d = Vec2<double>::Zero();
        d[c] = 1e-7;
        const Vec2<double> fd = (fovea::geo::distortNormalized<double>(k, Vec2<double>(xy + d)) -
                                 fovea::geo::distortNormalized<double>(k, Vec2<double>(xy - d))) /
                                2e-7;
        CHECK((fd - Jd.col(c)).norm() < 1e-6);
      }
    }
  }
}

TEST_CASE("The float path agrees with the double path", "[algo][geometry]") {
  std::mt19937 rng(13);
  for (DistortionModel model : kModels) {
    const CameraIntrinsics k = randomCamera(model, rng);
    for (const auto& px : testPixels(k, rng)) {
      auto xd = fovea::geo::undistortNormalized<double>(k, Vec2<double>(px.x, px.y));
      auto xf = fovea::geo::undistortNormalized<float>(k, Vec2<float>(float(px.x), float(px.y)), 1e-2F);
      REQUIRE(xd.has_value());
      REQUIRE(xf.has_value());
      // float has ~7 digits: 1e-2 px over a 640 px image.
      CHECK(std::abs(double(xf->x()) - xd->x()) * k.fx < 1e-2);
      CHECK(std::abs(double(xf->y()) - xd->y()) * k.fy < 1e-2);
      const Vec2<float> pf = fovea::geo::project<float>(k, Vec3<float>(xf->x(), xf->y(), 1.0F));
      CHECK(std::abs(double(pf.x()) - px.x) < 1e-2);
    }
  }
}

TEST_CASE("unprojectRay returns a unit ray through the pixel", "[algo][geometry]") {
  std::mt19937 rng(17);
  const CameraIntrinsics k = randomCamera(DistortionModel::kRational8, rng);
  auto ray = fovea::geo::unprojectRay<double>(k, Vec2<double>(10.0, 470.0));
  REQUIRE(ray.has_value());
  CHECK(std::abs(ray->norm() - 1) < 1e-12);
  const Vec2<double> back = fovea::geo::project<double>(k, Vec3<double>(*ray * 3.0));
  CHECK((back - Vec2<double>(10.0, 470.0)).norm() < 1e-6);
}

TEST_CASE("Undistortion reports a point where the distortion folds", "[algo][geometry]") {
  CameraIntrinsics k;
  k.width_px = 640;
  k.height_px = 480;
  k.fx = k.fy = 500;
  k.cx = 320;
  k.cy = 240;
  k.model = DistortionModel::kRadTan5;
  k.dist[0] = -1.0;  // r_d = r (1 - r^2) peaks at r = 0.577, r_d = 0.385 (192 px): the corners are unreachable
  auto xy = fovea::geo::undistortNormalized<double>(k, Vec2<double>(0.0, 0.0));
  REQUIRE_FALSE(xy.has_value());
  CHECK(xy.error().code == fovea::Errc::kNotConverged);
}

TEST_CASE("intrinsicsFromHfov and intrinsicsFromFocalMm give the ideal pinhole", "[algo][geometry]") {
  const CameraIntrinsics k = fovea::geo::intrinsicsFromHfov(640, 480, 90.0 * M_PI / 180.0);
  CHECK(k.fx == Approx(320.0));  // tan(45 deg) = 1: f = half the width
  CHECK(k.fy == k.fx);
  CHECK(k.cx == 319.5);
  CHECK(k.cy == 239.5);
  const CameraIntrinsics m = fovea::geo::intrinsicsFromFocalMm(4000, 3000, 4.25, 6.17);
  CHECK(m.fx == Approx(4.25 / 6.17 * 4000));
  CHECK(fovea::geo::validateIntrinsics(k).has_value());
}

TEST_CASE("Scaling a calibration keeps pixel edges and warns when the aspect changes", "[algo][geometry]") {
  std::mt19937 rng(19);
  const CameraIntrinsics k = randomCamera(DistortionModel::kRational8, rng);
  auto half = fovea::geo::scaleIntrinsics(k, 320, 240);
  REQUIRE(half.has_value());
  CHECK_FALSE(half->aspect_changed);
  CHECK(half->intrinsics.fx == Approx(k.fx / 2));
  CHECK(half->intrinsics.cx == Approx((k.cx + 0.5) / 2 - 0.5));
  // A point projects to the same place on the sensor: pixel edges scale, (u + 0.5) * s - 0.5.
  const Vec3<double> p(0.2, -0.1, 1.5);
  const Vec2<double> full_px = fovea::geo::project<double>(k, p);
  const Vec2<double> half_px = fovea::geo::project<double>(half->intrinsics, p);
  CHECK((half_px - ((full_px.array() + 0.5) * 0.5 - 0.5).matrix()).norm() < 1e-9);
  CHECK(half->intrinsics.dist == k.dist);

  auto wide = fovea::geo::scaleIntrinsics(k, 1280, 720);
  REQUIRE(wide.has_value());
  CHECK(wide->aspect_changed);
  CHECK_FALSE(fovea::geo::scaleIntrinsics(k, 0, 480).has_value());
}

TEST_CASE("validateIntrinsics rejects bad calibrations with a reason", "[algo][geometry]") {
  std::mt19937 rng(23);
  const CameraIntrinsics good = randomCamera(DistortionModel::kRational8, rng);
  REQUIRE(fovea::geo::validateIntrinsics(good).has_value());

  auto reason = [](const CameraIntrinsics& k) {
    auto s = fovea::geo::validateIntrinsics(k);
    return s ? std::string("ok") : std::string(s.error().message);
  };
  CameraIntrinsics k = good;
  k.fx = std::nan("");
  CHECK(reason(k) == "intrinsics must be finite");
  k = good;
  k.dist[3] = INFINITY;
  CHECK(reason(k) == "distortion coefficients must be finite");
  k = good;
  k.fy = 0;
  CHECK(reason(k) == "focal length must be positive");
  k = good;
  k.fx = -500;
  CHECK(reason(k) == "focal length must be positive");
  k = good;
  k.cx = 2000;
  CHECK(reason(k) == "principal point far outside the image");
  k = good;
  k.cy = -200;
  CHECK(reason(k) == "principal point far outside the image");
  k = good;
  k.width_px = 0;
  CHECK(reason(k) == "image size must be positive");
  k = good;
  k.model = DistortionModel::kRadTan5;
  CHECK(reason(k) == "distortion coefficient beyond the model's count");

  // Strong negative k1: r_d = r (1 - r^2) turns back at 192 px from the centre, inside a 640x480 image.
  CameraIntrinsics fold;
  fold.width_px = 640;
  fold.height_px = 480;
  fold.fx = fold.fy = 500;
  fold.cx = 320;
  fold.cy = 240;
  fold.model = DistortionModel::kRadTan5;
  fold.dist[0] = -1.0;
  CHECK(reason(fold) == "distortion folds inside the image");
  // The same lens on a small crop (100x80 around the centre) does not fold there.
  fold.width_px = 100;
  fold.height_px = 80;
  fold.cx = 50;
  fold.cy = 40;
  CHECK(reason(fold) == "ok");
  // A rational denominator that wins: r_d = r / (1 + 4 r^2) turns back at r = 0.5, r_d = 0.25 (~150 px).
  CameraIntrinsics rational = good;
  rational.dist = {};
  rational.dist[5] = 4.0;
  CHECK(reason(rational) == "distortion folds inside the image");
}

TEST_CASE("modelForCoefficientCount maps OpenCV's lengths", "[algo][geometry]") {
  CHECK(*fovea::geo::modelForCoefficientCount(0) == DistortionModel::kNone);
  CHECK(*fovea::geo::modelForCoefficientCount(4) == DistortionModel::kRadTan5);
  CHECK(*fovea::geo::modelForCoefficientCount(5) == DistortionModel::kRadTan5);
  CHECK(*fovea::geo::modelForCoefficientCount(8) == DistortionModel::kRational8);
  CHECK(*fovea::geo::modelForCoefficientCount(12) == DistortionModel::kThinPrism12);
  CHECK(*fovea::geo::modelForCoefficientCount(14) == DistortionModel::kTilted14);
  CHECK_FALSE(fovea::geo::modelForCoefficientCount(15).has_value());
}
