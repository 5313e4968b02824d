// Tests of the recording format: camera.json, frames.csv and truth.json round trips, and their bad-input
// messages (file, line, JSON path).
#include "fovea/hal/recording.hpp"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/hal/recording_truth.hpp"

using namespace fovea;
using namespace fovea::hal;

namespace {

std::string contextOf(const Error& e) { return std::string(e.message) + " " + std::string(e.contextView()); }

std::filesystem::path tempDir(const char* name) {
  const auto dir = std::filesystem::temp_directory_path() / (std::string("fovea-test-") + name + "-" +
                                                             std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  return dir;
}

RecordingCamera sampleCamera() {
  RecordingCamera camera;
  camera.name = "front";
  camera.intrinsics = geo::intrinsicsFromHfov(64, 48, 1.2);
  camera.intrinsics.model = geo::DistortionModel::kRational8;
  for (int i = 0; i < 8; ++i) camera.intrinsics.dist[static_cast<std::size_t>(i)] = 0.01 * (i + 1);
  camera.T_robot_camera = geo::T_robot_cameraFromMount(0.3, -0.1, 0.5, 0.0, -0.2, 0.4);
  camera.has_mounting = true;
  camera.fps = 60;
  camera.pixel_format = PixelFormat::kGray8;
  return camera;
}

}  // namespace

TEST_CASE("Recording round trip through RecordingWriter and the readers", "[hal][replay]") {
  const auto dir = tempDir("roundtrip");
  RecordingWriter writer;
  REQUIRE(writer.open(dir.string(), sampleCamera(), RecordingWriter::ImageFormat::kPng).has_value());
  std::vector<std::uint8_t> pixels(64 * 48);
  for (int i = 0; i < 3; ++i) {
    for (std::size_t p = 0; p < pixels.size(); ++p) pixels[p] = static_cast<std::uint8_t>(p * (i + 1));
    REQUIRE(writer.writeImage(i, GrayView(pixels.data(), 64, 48)).has_value());
    // A gyro heading on frames 0 and 2, none on frame 1 (its field stays empty).
    writer.addFrame({i, 1000 + 16667 * i, writer.frameFile(i), 2000 + i, 1.5F,
                     i == 1 ? std::optional<double>() : std::optional<double>(-179.99999999 + 0.1 * i)});
  }
  REQUIRE(writer.close().has_value());

  auto camera = readCameraJson((dir / "camera.json").string());
  REQUIRE(camera.has_value());
  const RecordingCamera expected = sampleCamera();
  CHECK(camera->name == "front");
  CHECK(camera->intrinsics == expected.intrinsics);
  CHECK(camera->fps == 60);
  CHECK(camera->pixel_format == PixelFormat::kGray8);
  CHECK(camera->has_mounting);
  CHECK((camera->T_robot_camera.t - expected.T_robot_camera.t).norm() < 1e-12);
  CHECK(geo::rotationDistanceRad(camera->T_robot_camera, expected.T_robot_camera) < 1e-9);

  auto frames = readFramesCsv((dir / "frames.csv").string());
  REQUIRE(frames.has_value());
  REQUIRE(frames->size() == 3);
  CHECK((*frames)[2].index == 2);
  CHECK((*frames)[2].capture_us == 1000 + 2 * 16667);
  CHECK((*frames)[2].file == "frames/000002.png");
  CHECK((*frames)[2].exposure_us == 2002);
  CHECK((*frames)[2].gain == Approx(1.5));
  REQUIRE((*frames)[0].robot_yaw_deg.has_value());
  CHECK(*(*frames)[0].robot_yaw_deg == -179.99999999);  // the same double back
  CHECK_FALSE((*frames)[1].robot_yaw_deg.has_value());
  REQUIRE((*frames)[2].robot_yaw_deg.has_value());
  CHECK(*(*frames)[2].robot_yaw_deg == -179.99999999 + 0.2);
  CHECK(std::filesystem::exists(dir / "frames/000002.png"));
  std::filesystem::remove_all(dir);
}

TEST_CASE("truth.json round trip keeps every field", "[hal][replay]") {
  Truth truth;
  truth.generator = "test";
  truth.scene = "crescendo";
  truth.path = "drive-by";
  truth.seed = 7;
  truth.camera = "front";
  truth.layout_name = "builtin:2024-crescendo";
  truth.family = "36h11";
  truth.tag_size_m = 0.1651;
  truth.T_robot_camera = geo::T_robot_cameraFromMount(0.3, 0.0, 0.5, 0.0, 0.1, 0.0);
  truth.notes_field = {{0, 2.9, 4.1}, {1, 8.27, 0.75}};
  FrameTruth f;
  f.frame = 3;
  f.file = "frames/000003.jpg";
  f.capture_us = 1000;
  f.time_us = 3000;
  f.exposure_us = 4000;
  f.gain = 1.25F;
  f.T_field_robot = geo::Pose3d(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix(), {1, 2, 0});
  f.T_field_camera = f.T_field_robot * truth.T_robot_camera;
  TruthTag tag;
  tag.id = 7;
  tag.corners_px = {geo::Vec2<double>(1, 2), geo::Vec2<double>(3, 4), geo::Vec2<double>(5, 6), geo::Vec2<double>(7, 8)};
  tag.center_px = {4, 5};
  tag.T_camera_tag = geo::Pose3d(Eigen::Matrix3d::Identity(), {0.1, 0.2, 3});
  tag.distance_m = 3.01;
  tag.in_image = true;
  tag.occluded_fraction = 0.2;
  f.tags.push_back(tag);
  TruthNote note;
  note.id = 1;
  note.field_m = {2.9, 4.1, 0.0254};
  note.x_m = 1.5;
  note.y_m = -0.3;
  note.distance_m = 1.53;
  note.bearing_rad = -0.2;
  note.center_px = {100, 200};
  note.ellipse_outer = {{101, 201}, 50, 20, 0.1};
  note.ellipse_center = {{101, 201}, 40, 16, 0.1};
  note.in_image = true;
  f.notes.push_back(note);
  truth.frames.push_back(f);

  const auto parsed = parseTruth(truthToJson(truth), "truth.json");
  REQUIRE(parsed.has_value());
  CHECK(parsed->seed == 7);
  CHECK(parsed->notes_field.size() == 2);
  REQUIRE(parsed->frames.size() == 1);
  const FrameTruth& g = parsed->frames[0];
  CHECK(g.frame == 3);
  CHECK(g.time_us == 3000);
  CHECK(g.gain == Approx(1.25));
  CHECK((g.T_field_camera.t - f.T_field_camera.t).norm() < 1e-12);
  REQUIRE(g.tags.size() == 1);
  CHECK(g.tags[0].corners_px[3] == geo::Vec2<double>(7, 8));
  CHECK(g.tags[0].occluded_fraction == Approx(0.2));
  REQUIRE(g.notes.size() == 1);
  CHECK(g.notes[0].ellipse_center.major_px == 40);
  CHECK(g.notes[0].bearing_rad == Approx(-0.2));
  CHECK(parsed->find(3) != nullptr);
  CHECK(parsed->find(4) == nullptr);
}

TEST_CASE("camera.json errors name the file and the JSON path", "[hal][replay]") {
  const json::Json good = cameraToJson(sampleCamera());
  auto missing = good;
  missing.erase("fx");
  auto r = parseCameraJson(missing, "cam.json");
  REQUIRE_FALSE(r.has_value());
  CHECK(contextOf(r.error()).find("cam.json: $.fx") != std::string::npos);

  auto negative = good;
  negative["fy"] = -3;
  r = parseCameraJson(negative, "cam.json");
  REQUIRE_FALSE(r.has_value());
  CHECK(contextOf(r.error()).find("$.fy") != std::string::npos);

  auto bad_dist = good;
  bad_dist["distortion"] = {0.1, 0.2, 0.3};
  r = parseCameraJson(bad_dist, "cam.json");
  REQUIRE_FALSE(r.has_value());
  CHECK(contextOf(r.error()).find("$.distortion") != std::string::npos);

  auto disagree = good;
  disagree["model"] = "radtan5";
  r = parseCameraJson(disagree, "cam.json");
  REQUIRE_FALSE(r.has_value());
  CHECK(contextOf(r.error()).find("disagrees") != std::string::npos);

  auto zero_q = good;
  zero_q["T_robot_camera"]["q"] = {0, 0, 0, 0};
  r = parseCameraJson(zero_q, "cam.json");
  REQUIRE_FALSE(r.has_value());
  CHECK(contextOf(r.error()).find("$.T_robot_camera.q") != std::string::npos);

  auto format = good;
  format["pixel_format"] = "nv12";
  CHECK_FALSE(parseCameraJson(format, "cam.json").has_value());

  auto text = json::parse("{\"width\": 64,\n \"height\": }", "cam.json");
  REQUIRE_FALSE(text.has_value());
  CHECK(contextOf(text.error()).find("cam.json:2") != std::string::npos);

  // Four coefficients are OpenCV's short radtan form: k3 = 0.
  auto four = good;
  four.erase("model");
  four["distortion"] = {0.1, 0.2, 0.0, 0.0};
  r = parseCameraJson(four, "cam.json");
  REQUIRE(r.has_value());
  CHECK(r->intrinsics.model == geo::DistortionModel::kRadTan5);
  // A bare calibration (no name, no mounting) is a camera too.
  const json::Json calibration = {{"width", 640}, {"height", 480}, {"fx", 500}, {"fy", 500}, {"cx", 320}, {"cy", 240}};
  r = parseCameraJson(calibration, "calib.json");
  REQUIRE(r.has_value());
  CHECK_FALSE(r->has_mounting);
  CHECK(r->intrinsics.model == geo::DistortionModel::kNone);
}

TEST_CASE("frames.csv errors name the file and line", "[hal][replay]") {
  auto ok = parseFramesCsv("# comment\nindex,capture_us,file\n0,10,a.png\n\n2,20,b.png\n", "f.csv");
  REQUIRE(ok.has_value());
  CHECK(ok->size() == 2);
  CHECK((*ok)[1].index == 2);
  CHECK_FALSE((*ok)[0].robot_yaw_deg.has_value());

  // The optional gyro heading column, after exposure_us,gain or alone; an empty field: no sample.
  auto yaw = parseFramesCsv(
      "index,capture_us,file,exposure_us,gain,robot_yaw_deg\n0,10,a.png,100,1,-45.5\n1,20,b.png,100,1,\n", "f.csv");
  REQUIRE(yaw.has_value());
  REQUIRE(yaw->size() == 2);
  CHECK((*yaw)[0].exposure_us == 100);
  CHECK((*yaw)[0].robot_yaw_deg == std::optional<double>(-45.5));
  CHECK_FALSE((*yaw)[1].robot_yaw_deg.has_value());
  auto yaw_only = parseFramesCsv("index,capture_us,file,robot_yaw_deg\n0,10,a.png,370\n", "f.csv");
  REQUIRE(yaw_only.has_value());
  CHECK((*yaw_only)[0].robot_yaw_deg == std::optional<double>(370.0));
  CHECK((*yaw_only)[0].exposure_us == 0);

  struct Bad {
    const char* text;
    const char* expect;
  };
  for (const Bad& bad :
       {Bad{"", "empty"}, Bad{"idx,time\n", "header"}, Bad{"index,capture_us,file\n0,10,a.png\n1,x,b.png\n", "f.csv:3"},
        Bad{"index,capture_us,file\n0,10\n", "f.csv:2"},
        Bad{"index,capture_us,file\n0,10,a.png\n0,20,b.png\n", "index must increase"},
        Bad{"index,capture_us,file\n0,20,a.png\n1,10,b.png\n", "backwards"},
        Bad{"index,capture_us,file,exposure_us,gain\n0,20,a.png,100\n", "f.csv:2"},
        Bad{"index,capture_us,file,exposure_us,gain\n0,20,a.png,100,-1\n", "gain"},
        Bad{"index,capture_us,file\n0,20,\n", "empty file name"},
        Bad{"index,capture_us,file,robot_yaw_deg\n0,20,a.png,north\n", "robot_yaw_deg 'north'"},
        Bad{"index,capture_us,file,robot_yaw_deg\n0,20,a.png,nan\n", "robot_yaw_deg"},
        Bad{"index,capture_us,file,robot_yaw_deg\n0,20,a.png\n", "expected 4"},
        Bad{"index,capture_us,file,robot_yaw_deg,exposure_us,gain\n", "header"}}) {
    CAPTURE(bad.text);
    auto r = parseFramesCsv(bad.text, "f.csv");
    REQUIRE_FALSE(r.has_value());
    CHECK(contextOf(r.error()).find(bad.expect) != std::string::npos);
  }
  auto missing = readFramesCsv("/nonexistent/frames.csv");
  REQUIRE_FALSE(missing.has_value());
  CHECK(missing.error().code == Errc::kNotFound);
}

TEST_CASE("truth.json errors name the JSON path", "[hal][replay]") {
  auto r = parseTruth(json::Json{{"format", "fovea-truth"}, {"version", 1}}, "t.json");
  REQUIRE_FALSE(r.has_value());
  CHECK(contextOf(r.error()).find("t.json: $.frames") != std::string::npos);
  r = parseTruth(json::Json{{"format", "other"}, {"version", 1}, {"frames", json::Json::array()}}, "t.json");
  REQUIRE_FALSE(r.has_value());
  const json::Json bad_frame = {{"format", "fovea-truth"},
                                {"version", 1},
                                {"frames", {{{"frame", 0}, {"T_field_robot", {{"t", {0, 0}}, {"q", {1, 0, 0, 0}}}}}}}};
  r = parseTruth(bad_frame, "t.json");
  REQUIRE_FALSE(r.has_value());
  CHECK(contextOf(r.error()).find("$.frames[0].T_field_robot.t") != std::string::npos);
}
