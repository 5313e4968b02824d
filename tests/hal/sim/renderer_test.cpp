// Tests of the simulator's renderer and truth: corners against an independent projection, libapriltag decoding
// of rendered tags, determinism, note truth and occlusion.
#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag36h11.h>

#include <Eigen/Core>
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/hal/sim/renderer.hpp"
#include "fovea/hal/sim/scene.hpp"

using namespace fovea;
using namespace fovea::hal::sim;
using fovea::hal::FrameTruth;
using fovea::hal::TruthNote;
using fovea::hal::TruthTag;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// One tag 1 m ahead of a camera 0.5 m up, facing it (the tag's +X points back at the camera).
geo::FieldLayout oneTagLayout(const std::string& family, int id, double yaw_offset_deg = 0) {
  geo::FieldLayout layout;
  layout.name = "test";
  layout.length_m = 8;
  layout.width_m = 8;
  layout.family = family;
  layout.tag_size_m = 0.1651;
  const double yaw = (180 + yaw_offset_deg) * kDeg;
  layout.tags.push_back({id, geo::Pose3d(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
                                         Eigen::Vector3d(3.0, 4.0, 0.55))});
  return layout;
}

geo::CameraIntrinsics smallCamera(bool distorted) {
  geo::CameraIntrinsics k = geo::intrinsicsFromHfov(240, 180, 60 * kDeg);
  if (distorted) {
    k.model = geo::DistortionModel::kRadTan5;
    k.dist[0] = -0.12;
    k.dist[1] = 0.03;
    k.dist[2] = 0.001;
    k.dist[3] = -0.0005;
  }
  return k;
}

const geo::Pose3d kRobot(Eigen::Matrix3d::Identity(), Eigen::Vector3d(2.0, 4.0, 0));
const geo::Pose3d kMount = geo::T_robot_cameraFromMount(0.0, 0.0, 0.5, 0.0, 0.0, 0.0);

struct Rig {
  std::shared_ptr<const Scene> scene;
  std::unique_ptr<Renderer> renderer;
  geo::FieldLayout layout;
};

Rig makeRig(const geo::FieldLayout& layout, bool distorted, std::vector<SceneNote> notes = {},
            RenderOptions options = {}) {
  SceneOptions so;
  so.notes = std::move(notes);
  so.distractors = false;
  auto scene = buildCrescendoScene(layout, so);
  REQUIRE(scene.has_value());
  Rig rig;
  rig.layout = layout;
  rig.scene = std::make_shared<const Scene>(std::move(*scene));
  auto renderer = Renderer::create(smallCamera(distorted), rig.scene, options);
  REQUIRE(renderer.has_value());
  rig.renderer = std::move(*renderer);
  return rig;
}

std::vector<Bgr8> renderFrame(const Rig& rig, const FrameRequest& request) {
  const auto& k = rig.renderer->intrinsics();
  std::vector<Bgr8> pixels(static_cast<std::size_t>(k.width_px * k.height_px));
  RenderBuffers buffers;
  REQUIRE(rig.renderer->render(request, buffers, MutableBgrView(pixels.data(), k.width_px, k.height_px)).has_value());
  return pixels;
}

FrameRequest still(const geo::Pose3d& T_field_camera, std::uint64_t seed = 1) {
  FrameRequest r;
  r.T_field_camera = r.T_field_camera_open = r.T_field_camera_close = T_field_camera;
  r.noise_seed = seed;
  return r;
}

}  // namespace

TEST_CASE("Truth tag corners match cv::projectPoints of the layout within 0.01 px", "[hal][sim]") {
  for (const bool distorted : {false, true}) {
    for (const double yaw : {0.0, 25.0, -40.0}) {
      const Rig rig = makeRig(oneTagLayout("36h11", 3, yaw), distorted);
      const geo::Pose3d robot(Eigen::AngleAxisd(8 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix(), kRobot.t);
      const FrameTruth truth = rig.renderer->truth(robot, kMount, rig.layout);
      REQUIRE(truth.tags.size() == 1);
      const TruthTag& tag = truth.tags[0];
      CHECK(tag.id == 3);
      CHECK(tag.in_image);
      CHECK(tag.occluded_fraction == 0);
      // Independent reference: OpenCV's projectPoints of the tag's corners in the field, through T_camera_field.
      const geo::Pose3d T_camera_field = (robot * kMount).inverse();
      const auto corners = tagCornersInTag(rig.layout.tag_size_m);
      std::vector<cv::Point3d> object;
      for (const auto& c : corners) {
        const Eigen::Vector3d p = rig.layout.tags[0].T_field_tag * c;
        object.emplace_back(p.x(), p.y(), p.z());
      }
      cv::Mat R, rvec, tvec;
      cv::eigen2cv(T_camera_field.R, R);
      cv::Rodrigues(R, rvec);
      tvec = (cv::Mat_<double>(3, 1) << T_camera_field.t.x(), T_camera_field.t.y(), T_camera_field.t.z());
      const auto& k = rig.renderer->intrinsics();
      const cv::Mat K = (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
      const cv::Mat D = (cv::Mat_<double>(1, 5) << k.dist[0], k.dist[1], k.dist[2], k.dist[3], k.dist[4]);
      std::vector<cv::Point2d> image;
      cv::projectPoints(object, rvec, tvec, K, D, image);
      for (int i = 0; i < 4; ++i) {
        CHECK(std::abs(tag.corners_px[static_cast<std::size_t>(i)].x() - image[static_cast<std::size_t>(i)].x) < 0.01);
        CHECK(std::abs(tag.corners_px[static_cast<std::size_t>(i)].y() - image[static_cast<std::size_t>(i)].y) < 0.01);
      }
      // libapriltag's order seen facing an upright tag: bottom-left, bottom-right, top-right, top-left.
      CHECK(tag.corners_px[0].x() < tag.corners_px[1].x());
      CHECK(tag.corners_px[0].y() > tag.corners_px[3].y());
      CHECK(tag.corners_px[2].x() > tag.corners_px[3].x());
    }
  }
}

TEST_CASE("A rendered tag is decoded by libapriltag with the right id and corners", "[hal][sim]") {
  struct Case {
    const char* family;
    int id;
  };
  for (const Case c : {Case{"36h11", 7}, Case{"36h11", 13}, Case{"16h5", 4}}) {
    CAPTURE(c.family, c.id);
    const Rig rig = makeRig(oneTagLayout(c.family, c.id, 20), true);
    const FrameTruth truth = rig.renderer->truth(kRobot, kMount, rig.layout);
    REQUIRE(truth.tags.size() == 1);
    const auto pixels = renderFrame(rig, still(truth.T_field_camera));
    const auto& k = rig.renderer->intrinsics();
    cv::Mat bgr(k.height_px, k.width_px, CV_8UC3, const_cast<Bgr8*>(pixels.data()));
    cv::Mat gray;
    cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
    const bool is36 = std::string(c.family) == "36h11";
    apriltag_family_t* family = is36 ? tag36h11_create() : tag16h5_create();
    apriltag_detector_t* detector = apriltag_detector_create();
    apriltag_detector_add_family_bits(detector, family, 1);
    detector->quad_decimate = 1;
    detector->nthreads = 1;
    detector->refine_edges = true;
    image_u8_t image{gray.cols, gray.rows, static_cast<int32_t>(gray.step), gray.data};
    zarray_t* detections = apriltag_detector_detect(detector, &image);
    int found = 0;
    double worst_px = 0;
    for (int i = 0; i < zarray_size(detections); ++i) {
      apriltag_detection_t* det = nullptr;
      zarray_get(detections, i, &det);
      if (det->id != c.id || det->hamming != 0) continue;
      ++found;
      for (int j = 0; j < 4; ++j) {
        // libapriltag's corners sit about +0.5 px off OpenCV's pixel-centre convention.
        const double dx = det->p[j][0] - 0.5 - truth.tags[0].corners_px[static_cast<std::size_t>(j)].x();
        const double dy = det->p[j][1] - 0.5 - truth.tags[0].corners_px[static_cast<std::size_t>(j)].y();
        worst_px = std::max(worst_px, std::hypot(dx, dy));
      }
    }
    CHECK(zarray_size(detections) == 1);
    apriltag_detections_destroy(detections);
    apriltag_detector_destroy(detector);
    if (is36) {
      tag36h11_destroy(family);
    } else {
      tag16h5_destroy(family);
    }
    CHECK(found == 1);
    // Same corner order, and the rendered edges where the truth says (distortion bends the edges a little).
    CHECK(worst_px < 0.6);
  }
}

TEST_CASE("Rendering is deterministic for a seed and differs across seeds", "[hal][sim]") {
  const Rig rig = makeRig(oneTagLayout("36h11", 1), true, {{0, 3.0, 4.3}});
  const FrameTruth truth = rig.renderer->truth(kRobot, kMount, rig.layout);
  FrameRequest request = still(truth.T_field_camera, 42);
  // Motion during the exposure: blur on.
  request.T_field_camera_open = geo::Pose3d(truth.T_field_camera.R, truth.T_field_camera.t + Eigen::Vector3d(0, -0.01, 0));
  request.T_field_camera_close = geo::Pose3d(truth.T_field_camera.R, truth.T_field_camera.t + Eigen::Vector3d(0, 0.01, 0));
  const auto a = renderFrame(rig, request);
  const auto b = renderFrame(rig, request);
  REQUIRE(a.size() == b.size());
  CHECK(std::equal(a.begin(), a.end(), b.begin()));
  request.noise_seed = 43;
  const auto c = renderFrame(rig, request);
  CHECK_FALSE(std::equal(a.begin(), a.end(), c.begin()));
}

TEST_CASE("Note truth: robot-frame position, bearing and an ellipse around the rendered orange", "[hal][sim]") {
  // A note 1.2 m ahead and 0.45 m to the right of the robot (clear of the tag's post at x 3.0..3.25, y 3.8..4.2).
  const Rig rig = makeRig(oneTagLayout("36h11", 1), false, {{5, 3.2, 3.55}});
  const geo::Pose3d mount = geo::T_robot_cameraFromMount(0.0, 0.0, 0.5, 0.0, 20 * kDeg, 0.0);
  const FrameTruth truth = rig.renderer->truth(kRobot, mount, rig.layout);
  REQUIRE(truth.notes.size() == 1);
  const TruthNote& note = truth.notes[0];
  CHECK(note.id == 5);
  CHECK(note.x_m == Approx(1.2).margin(1e-9));
  CHECK(note.y_m == Approx(-0.45).margin(1e-9));
  CHECK(note.distance_m == Approx(std::hypot(1.2, 0.45)));
  CHECK(note.bearing_rad == Approx(std::atan2(-0.45, 1.2)));
  CHECK(note.in_image);
  CHECK(note.occluded_fraction == 0);
  CHECK(note.ellipse_outer.major_px > note.ellipse_center.major_px);
  CHECK(note.ellipse_outer.major_px > note.ellipse_outer.minor_px);
  // The rendered image is orange at the ring (between the centre ring and the outer circle, near the major
  // axis' end) and not at the hole's centre.
  RenderOptions options;
  options.noise = false;
  const Rig noiseless = makeRig(oneTagLayout("36h11", 1), false, {{5, 3.2, 3.55}}, options);
  const auto pixels = renderFrame(noiseless, still(truth.T_field_camera));
  const auto& k = noiseless.renderer->intrinsics();
  auto at = [&](double x, double y) { return pixels[static_cast<std::size_t>(std::lround(y) * k.width_px + std::lround(x))]; };
  const double a = 0.5 * 0.5 * (note.ellipse_outer.major_px + note.ellipse_center.major_px);
  const Bgr8 ring = at(note.ellipse_outer.center_px.x() + a * std::cos(note.ellipse_outer.angle_rad),
                       note.ellipse_outer.center_px.y() + a * std::sin(note.ellipse_outer.angle_rad));
  CHECK(ring.r > 150);
  CHECK(ring.r > 2 * ring.b);
  const Bgr8 hole = at(note.ellipse_outer.center_px.x(), note.ellipse_outer.center_px.y());
  CHECK(hole.r < 2 * hole.b);
}

TEST_CASE("Truth marks a tag hidden behind a box as occluded", "[hal][sim]") {
  const geo::FieldLayout layout = oneTagLayout("36h11", 2);
  SceneOptions so;
  so.distractors = false;
  auto scene = buildCrescendoScene(layout, so);
  REQUIRE(scene.has_value());
  SceneBox wall;
  wall.T_field_box = geo::Pose3d(Eigen::Matrix3d::Identity(), Eigen::Vector3d(2.5, 4.0, 0.5));
  // A narrow post halfway to the tag: it hides the tag's centre (+-4 cm at the tag) but none of its corners.
  wall.half_extents_m = Eigen::Vector3d(0.02, 0.02, 0.5);
  scene->boxes.push_back(wall);
  auto renderer = Renderer::create(smallCamera(false), std::make_shared<const Scene>(std::move(*scene)), {});
  REQUIRE(renderer.has_value());
  const FrameTruth truth = (*renderer)->truth(kRobot, kMount, layout);
  REQUIRE(truth.tags.size() == 1);
  CHECK(truth.tags[0].occluded_fraction > 0);
  CHECK(truth.tags[0].occluded_fraction < 1);
}

TEST_CASE("Scene and renderer refuse bad configurations with a message", "[hal][sim]") {
  geo::FieldLayout layout = oneTagLayout("41h12", 1);
  auto scene = buildCrescendoScene(layout, {});
  REQUIRE_FALSE(scene.has_value());
  CHECK(scene.error().code == Errc::kUnsupported);
  layout = oneTagLayout("16h5", 40);  // tag16h5 has 30 codes
  scene = buildCrescendoScene(layout, {});
  REQUIRE_FALSE(scene.has_value());
  CHECK(scene.error().code == Errc::kInvalidConfig);
  layout = oneTagLayout("36h11", 1);
  layout.tag_size_m = 0;
  CHECK_FALSE(buildCrescendoScene(layout, {}).has_value());
  auto good = buildCrescendoScene(oneTagLayout("36h11", 1), {});
  REQUIRE(good.has_value());
  geo::CameraIntrinsics k = smallCamera(false);
  k.fx = 0;
  CHECK_FALSE(Renderer::create(k, std::make_shared<const Scene>(*good), {}).has_value());
  RenderOptions bad;
  bad.tag_supersample = 0;
  CHECK_FALSE(Renderer::create(smallCamera(false), std::make_shared<const Scene>(*good), bad).has_value());
}
