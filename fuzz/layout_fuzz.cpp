// Fuzz target: WPILib field layout JSON from bytes, with the layout's lookups exercised on what parses.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/hal/field_layout_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto document = fovea::hal::json::parse(text, "fuzz.json");
  if (!document) return 0;
  std::vector<std::string> warnings;
  auto layout = fovea::hal::parseFieldLayout(*document, "fuzz.json", "36h11", 0.1651, &warnings);
  if (layout) {
    for (int id = -1; id < 20; ++id) (void)layout->find(id);
  }
  return 0;
}
