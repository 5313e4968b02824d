// Frames over a test's gray buffer for feeding a FramePipeline directly, and one frame's calls as the camera
// thread makes them (robot inputs, then process) with their heap allocations counted.
#pragma once

#include <catch2/catch.hpp>
#include <cstdint>
#include <vector>

#include "fovea/fw/pipeline.hpp"
#include "fovea/hal/camera.hpp"
#include "support/alloc_counter.hpp"

namespace fovea::test {

/// A gray8 frame over `gray` (w x h, no copy) with the recording's index and capture time.
inline hal::Frame grayFrame(const std::vector<std::uint8_t>& gray, int w, int h, std::int64_t index,
                            std::int64_t capture_us = 0) {
  hal::Frame f;
  f.planes.format = PixelFormat::kGray8;
  f.planes.width_px = w;
  f.planes.height_px = h;
  f.planes.plane_count = 1;
  f.planes.planes[0] = GrayView(gray.data(), w, h);
  f.info.source_index = index;
  f.info.capture_us = capture_us;
  return f;
}

/// setRobotInputs then process (which must succeed), counting what the two allocate.
inline AllocCounts processCounted(fw::FramePipeline& p, const fw::RobotInputs& inputs, const hal::Frame& frame) {
  AllocGuard guard;
  p.setRobotInputs(inputs);
  REQUIRE(p.process(frame));
  return guard.counts();
}

}  // namespace fovea::test
