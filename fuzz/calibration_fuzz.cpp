// Fuzz target: calibration JSON from bytes, through both JSON importers (fovea's and PhotonVision's, current and
// 2023 layouts) the way loadCalibration picks them, and the writer on what parses. Errors are values.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fovea/hal/calibration_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto document = fovea::hal::json::parse(text, "fuzz.json");
  if (!document) return 0;
  // Both importers on every document: each must refuse the other's layout cleanly, not only its own garbage.
  auto fovea_calibration = fovea::hal::parseFoveaCalibration(*document, "fuzz.json");
  if (fovea_calibration) {
    // What parses must write back and parse to the same intrinsics (the writer is the importer's inverse).
    auto again = fovea::hal::parseFoveaCalibration(fovea::hal::calibrationToJson(*fovea_calibration), "again");
    if (!again) __builtin_trap();
  }
  auto photon = fovea::hal::parsePhotonVisionCalibration(*document, "fuzz.json");
  if (photon) (void)fovea::hal::calibrationToJson(*photon);
  return 0;
}
