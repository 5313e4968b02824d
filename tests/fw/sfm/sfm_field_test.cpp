// The sfm pipeline's map -> field fit, driven as the daemon and replay drive it: before each frame the newest
// robot pose (here: the truth of the previous frame, as the tag pipeline would have made it, with noise and a
// wrong lone-tag flip now and then) through setRobotInputs, paired by capture time with the map pose of that
// frame. The map must turn metric and its field poses land on the truth in metres, without any alignment.
#include <unistd.h>

#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "algo/sfm/stream_scene.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/sfm_io.hpp"
#include "fovea/hal/sim/simulate.hpp"
#include "pipelines/sfm_pipeline.hpp"
#include "support/alloc_counter.hpp"
#include "support/pipeline_frames.hpp"
// firmware/src is private to fovea_fw; the loop's header is reached by path.
#include "../../../firmware/src/replay/replay_loop.hpp"

namespace fovea::fw {
namespace {

namespace fs = std::filesystem;
constexpr double kDeg = 3.14159265358979323846 / 180.0;
constexpr std::int64_t kFrameUs = 33'333;

hal::Frame grayFrame(const std::vector<std::uint8_t>& gray, int w, int h, std::int64_t index) {
  return test::grayFrame(gray, w, h, index, 1'000'000 + index * kFrameUs);
}

// The scene's world (OpenCV axes: x right, y down, z forward) placed on a field (x forward, y left, z up),
// turned 30 deg and moved: the frame the fit must find.
geo::Pose3d T_field_world() {
  Eigen::Matrix3d R_axes;
  R_axes << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(30 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R_axes;
  return geo::Pose3d(R, Eigen::Vector3d(3.0, 2.0, 0.6));
}

struct Rig {
  test::StreamScene scene;
  geo::Pose3d T_robot_camera = geo::T_robot_cameraFromMount(0.3, 0.0, 0.5, 0.0, 10 * kDeg, 0.0);
  Rig() { scene.speed_m = 0.06; }

  [[nodiscard]] geo::Pose3d T_field_camera(int i) const { return T_field_world() * scene.T_world_camera(i); }

  // What the tag pipeline would share after frame i: 2 cm / 0.5 deg noise, every 9th pose a wrong flip.
  [[nodiscard]] geo::Pose3d tagRobotPose(int i, std::mt19937& rng) const {
    std::normal_distribution<double> n(0, 1);
    geo::Pose3d c = T_field_camera(i);
    if (i % 9 == 4) {
      c.R = Eigen::AngleAxisd(25 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix() * c.R;
      c.t += Eigen::Vector3d(0.2, 0.7, 0.1);
    } else {
      c.R = geo::Pose3d::fromRotationVector(Eigen::Vector3d(n(rng), n(rng), n(rng)) * 0.5 * kDeg, {}).R * c.R;
      c.t += Eigen::Vector3d(n(rng), n(rng), n(rng)) * 0.02;
    }
    return c * T_robot_camera.inverse();
  }

  [[nodiscard]] PipelineSetup setup() const {
    PipelineSetup s;
    s.camera_name = "front";
    s.intrinsics = scene.intrinsics();
    s.T_robot_camera = T_robot_camera;
    s.options = {{"max_features", "200"}, {"grid_cols", "16"}, {"grid_rows", "12"}, {"record_frames", "100"}};
    return s;
  }
};

geo::Pose3d poseOf(const nlohmann::json& j) {
  const auto& q = j["q"];
  const auto& t = j["t"];
  return geo::Pose3d::fromQuaternion(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>(),
                                     Eigen::Vector3d(t[0].get<double>(), t[1].get<double>(), t[2].get<double>()));
}

}  // namespace

TEST_CASE("sfm pipeline turns metric in the field frame from shared tag poses", "[fw][sfm][field_fit][nomalloc]") {
  const Rig rig;
  PipelineSetup setup = rig.setup();
  // A 1.4 m drive (24 frames keep the test quick): the spread rule at 0.2 m instead of 0.4 m.
  setup.options.emplace_back("field_min_spread_m", "0.2");
  auto made = makePipeline("sfm", setup);
  REQUIRE(made);
  FramePipeline& p = **made;
  std::mt19937 rng(11);
  std::vector<std::uint8_t> gray;
  RobotInputs inputs;
  int first_metric = -1;
  double worst_m = 0, sum_sq_m = 0, worst_deg = 0, worst_robot_m = 0, worst_robot_deg = 0;
  int metric_frames = 0;
  constexpr int kFrames = 24;
  for (int i = 0; i < kFrames; ++i) {
    rig.scene.render(i, gray);
    const hal::Frame frame = grayFrame(gray, rig.scene.width_px, rig.scene.height_px, i);
    const test::AllocCounts counts = test::processCounted(p, inputs, frame);
    INFO("frame " << i);
    CHECK(counts.allocations == 0);  // any frame, the initialisation's and the field fit's included
    // The daemon's order: this frame's tag pose is shared before the next frame.
    inputs.has_pose = true;
    inputs.T_field_robot = rig.tagRobotPose(i, rng);
    inputs.pose_capture_us = frame.info.capture_us;

    nlohmann::json r;
    p.resultJson(r);
    REQUIRE(r.contains("field_fit"));
    nt4::CameraSnapshot published;  // NT4's sfm_robot_pose: only once metric
    p.fillPublished(published);
    if (r["scale"] == "metric") {
      if (first_metric < 0) first_metric = i;
      REQUIRE(r["T_field_camera"].is_object());
      const geo::Pose3d est = poseOf(r["T_field_camera"]);
      const geo::Pose3d truth = rig.T_field_camera(i);
      const double e_m = (est.t - truth.t).norm();
      worst_m = std::max(worst_m, e_m);
      sum_sq_m += e_m * e_m;
      worst_deg = std::max(worst_deg, geo::rotationAngleRad<double>(est.R.transpose() * truth.R) / kDeg);
      ++metric_frames;
      CHECK(r["field_fit"]["inliers"].get<int>() >= 8);
      CHECK(r["field_fit"]["residual_m"].get<double>() < 0.12);
      CHECK(r["T_map_camera"].is_object());  // the map pose stays, next to the field pose
      // The robot on the field through the camera's mount.
      REQUIRE(published.has_sfm_pose);
      const nt4::Transform3& P = published.T_field_robot_sfm;
      const geo::Pose3d robot = geo::Pose3d::fromQuaternion(P.qw, P.qx, P.qy, P.qz, Eigen::Vector3d(P.x_m, P.y_m, P.z_m));
      const geo::Pose3d robot_truth = rig.T_field_camera(i) * rig.T_robot_camera.inverse();
      worst_robot_m = std::max(worst_robot_m, (robot.t - robot_truth.t).norm());
      worst_robot_deg =
          std::max(worst_robot_deg, geo::rotationAngleRad<double>(robot.R.transpose() * robot_truth.R) / kDeg);
    } else {
      CHECK_FALSE(published.has_sfm_pose);
      CHECK(r["T_field_camera"].is_null());
      CHECK(first_metric < 0);  // once metric, metric (the map did not reset)
    }
  }
  const double rms_m = metric_frames > 0 ? std::sqrt(sum_sq_m / metric_frames) : 0;
  std::printf("sfm field fit: metric from frame %d, %d metric frames, camera position error RMS %.3f m, max %.3f m, "
              "rotation max %.2f deg\n",
              first_metric, metric_frames, rms_m, worst_m, worst_deg);
  REQUIRE(first_metric >= 0);
  CHECK(first_metric <= 20);
  CHECK(rms_m < 0.05);
  CHECK(worst_m < 0.10);
  CHECK(worst_deg < 2.0);
  INFO("NT4 sfm_robot_pose: worst " << worst_robot_m << " m, " << worst_robot_deg << " deg");
  CHECK(worst_robot_m < 0.12);  // the camera's error, moved 0.58 m to the robot origin by a rotation error < 2 deg
  CHECK(worst_robot_deg < 2.0);
  CHECK(sfmSummary(p).find("scale metric") != std::string::npos);

  // The export is in the field frame: the trajectory lands on the truth without alignment.
  const fs::path dir = fs::temp_directory_path() / ("fovea_sfm_field_" + std::to_string(std::random_device{}()));
  REQUIRE(writeSfmOutputs(p, dir, [](std::int64_t i) { return std::to_string(i) + ".png"; }));
  auto tum = hal::readTum(dir / "trajectory.tum");
  REQUIRE(tum);
  REQUIRE(tum->size() >= 18);  // every frame with a pose: tracking starts at frame 4
  double tum_worst_m = 0;
  for (const auto& pose : *tum) {
    tum_worst_m = std::max(tum_worst_m, (pose.T_world_camera.t - rig.T_field_camera(static_cast<int>(pose.timestamp_s)).t).norm());
  }
  CHECK(tum_worst_m < 0.10);
  fs::remove_all(dir);

  // Three textureless frames (a covered lens) while the robot drives on: lost, no pose, the map and its fit
  // kept; then the scene again: relocalised in the same map, so the field poses come back at once, metric and
  // as accurate as before, without a new fit.
  const std::vector<std::uint8_t> blank(gray.size(), 90);
  int i = kFrames;
  for (const int end = i + 3; i < end; ++i) {
    p.setRobotInputs(inputs);
    REQUIRE(p.process(grayFrame(blank, rig.scene.width_px, rig.scene.height_px, i)));
    nlohmann::json r;
    p.resultJson(r);
    CHECK(r["state"] == "lost");
    CHECK(r["T_map_camera"].is_null());
    CHECK(r["T_field_camera"].is_null());
    CHECK(r["scale"] == "metric");
    CHECK(r["map_id"] == 0);
    nt4::CameraSnapshot published;  // NT4: lost (2), the kept map's points still counted
    p.fillPublished(published);
    CHECK(published.sfm_state == 2);
    CHECK(published.sfm_map_points > 0);
  }
  double back_worst_m = 0;
  bool relocalised = false;
  for (const int end = i + 6; i < end; ++i) {
    rig.scene.render(i, gray);
    p.setRobotInputs(inputs);
    REQUIRE(p.process(grayFrame(gray, rig.scene.width_px, rig.scene.height_px, i)));
    nlohmann::json r;
    p.resultJson(r);
    INFO("frame " << i << " after the blackout");
    relocalised = relocalised || r["relocalised"].get<bool>();
    REQUIRE(r["state"] == "tracking");
    CHECK(r["map_id"] == 0);
    REQUIRE(r["scale"] == "metric");
    back_worst_m = std::max(back_worst_m, (poseOf(r["T_field_camera"]).t - rig.T_field_camera(i).t).norm());
  }
  std::printf("sfm field fit: after a 3-frame blackout, relocalised; camera position error max %.3f m\n", back_worst_m);
  CHECK(relocalised);
  CHECK(back_worst_m < 0.10);
  CHECK(sfmSummary(p).find("1 relocalised") != std::string::npos);

  // A long blackout: the 30th failed attempt (relocalise_frames) drops the map, and the new map drops the
  // fit: arbitrary again.
  int reset_at = -1;
  for (int j = 0; j < 31 && reset_at < 0; ++j, ++i) {
    p.setRobotInputs(inputs);
    REQUIRE(p.process(grayFrame(blank, rig.scene.width_px, rig.scene.height_px, i)));
    nlohmann::json r;
    p.resultJson(r);
    CHECK(r["T_map_camera"].is_null());
    CHECK(r["T_field_camera"].is_null());
    if (r["map_id"].get<int>() > 0) {
      reset_at = j;
      CHECK(r["state"] == "initialising");
      CHECK(r["scale"] == "arbitrary");
      CHECK(r["field_fit"]["pairs"] == 0);
    } else {
      CHECK(r["state"] == "lost");
      CHECK(r["scale"] == "metric");
    }
  }
  CHECK(reset_at == 29);
}

TEST_CASE("sfm pipeline stays arbitrary without shared poses or with the fit off", "[fw][sfm][field_fit]") {
  const Rig rig;
  PipelineSetup setup = rig.setup();
  const bool fit_off = GENERATE(false, true);
  if (fit_off) setup.options.emplace_back("field_fit", "false");
  auto made = makePipeline("sfm", setup);
  REQUIRE(made);
  FramePipeline& p = **made;
  std::mt19937 rng(2);
  std::vector<std::uint8_t> gray;
  RobotInputs inputs;
  for (int i = 0; i < 12; ++i) {
    rig.scene.render(i, gray);
    const hal::Frame frame = grayFrame(gray, rig.scene.width_px, rig.scene.height_px, i);
    p.setRobotInputs(inputs);
    REQUIRE(p.process(frame));
    if (fit_off) {  // poses are shared, but the fit is off
      inputs.has_pose = true;
      inputs.T_field_robot = rig.tagRobotPose(i, rng);
      inputs.pose_capture_us = frame.info.capture_us;
    }
    nlohmann::json r;
    p.resultJson(r);
    CHECK(r["scale"] == "arbitrary");
    CHECK(r["T_field_camera"].is_null());
  }
  CHECK(sfmSummary(p).find("scale arbitrary") != std::string::npos);
  setup.options.emplace_back("field_inlier_m", "-1");
  CHECK_FALSE(makePipeline("sfm", setup));
}

// End to end, hidden (~7 s in a debug build: too slow for the qemu runs): a 45-frame 640x360 recording of the
// robot strafing 4.5 m past the blue speaker 3 m from it (camera 15 deg up, tags 7 and 8 in view), replayed
// through tags and sfm as `fovea replay --pipelines tags,sfm --sfm-out` does; the tag pipeline's poses reach the
// sfm pipeline through the replay's shared pose. Measured (debug build): metric from frame 15, field camera
// positions 0.028 m RMS / 0.046 m max from the truth.
TEST_CASE("replay of a simulated strafe past the speaker: a metric map in the field frame", "[.][fw][sfm][sim]") {
  const fs::path dir = fs::temp_directory_path() / ("fovea-sfm-field-sim-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  hal::sim::SimConfig config;
  auto layout = hal::loadFieldLayout("builtin:2024-crescendo");
  REQUIRE(layout.has_value());
  config.layout = *layout;
  config.frames = 45;
  config.path_name = "strafe";
  config.path.name = "strafe";
  config.path.keys = {{0.0, 3.0, 3.0, 3.14159265358979323846}, {6.0, 3.0, 7.5, 3.14159265358979323846}};
  config.camera.name = "strafe";
  config.camera.fps = 7.5;
  config.camera.intrinsics = geo::intrinsicsFromHfov(640, 360, 70 * kDeg);
  config.camera.T_robot_camera = geo::T_robot_cameraFromMount(0.3, 0.0, 0.5, 0.0, -15 * kDeg, 0.0);
  config.camera.has_mounting = true;
  config.threads = 2;
  auto rendered = hal::sim::simulateRecording(config, dir.string());
  REQUIRE(rendered.has_value());
  CHECK(rendered->frames_with_tags >= 40);

  ReplayRequest request;
  request.source = dir.string();
  request.out = (dir / "results.jsonl").string();
  request.pipelines = {"tags", "sfm"};
  request.sfm_out = (dir / "sfm").string();
  auto summary = runReplay(request, nullptr);
  REQUIRE(summary.has_value());
  auto truth = hal::readTum(dir / "trajectory.tum");  // the recording's camera truth, frame i on line i
  REQUIRE(truth.has_value());
  REQUIRE(truth->size() == 45);

  std::ifstream in(dir / "results.jsonl");
  int first_metric = -1, metric = 0;
  double sum_sq_m = 0, worst_m = 0, scale = 0;
  for (std::string line; std::getline(in, line);) {
    const auto j = nlohmann::json::parse(line);
    if (j["type"] != "frame" || !j["sfm"]["T_field_camera"].is_object()) continue;
    const int i = j["frame"].get<int>();
    if (first_metric < 0) first_metric = i;
    CHECK(j["sfm"]["scale"] == "metric");
    const double e = (poseOf(j["sfm"]["T_field_camera"]).t - (*truth)[static_cast<std::size_t>(i)].T_world_camera.t).norm();
    sum_sq_m += e * e;
    worst_m = std::max(worst_m, e);
    scale = j["sfm"]["field_fit"]["scale"].get<double>();
    ++metric;
  }
  const double rms_m = metric > 0 ? std::sqrt(sum_sq_m / metric) : 0;
  std::printf("sfm field fit, simulated strafe: metric from frame %d, %d metric frames, position error RMS %.3f m, "
              "max %.3f m, scale %.4f m per map unit\n",
              first_metric, metric, rms_m, worst_m, scale);
  REQUIRE(first_metric >= 0);
  CHECK(first_metric <= 25);
  CHECK(rms_m < 0.06);
  CHECK(worst_m < 0.10);
  // The export: trajectory.tum in the field frame, next to the truth without alignment.
  auto tum = hal::readTum(dir / "sfm" / "trajectory.tum");
  REQUIRE(tum.has_value());
  REQUIRE(tum->size() >= 30);
  double tum_worst_m = 0;
  for (const auto& pose : *tum) {
    const auto i = static_cast<std::size_t>(pose.timestamp_s);
    tum_worst_m = std::max(tum_worst_m, (pose.T_world_camera.t - (*truth)[i].T_world_camera.t).norm());
  }
  CHECK(tum_worst_m < 0.10);
  fs::remove_all(dir);
}

}  // namespace fovea::fw
