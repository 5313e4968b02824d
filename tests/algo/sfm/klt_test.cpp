// The streaming front-end's tracker (klt.hpp, trackPoint): pyramidal KLT between consecutive frames, on a moving
// texture with exact truth; and its refusals (a flat patch, a point at the image edge).
#include <catch2/catch.hpp>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <vector>

#include "algo/sfm/stream_scene.hpp"
#include "fovea/algo/sfm/stream/klt.hpp"

namespace fovea::sfm::stream {
namespace {

constexpr int kWidth = 160;
constexpr int kHeight = 120;

// Frame k: a smooth texture moved by k * shift pixels, plus per-frame sensor noise of +-2 gray levels.
void renderShifted(int k, const Eigen::Vector2d& shift, std::vector<std::uint8_t>& gray) {
  gray.resize(static_cast<std::size_t>(kWidth * kHeight));
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      const double u = (x - shift.x() * k) / 5.0, v = (y - shift.y() * k) / 5.0;
      const double noise = 4.0 * (test::StreamScene::hashNoise(x, y, 1000 + k) - 0.5);
      const double g = 30 + 190 * test::StreamScene::texture(u, v, 7) + noise;
      gray[static_cast<std::size_t>(y * kWidth + x)] = static_cast<std::uint8_t>(std::clamp(std::lround(g), 0L, 255L));
    }
  }
}

Pyramid pyramidOf(const std::vector<std::uint8_t>& gray) {
  auto p = Pyramid::create(kWidth, kHeight, 3);
  REQUIRE(p);
  REQUIRE(p->build(GrayView(gray.data(), kWidth, kHeight)));
  return std::move(*p);
}

}  // namespace

TEST_CASE("KLT follows a moving texture frame to frame over 80 frames", "[algo][sfm][stream][klt]") {
  const Eigen::Vector2d shift(0.31, 0.17);  // px per frame: 24.8 x 13.6 px over the 80 frames
  constexpr int kFrames = 80;
  std::vector<std::uint8_t> gray;
  renderShifted(0, shift, gray);
  Pyramid prev = pyramidOf(gray);
  std::vector<Eigen::Vector2f> start, pos;
  for (int y = 25; y <= 75; y += 10) {
    for (int x = 25; x <= 100; x += 15) start.emplace_back(static_cast<float>(x), static_cast<float>(y));
  }
  pos = start;
  std::vector<std::uint8_t> alive(start.size(), 1);
  const KltOptions o;
  for (int k = 1; k <= kFrames; ++k) {
    renderShifted(k, shift, gray);
    Pyramid cur = pyramidOf(gray);
    for (std::size_t i = 0; i < start.size(); ++i) {
      Eigen::Vector2f p = pos[i];  // the previous position as the guess: 0.35 px off
      if (alive[i] && trackPoint(prev, cur, pos[i], p, o)) {
        pos[i] = p;
      } else {
        alive[i] = 0;
      }
    }
    prev = std::move(cur);
  }
  std::vector<double> err;
  for (std::size_t i = 0; i < start.size(); ++i) {
    if (alive[i]) err.push_back((pos[i].cast<double>() - (start[i].cast<double>() + kFrames * shift)).norm());
  }
  REQUIRE(err.size() >= start.size() * 9 / 10);
  std::sort(err.begin(), err.end());
  INFO("error after " << kFrames << " frames: median " << err[err.size() / 2] << " px, worst " << err.back() << " px");
  // Measured 0.083 px median: each frame's alignment error (noise, bilinear resampling) adds up along a
  // chained track; far under the 2.5 px the mapper's PnP accepts.
  CHECK(err[err.size() / 2] < 0.15);
  CHECK(err.back() < 0.5);
}

TEST_CASE("KLT refuses a flat patch and a point at the image edge, and takes a pyramid's worth of motion",
          "[algo][sfm][stream][klt]") {
  std::vector<std::uint8_t> gray;
  renderShifted(0, Eigen::Vector2d::Zero(), gray);
  const Pyramid frame0 = pyramidOf(gray);
  renderShifted(1, Eigen::Vector2d(6.0, -4.0), gray);  // a jump of 7.2 px: the coarse levels carry it
  const Pyramid moved = pyramidOf(gray);
  const KltOptions o;

  Eigen::Vector2f p(80.0f, 60.0f);
  REQUIRE(trackPoint(frame0, moved, Eigen::Vector2f(80.0f, 60.0f), p, o));
  CHECK(std::abs(p.x() - 86.0f) < 0.1f);
  CHECK(std::abs(p.y() - 56.0f) < 0.1f);

  Eigen::Vector2f edge(3.0f, 60.0f);
  CHECK_FALSE(trackPoint(frame0, moved, Eigen::Vector2f(3.0f, 60.0f), edge, o));  // the window does not fit
  CHECK(edge == Eigen::Vector2f(3.0f, 60.0f));

  std::vector<std::uint8_t> flat(static_cast<std::size_t>(kWidth * kHeight), 128);
  const Pyramid blank = pyramidOf(flat);
  Eigen::Vector2f q(80.0f, 60.0f);
  CHECK_FALSE(trackPoint(blank, moved, Eigen::Vector2f(80.0f, 60.0f), q, o));
  CHECK(q == Eigen::Vector2f(80.0f, 60.0f));  // left alone on failure
}

TEST_CASE("KLT with skip_flat_coarse_levels tracks texture that only the finest level sees", "[algo][sfm][stream][klt]") {
  // Each 2x2 block is (+a, -a; -a, +a) around 128 with its own a: level 0 is all texture, and the 2x2 means of
  // the coarser levels are exactly 128, flat (what a blurred floor's fine grain comes close to).
  std::vector<std::uint8_t> gray(static_cast<std::size_t>(kWidth * kHeight));
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      const double a = 20 + 60 * test::StreamScene::hashNoise(x / 2, y / 2, 5);
      const double sign = ((x + y) % 2 == 0) ? 1.0 : -1.0;
      gray[static_cast<std::size_t>(y * kWidth + x)] = static_cast<std::uint8_t>(std::lround(128 + sign * a));
    }
  }
  const Pyramid frame = pyramidOf(gray);
  const Eigen::Vector2f truth(80.0f, 60.0f);
  KltOptions o;
  Eigen::Vector2f strict(80.3f, 59.8f);  // a guess 0.36 px off
  CHECK_FALSE(trackPoint(frame, frame, truth, strict, o));  // level 2 is flat: the point fails there
  CHECK(strict == Eigen::Vector2f(80.3f, 59.8f));
  o.skip_flat_coarse_levels = true;
  Eigen::Vector2f lenient(80.3f, 59.8f);
  REQUIRE(trackPoint(frame, frame, truth, lenient, o));
  // Measured 0.050 px: bilinear sampling of a one-pixel checker is far from linear between pixels, so the
  // Gauss-Newton steps shrink before the 0.02 px stop; what matters here is that it converges at all.
  CHECK((lenient - truth).norm() < 0.1f);

  // Level 0 still decides: a flat image fails either way.
  std::vector<std::uint8_t> flat(static_cast<std::size_t>(kWidth * kHeight), 128);
  const Pyramid blank = pyramidOf(flat);
  Eigen::Vector2f q(80.0f, 60.0f);
  CHECK_FALSE(trackPoint(blank, blank, truth, q, o));
}

}  // namespace fovea::sfm::stream
