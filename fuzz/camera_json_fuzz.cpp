// Fuzz target: a recording's camera.json (docs/RECORDING.md) from bytes; what parses is written back and must
// parse again (cameraToJson is the reader's inverse).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fovea/hal/recording.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto document = fovea::hal::json::parse(text, "camera.json");
  if (!document) return 0;
  auto camera = fovea::hal::parseCameraJson(*document, "camera.json");
  if (camera) {
    auto again = fovea::hal::parseCameraJson(fovea::hal::cameraToJson(*camera), "again");
    if (!again) __builtin_trap();
  }
  return 0;
}
