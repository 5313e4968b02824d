// Non-owning views of pixels (data, size, stride in bytes) and plane sets for the camera formats fovea reads.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "fovea/algo/core/assert.hpp"

namespace fovea {

/// Three interleaved 8-bit channels in OpenCV's order (blue, green, red).
struct Bgr8 {
  std::uint8_t b = 0, g = 0, r = 0;
  friend bool operator==(const Bgr8&, const Bgr8&) = default;
};
static_assert(sizeof(Bgr8) == 3, "Bgr8 must be tightly packed to alias an interleaved row");

/// A rectangle of pixels: x, y of the top-left pixel, width and height, all in pixels.
struct PixelRect {
  int x = 0, y = 0, width = 0, height = 0;
  friend bool operator==(const PixelRect&, const PixelRect&) = default;
};

/// A non-owning 2D view of pixels of type T. Rows are `stride_bytes` apart, which is at least
/// width * sizeof(T) (drivers pad rows). `ImageView<const T>` is the read-only form; a mutable view converts
/// to it implicitly. Copying a view never copies pixels.
template <class T>
class ImageView {
 public:
  using Pixel = T;
  using Byte = std::conditional_t<std::is_const_v<T>, const std::byte, std::byte>;

  constexpr ImageView() = default;
  /// `data` points at pixel (0, 0); `stride_bytes` 0 means tightly packed rows.
  constexpr ImageView(T* data, int width, int height, std::ptrdiff_t stride_bytes = 0)
      : data_(data),
        width_(width),
        height_(height),
        stride_bytes_(stride_bytes != 0 ? stride_bytes : static_cast<std::ptrdiff_t>(width) * sizeof(T)) {
    FOVEA_ASSERT(width >= 0 && height >= 0, "image size must not be negative");
    FOVEA_ASSERT(stride_bytes_ >= static_cast<std::ptrdiff_t>(width) * static_cast<std::ptrdiff_t>(sizeof(T)),
                 "stride shorter than a row");
  }

  /// A mutable view converts to a const one.
  template <class U>
    requires(std::is_same_v<const U, T> && !std::is_same_v<U, T>)
  constexpr ImageView(const ImageView<U>& other)  // NOLINT(google-explicit-constructor): const view of a view
      : data_(other.data()), width_(other.width()), height_(other.height()), stride_bytes_(other.strideBytes()) {}

  [[nodiscard]] constexpr T* data() const { return data_; }
  [[nodiscard]] constexpr int width() const { return width_; }
  [[nodiscard]] constexpr int height() const { return height_; }
  [[nodiscard]] constexpr std::ptrdiff_t strideBytes() const { return stride_bytes_; }
  [[nodiscard]] constexpr bool empty() const { return data_ == nullptr || width_ == 0 || height_ == 0; }
  [[nodiscard]] constexpr bool contiguous() const {
    return stride_bytes_ == static_cast<std::ptrdiff_t>(width_) * static_cast<std::ptrdiff_t>(sizeof(T));
  }

  /// Pointer to the first pixel of row `y`.
  [[nodiscard]] T* row(int y) const {
    FOVEA_ASSERT(y >= 0 && y < height_, "row out of range");
    return reinterpret_cast<T*>(reinterpret_cast<Byte*>(data_) + static_cast<std::ptrdiff_t>(y) * stride_bytes_);
  }

  /// Pixel at column x, row y.
  [[nodiscard]] T& operator()(int x, int y) const {
    FOVEA_ASSERT(x >= 0 && x < width_, "column out of range");
    return row(y)[x];
  }

  /// True when `rect` lies entirely inside the view.
  [[nodiscard]] constexpr bool contains(const PixelRect& rect) const {
    return rect.x >= 0 && rect.y >= 0 && rect.width >= 0 && rect.height >= 0 && rect.x + rect.width <= width_ &&
           rect.y + rect.height <= height_;
  }

  /// A view of the rectangle `rect` of this view, sharing its pixels and stride. The caller checks
  /// `contains(rect)` first; outside it is a bug.
  [[nodiscard]] ImageView sub(const PixelRect& rect) const {
    FOVEA_ASSERT(contains(rect), "sub-view outside the image");
    if (rect.width == 0 || rect.height == 0) return ImageView(data_, 0, 0, stride_bytes_);
    return ImageView(row(rect.y) + rect.x, rect.width, rect.height, stride_bytes_);
  }

 private:
  T* data_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  std::ptrdiff_t stride_bytes_ = 0;
};

using GrayView = ImageView<const std::uint8_t>;
using MutableGrayView = ImageView<std::uint8_t>;
using BgrView = ImageView<const Bgr8>;
using MutableBgrView = ImageView<Bgr8>;

/// Pixel layouts a camera can hand over. The names follow V4L2's fourcc names.
enum class PixelFormat : std::uint8_t {
  kGray8,  ///< one 8-bit luma plane
  kBgr8,   ///< one interleaved B, G, R plane
  kYuyv,   ///< one packed plane Y0 U Y1 V (4:2:2), 2 bytes per pixel
  kNv12,   ///< a Y plane and an interleaved UV plane at half width and half height (4:2:0)
  kI420,   ///< Y, U and V planes, U and V at half width and half height (4:2:0)
  kMjpeg,  ///< compressed: one plane of `bytes` bytes, width and height from the stream
};

/// The planes of one frame in one pixel format. Views are bytes; their width is in bytes per row
/// (2 * width for YUYV and the NV12 UV plane), so every plane is an ImageView<const uint8_t>.
struct PlaneSet {
  static constexpr int kMaxPlanes = 3;

  PixelFormat format = PixelFormat::kGray8;
  int width_px = 0;   ///< image width in pixels
  int height_px = 0;  ///< image height in pixels
  int plane_count = 0;
  GrayView planes[kMaxPlanes] = {};
  std::size_t bytes = 0;  ///< used bytes for compressed formats (kMjpeg), 0 otherwise

  /// The luma plane where the format has one (gray, YUYV excluded since its luma is interleaved).
  [[nodiscard]] GrayView luma() const {
    switch (format) {
      case PixelFormat::kGray8:
      case PixelFormat::kNv12:
      case PixelFormat::kI420: return planes[0];
      default: return {};
    }
  }
};

/// Plane set for a tightly or loosely packed gray image.
inline PlaneSet grayPlanes(GrayView gray) {
  PlaneSet set;
  set.format = PixelFormat::kGray8;
  set.width_px = gray.width();
  set.height_px = gray.height();
  set.plane_count = 1;
  set.planes[0] = gray;
  return set;
}

/// Plane set for NV12 with the UV plane given as a byte view (width = 2 * ceil(width / 2) bytes).
inline PlaneSet nv12Planes(GrayView y, GrayView uv) {
  PlaneSet set;
  set.format = PixelFormat::kNv12;
  set.width_px = y.width();
  set.height_px = y.height();
  set.plane_count = 2;
  set.planes[0] = y;
  set.planes[1] = uv;
  return set;
}

/// Plane set for I420 (Y, U, V planes).
inline PlaneSet i420Planes(GrayView y, GrayView u, GrayView v) {
  PlaneSet set;
  set.format = PixelFormat::kI420;
  set.width_px = y.width();
  set.height_px = y.height();
  set.plane_count = 3;
  set.planes[0] = y;
  set.planes[1] = u;
  set.planes[2] = v;
  return set;
}

}  // namespace fovea
