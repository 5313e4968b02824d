// Simulated truth for the tag stack: frames rendered by the simulator (hal/sim: 1280x720, distortion, sensor
// noise, motion blur) and JPEG-compressed like an MJPG camera, detected and solved by algo/tags, compared with
// the renderer's truth. A few frames only (the renderer is slow in debug builds); the figures over whole
// drive-bys are in docs/TAGS.md, measured with `fovea sim` / `fovea replay` / `fovea score`.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <memory>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/tags/field_pose.hpp"
#include "fovea/algo/tags/tag_detector.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/recording_truth.hpp"
#include "fovea/hal/sim/renderer.hpp"
#include "fovea/hal/sim/robot_path.hpp"
#include "fovea/hal/sim/scene.hpp"
#include "fovea/hal/sim/simulate.hpp"

using namespace fovea;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

/// A drive-by past the blue speaker (tags 7 and 8), the robot turned toward it: 5.3 m down to 1.8 m from the
/// tags and back out (the same keys as tests/fw/tags/speaker_driveby.path, used for the CLI figures).
hal::sim::RobotPath speakerDriveBy() {
  hal::sim::RobotPath path;
  path.name = "speaker-drive-by";
  path.keys = {{0.0, 4.8, 3.0, 2.60}, {2.5, 3.6, 4.0, 2.95}, {5.0, 2.2, 5.0, 3.25},
               {7.5, 2.0, 6.2, 3.60}, {10.0, 3.8, 7.0, 3.70}};
  return path;
}

struct SimCamera {
  geo::Pose3d T_robot_camera;
  std::unique_ptr<hal::sim::Renderer> renderer;
};

struct SimRig {
  geo::FieldLayout layout;
  std::shared_ptr<const hal::sim::Scene> scene;
  std::vector<SimCamera> cameras;
  hal::sim::RobotPath path = speakerDriveBy();

  /// Cameras as (x, y, z, roll, pitch, yaw) in metres and degrees, WPILib mounting (negative pitch looks up).
  explicit SimRig(const std::vector<std::array<double, 6>>& mounts) {
    auto l = hal::builtinFieldLayout("2024-crescendo");
    REQUIRE(l.has_value());
    layout = *l;
    hal::sim::SceneOptions options;
    options.notes = hal::sim::crescendoStartingNotes();
    auto s = hal::sim::buildCrescendoScene(layout, options);
    REQUIRE(s.has_value());
    scene = std::make_shared<const hal::sim::Scene>(std::move(*s));
    for (const auto& m : mounts) {
      SimCamera c;
      c.T_robot_camera = geo::T_robot_cameraFromMount(m[0], m[1], m[2], m[3] * kDeg, m[4] * kDeg, m[5] * kDeg);
      auto r = hal::sim::Renderer::create(hal::sim::defaultSimCamera().intrinsics, scene, {});
      REQUIRE(r.has_value());
      c.renderer = std::move(*r);
      cameras.push_back(std::move(c));
    }
  }

  /// Camera `c` at path time `t_s`: the frame (rendered with noise and motion blur over a 4 ms exposure, JPEG
  /// quality 90, decoded to gray) and its truth.
  std::pair<cv::Mat, hal::FrameTruth> frame(std::size_t c, double t_s, std::uint64_t seed) const {
    const SimCamera& cam = cameras[c];
    const auto& k = cam.renderer->intrinsics();
    hal::sim::FrameRequest request;
    request.T_field_camera = path.sample(t_s) * cam.T_robot_camera;
    request.T_field_camera_open = path.sample(t_s - 0.002) * cam.T_robot_camera;
    request.T_field_camera_close = path.sample(t_s + 0.002) * cam.T_robot_camera;
    request.noise_seed = seed;
    std::vector<Bgr8> pixels(static_cast<std::size_t>(k.width_px) * static_cast<std::size_t>(k.height_px));
    hal::sim::RenderBuffers buffers;
    REQUIRE(cam.renderer->render(request, buffers, MutableBgrView(pixels.data(), k.width_px, k.height_px)).has_value());
    const cv::Mat bgr(k.height_px, k.width_px, CV_8UC3, pixels.data());
    std::vector<std::uint8_t> jpeg;
    REQUIRE(cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90}));
    cv::Mat gray = cv::imdecode(jpeg, cv::IMREAD_GRAYSCALE);
    return {gray, cam.renderer->truth(path.sample(t_s), cam.T_robot_camera, layout)};
  }
};

GrayView viewOf(const cv::Mat& m) { return GrayView(m.ptr<std::uint8_t>(), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)); }

double median(std::vector<double> v) {
  REQUIRE_FALSE(v.empty());
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

const hal::TruthTag* truthTag(const hal::FrameTruth& truth, int id) {
  for (const auto& t : truth.tags) {
    if (t.id == id) return &t;
  }
  return nullptr;
}

/// One camera's detections and per-tag poses for one frame.
struct CameraFrame {
  FixedVector<tags::TagDetection> detections{32};
  FixedVector<tags::TagObservation> observations{32};
  hal::FrameTruth truth;
};

}  // namespace

TEST_CASE("Simulated drive-by: single-tag translation within 2 % and multi-tag pose within 3 cm and 1 deg",
          "[.][fw][tags][sim]") {
  // One camera 0.3 m ahead of the robot's centre, 0.5 m up, tilted 20 degrees up (the speaker tags are 1.45 m
  // high), like the 2024 field photos' camera.
  const SimRig rig({{0.3, 0.0, 0.5, 0.0, -20.0, 0.0}});
  const auto& k = rig.cameras[0].renderer->intrinsics();
  auto detector = tags::TagDetector::create({});
  REQUIRE(detector.has_value());
  tags::FieldSolver solver(32, 1);
  const tags::EstimatorConfig config;
  std::vector<double> single_pct, field_t_m, field_r_deg;
  int frames_with_pose = 0;
  constexpr int kFrames = 5;
  for (int i = 0; i < kFrames; ++i) {
    const double t_s = 1.0 + 8.0 * i / (kFrames - 1);
    CameraFrame f;
    auto [gray, truth] = rig.frame(0, t_s, 100 + static_cast<std::uint64_t>(i));
    f.truth = std::move(truth);
    tags::DetectionCounts counts;
    detector->detect(viewOf(gray), &rig.layout, f.detections, counts);
    tags::solveTagPoses(k, f.detections.span(), &rig.layout, config.tag_size_m, f.observations);
    double max_distance_m = 0;
    for (const auto& o : f.observations) {
      const hal::TruthTag* t = truthTag(f.truth, o.det.id);
      REQUIRE(t != nullptr);  // no phantom tags
      REQUIRE(o.pose_valid);
      single_pct.push_back(100.0 * (o.T_camera_tag.t - t->T_camera_tag.t).norm() / t->distance_m);
      max_distance_m = std::max(max_distance_m, t->distance_m);
    }
    const tags::CameraTags view{&k, rig.cameras[0].T_robot_camera, 0, f.observations.span()};
    const tags::FieldPose pose = solver.solve(std::span<const tags::CameraTags>(&view, 1), config, {});
    if (pose.valid && pose.tags_used >= 2 && max_distance_m <= 5.0) {
      ++frames_with_pose;
      field_t_m.push_back((pose.T_field_robot.t - f.truth.T_field_robot.t).norm());
      field_r_deg.push_back(geo::rotationDistanceRad(pose.T_field_robot, f.truth.T_field_robot) / kDeg);
    }
  }
  INFO("single-tag median " << median(single_pct) << " % of distance over " << single_pct.size() << " tags");
  INFO("multi-tag median " << median(field_t_m) * 100 << " cm, " << median(field_r_deg) << " deg over "
                           << frames_with_pose << " frames");
  CHECK(single_pct.size() >= 8);
  CHECK(frames_with_pose >= 4);
  CHECK(median(single_pct) <= 2.0);
  CHECK(median(field_t_m) <= 0.03);
  CHECK(median(field_r_deg) <= 1.0);
}

TEST_CASE("Simulated frontal single tags raise the ambiguity flag", "[.][fw][tags][sim]") {
  // The camera squarely in front of tag 7 at its height, 1.5 to 4 m away: the two IPPE flips fit about equally.
  const SimRig rig({{0.0, 0.0, 1.451, 0.0, 0.0, 0.0}});
  const auto& k = rig.cameras[0].renderer->intrinsics();
  auto detector = tags::TagDetector::create({});
  REQUIRE(detector.has_value());
  const geo::FieldTag* tag7 = rig.layout.find(7);
  REQUIRE(tag7 != nullptr);
  int seen = 0, flagged = 0;
  for (const double d : {1.5, 2.5, 4.0}) {
    const geo::Pose3d T_field_robot(geo::rotationFromRpy<double>(0, 0, std::numbers::pi),
                                    geo::Vec3<double>(tag7->T_field_tag.t.x() + d, tag7->T_field_tag.t.y(), 0));
    hal::sim::FrameRequest request;
    request.T_field_camera = request.T_field_camera_open = request.T_field_camera_close =
        T_field_robot * rig.cameras[0].T_robot_camera;
    request.noise_seed = 7;
    std::vector<Bgr8> pixels(static_cast<std::size_t>(k.width_px) * static_cast<std::size_t>(k.height_px));
    hal::sim::RenderBuffers buffers;
    REQUIRE(rig.cameras[0].renderer->render(request, buffers, MutableBgrView(pixels.data(), k.width_px, k.height_px)).has_value());
    cv::Mat gray;
    cv::cvtColor(cv::Mat(k.height_px, k.width_px, CV_8UC3, pixels.data()), gray, cv::COLOR_BGR2GRAY);
    FixedVector<tags::TagDetection> dets(32);
    FixedVector<tags::TagObservation> obs(32);
    tags::DetectionCounts counts;
    detector->detect(viewOf(gray), &rig.layout, dets, counts);
    tags::solveTagPoses(k, dets.span(), &rig.layout, 0.1651, obs);
    for (const auto& o : obs) {
      if (o.det.id != 7) continue;
      ++seen;
      INFO("distance " << d << " m: ambiguity " << o.ambiguity);
      CHECK(o.ambiguity > 0.2);
      if (o.ambiguity > 0.2) ++flagged;
    }
  }
  CHECK(seen == 3);
  CHECK(flagged == seen);
}

TEST_CASE("Simulated three-camera solve is at least as accurate as the best single camera", "[.][fw][tags][sim]") {
  // Front camera and two side cameras turned 20 degrees out, all tilted up; one generalised PnP on the robot.
  const SimRig rig({{0.3, 0.0, 0.5, 0.0, -20.0, 0.0}, {0.1, 0.25, 0.45, 0.0, -15.0, 20.0}, {0.1, -0.25, 0.45, 0.0, -15.0, -20.0}});
  const auto& k = rig.cameras[0].renderer->intrinsics();
  auto detector = tags::TagDetector::create({});
  REQUIRE(detector.has_value());
  tags::FieldSolver single(32, 1), multi(96, 3);
  const tags::EstimatorConfig config;
  std::vector<double> single_m[3], multi_m;
  constexpr int kFrames = 3;
  for (int i = 0; i < kFrames; ++i) {
    const double t_s = 2.0 + 6.0 * i / (kFrames - 1);
    CameraFrame f[3];
    std::vector<tags::CameraTags> views;
    for (std::size_t c = 0; c < 3; ++c) {
      auto [gray, truth] = rig.frame(c, t_s, 200 + 3 * static_cast<std::uint64_t>(i) + c);
      f[c].truth = std::move(truth);
      tags::DetectionCounts counts;
      detector->detect(viewOf(gray), &rig.layout, f[c].detections, counts);
      tags::solveTagPoses(k, f[c].detections.span(), &rig.layout, config.tag_size_m, f[c].observations);
      const tags::CameraTags view{&k, rig.cameras[c].T_robot_camera, 1'000'000, f[c].observations.span()};
      const tags::FieldPose pose = single.solve(std::span<const tags::CameraTags>(&view, 1), config, {});
      if (pose.valid) single_m[c].push_back((pose.T_field_robot.t - f[c].truth.T_field_robot.t).norm());
      views.push_back(view);
    }
    const tags::FieldPose pose = multi.solve(views, config, {}, 5000);
    REQUIRE(pose.valid);
    CHECK(pose.cameras_used == 3);
    multi_m.push_back((pose.T_field_robot.t - f[0].truth.T_field_robot.t).norm());
  }
  double best_single = INFINITY;
  for (const auto& s : single_m) {
    REQUIRE(s.size() == kFrames);
    best_single = std::min(best_single, median(s));
  }
  INFO("median robot position error: multi-camera " << median(multi_m) * 100 << " cm; single "
                                                    << median(single_m[0]) * 100 << ", " << median(single_m[1]) * 100
                                                    << ", " << median(single_m[2]) * 100 << " cm");
  CHECK(median(multi_m) <= best_single);
}

TEST_CASE("Recorded multi-camera drive-by: the joint solve against each camera alone", "[.][fw][tags][sim][multicam]") {
  // Recordings of the same path and timing from several cameras (`fovea sim ... --mount ...`, docs/TAGS.md),
  // named in FOVEA_TAGS_SIM_MULTI as DIR1,DIR2,...; skipped without it.
  const char* env = std::getenv("FOVEA_TAGS_SIM_MULTI");
  if (env == nullptr) {
    WARN("FOVEA_TAGS_SIM_MULTI not set: skipped");
    return;
  }
  std::vector<std::string> dirs;
  for (std::string rest = env; !rest.empty();) {
    const auto comma = rest.find(',');
    dirs.push_back(rest.substr(0, comma));
    rest = comma == std::string::npos ? "" : rest.substr(comma + 1);
  }
  std::vector<hal::Truth> truths;
  std::vector<hal::RecordingCamera> cams;
  for (const auto& d : dirs) {
    auto t = hal::readTruth(d + "/truth.json");
    auto c = hal::readCameraJson(d + "/camera.json");
    REQUIRE(t.has_value());
    REQUIRE(c.has_value());
    truths.push_back(std::move(*t));
    cams.push_back(std::move(*c));
  }
  auto layout = hal::builtinFieldLayout("2024-crescendo");
  REQUIRE(layout.has_value());
  auto detector = tags::TagDetector::create({});
  REQUIRE(detector.has_value());
  const std::size_t n = dirs.size();
  tags::FieldSolver single(32, 1), multi(32 * static_cast<int>(n), static_cast<int>(n));
  const tags::EstimatorConfig config;
  std::vector<std::vector<double>> single_m(n);
  std::vector<double> multi_m, best_single_same_frame;
  for (std::size_t i = 0; i < truths[0].frames.size(); ++i) {
    std::vector<CameraFrame> f(n);
    std::vector<tags::CameraTags> views;
    double best_here = INFINITY;
    for (std::size_t c = 0; c < n; ++c) {
      REQUIRE(truths[c].frames.size() == truths[0].frames.size());
      const hal::FrameTruth& t = truths[c].frames[i];
      const cv::Mat gray = cv::imread(dirs[c] + "/" + t.file, cv::IMREAD_GRAYSCALE);
      REQUIRE_FALSE(gray.empty());
      tags::DetectionCounts counts;
      detector->detect(viewOf(gray), &*layout, f[c].detections, counts);
      tags::solveTagPoses(cams[c].intrinsics, f[c].detections.span(), &*layout, config.tag_size_m, f[c].observations);
      const tags::CameraTags view{&cams[c].intrinsics, cams[c].T_robot_camera, t.capture_us, f[c].observations.span()};
      const tags::FieldPose pose = single.solve(std::span<const tags::CameraTags>(&view, 1), config, {});
      if (pose.valid && pose.tags_used >= 2) {
        const double e = (pose.T_field_robot.t - t.T_field_robot.t).norm();
        single_m[c].push_back(e);
        best_here = std::min(best_here, e);
      }
      views.push_back(view);
    }
    const tags::FieldPose pose = multi.solve(views, config, {}, 5000);
    if (pose.valid && pose.tags_used >= 2) {
      multi_m.push_back((pose.T_field_robot.t - truths[0].frames[i].T_field_robot.t).norm());
      if (std::isfinite(best_here)) best_single_same_frame.push_back(best_here);
    }
  }
  double best_single = INFINITY;
  std::printf("multi-camera drive-by, %zu frames: joint solve median %.3f cm over %zu frames;", truths[0].frames.size(),
              100 * median(multi_m), multi_m.size());
  for (std::size_t c = 0; c < n; ++c) {
    if (single_m[c].empty()) continue;
    std::printf(" %s %.3f cm (%zu frames);", dirs[c].c_str(), 100 * median(single_m[c]), single_m[c].size());
    best_single = std::min(best_single, median(single_m[c]));
  }
  std::printf(" per-frame best single camera median %.3f cm\n", 100 * median(best_single_same_frame));
  CHECK(median(multi_m) <= best_single);
}
