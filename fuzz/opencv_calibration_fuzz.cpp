// Fuzz target: OpenCV FileStorage calibration files (YAML; XML when the first non-blank byte is '<') from bytes,
// through parseOpenCvCalibration, which reads them with fovea's own reader (hal/src/opencv_storage.cpp), never
// with cv::FileStorage. Both tree parsers also see every input, whatever it starts with.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/opencv_storage.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)fovea::hal::ocv::parseYaml(text, "fuzz.yaml");
  (void)fovea::hal::ocv::parseXml(text, "fuzz.xml");
  auto calibration = fovea::hal::parseOpenCvCalibration(text, "fuzz");
  // What imports must write back as JSON (dump throws, ending the run, on strings that are not UTF-8).
  if (calibration) (void)fovea::hal::calibrationToJson(*calibration).dump();
  return 0;
}
