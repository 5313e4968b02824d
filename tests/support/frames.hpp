// hal::Frame views over test images (no copy), for feeding pipelines directly.
#pragma once

#include <cstddef>
#include <cstdint>

#include "fovea/hal/camera.hpp"

namespace fovea::test {

/// A one-plane BGR frame over interleaved B, G, R bytes with `stride` bytes per row.
inline hal::Frame bgrFrame(const std::uint8_t* pixels, int width, int height, std::ptrdiff_t stride) {
  hal::Frame f;
  f.planes.format = PixelFormat::kBgr8;
  f.planes.width_px = width;
  f.planes.height_px = height;
  f.planes.plane_count = 1;
  f.planes.planes[0] = GrayView(pixels, 3 * width, height, stride);
  return f;
}

}  // namespace fovea::test
