// MJPG frames decoded into preallocated planes with libjpeg-turbo: luma only for grey pipelines, BGR for colour.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"

namespace fovea::hal::decode {

/// What a JPEG header says about the image.
struct JpegHeader {
  int width_px = 0;
  int height_px = 0;
  int subsampling = -1;  ///< TurboJPEG's TJSAMP_* (0 = 4:4:4, 1 = 4:2:2, 2 = 4:2:0, 3 = grey)
};

/// One TurboJPEG decompressor. Not thread-safe: one per camera. Decoding writes into the caller's planes (their
/// size must be the JPEG's), so no image buffer is allocated per frame; libjpeg-turbo's own working memory
/// (its per-image pools, a few small blocks) is taken and given back inside each call.
/// Corrupt or truncated data is an error (kBadInput), never a partly grey image: warnings stop the decoder.
class MjpegDecoder {
 public:
  /// kIo when TurboJPEG cannot make a decompressor.
  [[nodiscard]] static Expected<MjpegDecoder> create();
  MjpegDecoder(MjpegDecoder&& other) noexcept;
  MjpegDecoder& operator=(MjpegDecoder&& other) noexcept;
  MjpegDecoder(const MjpegDecoder&) = delete;
  MjpegDecoder& operator=(const MjpegDecoder&) = delete;
  ~MjpegDecoder();

  /// Reads the header only. kBadInput when it is not a JPEG.
  [[nodiscard]] Expected<JpegHeader> header(std::span<const std::uint8_t> jpeg);
  /// Decodes the luma channel into `out` (its size must equal the JPEG's): kBadInput for corrupt, truncated or
  /// mis-sized frames, with TurboJPEG's reason in the context.
  [[nodiscard]] Status decodeGray(std::span<const std::uint8_t> jpeg, MutableGrayView out);
  /// Decodes to interleaved B, G, R into `out` (its size must equal the JPEG's). Errors as decodeGray.
  [[nodiscard]] Status decodeBgr(std::span<const std::uint8_t> jpeg, MutableBgrView out);

 private:
  explicit MjpegDecoder(void* handle) : handle_(handle) {}
  Status decode(std::span<const std::uint8_t> jpeg, std::uint8_t* out, int width, int height,
                std::ptrdiff_t stride, int pixel_format);
  void reset();
  void* handle_ = nullptr;  // tjhandle
};

}  // namespace fovea::hal::decode
