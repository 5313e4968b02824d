// Binary patch descriptors for relocalisation: 256 intensity comparisons between point pairs around a corner
// (the BRIEF idea, Calonder et al. 2010), sampled on the pyramid's level 1, whose 2x2 mean is the smoothing the
// comparisons need against sensor noise. The pairs are drawn once, at compile time, from a fixed generator.
// Neither rotation nor scale invariant, on purpose: relocalisation looks for the map from near where it was
// lost (the same robot, moments later, camera upright), not from anywhere, and invariance would cost both time
// and distinctiveness.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>

#include "fovea/algo/sfm/stream/klt.hpp"

namespace fovea::sfm::stream {

struct PatchDescriptor {
  std::array<std::uint64_t, 4> words{};
};

inline constexpr int kPatchDescriptorBits = 256;
inline constexpr int kPatchDescriptorRadius = 8;  ///< in level-1 pixels: 16 px at level 0

namespace patch_descriptor_detail {

struct Offsets {
  std::int8_t ax, ay, bx, by;
};

// The comparison pairs: both points uniform in the disc of kPatchDescriptorRadius, a pair's points distinct.
// The generator is splitmix64, only so the pattern is the same on every build.
constexpr std::array<Offsets, kPatchDescriptorBits> makePattern() {
  std::array<Offsets, kPatchDescriptorBits> out{};
  std::uint64_t state = 0x9E3779B97F4A7C15ull;
  const auto next = [&state]() {
    state += 0x9E3779B97F4A7C15ull;
    std::uint64_t z = state;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  };
  constexpr int r = kPatchDescriptorRadius;
  const auto point = [&](std::int8_t& x, std::int8_t& y) {
    for (;;) {
      const int px = static_cast<int>(next() % (2 * r + 1)) - r, py = static_cast<int>(next() % (2 * r + 1)) - r;
      if (px * px + py * py <= r * r) {
        x = static_cast<std::int8_t>(px);
        y = static_cast<std::int8_t>(py);
        return;
      }
    }
  };
  for (Offsets& o : out) {
    do {
      point(o.ax, o.ay);
      point(o.bx, o.by);
    } while (o.ax == o.bx && o.ay == o.by);
  }
  return out;
}

inline constexpr std::array<Offsets, kPatchDescriptorBits> kPattern = makePattern();

}  // namespace patch_descriptor_detail

/// The descriptor of the patch around `raw` (level-0 pixels). Samples are clamped to the level, so a corner
/// near the border is described too (its outer comparisons then see the edge pixels).
[[nodiscard]] inline PatchDescriptor describePatch(const Pyramid& pyr, const Eigen::Vector2f& raw) {
  const int l = pyr.levels() > 1 ? 1 : 0;
  const float step = l == 1 ? 1.0f : 2.0f;  // the same footprint in the image at either level
  // Level-1 coordinates of a level-0 point: x1 = (x0 - 0.5) / 2 (Pyramid's pixel centres).
  const float cx = l == 1 ? (raw.x() - 0.5f) * 0.5f : raw.x();
  const float cy = l == 1 ? (raw.y() - 0.5f) * 0.5f : raw.y();
  const float max_x = static_cast<float>(pyr.width(l)) - 1.001f, max_y = static_cast<float>(pyr.height(l)) - 1.001f;
  const auto at = [&](int dx, int dy) {
    const float x = std::clamp(cx + step * static_cast<float>(dx), 0.0f, max_x);
    const float y = std::clamp(cy + step * static_cast<float>(dy), 0.0f, max_y);
    return pyr.sample(l, x, y);
  };
  PatchDescriptor d;
  for (int i = 0; i < kPatchDescriptorBits; ++i) {
    const auto& o = patch_descriptor_detail::kPattern[static_cast<std::size_t>(i)];
    if (at(o.ax, o.ay) < at(o.bx, o.by)) d.words[static_cast<std::size_t>(i / 64)] |= std::uint64_t{1} << (i % 64);
  }
  return d;
}

/// Bits that differ, 0..256.
[[nodiscard]] inline int hammingDistance(const PatchDescriptor& a, const PatchDescriptor& b) {
  int d = 0;
  for (std::size_t w = 0; w < a.words.size(); ++w) d += std::popcount(a.words[w] ^ b.words[w]);
  return d;
}

}  // namespace fovea::sfm::stream
