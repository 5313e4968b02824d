// Tests for fovea/algo/tags/ippe_square.hpp: exact recovery, both solutions against OpenCV's IPPE-square, the
// ambiguity figure, and agreement with libapriltag's orthogonal iteration on a rendered tag.
#include "fovea/algo/tags/ippe_square.hpp"

#include <apriltag/apriltag_pose.h>

#include <catch2/catch.hpp>
#include <opencv2/calib3d.hpp>
#include <random>

#include "algo/tags/tag_render.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/tags/tag_detector.hpp"
#include "support/alloc_counter.hpp"

using namespace fovea;
using fovea::geo::Pose3d;
using fovea::geo::Vec2;
using fovea::geo::Vec3;

namespace {

constexpr double kSize = 0.1651;

geo::CameraIntrinsics camera(bool distorted) {
  geo::CameraIntrinsics k = geo::intrinsicsFromHfov(1280, 720, 70 * M_PI / 180);
  if (distorted) {
    k.model = geo::DistortionModel::kRadTan5;
    k.dist = {0.12, -0.25, 0.001, -0.0005, 0.09};
  }
  return k;
}

/// A tag somewhere in front of the camera, facing it within +-60 degrees.
Pose3d randomTagPose(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  const double z = 0.5 + 4.5 * (0.5 + 0.5 * u(rng));
  const Vec3<double> t(0.35 * z * u(rng), 0.2 * z * u(rng), z);
  // Start from a tag facing the camera (tag +X toward -z_camera), then tilt.
  Eigen::Matrix3d facing;
  facing.col(0) = -Vec3<double>::UnitZ();  // tag X (out of face) toward the camera
  facing.col(1) = Vec3<double>::UnitX();   // tag Y: the camera's right... of a viewer facing the tag
  facing.col(2) = -Vec3<double>::UnitY();  // tag Z up = -y_camera
  const Eigen::Matrix3d tilt = geo::rotationFromRpy(0.3 * u(rng), 0.9 * u(rng), 0.9 * u(rng));
  return Pose3d(facing * tilt, t);
}

}  // namespace

TEST_CASE("IPPE-square recovers exact poses and names the tag frame", "[algo][tags]") {
  std::mt19937 rng(11);
  for (bool distorted : {false, true}) {
    const auto k = camera(distorted);
    for (int trial = 0; trial < 200; ++trial) {
      const Pose3d T = randomTagPose(rng);
      const auto corners = test::projectTag(k, T, kSize);
      auto pose = tags::solveIppeSquare(k, corners, kSize);
      REQUIRE(pose.has_value());
      const Pose3d est = pose->T_camera_tag(0);
      INFO("trial " << trial << " distorted " << distorted);
      CHECK((est.t - T.t).norm() < 1e-6 * T.t.norm());
      CHECK(geo::rotationDistanceRad(est, T) < 1e-6);
      CHECK(pose->error_px[0] < 1e-6);
    }
  }
  // A frontal tag: the WPILib tag frame's +X points back at the camera.
  const auto k = camera(false);
  const Pose3d frontal = Pose3d(geo::R_cameraWpi_camera<double>().transpose() *
                                    geo::rotationFromRpy(0.0, 0.0, M_PI),
                                Vec3<double>(0, 0, 2));
  auto pose = tags::solveIppeSquare(k, test::projectTag(k, frontal, kSize), kSize);
  REQUIRE(pose.has_value());
  CHECK((pose->T_camera_tag(0).R * Vec3<double>::UnitX() - Vec3<double>(0, 0, -1)).norm() < 1e-6);
}

TEST_CASE("IPPE-square matches OpenCV's SOLVEPNP_IPPE_SQUARE on noisy corners", "[algo][tags]") {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.5);
  const auto k = camera(false);
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  // OpenCV's IPPE_SQUARE corner order is (-h, h), (h, h), (h, -h), (-h, -h) in the square frame: libapriltag's
  // order reversed.
  const double h = kSize / 2;
  const std::vector<cv::Point3d> object = {{-h, h, 0}, {h, h, 0}, {h, -h, 0}, {-h, -h, 0}};
  int compared = 0;
  double worst_t = 0, worst_r = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Pose3d T = randomTagPose(rng);
    auto corners = test::projectTag(k, T, kSize);
    for (auto& c : corners) c += Vec2<double>(noise(rng), noise(rng));
    auto ours = tags::solveIppeSquare(k, corners, kSize);
    REQUIRE(ours.has_value());
    std::vector<cv::Point2d> image = {{corners[3].x(), corners[3].y()}, {corners[2].x(), corners[2].y()},
                                      {corners[1].x(), corners[1].y()}, {corners[0].x(), corners[0].y()}};
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat errors;
    const int n = cv::solvePnPGeneric(object, image, K, cv::noArray(), rvecs, tvecs, false, cv::SOLVEPNP_IPPE_SQUARE,
                                      cv::noArray(), cv::noArray(), errors);
    REQUIRE(n == 2);
    for (int s = 0; s < 2; ++s) {
      const Pose3d theirs = Pose3d::fromRotationVector(
          Vec3<double>(rvecs[s].at<double>(0), rvecs[s].at<double>(1), rvecs[s].at<double>(2)),
          Vec3<double>(tvecs[s].at<double>(0), tvecs[s].at<double>(1), tvecs[s].at<double>(2)));
      worst_t = std::max(worst_t, (theirs.t - ours->T_camera_square[s].t).norm() / theirs.t.norm());
      worst_r = std::max(worst_r, geo::rotationDistanceRad(theirs, ours->T_camera_square[s]));
      // OpenCV reports the RMS per coordinate (norm / sqrt(2N)); fovea the RMS corner distance: sqrt(2) apart.
      CHECK(ours->error_px[s] == Approx(std::sqrt(2.0) * errors.at<double>(s)).margin(1e-6).epsilon(1e-4));
    }
    ++compared;
  }
  INFO("worst relative translation difference " << worst_t << ", rotation " << worst_r << " rad");
  CHECK(compared == 300);
  CHECK(worst_t < 1e-6);
  CHECK(worst_r < 1e-6);
}

TEST_CASE("A frontal distant tag is ambiguous and an oblique near one is not", "[algo][tags]") {
  const auto k = camera(false);
  std::mt19937 rng(8);
  std::normal_distribution<double> noise(0, 0.3);
  auto ambiguity = [&](const Pose3d& T) {
    auto corners = test::projectTag(k, T, kSize);
    for (auto& c : corners) c += Vec2<double>(noise(rng), noise(rng));
    return tags::solveIppeSquare(k, corners, kSize)->ambiguity();
  };
  Eigen::Matrix3d facing;
  facing.col(0) = -Vec3<double>::UnitZ();
  facing.col(1) = Vec3<double>::UnitX();
  facing.col(2) = -Vec3<double>::UnitY();
  int frontal_flagged = 0, oblique_flagged = 0;
  for (int i = 0; i < 50; ++i) {
    frontal_flagged += ambiguity(Pose3d(facing, Vec3<double>(0.1, 0.05, 4.0))) > 0.2 ? 1 : 0;
    oblique_flagged += ambiguity(Pose3d(facing * geo::rotationFromRpy(0.0, 0.0, 0.9), Vec3<double>(0.1, 0.0, 1.0))) > 0.2 ? 1 : 0;
  }
  CHECK(frontal_flagged >= 45);
  CHECK(oblique_flagged == 0);
}

TEST_CASE("IPPE-square agrees with libapriltag's orthogonal iteration on a rendered tag", "[algo][tags]") {
  // Ideal pinhole 640x480 (libapriltag's estimator has no distortion).
  geo::CameraIntrinsics k;
  k.width_px = 640;
  k.height_px = 480;
  k.fx = k.fy = 600;
  k.cx = 319.5;
  k.cy = 239.5;
  Eigen::Matrix3d facing;
  facing.col(0) = -Vec3<double>::UnitZ();
  facing.col(1) = Vec3<double>::UnitX();
  facing.col(2) = -Vec3<double>::UnitY();
  const Pose3d truth(facing * geo::rotationFromRpy(0.1, 0.35, -0.5), Vec3<double>(0.12, -0.05, 0.9));
  const test::TagImages images;
  cv::Mat canvas(480, 640, CV_8UC1, cv::Scalar(160));
  test::drawTag(canvas, images.image(7), images.borderOffset(), test::projectTag(k, truth, kSize));
  auto detector = tags::TagDetector::create({.decimate = 1.0F});
  REQUIRE(detector.has_value());
  zarray_t* raw = detector->detectRaw(GrayView(canvas.ptr<std::uint8_t>(), 640, 480));
  REQUIRE(zarray_size(raw) == 1);
  apriltag_detection_t* det = nullptr;
  zarray_get(raw, 0, &det);
  // libapriltag's estimator in its own pixel convention: principal point + 0.5.
  apriltag_detection_info_t info{det, kSize, k.fx, k.fy, k.cx + 0.5, k.cy + 0.5};
  apriltag_pose_t ap{};
  estimate_tag_pose(&info, &ap);
  // libapriltag's tag frame: x right, y down, z into the tag = the square frame with y and z flipped.
  Eigen::Matrix3d R_ap;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R_ap(r, c) = MATD_EL(ap.R, r, c);
  const Vec3<double> t_ap(MATD_EL(ap.t, 0, 0), MATD_EL(ap.t, 1, 0), MATD_EL(ap.t, 2, 0));
  std::free(ap.R);  // matd_destroy is not exported by Debian's libapriltag 3.3; a matd_t is one block
  std::free(ap.t);
  FixedVector<tags::TagDetection> table(2);
  tags::DetectionCounts counts;
  detector->collect(raw, 640, 480, nullptr, table, counts);
  tags::TagDetector::release(raw);
  REQUIRE(table.size() == 1);
  auto ours = tags::solveIppeSquare(k, table[0].corners_px, kSize);
  REQUIRE(ours.has_value());
  const Pose3d apriltag_square(R_ap * Eigen::Vector3d(1, -1, -1).asDiagonal(), t_ap);
  INFO("ours t " << ours->T_camera_square[0].t.transpose() << ", libapriltag t " << t_ap.transpose()
                 << ", truth " << truth.t.transpose());
  CHECK((ours->T_camera_square[0].t - t_ap).norm() < 0.005);
  CHECK(geo::rotationDistanceRad(ours->T_camera_square[0], apriltag_square) < 0.02);
  CHECK((ours->T_camera_tag(0).t - truth.t).norm() < 0.01);
  CHECK(geo::rotationDistanceRad(ours->T_camera_tag(0), truth) < 0.03);
}

TEST_CASE("IPPE-square does not allocate", "[algo][tags][nomalloc]") {
  const auto k = camera(true);
  std::mt19937 rng(1);
  const auto corners = test::projectTag(k, randomTagPose(rng), kSize);
  test::AllocGuard guard;
  double sum = 0;
  for (int i = 0; i < 1000; ++i) sum += tags::solveIppeSquare(k, corners, kSize)->error_px[0];
  CHECK(guard.counts().allocations == 0);
  CHECK(sum < 1e-3);
}
