// The simulator's hash (private to hal/sim): the renderer's textures and noise seeds, fovea sim's gyro noise.
#pragma once

#include <cstdint>

namespace fovea::hal::sim {

/// splitmix64 (Steele, Lea, Flood 2014): a fast, well-mixed hash of 64-bit values.
inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

}  // namespace fovea::hal::sim
