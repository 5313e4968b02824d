// Inputs the fuzz targets (fuzz/) found crashing or misbehaving, kept as tests so the fixes stay fixed. Each case
// names its target; the input is inline (small) and the outcome is a clean error value.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <string>

#include "fovea/hal/calibration_io.hpp"

namespace fs = std::filesystem;

TEST_CASE("opencv_calibration fuzz: a malformed matrix size is refused before OpenCV allocates it",
          "[reliability][fuzz][calibration]") {
  // "cols:$1" made cv::FileStorage read a column count that asked cv::Mat::create for 80 GB (ASan: out of
  // memory); without ASan a smaller bogus count could still reserve hundreds of MB on a 4 GB board.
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

TEST_CASE("opencv_calibration fuzz: NUL bytes in an XML declaration are refused before OpenCV reads them",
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
  // OpenCV's YAML reader let a standard exception (not cv::Exception) out of FileStorage's constructor here.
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
  fs::remove(path);
}

TEST_CASE("opencv_calibration fuzz: a malformed %YAML directive is refused before OpenCV's reader hangs on it",
          "[reliability][fuzz][calibration]") {
  // OpenCV 4.6's YAML reader never returned on this input (libFuzzer timeout in FileStorage::Impl::open).
  const fs::path path = fs::temp_directory_path() / ("fovea-fuzz-regression-" + std::to_string(getpid()) + ".yml");
  std::ofstream(path, std::ios::binary)
      << "%YAML:1.: 3\n   cols: 3\n   dt: d\n300-e, 0.03 ]\naAvg_reprojocn_iteerr, M-,1.0e-03, or: 0.42\n";
  auto calibration = fovea::hal::loadOpenCvCalibration(path.string());
  REQUIRE_FALSE(calibration.has_value());
  CHECK(calibration.error().code == fovea::Errc::kBadInput);
  // A well-formed directive still reaches OpenCV (and here fails for want of a camera matrix, not the header).
  std::ofstream(path, std::ios::binary) << "%YAML:1.0\n---\nimage_width: 640\n";
  auto partial = fovea::hal::loadOpenCvCalibration(path.string());
  REQUIRE_FALSE(partial.has_value());
  CHECK(std::string(partial.error().message).find("%YAML") == std::string::npos);
  fs::remove(path);
}
