// Fuzz target: a recording's frames.csv (docs/RECORDING.md) from bytes. Every parsed line must hold what the
// format promises: a non-empty file name and no negative exposure.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fovea/hal/recording.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto frames = fovea::hal::parseFramesCsv(text, "frames.csv");
  if (!frames) return 0;
  for (const auto& f : *frames) {
    if (f.file.empty() || f.exposure_us < 0) __builtin_trap();
  }
  return 0;
}
