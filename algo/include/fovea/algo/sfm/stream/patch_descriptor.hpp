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
#include <cmath>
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

/// The descriptor of the patch around `raw` (level-0 pixels). Bilinear: a pixel-rounded centre moves the
/// comparisons enough to raise the distance of the same place seen again from 9 to 49 bits at the median
/// (patch_descriptor_test.cpp, measured with both); the offsets are whole pixels, so the four weights are the
/// same for every sample and are computed once. Reads are clamped to the level, so a corner near the border is
/// described too (its outer comparisons then see the edge pixels).
[[nodiscard]] inline PatchDescriptor describePatch(const Pyramid& pyr, const Eigen::Vector2f& raw) {
  const int l = pyr.levels() > 1 ? 1 : 0;
  const int step = l == 1 ? 1 : 2;  // the same footprint in the image at either level
  // Level-1 coordinates of a level-0 point: x1 = (x0 - 0.5) / 2 (Pyramid's pixel centres).
  const float fx = std::clamp(l == 1 ? (raw.x() - 0.5f) * 0.5f : raw.x(), -1e6f, 1e6f);
  const float fy = std::clamp(l == 1 ? (raw.y() - 0.5f) * 0.5f : raw.y(), -1e6f, 1e6f);
  const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
  const float ax = fx - static_cast<float>(x0), ay = fy - static_cast<float>(y0);
  const float w00 = (1 - ax) * (1 - ay), w10 = ax * (1 - ay), w01 = (1 - ax) * ay, w11 = ax * ay;
  const int w = pyr.width(l), h = pyr.height(l);
  const int reach = step * kPatchDescriptorRadius;
  const bool inside = x0 - reach >= 0 && y0 - reach >= 0 && x0 + reach + 1 < w && y0 + reach + 1 < h;
  const auto px = [&](int x, int y) {
    return static_cast<float>(inside ? pyr.at(l, x, y) : pyr.at(l, std::clamp(x, 0, w - 1), std::clamp(y, 0, h - 1)));
  };
  const auto at = [&](int dx, int dy) {
    const int x = x0 + step * dx, y = y0 + step * dy;
    return w00 * px(x, y) + w10 * px(x + 1, y) + w01 * px(x, y + 1) + w11 * px(x + 1, y + 1);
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
