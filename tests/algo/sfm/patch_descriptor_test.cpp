// Relocalisation's patch descriptor (patch_descriptor.hpp): the same texture seen again, moved and with fresh
// sensor noise, is near; other places are far; the border is safe.
#include <catch2/catch.hpp>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <vector>

#include "algo/sfm/stream_scene.hpp"
#include "fovea/algo/sfm/stream/patch_descriptor.hpp"

namespace fovea::sfm::stream {
namespace {

constexpr int kWidth = 200;
constexpr int kHeight = 150;

// A smooth texture moved by `shift` pixels, plus +-2 gray levels of noise drawn with `noise_seed`.
Pyramid renderShifted(const Eigen::Vector2d& shift, int noise_seed) {
  std::vector<std::uint8_t> gray(static_cast<std::size_t>(kWidth * kHeight));
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      const double u = (x - shift.x()) / 4.0, v = (y - shift.y()) / 4.0;
      const double noise = 4.0 * (test::StreamScene::hashNoise(x, y, noise_seed) - 0.5);
      const double g = 30 + 190 * test::StreamScene::texture(u, v, 3) + noise;
      gray[static_cast<std::size_t>(y * kWidth + x)] = static_cast<std::uint8_t>(std::clamp(std::lround(g), 0L, 255L));
    }
  }
  auto p = Pyramid::create(kWidth, kHeight, 3);
  REQUIRE(p);
  REQUIRE(p->build(GrayView(gray.data(), kWidth, kHeight)));
  return std::move(*p);
}

}  // namespace

TEST_CASE("patch descriptors match the same place seen again and tell other places apart",
          "[algo][sfm][stream][descriptor]") {
  const Pyramid a = renderShifted({0, 0}, 1);
  // The texture moved by (3.4, -2.2) px with new noise: the same points are at p + shift.
  const Eigen::Vector2d shift(3.4, -2.2);
  const Pyramid b = renderShifted(shift, 2);
  std::vector<int> same, other;
  for (int y = 30; y <= 120; y += 15) {
    for (int x = 30; x <= 170; x += 20) {
      const Eigen::Vector2f p(static_cast<float>(x), static_cast<float>(y));
      const PatchDescriptor da = describePatch(a, p);
      same.push_back(hammingDistance(da, describePatch(b, p + shift.cast<float>())));
      // A place 40 px away (beyond the 16 px footprint): unrelated texture.
      other.push_back(hammingDistance(da, describePatch(b, p + shift.cast<float>() + Eigen::Vector2f(40, 0))));
    }
  }
  std::sort(same.begin(), same.end());
  std::sort(other.begin(), other.end());
  const int same_median = same[same.size() / 2], same_worst = same.back();
  const int other_median = other[other.size() / 2], other_best = other.front();
  INFO("same place: median " << same_median << " worst " << same_worst << "; another place: median " << other_median
                             << " best " << other_best << " (of 256 bits)");
  // Relocalisation accepts matches within 64 bits: the same place must be well inside, another well outside.
  CHECK(same_median < 32);
  CHECK(same_worst <= 64);
  CHECK(other_median > 96);
  CHECK(other_best > 64);
}

TEST_CASE("patch descriptors near and beyond the image border stay defined", "[algo][sfm][stream][descriptor]") {
  const Pyramid a = renderShifted({0, 0}, 1);
  // Reads are clamped to the image (out-of-bounds reads would show in the sanitizer builds). A point at an
  // image corner still sees texture: some comparison is "<".
  for (const Eigen::Vector2f& p : {Eigen::Vector2f(0, 0), Eigen::Vector2f(kWidth - 1, kHeight - 1)}) {
    CHECK(hammingDistance(describePatch(a, p), PatchDescriptor{}) > 0);
  }
  // A point so far beyond an image corner that its whole footprint clamps to that corner pixel: every
  // comparison is between equal values, so no bit is set. (Beyond one edge only, the footprint still runs
  // along that edge's pixels and sets bits.)
  for (const Eigen::Vector2f& p : {Eigen::Vector2f(-60, -70), Eigen::Vector2f(kWidth + 50, -40)}) {
    CHECK(hammingDistance(describePatch(a, p), PatchDescriptor{}) == 0);
  }
  // One pyramid level: the same footprint sampled at level 0 (every other pixel).
  std::vector<std::uint8_t> gray(static_cast<std::size_t>(kWidth * kHeight), 100);
  auto one = Pyramid::create(kWidth, kHeight, 1);
  REQUIRE(one);
  REQUIRE(one->build(GrayView(gray.data(), kWidth, kHeight)));
  CHECK(hammingDistance(describePatch(*one, {50, 50}), PatchDescriptor{}) == 0);  // flat: no comparison is "<"
}

}  // namespace fovea::sfm::stream
