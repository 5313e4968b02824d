// Own loops for YUYV / NV12 / I420 / grey to grey and BGR (libyuv has no pkg-config file in Debian 12).
#include "fovea/hal/decode/pixel_convert.hpp"

#include <algorithm>
#include <cstring>

namespace fovea::hal::decode {

namespace {

bool sameSize(const PlaneSet& in, int width, int height) { return in.width_px == width && in.height_px == height; }

std::uint8_t clamp8(int v) { return static_cast<std::uint8_t>(std::clamp(v, 0, 255)); }

// BT.601 limited range in 8.8 fixed point: 1.164 = 298/256, 1.596 = 409/256, 0.392 = 100/256, 0.813 = 208/256,
// 2.017 = 516/256 (the coefficients of ITU-R BT.601 for 16..235 luma, 16..240 chroma).
Bgr8 yuvToBgr(int y, int u, int v) {
  const int c = 298 * (y - 16) + 128;
  const int d = u - 128;
  const int e = v - 128;
  return Bgr8{clamp8((c + 516 * d) >> 8), clamp8((c - 100 * d - 208 * e) >> 8), clamp8((c + 409 * e) >> 8)};
}

}  // namespace

PlaneSet yuyvPlanes(const std::uint8_t* data, int width_px, int height_px, std::ptrdiff_t stride_bytes) {
  PlaneSet set;
  set.format = PixelFormat::kYuyv;
  set.width_px = width_px;
  set.height_px = height_px;
  set.plane_count = 1;
  set.planes[0] = GrayView(data, 2 * width_px, height_px, stride_bytes);
  return set;
}

Status toGray(const PlaneSet& in, MutableGrayView out) {
  if (!sameSize(in, out.width(), out.height())) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "grey output size differs from the frame",
                                     "frame %dx%d, output %dx%d", in.width_px, in.height_px, out.width(), out.height()));
  }
  const int w = in.width_px;
  switch (in.format) {
    case PixelFormat::kGray8:
    case PixelFormat::kNv12:
    case PixelFormat::kI420:
      for (int y = 0; y < in.height_px; ++y) std::memcpy(out.row(y), in.planes[0].row(y), static_cast<std::size_t>(w));
      return {};
    case PixelFormat::kYuyv:
      for (int y = 0; y < in.height_px; ++y) {
        const std::uint8_t* src = in.planes[0].row(y);
        std::uint8_t* dst = out.row(y);
        for (int x = 0; x < w; ++x) dst[x] = src[2 * x];
      }
      return {};
    default:
      return fail(Errc::kInvalidArgument, "toGray: format has no luma plane to extract (decode MJPG instead)");
  }
}

Status toBgr(const PlaneSet& in, MutableBgrView out) {
  if (!sameSize(in, out.width(), out.height())) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "BGR output size differs from the frame",
                                     "frame %dx%d, output %dx%d", in.width_px, in.height_px, out.width(), out.height()));
  }
  const int w = in.width_px;
  for (int y = 0; y < in.height_px; ++y) {
    Bgr8* dst = out.row(y);
    switch (in.format) {
      case PixelFormat::kGray8: {
        const std::uint8_t* src = in.planes[0].row(y);
        for (int x = 0; x < w; ++x) dst[x] = Bgr8{src[x], src[x], src[x]};
        break;
      }
      case PixelFormat::kBgr8: std::memcpy(dst, in.planes[0].row(y), static_cast<std::size_t>(w) * 3); break;
      case PixelFormat::kYuyv: {
        const std::uint8_t* src = in.planes[0].row(y);
        for (int x = 0; x < w; ++x) {
          const int pair = (x / 2) * 4;
          dst[x] = yuvToBgr(src[2 * x], src[pair + 1], src[pair + 3]);
        }
        break;
      }
      case PixelFormat::kNv12: {
        const std::uint8_t* luma = in.planes[0].row(y);
        const std::uint8_t* uv = in.planes[1].row(y / 2);
        for (int x = 0; x < w; ++x) dst[x] = yuvToBgr(luma[x], uv[(x / 2) * 2], uv[(x / 2) * 2 + 1]);
        break;
      }
      case PixelFormat::kI420: {
        const std::uint8_t* luma = in.planes[0].row(y);
        const std::uint8_t* u = in.planes[1].row(y / 2);
        const std::uint8_t* v = in.planes[2].row(y / 2);
        for (int x = 0; x < w; ++x) dst[x] = yuvToBgr(luma[x], u[x / 2], v[x / 2]);
        break;
      }
      default: return fail(Errc::kInvalidArgument, "toBgr: compressed frames need MjpegDecoder");
    }
  }
  return {};
}

}  // namespace fovea::hal::decode
