// Tests for the tags pipeline's hand-off to the daemon: snapshot()/snapshotJson() (the logger's copy of a frame's
// result) and fillPublished() (the NT4 publisher's record), on rendered tags at known poses.
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "algo/tags/tag_render.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "pipelines/tag_pipeline.hpp"
#include "support/alloc_counter.hpp"

using namespace fovea;

namespace {

constexpr double kTagSizeM = 0.1651;
constexpr double kDeg = 3.14159265358979323846 / 180.0;

/// A tag facing the camera squarely at `t_cv` (OpenCV camera frame): tag +X toward the camera, +Y to the
/// camera's right, +Z up.
geo::Pose3d frontalTag(const geo::Vec3<double>& t_cv) {
  geo::Mat3<double> R;
  R << 0, 1, 0,  //
      0, 0, -1,  //
      -1, 0, 0;
  return geo::Pose3d(R, t_cv);
}

struct Scene {
  geo::CameraIntrinsics k = geo::intrinsicsFromHfov(1280, 720, 70.0 * kDeg);
  geo::FieldLayout layout;
  geo::Pose3d T_robot_camera;
  geo::Pose3d T_field_camera;  // truth, OpenCV camera frame
  test::TagImages images;

  Scene() {
    auto l = hal::builtinFieldLayout("2024-crescendo");
    REQUIRE(l.has_value());
    layout = *l;
    const geo::FieldTag* tag7 = layout.find(7);
    REQUIRE(tag7 != nullptr);
    // The camera at tag 7's height, so the robot stands on the floor; 3 m in front of it, looking at it.
    T_robot_camera = geo::T_robot_cameraFromMount(0.2, 0.0, tag7->T_field_tag.t.z(), 0.0, 0.0, 0.0);
    T_field_camera = tag7->T_field_tag * frontalTag({0, 0, 3.0}).inverse();
  }

  /// Moves the camera to `p_field` (same height) looking level at `target_field`.
  void lookAt(const geo::Vec3<double>& p_field, const geo::Vec3<double>& target_field) {
    T_field_camera = test::lookingAt(p_field, target_field);
  }

  /// An oblique view of tags 7 and 8 from 2.5 m, 35 deg off their normal.
  void obliqueSpeaker() {
    const geo::Vec3<double> mid = 0.5 * (layout.find(7)->T_field_tag.t + layout.find(8)->T_field_tag.t);
    lookAt(mid + geo::Vec3<double>(2.5 * std::cos(35 * kDeg), 2.5 * std::sin(35 * kDeg), 0), mid);
  }

  [[nodiscard]] geo::Pose3d T_field_robot() const { return T_field_camera * T_robot_camera.inverse(); }
  [[nodiscard]] geo::Pose3d T_camera_tag(int id) const {
    return T_field_camera.inverse() * layout.find(id)->T_field_tag;
  }

  /// Renders tags at the given camera-frame poses on a mid-gray frame.
  [[nodiscard]] cv::Mat render(const std::vector<std::pair<int, geo::Pose3d>>& tags) const {
    cv::Mat gray(k.height_px, k.width_px, CV_8UC1, cv::Scalar(100));
    for (const auto& [id, T] : tags) {
      test::drawTag(gray, images.image(id), images.borderOffset(), test::projectTag(k, T, kTagSizeM));
    }
    return gray;
  }

  [[nodiscard]] std::unique_ptr<fw::FramePipeline> pipeline() const {
    fw::PipelineSetup setup;
    setup.camera_name = "front";
    setup.intrinsics = k;
    setup.T_robot_camera = T_robot_camera;
    setup.layout = &layout;
    auto p = fw::makeTagPipeline(setup);
    REQUIRE(p.has_value());
    return std::move(*p);
  }
};

hal::Frame frameOf(const cv::Mat& gray, std::int64_t capture_us) {
  hal::Frame frame;
  frame.planes = grayPlanes(GrayView(gray.ptr<std::uint8_t>(), gray.cols, gray.rows, static_cast<std::ptrdiff_t>(gray.step)));
  frame.info.capture_us = capture_us;
  return frame;
}

geo::Pose3d poseOf(const fw::nt4::Transform3& T) {
  return geo::Pose3d::fromQuaternion(T.qw, T.qx, T.qy, T.qz, geo::Vec3<double>(T.x_m, T.y_m, T.z_m));
}

std::vector<std::max_align_t> takeSnapshot(const fw::FramePipeline& p) {
  std::vector<std::max_align_t> buffer((p.snapshotBytes() + sizeof(std::max_align_t) - 1) / sizeof(std::max_align_t));
  p.snapshot(buffer.data());
  return buffer;
}

}  // namespace

TEST_CASE("fillPublished: a tag straight ahead has tx and ty near 0 and its pose in WPILib camera axes", "[fw][tags]") {
  const Scene scene;
  auto p = scene.pipeline();
  const cv::Mat gray = scene.render({{7, frontalTag({0, 0, 3.0})}});
  REQUIRE(p->process(frameOf(gray, 1'000'000)).has_value());
  fw::nt4::CameraSnapshot out;
  p->fillPublished(out);
  REQUIRE(out.tag_count == 1);
  const auto& t = out.tags[0];
  CHECK(t.id == 7);
  CHECK(std::abs(t.tx_deg) < 0.05);
  CHECK(std::abs(t.ty_deg) < 0.05);
  // WPILib camera axes: X forward, Y left, Z up; the tag's +X (out of its face) points back at the camera
  // (within the few degrees a frontal lone tag's rotation is known to).
  CHECK(t.T_camera_tag_best.x_m == Approx(3.0).margin(0.03));
  CHECK(std::abs(t.T_camera_tag_best.y_m) < 0.01);
  CHECK(std::abs(t.T_camera_tag_best.z_m) < 0.01);
  const geo::Pose3d T_best = poseOf(t.T_camera_tag_best);
  CHECK(T_best.R.col(0).dot(geo::Vec3<double>(-1, 0, 0)) > std::cos(8 * kDeg));
  CHECK(T_best.R.col(2).dot(geo::Vec3<double>(0, 0, 1)) > std::cos(8 * kDeg));
  CHECK(t.distance_camera_m == Approx(3.0).margin(0.03));
  // Robot origin 0.2 m behind the camera, tag-height below it.
  CHECK(t.distance_robot_m == Approx(std::hypot(3.2, scene.T_robot_camera.t.z())).margin(0.04));
  const double side_px = scene.k.fx * kTagSizeM / 3.0;
  CHECK(t.area_percent == Approx(100.0 * side_px * side_px / (1280.0 * 720.0)).epsilon(0.03));
  CHECK(std::abs(t.skew_deg) < 0.5);
  // A frontal lone tag is ambiguous (the two IPPE flips fit almost equally well).
  CHECK(t.ambiguity > 0.2);
  nlohmann::json j;
  p->resultJson(j);
  for (std::size_t c = 0; c < 4; ++c) {
    CHECK(t.corners_px[c][0] == j["detections"][0]["corners_px"][c][0].get<double>());
    CHECK(t.corners_px[c][1] == j["detections"][0]["corners_px"][c][1].get<double>());
  }
  CHECK(out.has_pose);
  CHECK_FALSE(out.has_multitag);
  CHECK_FALSE(t.used_in_pose);  // marks multi-tag members only
}

TEST_CASE("fillPublished: tx is positive right, ty positive up, in degrees of the ray", "[fw][tags]") {
  const Scene scene;
  auto p = scene.pipeline();
  const geo::Vec3<double> t_cv(0.6, -0.4, 3.0);  // right of and above the optical axis (OpenCV y is down)
  const cv::Mat gray = scene.render({{7, frontalTag(t_cv)}});
  REQUIRE(p->process(frameOf(gray, 1'000'000)).has_value());
  fw::nt4::CameraSnapshot out;
  p->fillPublished(out);
  REQUIRE(out.tag_count == 1);
  const auto& t = out.tags[0];
  CHECK(t.tx_deg == Approx(std::atan2(0.6, 3.0) / kDeg).margin(0.05));
  CHECK(t.ty_deg == Approx(std::atan2(0.4, std::hypot(3.0, 0.6)) / kDeg).margin(0.05));
  CHECK(t.T_camera_tag_best.y_m == Approx(-0.6).margin(0.02));  // right is -Y in WPILib axes
  CHECK(t.T_camera_tag_best.z_m == Approx(0.4).margin(0.02));   // up is +Z
}

TEST_CASE("fillPublished: the multi-tag pose round-trips in the field frame and WPILib camera axes", "[fw][tags]") {
  Scene scene;
  scene.obliqueSpeaker();
  auto p = scene.pipeline();
  const cv::Mat gray = scene.render({{7, scene.T_camera_tag(7)}, {8, scene.T_camera_tag(8)}});
  REQUIRE(p->process(frameOf(gray, 1'000'000)).has_value());
  fw::nt4::CameraSnapshot out;
  p->fillPublished(out);
  REQUIRE(out.tag_count == 2);
  REQUIRE(out.has_pose);
  REQUIRE(out.has_multitag);
  for (std::size_t i = 0; i < 2; ++i) CHECK(out.tags[i].used_in_pose);
  const geo::Pose3d T_field_robot = poseOf(out.T_field_robot);
  const geo::Pose3d truth = scene.T_field_robot();
  CHECK((T_field_robot.t - truth.t).norm() < 0.03);
  CHECK(geo::rotationDistanceRad(T_field_robot, truth) < 0.5 * kDeg);
  // T_field_camera in WPILib camera axes: its X axis is the optical axis (OpenCV z), Z is up (OpenCV -y).
  const geo::Pose3d T_field_cameraWpi = poseOf(out.T_field_camera);
  CHECK((T_field_cameraWpi.t - scene.T_field_camera.t).norm() < 0.03);
  CHECK(T_field_cameraWpi.R.col(0).dot(scene.T_field_camera.R.col(2)) > std::cos(0.5 * kDeg));
  CHECK(T_field_cameraWpi.R.col(2).dot(-scene.T_field_camera.R.col(1)) > std::cos(0.5 * kDeg));
  CHECK(out.multitag_reprojection_px > 0);
  CHECK(out.multitag_reprojection_px < 1.0);
  // Tag 8 (field y 4.98 m, tag 7 at 5.55 m) is to the camera's left: the camera looks toward the blue wall,
  // field +Y on its right.
  const auto& tag8 = out.tags[0].id == 8 ? out.tags[0] : out.tags[1];
  REQUIRE(tag8.id == 8);
  const geo::Vec3<double> p8 = scene.T_camera_tag(8).t;
  CHECK(tag8.tx_deg == Approx(std::atan2(p8.x(), p8.z()) / kDeg).margin(0.05));
  CHECK(tag8.tx_deg < -2);
  // The same numbers as the result JSON.
  nlohmann::json j;
  p->resultJson(j);
  const auto& f = j["field_pose"];
  CHECK(out.T_field_robot.x_m == f["T_field_robot"]["t"][0].get<double>());
  CHECK(out.T_field_robot.qw == f["T_field_robot"]["q"][0].get<double>());
  CHECK(out.std_devs[0] == f["std_devs"]["x_m"].get<double>());
  CHECK(out.std_devs[5] == f["std_devs"]["yaw_rad"].get<double>());
  CHECK(out.multitag_reprojection_px == f["rms_px"].get<double>());
}

TEST_CASE("snapshotJson of a frame's snapshot equals that frame's resultJson, also after later frames", "[fw][tags]") {
  Scene scene;
  scene.obliqueSpeaker();
  auto p = scene.pipeline();
  const std::size_t bytes = p->snapshotBytes();
  CHECK(bytes > 0);
  CHECK(bytes == 7304);  // 32 detections, 2 aim targets (docs/TAGS.md)
  const cv::Mat two = scene.render({{7, scene.T_camera_tag(7)}, {8, scene.T_camera_tag(8)}});
  const cv::Mat one = scene.render({{7, frontalTag({0.3, 0.1, 2.0})}});
  const cv::Mat none = scene.render({});

  REQUIRE(p->process(frameOf(two, 1'000'000)).has_value());
  nlohmann::json json_two;
  p->resultJson(json_two);
  REQUIRE(json_two["field_pose"].is_object());
  CHECK(json_two["detections"].size() == 2);
  CHECK(json_two["aim"].size() == 2);
  const auto snap_two = takeSnapshot(*p);

  REQUIRE(p->process(frameOf(one, 1'033'000)).has_value());
  nlohmann::json json_one;
  p->resultJson(json_one);
  CHECK(json_one["field_pose"]["T_field_robot_alt"].is_object());  // a lone tag: both solutions
  const auto snap_one = takeSnapshot(*p);

  REQUIRE(p->process(frameOf(none, 1'066'000)).has_value());
  nlohmann::json json_none;
  p->resultJson(json_none);
  CHECK(json_none["field_pose"].is_null());
  const auto snap_none = takeSnapshot(*p);

  CHECK(p->snapshotBytes() == bytes);
  nlohmann::json back;
  p->snapshotJson(snap_two.data(), back);
  CHECK(back == json_two);
  p->snapshotJson(snap_one.data(), back);
  CHECK(back == json_one);
  p->snapshotJson(snap_none.data(), back);
  CHECK(back == json_none);
  CHECK(back.dump() == json_none.dump());
}

TEST_CASE("snapshot() and fillPublished() allocate nothing over 1000 frames", "[fw][tags][nomalloc]") {
  const Scene scene;
  auto p = scene.pipeline();
  const cv::Mat two = scene.render({{7, scene.T_camera_tag(7)}, {8, scene.T_camera_tag(8)}});
  REQUIRE(p->process(frameOf(two, 1'000'000)).has_value());
  std::vector<std::max_align_t> slot((p->snapshotBytes() + sizeof(std::max_align_t) - 1) / sizeof(std::max_align_t));
  fw::nt4::CameraSnapshot record;
  std::uint64_t allocations = 0;
  int tags = 0;
  {
    test::AllocGuard guard;
    for (int i = 0; i < 1000; ++i) {
      p->snapshot(slot.data());
      p->fillPublished(record);
      tags += record.tag_count;
    }
    allocations = guard.counts().allocations;
  }
  CHECK(tags == 2000);
  CHECK(allocations == 0);
}
