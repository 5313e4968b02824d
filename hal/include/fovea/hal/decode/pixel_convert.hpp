// Conversions of uncompressed camera formats (YUYV, NV12, I420, grey) to the grey and BGR planes pipelines read.
#pragma once

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"

namespace fovea::hal::decode {

/// Writes the luma of `in` (kGray8, kYuyv, kNv12 or kI420) into `out`, which must have the same size.
/// kInvalidArgument for a size mismatch or a format without luma (kMjpeg: use MjpegDecoder). No allocation.
[[nodiscard]] Status toGray(const PlaneSet& in, MutableGrayView out);

/// Converts `in` (kGray8, kBgr8, kYuyv, kNv12 or kI420) to BGR in `out` (same size). YUV is read as BT.601
/// limited range, the range UVC cameras and vivid send, with the integer coefficients of ITU-R BT.601
/// (R = 1.164 (Y - 16) + 1.596 (V - 128), G = 1.164 (Y - 16) - 0.392 (U - 128) - 0.813 (V - 128),
/// B = 1.164 (Y - 16) + 2.017 (U - 128)) in 8.8 fixed point. No allocation.
[[nodiscard]] Status toBgr(const PlaneSet& in, MutableBgrView out);

/// Plane set of a packed YUYV buffer (`stride_bytes` >= 2 * width).
[[nodiscard]] PlaneSet yuyvPlanes(const std::uint8_t* data, int width_px, int height_px, std::ptrdiff_t stride_bytes);

}  // namespace fovea::hal::decode
