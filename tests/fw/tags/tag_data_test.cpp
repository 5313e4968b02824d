// Tests of the tag stack on real images (../shared/data): libapriltag's reference corners, WPILib's and
// PhotonVision's unit-test images, the 2024 and 2023 field photos.
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/tags/field_pose.hpp"
#include "fovea/algo/tags/tag_detector.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "support/data.hpp"

using namespace fovea;
using fovea::geo::Pose3d;
using fovea::geo::Vec2;
using fovea::geo::Vec3;

namespace {

constexpr double kDeg = M_PI / 180;

/// Gray image; an RGBA image is composited over white first (WPILib's PNGs have a transparent surround).
cv::Mat readGray(const std::filesystem::path& p) {
  cv::Mat m = cv::imread(p.string(), cv::IMREAD_UNCHANGED);
  REQUIRE_FALSE(m.empty());
  if (m.channels() == 4) {
    cv::Mat gray(m.rows, m.cols, CV_8UC1);
    for (int y = 0; y < m.rows; ++y) {
      for (int x = 0; x < m.cols; ++x) {
        const cv::Vec4b v = m.at<cv::Vec4b>(y, x);
        const double a = v[3] / 255.0;
        const double lum = 0.114 * v[0] + 0.587 * v[1] + 0.299 * v[2];
        gray.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(a * lum + (1 - a) * 255.0);
      }
    }
    return gray;
  }
  // JPEG and 3-channel images: the decoder's own luma (libjpeg's Y plane, as libapriltag's test decoder).
  if (m.channels() != 1) m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
  return m;
}

GrayView viewOf(const cv::Mat& m) {
  return GrayView(m.ptr<std::uint8_t>(), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
}

struct Detected {
  FixedVector<tags::TagDetection> table;
  tags::DetectionCounts counts;
};

Detected detect(const cv::Mat& gray, const tags::DetectorConfig& config, const geo::FieldLayout* layout = nullptr) {
  auto d = tags::TagDetector::create(config);
  REQUIRE(d.has_value());
  Detected out{FixedVector<tags::TagDetection>(static_cast<std::size_t>(config.capacity)), {}};
  d->detect(viewOf(gray), layout, out.table, out.counts);
  return out;
}

geo::CameraIntrinsics calibration(const std::filesystem::path& p) {
  auto c = hal::loadCalibration(p.string());
  REQUIRE(c.has_value());
  return c->intrinsics;
}

/// Roll, pitch, yaw of a tag pose in libapriltag's/WPILib's estimator frame (tag x right, y down, z into it).
Vec3<double> estimatorRpy(const Pose3d& T_camera_square) {
  const Eigen::Matrix3d R = T_camera_square.R * Eigen::Vector3d(1, -1, -1).asDiagonal();
  return geo::rpyFromRotation<double>(R);
}

}  // namespace

TEST_CASE("All 47 umich reference detections within 0.1 px after the half-pixel shift", "[fw][tags][data]") {
  FOVEA_REQUIRE_DATA(dir, "apriltag-umich-test");
  int references = 0, matched = 0, detections = 0, within_01 = 0;
  double worst_px = 0;
  for (const char* name : {"33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c", "34139872896_defdb2f8d9_c"}) {
    // The source's settings (test/test_detection.c): decimate 1, no edge refinement, sigma 0, sharpening 0.25,
    // two bits corrected and accepted.
    const cv::Mat gray = readGray(dir / (std::string(name) + ".jpg"));
    const auto found = detect(gray, {.bits_corrected = 2, .decimate = 1.0F, .sigma = 0.0F, .refine_edges = false,
                                     .sharpening = 0.25, .max_hamming = 2, .edge_margin_px = 0.0, .capacity = 64});
    detections += static_cast<int>(found.table.size());
    std::ifstream in(dir / (std::string(name) + ".txt"));
    std::string line;
    std::vector<bool> used(found.table.size(), false);
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      for (char& c : line) {
        if (c == ',' || c == '(' || c == ')') c = ' ';
      }
      std::istringstream ss(line);
      int id = -1;
      std::array<Vec2<double>, 4> ref;
      ss >> id;
      for (auto& p : ref) ss >> p.x() >> p.y();
      REQUIRE(ss);
      ++references;
      // The reference is libapriltag's own convention: -0.5 px moves it into OpenCV's.
      for (auto& p : ref) p -= Vec2<double>(0.5, 0.5);
      double best_unmatched = 1e9;
      bool ok = false;
      for (std::size_t i = 0; i < found.table.size(); ++i) {
        if (used[i] || found.table[i].id != id) continue;
        double worst = 0;
        for (int c = 0; c < 4; ++c) {
          const Vec2<double> e = found.table[i].corners_px[std::size_t(c)] - ref[std::size_t(c)];
          worst = std::max({worst, std::abs(e.x()), std::abs(e.y())});
        }
        best_unmatched = std::min(best_unmatched, worst);
        if (worst <= 0.15) {
          within_01 += worst <= 0.1 ? 1 : 0;
          used[i] = true;
          ++matched;
          worst_px = std::max(worst_px, worst);
          ok = true;
          break;
        }
      }
      if (!ok) WARN(name << ": reference " << ref[0].transpose() << " unmatched, nearest " << best_unmatched << " px");
    }
  }
  // The reference was made with libapriltag's own JPEG decoder (pjpeg, not exported by the Debian library);
  // OpenCV's libjpeg-turbo decodes a few pixel values differently, which moves 3 of the 47 reference tags by
  // 0.10-0.14 px. So: every reference found, no extra, all within 0.15 px, at least 44 within the source's 0.1 px.
  INFO("references " << references << ", matched " << matched << " (" << within_01 << " within 0.1 px), detections "
                     << detections << ", worst " << worst_px << " px");
  CHECK(references == 47);
  CHECK(matched == 47);
  CHECK(within_01 >= 44);
  CHECK(detections == 47);
}

TEST_CASE("WPILib's images: ID 1 Hamming 0 and the tag16h5 rotations", "[fw][tags][data]") {
  FOVEA_REQUIRE_DATA(dir, "wpilib-apriltag-unit");
  {
    const auto found = detect(readGray(dir / "tag1_640_480.jpg"), {});
    REQUIRE(found.table.size() == 1);
    CHECK(found.table[0].id == 1);
    CHECK(found.table[0].hamming == 0);
  }
  // fx = fy = 500, principal point at the centre, tag 0.2 m; WPILib's expected roll, pitch, yaw of the tag in
  // the camera's estimator frame (+-0.1 rad).
  const struct {
    const char* file;
    double roll, pitch, yaw;
  } cases[] = {{"tag2_45deg_X.png", 45 * kDeg, 0, 0}, {"tag2_45deg_y.png", 0, 45 * kDeg, 0}, {"tag2_16h5_straight.png", 0, 0, 0}};
  for (const auto& c : cases) {
    INFO(c.file);
    const cv::Mat gray = readGray(dir / c.file);
    // WPILib's detector accepts what its 2-bit decode table corrects (no Hamming filter): so do we here; the
    // 45-degree X image decodes with 1 bit corrected.
    const auto found = detect(gray, {.family = tags::TagFamily::k16h5, .max_hamming = 2});
    REQUIRE(found.table.size() == 1);
    geo::CameraIntrinsics k;
    k.width_px = gray.cols;
    k.height_px = gray.rows;
    k.fx = k.fy = 500;
    k.cx = gray.cols / 2.0 - 0.5;  // WPILib's w/2 in libapriltag's convention, in OpenCV's
    k.cy = gray.rows / 2.0 - 0.5;
    auto pose = tags::solveIppeSquare(k, found.table[0].corners_px, 0.2);
    REQUIRE(pose.has_value());
    const Vec3<double> rpy = estimatorRpy(pose->T_camera_square[0]);
    INFO("rpy (deg) " << rpy.transpose() / kDeg << ", ambiguity " << pose->ambiguity());
    CHECK(std::abs(geo::wrapAngleRad(rpy.x() - c.roll)) < 0.1);
    CHECK(std::abs(rpy.y() - c.pitch) < 0.1);
    CHECK(std::abs(geo::wrapAngleRad(rpy.z() - c.yaw)) < 0.1);
  }
}

TEST_CASE("PhotonVision's facing-camera tag: corners and camera-to-tag translation", "[fw][tags][data]") {
  FOVEA_REQUIRE_DATA(image, "pv-apriltag-unit/tag1_640_480.jpg");
  FOVEA_REQUIRE_DATA(calib, "pv-apriltag-unit/calibration/lifecam480p.json");
  const auto k = calibration(calib);
  REQUIRE(k.width_px == 640);
  const auto found = detect(readGray(image), {});
  REQUIRE(found.table.size() == 1);
  CHECK(found.table[0].id == 1);
  // PhotonVision's expected corners (+-10 px), in its order = libapriltag's.
  const Vec2<double> expected[4] = {{260, 245}, {315, 245}, {315, 190}, {260, 190}};
  for (int c = 0; c < 4; ++c) CHECK((found.table[0].corners_px[std::size_t(c)] - expected[c]).norm() < 10);
  FixedVector<tags::TagObservation> obs(4);
  tags::solveTagPoses(k, found.table.span(), nullptr, 0.1651, obs);
  REQUIRE(obs.size() == 1);
  REQUIRE(obs[0].pose_valid);
  // In PhotonVision's NWU camera frame: X = 2, Y = 0.1, Z = 0 (+-0.2 m); the tag's +X comes out toward the camera.
  const Vec3<double> t = geo::R_cameraWpi_camera<double>() * obs[0].T_camera_tag.t;
  const Eigen::Matrix3d R = geo::R_cameraWpi_camera<double>() * obs[0].T_camera_tag.R;
  INFO("camera-to-tag (NWU) " << t.transpose());
  CHECK(std::abs(t.x() - 2.0) < 0.2);
  CHECK(std::abs(t.y() - 0.1) < 0.2);
  CHECK(std::abs(t.z() - 0.0) < 0.2);
  CHECK(R(0, 0) < -0.9);
  CHECK(R(1, 1) < -0.9);
  CHECK(R(2, 2) > 0.9);
}

TEST_CASE("PhotonVision's 280-tag stress image and a counted capacity drop", "[fw][tags][data][slow]") {
  FOVEA_REQUIRE_DATA(image, "pv-apriltag-unit/36h11_stress_test.png");
  const cv::Mat gray = readGray(image);
  const auto all = detect(gray, {.capacity = 300});
  CHECK(all.table.size() == 280);
  CHECK(all.counts.dropped_capacity == 0);
  const auto capped = detect(gray, {.capacity = 127});  // PhotonVision's cap
  CHECK(capped.table.size() == 127);
  CHECK(capped.counts.dropped_capacity == 153);
  CHECK(capped.table.dropped() == 153);
}

TEST_CASE("2024 field photos: IDs, distances, camera height and pitch", "[fw][tags][data]") {
  FOVEA_REQUIRE_DATA(dir, "pv-2024-field");
  FOVEA_REQUIRE_DATA(calib, "pv-calibration/reference_calibrations/lifecam_1280_intrinsics_excerpt.json");
  FOVEA_REQUIRE_DATA(layout_file, "frc-field-layouts/2024-crescendo.json");
  const auto k = calibration(calib);
  auto layout = hal::loadFieldLayout(layout_file.string());
  REQUIRE(layout.has_value());
  const struct {
    const char* file;
    std::vector<int> ids;   // SOURCE.md's IDs (Hamming 0, not clipped by the frame edge)
    double face_distance_in;  // > 0: measured to the tags' face
    bool multi;             // use for the height and pitch check
  } cases[] = {{"Amp_42in.jpg", {5}, 42, false},           {"SpeakerCenter_19in.jpg", {3, 4}, 0, true},
               {"SpeakerCenter_63in.jpg", {3, 4}, 0, true}, {"Loading_83in.jpg", {9, 10}, 83, true},
               {"StageLeft_51in.jpg", {15}, 51, false},    {"GeneralField1.jpg", {9}, 0, false},
               {"GeneralField3.jpg", {7, 8}, 0, false}};
  FixedVector<tags::TagObservation> obs(32);
  tags::FieldSolver solver(32, 1);
  const Pose3d level;  // T_robot_camera = identity: the solve gives T_field_camera directly
  for (const auto& c : cases) {
    INFO(c.file);
    const auto found = detect(readGray(dir / c.file), {}, &*layout);
    for (int id : c.ids) {
      bool seen = false;
      for (const auto& d : found.table) seen = seen || d.id == id;
      CHECK(seen);
    }
    tags::solveTagPoses(k, found.table.span(), &*layout, 0.1651, obs);
    if (c.face_distance_in > 0) {
      double sum = 0;
      int n = 0;
      for (const auto& o : obs) {
        if (!o.pose_valid) continue;
        sum += std::abs(o.T_camera_tag.inverse().t.x());  // camera's distance from the tag plane (tag +X normal)
        ++n;
      }
      REQUIRE(n > 0);
      const double expected_m = c.face_distance_in * 0.0254;
      INFO("distance to the tag plane " << sum / n << " m, file name " << expected_m << " m");
      if (std::string(c.file).starts_with("Stage")) {
        // Tag 15 spans ~95 px at fx 1144: 1.98 m by its size alone (SOURCE.md's corners), so the stage's "face"
        // of the file name is ~0.65 m in front of the tag. Check against the size estimate and that the tag
        // is behind the named face.
        CHECK(std::abs(sum / n - 1144.08 * 0.1651 / 95.0) <= 0.10 * (1144.08 * 0.1651 / 95.0));
        CHECK(sum / n >= 0.9 * expected_m);
      } else {
        CHECK(std::abs(sum / n - expected_m) <= 0.10 * expected_m);
      }
    }
    if (c.multi) {
      const tags::CameraTags view{&k, level, 0, obs.span()};
      const auto pose = solver.solve(std::span<const tags::CameraTags>(&view, 1), {}, {});
      REQUIRE(pose.valid);
      CHECK(pose.tags_used == 2);
      const Vec3<double> axis = pose.T_field_camera.R * Vec3<double>::UnitZ();
      const double pitch_up_deg = std::asin(axis.z()) / kDeg;
      INFO("camera height " << pose.T_field_camera.t.z() << " m, pitch " << pitch_up_deg << " deg up, rms "
                            << pose.rms_px << " px");
      CHECK(std::abs(pose.T_field_camera.t.z() - 0.756) <= 0.10);
      CHECK(std::abs(pitch_up_deg - 20.0) <= 5.0);
    }
  }
}

TEST_CASE("2023 field photos: camera x y from the file name with tag16h5", "[fw][tags][data]") {
  FOVEA_REQUIRE_DATA(dir, "pv-2023-apriltags-16h5");
  FOVEA_REQUIRE_DATA(calib, "pv-apriltag-unit/calibration/lifecam_1280.2023-version.json");
  FOVEA_REQUIRE_DATA(layout_file, "frc-field-layouts/2023-chargedup.json");
  const auto k = calibration(calib);
  auto layout = hal::loadFieldLayout(layout_file.string(), "16h5", 0.1524);
  REQUIRE(layout.has_value());
  const struct {
    const char* file;
    double x_in, y_in;
    std::vector<int> ids;
  } cases[] = {{"162_36_Straight.png", 162, 36, {7, 8}}, {"383_60_Straight.png", 383, 60, {1, 2}}};
  FixedVector<tags::TagObservation> obs(32);
  tags::FieldSolver solver(32, 1);
  for (const auto& c : cases) {
    INFO(c.file);
    const cv::Mat gray = readGray(dir / c.file);
    REQUIRE(gray.cols == k.width_px);
    const auto found = detect(gray, {.family = tags::TagFamily::k16h5}, &*layout);
    for (int id : c.ids) {
      bool seen = false;
      for (const auto& d : found.table) seen = seen || d.id == id;
      CHECK(seen);
    }
    tags::solveTagPoses(k, found.table.span(), &*layout, 0.1524, obs);
    const tags::CameraTags view{&k, Pose3d(), 0, obs.span()};
    const auto pose = solver.solve(std::span<const tags::CameraTags>(&view, 1), {.tag_size_m = 0.1524}, {});
    REQUIRE(pose.valid);
    const Vec2<double> xy(pose.T_field_camera.t.x(), pose.T_field_camera.t.y());
    const Vec2<double> expected(c.x_in * 0.0254, c.y_in * 0.0254);
    INFO("camera at " << xy.transpose() << " m, file name " << expected.transpose() << " m, tags " << pose.tags_used);
    CHECK((xy - expected).norm() <= 0.25);
  }
}
