// Tests of YUYV / NV12 / I420 to grey and BGR conversion against hand-computed BT.601 values.
#include "fovea/hal/decode/pixel_convert.hpp"

#include <catch2/catch.hpp>
#include <cstdint>
#include <vector>

#include "support/alloc_counter.hpp"

namespace {

using fovea::Bgr8;
using fovea::GrayView;
using fovea::hal::decode::toBgr;
using fovea::hal::decode::toGray;
using fovea::hal::decode::yuyvPlanes;

// BT.601 limited range in floating point, the reference the fixed-point loops must match within 1 level.
Bgr8 reference(int y, int u, int v) {
  auto clamp = [](double x) { return static_cast<std::uint8_t>(x < 0 ? 0 : (x > 255 ? 255 : x + 0.5)); };
  const double c = 1.164 * (y - 16);
  return Bgr8{clamp(c + 2.017 * (u - 128)), clamp(c - 0.392 * (u - 128) - 0.813 * (v - 128)),
              clamp(c + 1.596 * (v - 128))};
}

bool near(const Bgr8& a, const Bgr8& b) {
  return std::abs(a.b - b.b) <= 1 && std::abs(a.g - b.g) <= 1 && std::abs(a.r - b.r) <= 1;
}

}  // namespace

TEST_CASE("YUYV converts to grey and BGR per BT.601", "[hal][decode]") {
  constexpr int kW = 8, kH = 2;
  // Each pixel pair: Y0 U Y1 V; stride padded by 4 bytes.
  const int stride = 2 * kW + 4;
  std::vector<std::uint8_t> yuyv(static_cast<std::size_t>(stride) * kH);
  const int ys[kW] = {16, 235, 128, 60, 200, 90, 30, 180};
  const int us[kW / 2] = {128, 90, 200, 16};
  const int vs[kW / 2] = {128, 240, 60, 128};
  for (int row = 0; row < kH; ++row) {
    for (int x = 0; x < kW; ++x) {
      yuyv[row * stride + 2 * x] = static_cast<std::uint8_t>(ys[x]);
      yuyv[row * stride + 2 * x + 1] = static_cast<std::uint8_t>(x % 2 == 0 ? us[x / 2] : vs[x / 2]);
    }
  }
  const auto planes = yuyvPlanes(yuyv.data(), kW, kH, stride);
  std::vector<std::uint8_t> gray(kW * kH);
  std::vector<Bgr8> bgr(kW * kH);
  std::uint64_t allocations = 0;
  bool converted = false;
  {
    fovea::test::AllocGuard guard;
    converted = toGray(planes, fovea::MutableGrayView(gray.data(), kW, kH)).has_value() &&
                toBgr(planes, fovea::MutableBgrView(bgr.data(), kW, kH)).has_value();
    allocations = guard.counts().allocations;
  }
  REQUIRE(converted);
  CHECK(allocations == 0);
  for (int x = 0; x < kW; ++x) {
    CHECK(gray[kW + x] == ys[x]);
    INFO("pixel " << x);
    CHECK(near(bgr[kW + x], reference(ys[x], us[x / 2], vs[x / 2])));
  }
  CHECK(bgr[0] == Bgr8{0, 0, 0});        // Y 16, neutral chroma: black
  CHECK(bgr[1].g >= 254);                // Y 235 with V 240: red-shifted but bright
}

TEST_CASE("NV12 and I420 give the same BGR as YUYV of the same samples", "[hal][decode][nomalloc]") {
  constexpr int kW = 6, kH = 4;
  std::vector<std::uint8_t> y(kW * kH), uv(kW * kH / 2), u(kW * kH / 4), v(kW * kH / 4);
  for (int i = 0; i < kW * kH; ++i) y[i] = static_cast<std::uint8_t>(20 + 9 * i);
  for (int i = 0; i < kW * kH / 4; ++i) {
    u[i] = static_cast<std::uint8_t>(60 + 30 * i);
    v[i] = static_cast<std::uint8_t>(200 - 25 * i);
    uv[2 * i] = u[i];
    uv[2 * i + 1] = v[i];
  }
  const auto nv12 = fovea::nv12Planes(GrayView(y.data(), kW, kH), GrayView(uv.data(), kW, kH / 2));
  const auto i420 = fovea::i420Planes(GrayView(y.data(), kW, kH), GrayView(u.data(), kW / 2, kH / 2),
                                      GrayView(v.data(), kW / 2, kH / 2));
  std::vector<Bgr8> a(kW * kH), b(kW * kH);
  std::vector<std::uint8_t> gray(kW * kH);
  bool converted = true;
  std::uint64_t allocations = 0;
  {
    fovea::test::AllocGuard guard;
    for (int frame = 0; frame < 50; ++frame) {
      converted = converted && toBgr(nv12, fovea::MutableBgrView(a.data(), kW, kH)).has_value();
      converted = converted && toBgr(i420, fovea::MutableBgrView(b.data(), kW, kH)).has_value();
      converted = converted && toGray(nv12, fovea::MutableGrayView(gray.data(), kW, kH)).has_value();
    }
    allocations = guard.counts().allocations;
  }
  REQUIRE(converted);
  CHECK(allocations == 0);
  CHECK(a == b);
  CHECK(gray == y);
  for (int row = 0; row < kH; ++row) {
    for (int x = 0; x < kW; ++x) {
      const int c = (row / 2) * (kW / 2) + x / 2;
      CHECK(near(a[row * kW + x], reference(y[row * kW + x], u[c], v[c])));
    }
  }
}

TEST_CASE("Conversions refuse mismatched sizes and compressed input", "[hal][decode]") {
  std::vector<std::uint8_t> buffer(64);
  const auto gray = fovea::grayPlanes(GrayView(buffer.data(), 8, 8));
  std::vector<std::uint8_t> out(16);
  auto wrong = toGray(gray, fovea::MutableGrayView(out.data(), 4, 4));
  REQUIRE_FALSE(wrong);
  CHECK(wrong.error().code == fovea::Errc::kInvalidArgument);
  fovea::PlaneSet mjpeg;
  mjpeg.format = fovea::PixelFormat::kMjpeg;
  mjpeg.width_px = 4;
  mjpeg.height_px = 4;
  CHECK_FALSE(toGray(mjpeg, fovea::MutableGrayView(out.data(), 4, 4)));
}
