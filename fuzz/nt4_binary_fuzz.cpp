// Fuzz target: NT4 binary frames (MessagePack `[id, timestamp, type, value]` messages from the server) from
// bytes, through decodeBinaryFrame and a ClientCore whose robot inputs are announced (ids 7 and 8), so values
// reach the input slots; id -1 messages reach the time sync.
#include <cstddef>
#include <cstdint>
#include <span>

#include "fovea/fw/nt4/codec.hpp"
#include "nt4_fuzz_core.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> frame(data, size);
  std::size_t seen = 0;
  auto counts = fovea::fw::nt4::decodeBinaryFrame(frame, [&](const fovea::fw::nt4::BinaryMessage&) { ++seen; });
  if (counts && counts->delivered != seen) __builtin_trap();
  auto core = fovea::fuzz::makeCore();
  core.onConnected(fovea::fw::nt4::Protocol::kV40, 1'000'000);
  core.onText(R"([{"method":"announce","params":{"name":"/limelight-cam/robot_orientation_set","id":7,)"
              R"("type":"double[]","properties":{}}},)"
              R"({"method":"announce","params":{"name":"/SmartDashboard/gyro","id":8,"type":"double","properties":{}}}])");
  core.onBinary(frame, 1'000'500);
  (void)core.input(0).read();
  (void)core.input(1).read();
  fovea::fuzz::drain(core, 1'001'000);
  return 0;
}
