// Fuzz target: board files (board.json) from bytes. Must never crash, hang or leak; errors are values.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fovea/fw/board.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto document = fovea::hal::json::parse(text, "fuzz.json");
  if (document) (void)fovea::fw::parseBoard(*document, "fuzz.json");
  return 0;
}
