// Fuzz target: OpenCV FileStorage calibration files (YAML; XML when the first byte is '<') from bytes. The
// importer takes a path (cv::FileStorage reads files), so each input is written to a private temporary file.
// OpenCV's own parser runs too: a crash inside libopencv_core is reported, but fovea's part is the edge that
// turns cv::Exception into an Error and the checks on what FileStorage returns.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "fovea/hal/calibration_io.hpp"

namespace {
std::string tempPath(const char* suffix) {
  const char* dir = std::getenv("TMPDIR");
  return std::string(dir != nullptr ? dir : "/tmp") + "/fovea-fuzz-opencv-" + std::to_string(getpid()) + suffix;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string yaml = tempPath(".yaml");
  static const std::string xml = tempPath(".xml");
  const bool is_xml = size > 0 && data[0] == '<';
  const std::string& path = is_xml ? xml : yaml;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return 0;
  if (size > 0) std::fwrite(data, 1, size, f);
  std::fclose(f);
  auto calibration = fovea::hal::loadOpenCvCalibration(path);
  if (calibration) (void)fovea::hal::calibrationToJson(*calibration);
  std::remove(path.c_str());
  return 0;
}
