// Tests for fovea/hal/calibration_io.hpp: every calibration JSON in the data folder imports with its values read
// exactly as stored, fovea JSON round-trips, OpenCV YAML/XML import, and bad files get messages naming them.
#include "fovea/hal/calibration_io.hpp"

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/core/persistence.hpp>
#include <unistd.h>

#include "fovea/hal/opencv_storage.hpp"
#include "support/data.hpp"

namespace fs = std::filesystem;
using fovea::geo::DistortionModel;
using fovea::hal::Calibration;

namespace {

// A scratch directory for this process, removed at the end of each test.
struct TempDir {
  fs::path path = fs::temp_directory_path() / ("fovea_calib_io_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  [[nodiscard]] std::string file(const std::string& name) const { return (path / name).string(); }
};

void writeText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

std::string errorText(const fovea::Error& e) { return std::string(e.message) + " | " + std::string(e.contextView()); }

Calibration sampleCalibration() {
  Calibration c;
  c.intrinsics.width_px = 640;
  c.intrinsics.height_px = 480;
  c.intrinsics.fx = 701.123456789012345;
  c.intrinsics.fy = 699.9876543210987;
  c.intrinsics.cx = 318.4;
  c.intrinsics.cy = 241.1;
  c.intrinsics.model = DistortionModel::kRational8;
  c.intrinsics.dist = {0.11, -0.3, 0.001, -0.002, 0.05, 0.01, -0.02, 0.003};
  c.rms_px = 0.3141592653589793;
  c.date = "2026-12-12T13:00:00Z";
  c.camera = "front";
  c.board = "chessboard 10x10 inner corners, 0.0254 m";
  c.views = {{"img0.png", 0.25, 100, true, ""}, {"img1.png", std::nullopt, 0, false, "board not found"}};
  return c;
}

}  // namespace

TEST_CASE("Every calibration JSON in the data folder imports with its values as stored", "[hal][calibration][data]") {
  FOVEA_REQUIRE_DATA(root, "pv-calibration");
  int files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(fovea::test::dataRoot())) {
    if (!entry.is_regular_file() || entry.path().extension() != ".json") continue;
    auto raw = fovea::hal::json::readFile(entry.path().string());
    REQUIRE(raw.has_value());
    if (!raw->is_object() || !raw->contains("cameraIntrinsics")) continue;  // field layouts and the like
    ++files;
    INFO(entry.path().string());
    auto cal = fovea::hal::loadCalibration(entry.path().string());
    if (!cal) FAIL(errorText(cal.error()));
    const auto& K = (*raw)["cameraIntrinsics"]["data"];
    const auto& k = cal->intrinsics;
    // Exact equality: the importer must not round or rescale anything.
    CHECK(k.fx == K[0].get<double>());
    CHECK(k.cx == K[2].get<double>());
    CHECK(k.fy == K[4].get<double>());
    CHECK(k.cy == K[5].get<double>());
    CHECK(k.width_px == static_cast<int>((*raw)["resolution"]["width"].get<double>()));
    CHECK(k.height_px == static_cast<int>((*raw)["resolution"]["height"].get<double>()));
    const bool v2023 = !raw->contains("distCoeffs");
    const auto& D = (*raw)[v2023 ? "cameraExtrinsics" : "distCoeffs"]["data"];
    REQUIRE(static_cast<int>(D.size()) <= fovea::geo::coefficientCount(k.model));
    for (std::size_t i = 0; i < D.size(); ++i) CHECK(k.dist[i] == D[i].get<double>());
    CHECK(cal->source == (v2023 ? fovea::hal::CalibrationSource::kPhotonVision2023
                                : fovea::hal::CalibrationSource::kPhotonVision));
    if (raw->contains("perViewErrors")) CHECK(cal->views.size() == (*raw)["perViewErrors"].size());
    if (raw->contains("observations")) CHECK(cal->views.size() == (*raw)["observations"].size());
  }
  // 6 in pv-apriltag-unit/calibration, 2 in pv-calibration/reference_calibrations (data README).
  CHECK(files >= 8);
}

TEST_CASE("The PhotonVision reference calibration imports with its stated values", "[hal][calibration][data]") {
  FOVEA_REQUIRE_DATA(path, "pv-calibration/reference_calibrations/lifecam480p.json");
  auto cal = fovea::hal::loadCalibration(path.string());
  REQUIRE(cal.has_value());
  // Values from pv-calibration/SOURCE.md.
  CHECK(cal->intrinsics.fx == 699.3778103);
  CHECK(cal->intrinsics.fy == 677.7161226393);
  CHECK(cal->intrinsics.model == DistortionModel::kRadTan5);
  CHECK(cal->intrinsics.dist[4] == 3.0777378558802435);
  REQUIRE(cal->views.size() == 14);
  CHECK(cal->views[0].name == "img0.png");
  CHECK(cal->views[0].corners == 100);
  REQUIRE(cal->rms_px.has_value());
  CHECK(*cal->rms_px == Approx(1.05).margin(0.05));  // SOURCE.md: "overall RMS about 1.05 px"

  FOVEA_REQUIRE_DATA(mrcal, "pv-calibration/reference_calibrations/lifecam_1280_intrinsics_excerpt.json");
  auto eight = fovea::hal::loadCalibration(mrcal.string());
  REQUIRE(eight.has_value());
  CHECK(eight->intrinsics.model == DistortionModel::kRational8);
  CHECK(eight->intrinsics.dist[7] == -0.06906901288666555);

  FOVEA_REQUIRE_DATA(old, "pv-apriltag-unit/calibration/lifecam_1280.2023-version.json");
  auto v2023 = fovea::hal::loadCalibration(old.string());
  REQUIRE(v2023.has_value());
  CHECK(v2023->source == fovea::hal::CalibrationSource::kPhotonVision2023);
  CHECK(v2023->intrinsics.dist[0] == 0.1621109548975541);
  CHECK(v2023->intrinsics.dist[4] == 2.502076853514765);
}

TEST_CASE("fovea calibration JSON round-trips exactly", "[hal][calibration]") {
  TempDir dir;
  const Calibration c = sampleCalibration();
  REQUIRE(fovea::hal::writeCalibration(dir.file("c.json"), c).has_value());
  auto back = fovea::hal::loadCalibration(dir.file("c.json"));
  if (!back) FAIL(errorText(back.error()));
  CHECK(back->intrinsics == c.intrinsics);
  CHECK(back->rms_px == c.rms_px);
  CHECK(back->views == c.views);
  CHECK(back->date == c.date);
  CHECK(back->camera == c.camera);
  CHECK(back->board == c.board);
  // The contract fields scripts rely on are at the top level.
  auto raw = fovea::hal::json::readFile(dir.file("c.json"));
  REQUIRE(raw.has_value());
  for (const char* key : {"width", "height", "fx", "fy", "cx", "cy", "model", "distortion", "rms_px"}) {
    INFO(key);
    CHECK(raw->contains(key));
  }
  CHECK((*raw)["distortion"].size() == 8);
  CHECK((*raw)["model"] == "rational8");
}

TEST_CASE("OpenCV YAML and XML calibrations import", "[hal][calibration]") {
  TempDir dir;
  for (const char* name : {"cam.yaml", "cam.xml"}) {
    INFO(name);
    {
      cv::FileStorage out(dir.file(name), cv::FileStorage::WRITE);
      out << "image_width" << 1280 << "image_height" << 720;
      out << "camera_matrix" << cv::Mat(cv::Matx33d(1000.5, 0, 640.25, 0, 1001.75, 360.125, 0, 0, 1));
      out << "distortion_coefficients" << cv::Mat(cv::Matx<double, 5, 1>(0.1, -0.2, 0.001, 0.002, 0.03));
      out << "avg_reprojection_error" << 0.42;
    }
    auto cal = fovea::hal::loadCalibration(dir.file(name));
    if (!cal) FAIL(errorText(cal.error()));
    CHECK(cal->intrinsics.width_px == 1280);
    CHECK(cal->intrinsics.fx == 1000.5);
    CHECK(cal->intrinsics.fy == 1001.75);
    CHECK(cal->intrinsics.cx == 640.25);
    CHECK(cal->intrinsics.cy == 360.125);
    CHECK(cal->intrinsics.model == DistortionModel::kRadTan5);
    CHECK(cal->intrinsics.dist[4] == 0.03);
    CHECK(cal->rms_px == 0.42);
  }
}

TEST_CASE("A calibration as OpenCV's calibration sample writes it loads from YAML and XML", "[hal][calibration]") {
  // Every key the sample (samples/cpp/calibration.cpp) writes, comments and the per-view outputs included, so
  // the keys fovea ignores are parsed too; written by cv::FileStorage itself.
  TempDir dir;
  cv::RNG rng(7);
  for (const char* name : {"sample.yml", "sample.xml"}) {
    INFO(name);
    {
      cv::FileStorage out(dir.file(name), cv::FileStorage::WRITE);
      out << "calibration_time" << "Sat Dec 12 23:59:00 2026";
      out << "nframes" << 12 << "image_width" << 1600 << "image_height" << 1200;
      out << "board_width" << 9 << "board_height" << 6 << "square_size" << 0.025;
      out << "aspectRatio" << 1.0;
      out.writeComment("flags: +fix_aspectRatio +fix_principal_point", false);
      out << "flags" << 6;
      out << "camera_matrix" << cv::Mat(cv::Matx33d(1234.5678901234567, 0, 799.5, 0, 1234.5678901234567, 599.25, 0, 0, 1));
      out << "distortion_coefficients"
          << cv::Mat(cv::Matx<double, 1, 8>(-0.25, 0.125, 1e-4, -2e-4, 0.0625, 0.01, -0.02, 3.5e-3));
      out << "avg_reprojection_error" << 0.2718281828459045;
      cv::Mat per_view(12, 1, CV_64F), extrinsics(12, 6, CV_64F), points(12, 54, CV_32FC2);
      rng.fill(per_view, cv::RNG::UNIFORM, 0, 1);
      rng.fill(extrinsics, cv::RNG::UNIFORM, -3, 3);
      rng.fill(points, cv::RNG::UNIFORM, 0, 1600);
      out << "per_view_reprojection_errors" << per_view << "extrinsic_parameters" << extrinsics;
      out << "image_points" << points;
    }
    auto cal = fovea::hal::loadCalibration(dir.file(name));
    if (!cal) FAIL(errorText(cal.error()));
    CHECK(cal->source == (std::string(name).ends_with(".xml") ? fovea::hal::CalibrationSource::kOpenCvXml
                                                              : fovea::hal::CalibrationSource::kOpenCvYaml));
    CHECK(cal->intrinsics.width_px == 1600);
    CHECK(cal->intrinsics.height_px == 1200);
    CHECK(cal->intrinsics.fx == 1234.5678901234567);
    CHECK(cal->intrinsics.fy == 1234.5678901234567);
    CHECK(cal->intrinsics.cx == 799.5);
    CHECK(cal->intrinsics.cy == 599.25);
    CHECK(cal->intrinsics.model == DistortionModel::kRational8);
    CHECK(cal->intrinsics.dist[0] == -0.25);
    CHECK(cal->intrinsics.dist[3] == -2e-4);
    CHECK(cal->intrinsics.dist[7] == 3.5e-3);
    CHECK(cal->rms_px == 0.2718281828459045);
    CHECK(cal->date == "Sat Dec 12 23:59:00 2026");
  }
}

TEST_CASE("fovea's reader gives what cv::FileStorage reads, for calibrations OpenCV writes", "[hal][calibration]") {
  // cv::FileStorage is the reference here (in memory, on files it wrote itself: never on outside input).
  cv::RNG rng(11);
  const int counts[] = {0, 4, 5, 8, 12, 14};
  int compared = 0;
  for (int trial = 0; trial < 24; ++trial) {  // every format x element type x coefficient count once
    const int format = trial % 2 == 0 ? cv::FileStorage::FORMAT_YAML : cv::FileStorage::FORMAT_XML;
    const int depth = (trial / 2) % 2 == 0 ? CV_64F : CV_32F;
    const int n = counts[(trial / 4) % 6];
    const double f = rng.uniform(200.0, 2000.0);
    cv::Mat K = (cv::Mat_<double>(3, 3) << f, 0, rng.uniform(300.0, 340.0), 0, f * rng.uniform(0.9, 1.1),
                 rng.uniform(220.0, 260.0), 0, 0, 1);
    cv::Mat D(trial % 3 == 0 ? n : 1, trial % 3 == 0 ? 1 : n, CV_64F);
    if (n > 0) rng.fill(D, cv::RNG::UNIFORM, -1e-3, 1e-3);
    K.convertTo(K, depth);
    D.convertTo(D, depth);
    cv::FileStorage out(".txt", cv::FileStorage::WRITE | cv::FileStorage::MEMORY | format);
    out << "image_width" << 640 << "image_height" << 480 << "camera_matrix" << K << "distortion_coefficients" << D;
    out << "avg_reprojection_error" << rng.uniform(0.0, 2.0);
    const std::string text = out.releaseAndGetString();
    INFO(text);
    cv::FileStorage in(text, cv::FileStorage::READ | cv::FileStorage::MEMORY);
    cv::Mat K_cv, D_cv;
    in["camera_matrix"] >> K_cv;
    in["distortion_coefficients"] >> D_cv;
    K_cv.convertTo(K_cv, CV_64F);
    D_cv.convertTo(D_cv, CV_64F);
    auto cal = fovea::hal::parseOpenCvCalibration(text, "mem");
    if (!cal) FAIL(errorText(cal.error()));
    CHECK(cal->intrinsics.fx == K_cv.at<double>(0, 0));
    CHECK(cal->intrinsics.fy == K_cv.at<double>(1, 1));
    CHECK(cal->intrinsics.cx == K_cv.at<double>(0, 2));
    CHECK(cal->intrinsics.cy == K_cv.at<double>(1, 2));
    REQUIRE(cal->intrinsics.model == *fovea::geo::modelForCoefficientCount(n));
    for (int i = 0; i < n; ++i) CHECK(cal->intrinsics.dist[i] == D_cv.at<double>(i));
    CHECK(cal->rms_px == static_cast<double>(in["avg_reprojection_error"]));
    ++compared;
  }
  CHECK(compared == 24);
}

TEST_CASE("Malformed OpenCV calibrations name the file, the line and the key", "[hal][calibration]") {
  const std::string head = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n";
  const std::string K = "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                        "   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]\n";
  const std::string D = "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 4\n   dt: d\n"
                        "   data: [ 0.1, -0.2, 0., 0. ]\n";
  auto error = [](const std::string& text) {
    INFO(text);
    auto cal = fovea::hal::parseOpenCvCalibration(text, "cam.yaml");
    REQUIRE_FALSE(cal.has_value());
    return errorText(cal.error());
  };
  REQUIRE(fovea::hal::parseOpenCvCalibration(head + K + D, "cam.yaml").has_value());
  CHECK_THAT(error("%YAML:1.0\nimage_width: \"640\"\nimage_height: 480\n" + K + D),
             Catch::Matchers::Contains("cam.yaml:2: image_width: expected a whole number"));
  CHECK_THAT(error("%YAML:1.0\nimage_width: 640.5\nimage_height: 480\n" + K + D),
             Catch::Matchers::Contains("cam.yaml:2: image_width"));
  CHECK_THAT(error("%YAML:1.0\nimage_width: 99999999999\nimage_height: 480\n" + K + D),
             Catch::Matchers::Contains("image_width"));
  CHECK_THAT(error(head + D), Catch::Matchers::Contains("cam.yaml: camera_matrix (missing)"));
  CHECK_THAT(error(head + K), Catch::Matchers::Contains("cam.yaml: distortion_coefficients (missing)"));
  CHECK_THAT(error(head + "camera_matrix: [ 500., 0., 320. ]\n" + D),
             Catch::Matchers::Contains("cam.yaml:5: camera_matrix: expected an !!opencv-matrix"));
  CHECK_THAT(error(head + "camera_matrix: !!opencv-matrix\n   rows: 2\n   cols: 2\n   dt: d\n   data: [1, 0, 0, 1]\n" + D),
             Catch::Matchers::Contains("cam.yaml:5: camera_matrix: expected a 3x3 matrix"));
  CHECK_THAT(error(head + "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [1, 0, 0, 1]\n" + D),
             Catch::Matchers::Contains("cam.yaml:9: camera_matrix: data has 4 values, rows x cols is 9"));
  CHECK_THAT(error(head + "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: \"2f\"\n"
                          "   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]\n" + D),
             Catch::Matchers::Contains("cam.yaml:8: camera_matrix: dt"));
  CHECK_THAT(error(head + "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: u\n"
                          "   data: [ 500, 0, 320, 0, 500, 240, 0, 0, 1 ]\n" + D),
             Catch::Matchers::Contains("cam.yaml:9: camera_matrix: data: expected whole numbers in the range of dt"));
  CHECK_THAT(error(head + "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                          "   data: [ 500., 0., 320., 0., 500., 240., 0., 0., \"1\" ]\n" + D),
             Catch::Matchers::Contains("camera_matrix: data: expected a number"));
  CHECK_THAT(error(head + "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                          "   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1e999 ]\n" + D),
             Catch::Matchers::Contains("camera_matrix: data: expected a number"));
  CHECK_THAT(error(head + "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                          "   data: [ 500., 0., 320., 0., 500., 240., 0., 1., 1. ]\n" + D),
             Catch::Matchers::Contains("cam.yaml:5: camera_matrix: not a camera matrix"));
  CHECK_THAT(error(head + "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 500.,\n"
                          "      2., 320., 0., 500., 240., 0., 0., 1. ]\n" + D),
             Catch::Matchers::Contains("camera matrix has skew"));
  CHECK_THAT(error(head + K + "distortion_coefficients: !!opencv-matrix\n   rows: 2\n   cols: 2\n   dt: d\n"
                              "   data: [ 0., 0., 0., 0. ]\n"),
             Catch::Matchers::Contains("cam.yaml:10: distortion_coefficients: expected a vector"));
  CHECK_THAT(error(head + K + "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 15\n   dt: d\n"
                              "   data: [ 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0. ]\n"),
             Catch::Matchers::Contains("cam.yaml:10: distortion_coefficients: rows and cols"));
  CHECK_THAT(error(head + K + "distortion_coefficients: [ 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0 ]\n"),
             Catch::Matchers::Contains("cam.yaml:10: distortion_coefficients: too many values"));
  CHECK_THAT(error(head + K + D + "avg_reprojection_error: \"low\"\n"),
             Catch::Matchers::Contains("cam.yaml:15: avg_reprojection_error: expected a finite number"));
  CHECK_THAT(error(head + K + D + "calibration_time: [ 1 ]\n"),
             Catch::Matchers::Contains("cam.yaml:15: calibration_time: expected a string"));
  CHECK_THAT(error(head + K + D + "image_width: 1\n"), Catch::Matchers::Contains("cam.yaml:15: duplicate key 'image_width'"));
  // A plain list of coefficients (as people write by hand) and a one-value XML data element read as OpenCV does.
  auto plain = fovea::hal::parseOpenCvCalibration(head + K + "distortion_coefficients: [ 0.1, -0.2, 0., 0. ]\n", "p.yaml");
  if (!plain) FAIL(errorText(plain.error()));
  CHECK(plain->intrinsics.model == DistortionModel::kRadTan5);
  CHECK(plain->intrinsics.dist[1] == -0.2);
  auto xml = fovea::hal::parseOpenCvCalibration(
      "<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_width>640</image_width><image_height>480</image_height>\n"
      "<camera_matrix type_id=\"opencv-matrix\"><rows>3</rows><cols>3</cols><dt>f</dt>\n"
      "<data>500. 0. 320. 0. 500. 240. 0. 0. 1.</data></camera_matrix>\n"
      "<distortion_coefficients type_id=\"opencv-matrix\"><rows>0</rows><cols>1</cols><dt>d</dt><data></data>"
      "</distortion_coefficients>\n</opencv_storage>\n",
      "k.xml");
  if (!xml) FAIL(errorText(xml.error()));
  CHECK(xml->source == fovea::hal::CalibrationSource::kOpenCvXml);
  CHECK(xml->intrinsics.model == DistortionModel::kNone);
  // Text that is not text: NUL, control bytes, invalid UTF-8 (the line is named), and the size bound.
  CHECK_THAT(error(head + "camera_matrix: \x01\n"), Catch::Matchers::Contains("cam.yaml:5: byte"));
  CHECK_THAT(error(head + "calibration_time: \"\xc3\x28\"\n"), Catch::Matchers::Contains("invalid UTF-8"));
  CHECK_THAT(error(head + std::string(fovea::hal::ocv::kMaxBytes, ' ')), Catch::Matchers::Contains("too large"));
  auto bom = fovea::hal::parseOpenCvCalibration("\xef\xbb\xbf" + head + K + D + "calibration_time: \"d\xc3\xa9j\xc3\xa0\"\n", "bom.yaml");
  if (!bom) FAIL(errorText(bom.error()));
  CHECK(bom->date == "d\xc3\xa9j\xc3\xa0");
}

TEST_CASE("Bad calibration files get messages naming the file and the problem", "[hal][calibration]") {
  TempDir dir;
  auto loadError = [&](const std::string& name, const std::string& text) {
    writeText(dir.file(name), text);
    auto cal = fovea::hal::loadCalibration(dir.file(name));
    REQUIRE_FALSE(cal.has_value());
    const std::string message = errorText(cal.error());
    CHECK(message.find(name) != std::string::npos);
    return message;
  };
  CHECK_THAT(loadError("trunc.json", "{\"fx\": 1,"), Catch::Matchers::Contains("malformed JSON"));
  CHECK_THAT(loadError("other.json", "{\"tags\": []}"), Catch::Matchers::Contains("not a calibration file"));
  const std::string base = R"("width":640,"height":480,"fy":500,"cx":320,"cy":240,"model":"radtan5")";
  CHECK_THAT(loadError("nofx.json", "{" + base + ",\"distortion\":[0,0,0,0,0]}"), Catch::Matchers::Contains("$.fx"));
  CHECK_THAT(loadError("neg.json", "{" + base + ",\"fx\":-5,\"distortion\":[0,0,0,0,0]}"), Catch::Matchers::Contains("focal length must be positive"));
  CHECK_THAT(loadError("len.json", "{" + base + ",\"fx\":500,\"distortion\":[0,0,0]}"), Catch::Matchers::Contains("does not match the model"));
  CHECK_THAT(loadError("str.json", "{" + base + ",\"fx\":\"500\",\"distortion\":[0,0,0,0,0]}"), Catch::Matchers::Contains("expected a number"));
  CHECK_THAT(loadError("fold.json", "{" + base + ",\"fx\":500,\"distortion\":[-1,0,0,0,0]}"), Catch::Matchers::Contains("folds"));
  CHECK_THAT(loadError("pv.json", R"({"resolution":{"width":640,"height":480},"cameraIntrinsics":{"data":[1,2,3]},
                                "distCoeffs":{"data":[]}})"), Catch::Matchers::Contains("expected 9 values"));
  CHECK_THAT(loadError("pvskew.json", R"({"resolution":{"width":640.5,"height":480},
                                    "cameraIntrinsics":{"data":[500,0,320,0,500,240,0,0,1]},"distCoeffs":{"data":[]}})"), Catch::Matchers::Contains("whole number"));
  CHECK_THAT(loadError("bad.yaml", "%YAML:1.0\ncamera_matrix: [unclosed\n"), Catch::Matchers::Contains("bad.yaml"));
  CHECK_THAT(loadError("nokey.yaml", "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"), Catch::Matchers::Contains("camera_matrix"));
  auto missing = fovea::hal::loadCalibration(dir.file("absent.yaml"));
  REQUIRE_FALSE(missing.has_value());
  CHECK(missing.error().code == fovea::Errc::kNotFound);
}
