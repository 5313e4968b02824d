// Image files (PNG, JPEG, PGM/PPM) to and from cv::Mat, with libpng and libjpeg-turbo directly.
//
// Why not cv::imread/cv::imwrite: Debian's libopencv_imgcodecs links GDAL, GDCM and their ~140 shared
// libraries, which cost every fovea process about 60 MB of resident memory and 0.2 s at start-up, on a board
// whose daemon never reads an image file. fovea reads and writes only the formats it makes and meets, and says
// which format it cannot read instead of guessing.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::hal {

/// What a read produces (OpenCV's IMREAD_UNCHANGED, IMREAD_GRAYSCALE and IMREAD_COLOR).
enum class ImageMode {
  kUnchanged,  ///< as stored: 1, 2 (grey + alpha), 3 (BGR) or 4 (BGRA) channels, 8 or 16 bits
  kGray,       ///< 8-bit grey (colour converted with the ITU-R 601 weights, as OpenCV does)
  kBgr,        ///< 8-bit BGR
};

/// The largest image read: 16384 px a side and 2^28 pixels (a 16-bit RGBA image of that size is 2 GiB).
inline constexpr int kMaxImageSidePx = 16384;
inline constexpr std::int64_t kMaxImagePixels = std::int64_t{1} << 28;

struct ImageReadOptions {
  ImageMode mode = ImageMode::kBgr;
  /// A JPEG's EXIF orientation is applied (the picture as the photographer saw it), as cv::imread does for
  /// grey and colour reads. Off for code that reads sizes against the sensor's EXIF fields.
  bool apply_exif_orientation = true;
  /// A header claiming more pixels is refused before any pixel memory is taken (a 40-byte file can claim
  /// 16384x16384).
  std::int64_t max_pixels = kMaxImagePixels;
  /// JPEG only: decode at 1/2, 1/4 or 1/8 size (TurboJPEG's DCT scaling) when the result's longer side is still at
  /// least this many pixels; 0: full size. For callers that shrink the picture anyway (`fovea sfm
  /// --max-image-size`): a 3072x2048 photo decodes at 1536x1024 in about a third of the time and a quarter of the
  /// memory. Other formats decode at full size.
  int min_long_side_px = 0;
};

/// What readImageFile decoded from: the picture's full size (after EXIF orientation) and the DCT scale used.
struct ImageFileInfo {
  int source_width_px = 0, source_height_px = 0;
  int scale_denominator = 1;  ///< 1, 2, 4 or 8
};

/// Decodes an encoded image (the format is found from its first bytes) into `out`, reusing out's memory when it
/// already has the size and type. `name` is used in error messages (a file name). Errors: kBadInput for a
/// corrupt, truncated or oversized image, kUnsupported for a format fovea does not read (named).
[[nodiscard]] Status decodeImage(std::span<const std::uint8_t> bytes, const ImageReadOptions& options, cv::Mat& out,
                                 std::string_view name, ImageFileInfo* info = nullptr);

/// Reads and decodes an image file (kIo when it cannot be read; else decodeImage's errors).
/// `info`, when given, gets the full size and scale (see min_long_side_px).
[[nodiscard]] Expected<cv::Mat> readImageFile(const std::string& path, const ImageReadOptions& options = {},
                                              ImageFileInfo* info = nullptr);

/// Writes `image` (8-bit 1/3/4 channels; PNG and PGM/PPM also 16-bit) in the format its extension names: .png,
/// .jpg/.jpeg (quality 1..100, 4:2:0 chroma as cv::imwrite), .pgm (1 channel), .ppm (3 channels). The file is
/// written whole or reported as an error (kIo, kUnsupported, kInvalidArgument), never half-written silently.
[[nodiscard]] Status writeImageFile(const std::string& path, const cv::Mat& image, int jpeg_quality = 95);

/// Encodes `image` as PNG (compression level 1: fast, as cv::imwrite's default) into `out`.
[[nodiscard]] Status encodePng(const cv::Mat& image, std::vector<std::uint8_t>& out);
/// Encodes 8-bit grey or BGR `image` as a baseline JPEG into `out`.
[[nodiscard]] Status encodeJpeg(const cv::Mat& image, int quality, std::vector<std::uint8_t>& out);

/// True for the extensions readImageFile decodes (.png, .jpg, .jpeg, .pgm, .ppm, .pnm; any case).
[[nodiscard]] bool isReadableImageName(std::string_view file_name);

}  // namespace fovea::hal
