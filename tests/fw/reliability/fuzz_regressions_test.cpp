// Inputs the fuzz targets (fuzz/) found crashing or misbehaving, kept as tests so the fixes stay fixed. Each case
// names its target; the input is inline (small) and the outcome is a clean error value.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <string>

#include "fovea/hal/calibration_io.hpp"

namespace fs = std::filesystem;

TEST_CASE("opencv_calibration fuzz: a malformed matrix size is refused before anything is allocated for it",
          "[reliability][fuzz][calibration]") {
  // "cols:$1" made cv::FileStorage (fovea's reader before its own) read a column count that asked
  // cv::Mat::create for 80 GB (ASan: out of memory). fovea's reader bounds rows x cols before storing data.
  const fs::path path = fs::temp_directory_path() / ("fovea-fuzz-regression-" + std::to_string(getpid()) + ".yaml");
  for (const char* cols : {"$1", "2147483647", "-1", "\"x\""}) {
    INFO("cols: " << cols);
    std::ofstream(path) << "%YAML:1.0\n---\nimage_width: 1280\nimage_height: 720\n"
                           "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                           "   data: [ 1000.5, 0., 640.25, 0., 1001.75, 360.125, 0., 0., 1. ]\n"
                           "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols:"
                        << cols << "\n   dt: d\n   data: [ 0.1, -0.2, 1.0e-03, 2.0e-03, 0.03 ]\n";
    auto calibration = fovea::hal::loadOpenCvCalibration(path.string());
    REQUIRE_FALSE(calibration.has_value());
    CHECK(calibration.error().code == fovea::Errc::kBadInput);
  }
  // The same file with a sane size still imports.
  std::ofstream(path) << "%YAML:1.0\n---\nimage_width: 1280\nimage_height: 720\n"
                         "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                         "   data: [ 1000.5, 0., 640.25, 0., 1001.75, 360.125, 0., 0., 1. ]\n"
                         "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
                         "   data: [ 0.1, -0.2, 1.0e-03, 2.0e-03, 0.03 ]\n";
  auto good = fovea::hal::loadOpenCvCalibration(path.string());
  REQUIRE(good.has_value());
  CHECK(good->intrinsics.fx == 1000.5);
  fs::remove(path);
}

TEST_CASE("opencv_calibration fuzz: NUL bytes in an XML declaration are refused",
          "[reliability][fuzz][calibration]") {
  // OpenCV 4.6's XML parser crashed (null dereference in FileStorage::Impl::open) on this declaration.
  const fs::path path = fs::temp_directory_path() / ("fovea-fuzz-regression-" + std::to_string(getpid()) + ".xml");
  std::string text = "<?xml version=";
  text.append(40, '\0');
  text += "\"1.0\"?>\n<opencv_storage>\n<image_width>640</image_width>\n</opencv_storage>\n";
  std::ofstream(path, std::ios::binary) << text;
  auto calibration = fovea::hal::loadOpenCvCalibration(path.string());
  REQUIRE_FALSE(calibration.has_value());
  CHECK(calibration.error().code == fovea::Errc::kBadInput);
  CHECK(std::string(calibration.error().contextView()).find(path.string()) != std::string::npos);
  fs::remove(path);
}

TEST_CASE("opencv_calibration fuzz: a matrix without its data key is an error, not std::terminate",
          "[reliability][fuzz][calibration]") {
  // OpenCV's YAML reader let a standard exception (not cv::Exception) out of FileStorage's constructor here;
  // fovea's reader names the line where a key was expected.
  const fs::path path = fs::temp_directory_path() / ("fovea-fuzz-regression-" + std::to_string(getpid()) + ".yaml");
  std::ofstream(path, std::ios::binary)
      << "%YAML:1.0\n---\ncalibration_time: \"2026-12-12 13:00:00\"\nimage_width: 1280\nimage_height: 720\n"
         "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
         "   data: [ 1000.5, 0., 640.25, 0., 1001.75, 360.125, 0., 0., 1. ]\n"
         "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
         "   : [ 5.1, -0.2, 1.0e-03, 2.0e-03, 0.03 ]\navg_reprojection\xdf" "error: 0.42\n";
  auto calibration = fovea::hal::loadOpenCvCalibration(path.string());
  REQUIRE_FALSE(calibration.has_value());
  CHECK(calibration.error().code == fovea::Errc::kBadInput);
  CHECK(std::string(calibration.error().contextView()).find(path.string() + ":16:") != std::string::npos);
  fs::remove(path);
}

TEST_CASE("opencv_calibration fuzz: a malformed %YAML directive is refused, never hangs",
          "[reliability][fuzz][calibration]") {
  // OpenCV 4.6's YAML reader never returned on this input (libFuzzer timeout in FileStorage::Impl::open).
  const fs::path path = fs::temp_directory_path() / ("fovea-fuzz-regression-" + std::to_string(getpid()) + ".yml");
  std::ofstream(path, std::ios::binary)
      << "%YAML:1.: 3\n   cols: 3\n   dt: d\n300-e, 0.03 ]\naAvg_reprojocn_iteerr, M-,1.0e-03, or: 0.42\n";
  auto calibration = fovea::hal::loadOpenCvCalibration(path.string());
  REQUIRE_FALSE(calibration.has_value());
  CHECK(calibration.error().code == fovea::Errc::kBadInput);
  // A well-formed directive passes (and here the file fails for want of a camera matrix, not the header).
  std::ofstream(path, std::ios::binary) << "%YAML:1.0\n---\nimage_width: 640\n";
  auto partial = fovea::hal::loadOpenCvCalibration(path.string());
  REQUIRE_FALSE(partial.has_value());
  CHECK(std::string(partial.error().message).find("%YAML") == std::string::npos);
  fs::remove(path);
}

TEST_CASE("opencv_calibration fuzz: a truncated <?xml declaration is an error, not a crash",
          "[reliability][fuzz][calibration]") {
  // OpenCV 4.6's XML reader died with SEGV inside libopencv_core on these 19 bytes (the crash that made
  // fovea read FileStorage files itself); fovea's reader names the declaration.
  auto calibration = fovea::hal::parseOpenCvCalibration("<?xml ioYrsioYAMLn=", "crash.xml");
  REQUIRE_FALSE(calibration.has_value());
  CHECK(calibration.error().code == fovea::Errc::kBadInput);
  CHECK(std::string(calibration.error().contextView()).find("crash.xml:1:") != std::string::npos);
}

TEST_CASE("opencv_calibration fuzz: focal lengths 10^6 apart are refused, not overflowed",
          "[reliability][fuzz][calibration]") {
  // fy = .001175 beside fx = 1001.5 overflowed the fold check's step count (UBSan): now refused by validation.
  auto calibration = fovea::hal::parseOpenCvCalibration(
      "%YAML:1.0\n---\ncalibuation_time: \"2026-12-12 13:00:04\"\nimage_width: 1820\nimage_height: 730\n"
      "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
      "   data: [ 1001.5, 0., 640.25, 0., .001175, 360.125, 0., 0., 1. ]\n"
      "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
      "   data: [ 0.1, -0.2, 1.0e-03, 2.0e-03, 0.06 ]\naAvg_reprojection_error: 0.42\n",
      "ratio.yaml");
  REQUIRE_FALSE(calibration.has_value());
  CHECK(calibration.error().code == fovea::Errc::kInvalidConfig);
}

TEST_CASE("opencv_calibration fuzz: every input in the seed corpus gives a value or an error",
          "[reliability][fuzz][calibration]") {
  // The corpus holds the crash inputs above as files (regression-*: refused) beside files OpenCV wrote
  // (sample_full.*, calibration.*: imported) and one with skew (refused).
  const fs::path corpus = "fuzz/corpus/opencv_calibration";  // tests run from the project root
  REQUIRE(fs::is_directory(corpus));
  int files = 0, loaded = 0;
  for (const auto& entry : fs::directory_iterator(corpus)) {
    INFO(entry.path().string());
    auto calibration = fovea::hal::loadOpenCvCalibration(entry.path().string());
    const std::string name = entry.path().filename().string();
    if (name.starts_with("regression-")) CHECK_FALSE(calibration.has_value());
    if (name.starts_with("sample_full.") || name.starts_with("calibration.")) CHECK(calibration.has_value());
    ++files;
    loaded += calibration.has_value() ? 1 : 0;
  }
  CHECK(files >= 8);
  CHECK(loaded >= 4);
}
