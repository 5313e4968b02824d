// Fuzz target: image files (hal/image_file: PNG through libpng, JPEG through TurboJPEG and libexif, PGM/PPM by
// fovea) in every read mode, then the decoded picture back through the encoders, as replay, calibration and
// offline SfM read files from outside. Pictures are capped at 4 Mpx (max_pixels) so one input cannot ask for
// gigabytes; the cap itself is part of what is tested.
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "fovea/hal/image_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using fovea::hal::ImageMode;
  const std::span<const std::uint8_t> bytes(data, size);
  static cv::Mat image;  // reused across inputs, as replay reuses its decode buffer: no state may leak
  static std::vector<std::uint8_t> encoded;
  for (const ImageMode mode : {ImageMode::kUnchanged, ImageMode::kGray, ImageMode::kBgr}) {
    const fovea::hal::ImageReadOptions options{.mode = mode, .max_pixels = 4 << 20};
    const bool ok = fovea::hal::decodeImage(bytes, options, image, "fuzz").has_value();
    if (ok != !image.empty()) __builtin_trap();  // a failed decode must leave no picture behind
    if (!ok) continue;
    if (mode == ImageMode::kGray && image.type() != CV_8UC1) __builtin_trap();
    if (mode == ImageMode::kBgr && image.type() != CV_8UC3) __builtin_trap();
    if (static_cast<long>(image.total()) > (4L << 20)) __builtin_trap();
    if (image.total() <= 4096) {  // small pictures round-trip through the encoders
      (void)fovea::hal::encodePng(image, encoded);
      if (image.depth() == CV_8U) (void)fovea::hal::encodeJpeg(image, 90, encoded);
    }
  }
  return 0;
}
