// MJPG frames decoded into preallocated planes with libjpeg-turbo: luma only for grey pipelines, BGR for colour.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"

namespace fovea::hal::decode {

/// What a JPEG header says about the image.
struct JpegHeader {
  int width_px = 0;
  int height_px = 0;
  int subsampling = -1;  ///< TurboJPEG's TJSAMP_* numbering (0 = 4:4:4, 1 = 4:2:2, 2 = 4:2:0, 3 = grey, 4 = 4:4:0, 5 = 4:1:1)
};

/// One libjpeg decompressor with its working memory in an arena reserved at create(): decoding a frame takes
/// no heap memory (libjpeg's per-image pools are bump allocations in the arena, released at the end of each
/// frame). Writes into the caller's planes (their size must be the JPEG's). Not thread-safe: one per camera.
/// Corrupt or truncated data is an error (kBadInput), never a partly grey image: warnings stop the decoder.
/// Multi-scan streams (progressive, non-interleaved) need whole-image buffers and are refused: UVC cameras
/// send baseline single-scan frames.
class MjpegDecoder {
 public:
  /// Working memory for one frame: 1280x720 4:2:2 takes 36 KiB (measured by the [nomalloc] test, which prints
  /// it); it grows with the width, so 4 MiB leaves room for any UVC mode.
  static constexpr std::size_t kDefaultArenaBytes = 4u << 20;

  /// kIo when libjpeg cannot make a decompressor.
  [[nodiscard]] static Expected<MjpegDecoder> create(std::size_t arena_bytes = kDefaultArenaBytes);
  MjpegDecoder(MjpegDecoder&& other) noexcept;
  MjpegDecoder& operator=(MjpegDecoder&& other) noexcept;
  MjpegDecoder(const MjpegDecoder&) = delete;
  MjpegDecoder& operator=(const MjpegDecoder&) = delete;
  ~MjpegDecoder();

  /// Reads the header only. kBadInput when it is not a JPEG.
  [[nodiscard]] Expected<JpegHeader> header(std::span<const std::uint8_t> jpeg);
  /// Decodes the luma channel into `out` (its size must equal the JPEG's): kBadInput for corrupt, truncated or
  /// mis-sized frames, with libjpeg's reason in the context.
  [[nodiscard]] Status decodeGray(std::span<const std::uint8_t> jpeg, MutableGrayView out);
  /// Decodes to interleaved B, G, R into `out` (its size must equal the JPEG's). Errors as decodeGray.
  [[nodiscard]] Status decodeBgr(std::span<const std::uint8_t> jpeg, MutableBgrView out);

  /// The most arena bytes one frame has needed so far (for the footprint line and the tests).
  [[nodiscard]] std::size_t arenaPeakBytes() const;

 private:
  struct State;
  explicit MjpegDecoder(std::unique_ptr<State> state);
  Status decode(std::span<const std::uint8_t> jpeg, std::uint8_t* out, int width, int height,
                std::ptrdiff_t stride, bool gray);
  std::unique_ptr<State> state_;
};

}  // namespace fovea::hal::decode
