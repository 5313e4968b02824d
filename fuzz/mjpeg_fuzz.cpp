// Fuzz target: the MJPG decode path of the V4L2 and replay cameras (hal/decode/mjpeg_decoder) on arbitrary
// bytes: header(), then decodeGray and decodeBgr into planes of the size the header claims (bounded so one
// input cannot ask for gigabytes; a camera's planes are preallocated at its mode's size the same way).
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "fovea/hal/decode/mjpeg_decoder.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // One decoder for the whole run, as one camera keeps one: state must not leak from a failed frame to the next.
  static auto decoder = fovea::hal::decode::MjpegDecoder::create();
  if (!decoder) __builtin_trap();
  static std::vector<std::uint8_t> plane;
  const std::span<const std::uint8_t> jpeg(data, size);
  auto header = decoder->header(jpeg);
  if (!header) return 0;
  const int w = header->width_px, h = header->height_px;
  if (w <= 0 || h <= 0 || static_cast<long>(w) * h > 2048L * 2048L) return 0;
  plane.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3);
  (void)decoder->decodeGray(jpeg, fovea::MutableGrayView(plane.data(), w, h));
  (void)decoder->decodeBgr(jpeg, fovea::MutableBgrView(reinterpret_cast<fovea::Bgr8*>(plane.data()), w, h));
  // A plane of the wrong size must be refused, not written past.
  if (w > 1) (void)decoder->decodeGray(jpeg, fovea::MutableGrayView(plane.data(), w - 1, h));
  return 0;
}
