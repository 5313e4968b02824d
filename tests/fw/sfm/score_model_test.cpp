// Tests for `fovea sfm-score`'s per-image errors (scoreModel, firmware/src/sfm/offline_sfm.cpp): a model that is
// the truth under a similarity, with every camera turned by the same small rotation in its own axes (what half
// a pixel of principal point does), reports that rotation as each image's error and as the shared bias.
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <string>

#include "sfm/offline_sfm.hpp"

namespace {

constexpr double kDeg = std::numbers::pi / 180;

// A ring of cameras looking at its centre, as the truth (T_camera_world).
std::vector<fovea::hal::TruthCamera> ringTruth(int n) {
  std::vector<fovea::hal::TruthCamera> truth;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * std::numbers::pi * i / n;
    const Eigen::Vector3d centre(2 * std::cos(a), 2 * std::sin(a), 0.3 * std::sin(3 * a));
    // Camera z towards the ring's centre, y in the plane of z and the world's z, x = y cross z.
    const Eigen::Vector3d z = -centre.normalized(), y = -Eigen::Vector3d::UnitZ().cross(z).cross(z).normalized();
    Eigen::Matrix3d R_world_camera;
    R_world_camera << y.cross(z), y, z;
    fovea::hal::TruthCamera c;
    c.name = "img" + std::to_string(i) + ".png";
    c.T_camera_world = fovea::geo::Pose3d(R_world_camera, centre).inverse();
    truth.push_back(c);
  }
  return truth;
}

}  // namespace

TEST_CASE("sfm-score reports each image's errors and the rotation bias the cameras share", "[fw][sfm]") {
  const auto truth = ringTruth(12);
  // The model: the truth in another frame (scale 0.5, rotated, moved), every camera turned by `bias` in its
  // own axes, and image 5 missing.
  const Eigen::Vector3d bias(0.02 * kDeg, 0.1 * kDeg, -0.01 * kDeg);
  const Eigen::Matrix3d E = fovea::geo::Pose3d::fromRotationVector(bias, Eigen::Vector3d::Zero()).R;
  const fovea::geo::Pose3d T_model_world =
      fovea::geo::Pose3d::fromRotationVector(Eigen::Vector3d(0.3, -0.2, 1.1), Eigen::Vector3d(1, 2, 3));
  constexpr double kScale = 0.5;
  fovea::hal::SfmModel model;
  model.cameras.push_back({1, "PINHOLE", 640, 480, {500, 500, 319.5, 239.5}});
  for (std::size_t i = 0; i < truth.size(); ++i) {
    if (i == 5) continue;
    const fovea::geo::Pose3d T_world_camera = truth[i].T_camera_world.inverse();
    fovea::hal::SfmImage im;
    im.id = static_cast<std::uint32_t>(i + 1);
    im.name = truth[i].name;
    const Eigen::Matrix3d R_model_camera = T_model_world.R * T_world_camera.R * E;
    const Eigen::Vector3d c_model = kScale * (T_model_world.R * T_world_camera.t) + T_model_world.t;
    im.T_camera_world = fovea::geo::Pose3d(R_model_camera, c_model).inverse();
    model.images.push_back(im);
  }
  const auto score = fovea::fw::sfm::scoreModel(model, truth, {});
  REQUIRE(score.has_value());
  REQUIRE(score->trajectory.correct == 11);
  REQUIRE(score->per_image.size() == 12);
  double mean_rad = 0;
  for (std::size_t i = 0; i < 12; ++i) {
    const auto& e = score->per_image[i];
    CHECK(e.name == truth[i].name);
    CHECK(e.registered == (i != 5));
    CHECK(e.correct == (i != 5));
    if (i == 5) {
      CHECK(e.rotation_error_rad == 0);
      continue;
    }
    CHECK(e.centre_error_m < 1e-9);
    CHECK((e.rotation_error_camera_rad - bias).norm() < 1e-9);
    CHECK(std::abs(e.rotation_error_rad - bias.norm()) < 1e-9);
    mean_rad += e.rotation_error_rad / 11;
  }
  CHECK((score->rotation_bias_camera_rad - bias).norm() < 1e-9);
  // The per-image errors are the ones the mean rotation error is made of.
  CHECK(std::abs(mean_rad - score->trajectory.rotation_mean_rad) < 1e-12);
}
