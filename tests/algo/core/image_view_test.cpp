// Tests for fovea/algo/core/image_view.hpp: strides, sub-views, const conversion, plane sets.
#include "fovea/algo/core/image_view.hpp"

#include <catch2/catch.hpp>
#include <vector>

TEST_CASE("ImageView addresses pixels through a padded stride", "[algo][core]") {
  constexpr int kWidth = 5, kHeight = 3, kStride = 8;
  std::vector<std::uint8_t> buffer(kStride * kHeight, 0);
  fovea::MutableGrayView view(buffer.data(), kWidth, kHeight, kStride);
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) view(x, y) = static_cast<std::uint8_t>(10 * y + x);
  CHECK(buffer[2 * kStride + 4] == 24);
  CHECK(buffer[kWidth] == 0);  // padding untouched
  CHECK_FALSE(view.contiguous());
  CHECK(fovea::MutableGrayView(buffer.data(), kWidth, kHeight).contiguous());
}

TEST_CASE("Sub-views share pixels and stride", "[algo][core]") {
  std::vector<std::uint8_t> buffer(6 * 4);
  for (std::size_t i = 0; i < buffer.size(); ++i) buffer[i] = static_cast<std::uint8_t>(i);
  const fovea::GrayView view(buffer.data(), 6, 4);
  REQUIRE(view.contains({1, 2, 3, 2}));
  CHECK_FALSE(view.contains({4, 2, 3, 2}));
  CHECK_FALSE(view.contains({-1, 0, 1, 1}));
  const fovea::GrayView sub = view.sub({1, 2, 3, 2});
  CHECK(sub.width() == 3);
  CHECK(sub.height() == 2);
  CHECK(sub.strideBytes() == 6);
  CHECK(sub(0, 0) == 13);
  CHECK(sub(2, 1) == 21);
  CHECK(view.sub({0, 0, 0, 0}).empty());
}

TEST_CASE("A mutable view converts to a const view of the same pixels", "[algo][core]") {
  std::vector<fovea::Bgr8> pixels(4, {1, 2, 3});
  fovea::MutableBgrView mutable_view(pixels.data(), 2, 2);
  const fovea::BgrView const_view = mutable_view;
  mutable_view(1, 1).r = 99;
  CHECK(const_view(1, 1).r == 99);
  CHECK(const_view.strideBytes() == 6);
}

TEST_CASE("Plane sets expose the luma plane where the format has one", "[algo][core]") {
  std::vector<std::uint8_t> y(8 * 4, 7), uv(8 * 2, 128);
  const fovea::PlaneSet nv12 = fovea::nv12Planes({y.data(), 8, 4}, {uv.data(), 8, 2});
  CHECK(nv12.format == fovea::PixelFormat::kNv12);
  CHECK(nv12.plane_count == 2);
  CHECK(nv12.luma().data() == y.data());
  fovea::PlaneSet yuyv;
  yuyv.format = fovea::PixelFormat::kYuyv;
  CHECK(yuyv.luma().empty());
}
