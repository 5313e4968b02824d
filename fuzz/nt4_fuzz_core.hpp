// A ClientCore set up like the publisher's (a published topic, a robot input, the `$sub$` meta subscription),
// shared by the NT4 fuzz targets so received frames reach the code that acts on them, not only the parsers.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "fovea/fw/nt4/client_core.hpp"

namespace fovea::fuzz {

inline fw::nt4::ClientCore makeCore() {
  fw::nt4::ClientCore core;
  core.addTopic({.name = "/photonvision/cam/latencyMillis", .type_string = "double"});
  core.addTopic({.name = "/photonvision/cam/rawBytes", .type_string = "raw", .max_value_bytes = 256});
  core.addInput("/limelight-cam/robot_orientation_set");
  core.addInput("/SmartDashboard/gyro");
  return core;
}

/// Runs the core's send side after a received frame: whatever it decided must still encode.
inline void drain(fw::nt4::ClientCore& core, std::int64_t now_us) {
  std::string text;
  std::vector<std::uint8_t> binary;
  for (int i = 0; i < 16; ++i) {
    if (core.nextFrame(now_us, text, binary) == fw::nt4::ClientCore::FrameKind::kNone) break;
    core.onFrameWritten(now_us);
  }
}

}  // namespace fovea::fuzz
