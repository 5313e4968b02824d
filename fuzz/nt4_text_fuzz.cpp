// Fuzz target: NT4 text frames (JSON control messages from the server: announce, unannounce, properties) from
// bytes, through parseTextFrame and a connected ClientCore acting on them. Malformed input is ignored and
// counted, never thrown.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fovea/fw/nt4/messages.hpp"
#include "nt4_fuzz_core.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto parsed = fovea::fw::nt4::parseTextFrame(text);
  if (!parsed.valid_json && !parsed.messages.empty()) __builtin_trap();
  auto core = fovea::fuzz::makeCore();
  core.onConnected(fovea::fw::nt4::Protocol::kV41, 1'000'000);
  core.onText(text);
  fovea::fuzz::drain(core, 1'000'000);
  return 0;
}
