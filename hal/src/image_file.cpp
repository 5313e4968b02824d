// PNG (libpng), JPEG (libjpeg-turbo's TurboJPEG API, libexif for the orientation) and binary PGM/PPM.
#include "fovea/hal/image_file.hpp"

#include <libexif/exif-data.h>
#include <png.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace fovea::hal {
namespace {

enum class Format { kPng, kJpeg, kPnm, kUnknown };

Format sniff(std::span<const std::uint8_t> b) {
  static constexpr std::uint8_t kPngMagic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (b.size() >= 8 && std::memcmp(b.data(), kPngMagic, 8) == 0) return Format::kPng;
  if (b.size() >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) return Format::kJpeg;
  if (b.size() >= 2 && b[0] == 'P' && (b[1] == '5' || b[1] == '6')) return Format::kPnm;
  return Format::kUnknown;
}

// What a file that is none of ours looks like, so the message names it.
const char* otherFormatName(std::span<const std::uint8_t> b) {
  if (b.size() >= 2 && b[0] == 'B' && b[1] == 'M') return "BMP";
  if (b.size() >= 4 && (std::memcmp(b.data(), "II*\0", 4) == 0 || std::memcmp(b.data(), "MM\0*", 4) == 0)) return "TIFF";
  if (b.size() >= 12 && std::memcmp(b.data(), "RIFF", 4) == 0 && std::memcmp(b.data() + 8, "WEBP", 4) == 0) return "WebP";
  if (b.size() >= 6 && std::memcmp(b.data(), "GIF8", 4) == 0) return "GIF";
  if (b.size() >= 2 && b[0] == 'P' && b[1] >= '1' && b[1] <= '4') return "ASCII or 1-bit PNM";
  return nullptr;
}

Status sizeCheck(int width, int height, std::int64_t max_pixels, std::string_view name) {
  const std::int64_t limit = std::min(max_pixels, kMaxImagePixels);
  if (width < 1 || height < 1 || width > kMaxImageSidePx || height > kMaxImageSidePx ||
      static_cast<std::int64_t>(width) * height > limit) {
    return std::unexpected(makeError(Errc::kBadInput, "image size out of range",
                                     "%.*s: %dx%d (at most %d a side, %lld pixels)", static_cast<int>(name.size()),
                                     name.data(), width, height, kMaxImageSidePx, static_cast<long long>(limit)));
  }
  return {};
}

// The final conversion every decoder shares: whatever the file held, the mode's channels and depth.
void toMode(cv::Mat& image, ImageMode mode) {
  if (mode == ImageMode::kUnchanged) return;
  if (image.depth() != CV_8U) image.convertTo(image, CV_8U, 1.0 / 257.0);
  const int channels = image.channels();
  if (mode == ImageMode::kGray) {
    if (channels == 3) cv::cvtColor(image, image, cv::COLOR_BGR2GRAY);
    if (channels == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2GRAY);
    if (channels == 2) cv::extractChannel(image, image, 0);
  } else {
    if (channels == 1) cv::cvtColor(image, image, cv::COLOR_GRAY2BGR);
    if (channels == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
    if (channels == 2) {
      cv::extractChannel(image, image, 0);
      cv::cvtColor(image, image, cv::COLOR_GRAY2BGR);
    }
  }
}

// ---- PNG -------------------------------------------------------------------------------------------------
// libpng reports errors by longjmp: the functions that call it hold no object with a destructor between
// setjmp and the calls that can jump (the rule that makes longjmp through C++ frames defined).

struct PngContext {
  const std::uint8_t* data = nullptr;
  std::size_t size = 0, offset = 0;
  char message[160] = {};
  std::vector<std::uint8_t>* out = nullptr;  // the encoded bytes, when writing
};

void pngError(png_structp png, png_const_charp message) {
  auto* ctx = static_cast<PngContext*>(png_get_error_ptr(png));
  std::snprintf(ctx->message, sizeof(ctx->message), "%s", message);
  png_longjmp(png, 1);
}
void pngWarning(png_structp, png_const_charp) {}  // a warning still decodes; nothing to tell the caller

void pngRead(png_structp png, png_bytep dst, png_size_t count) {
  auto* ctx = static_cast<PngContext*>(png_get_io_ptr(png));
  if (count > ctx->size - ctx->offset) png_error(png, "file is truncated");
  std::memcpy(dst, ctx->data + ctx->offset, count);
  ctx->offset += count;
}

struct PngLayout {
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0, channels = 0, passes = 1;
};

// Reads the header and sets up the transformations for `mode`. Returns false on a libpng error (message set).
bool pngReadHeader(png_structp png, png_infop info, ImageMode mode, PngLayout& layout) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_user_limits(png, kMaxImageSidePx, kMaxImageSidePx);
  png_read_info(png, info);
  png_get_IHDR(png, info, &layout.width, &layout.height, &layout.bit_depth, &layout.color_type, nullptr, nullptr,
               nullptr);
  png_set_expand(png);  // palette to RGB, grey under 8 bits to 8, tRNS to alpha
  if (layout.bit_depth == 16) {
    if (mode == ImageMode::kUnchanged) {
      png_set_swap(png);  // PNG is big-endian; cv::Mat holds native (little-endian) 16-bit values
    } else {
      png_set_strip_16(png);
    }
  }
  const bool colour = (layout.color_type & PNG_COLOR_MASK_COLOR) != 0;
  if (mode != ImageMode::kUnchanged) png_set_strip_alpha(png);
  if (mode == ImageMode::kGray && colour) png_set_rgb_to_gray_fixed(png, 1, 29900, 58700);
  if (mode == ImageMode::kBgr && !colour) png_set_gray_to_rgb(png);
  png_set_bgr(png);
  layout.passes = png_set_interlace_handling(png);
  png_read_update_info(png, info);
  layout.channels = png_get_channels(png, info);
  layout.bit_depth = png_get_bit_depth(png, info);
  return true;
}

bool pngReadRows(png_structp png, png_infop info, const PngLayout& layout, cv::Mat& out) {
  if (setjmp(png_jmpbuf(png))) return false;
  for (int pass = 0; pass < layout.passes; ++pass) {
    for (png_uint_32 y = 0; y < layout.height; ++y) png_read_row(png, out.ptr<png_byte>(static_cast<int>(y)), nullptr);
  }
  png_read_end(png, info);
  return true;
}

Status decodePng(std::span<const std::uint8_t> bytes, const ImageReadOptions& options, cv::Mat& out,
                 std::string_view name) {
  const ImageMode mode = options.mode;
  PngContext ctx;
  ctx.data = bytes.data();
  ctx.size = bytes.size();
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &ctx, pngError, pngWarning);
  png_infop info = png != nullptr ? png_create_info_struct(png) : nullptr;
  if (info == nullptr) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return std::unexpected(makeError(Errc::kIo, "out of memory decoding a PNG"));
  }
  png_set_read_fn(png, &ctx, pngRead);
  PngLayout layout;
  bool ok = pngReadHeader(png, info, mode, layout);
  if (ok) {
    const int width = static_cast<int>(layout.width), height = static_cast<int>(layout.height);
    if (auto size = sizeCheck(width, height, options.max_pixels, name); !size) {
      png_destroy_read_struct(&png, &info, nullptr);
      return size;
    }
    out.create(static_cast<int>(layout.height), static_cast<int>(layout.width),
               CV_MAKETYPE(layout.bit_depth == 16 ? CV_16U : CV_8U, layout.channels));
    ok = pngReadRows(png, info, layout, out);
  }
  png_destroy_read_struct(&png, &info, nullptr);
  if (!ok) {
    out.release();  // never hand on a half-decoded (or a previous) picture
    return std::unexpected(makeError(Errc::kBadInput, "PNG cannot be decoded", "%.*s: %s",
                                     static_cast<int>(name.size()), name.data(), ctx.message));
  }
  return {};
}

void pngWrite(png_structp png, png_bytep src, png_size_t count) {
  auto* ctx = static_cast<PngContext*>(png_get_io_ptr(png));
  ctx->out->insert(ctx->out->end(), src, src + count);
}
void pngFlush(png_structp) {}

bool pngWriteAll(png_structp png, png_infop info, const cv::Mat& image) {
  if (setjmp(png_jmpbuf(png))) return false;
  const int channels = image.channels();
  const int colour_type = channels == 1   ? PNG_COLOR_TYPE_GRAY
                          : channels == 2 ? PNG_COLOR_TYPE_GRAY_ALPHA
                          : channels == 3 ? PNG_COLOR_TYPE_RGB
                                          : PNG_COLOR_TYPE_RGB_ALPHA;
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.cols), static_cast<png_uint_32>(image.rows),
               image.depth() == CV_16U ? 16 : 8, colour_type, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, 1);
  png_write_info(png, info);
  if (channels >= 3) png_set_bgr(png);
  if (image.depth() == CV_16U) png_set_swap(png);
  for (int y = 0; y < image.rows; ++y) png_write_row(png, image.ptr<png_byte>(y));
  png_write_end(png, info);
  return true;
}

Status checkWritable(const cv::Mat& image, bool allow16, int max_channels) {
  if (image.empty()) return std::unexpected(makeError(Errc::kInvalidArgument, "image to write is empty"));
  const bool depth_ok = image.depth() == CV_8U || (allow16 && image.depth() == CV_16U);
  if (!depth_ok || image.channels() > max_channels) {
    return std::unexpected(makeError(Errc::kUnsupported, "image type cannot be written in this format",
                                     "depth %d, %d channels", image.depth(), image.channels()));
  }
  return {};
}

Status encodePngTo(const cv::Mat& image, PngContext& ctx) {
  FOVEA_TRY(checkWritable(image, true, 4));
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &ctx, pngError, pngWarning);
  png_infop info = png != nullptr ? png_create_info_struct(png) : nullptr;
  if (info == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    return std::unexpected(makeError(Errc::kIo, "out of memory encoding a PNG"));
  }
  png_set_write_fn(png, &ctx, pngWrite, pngFlush);
  const bool ok = pngWriteAll(png, info, image);
  png_destroy_write_struct(&png, &info);
  if (!ok) return std::unexpected(makeError(Errc::kIo, "PNG cannot be written", "%s", ctx.message));
  return {};
}

// ---- JPEG ------------------------------------------------------------------------------------------------

struct TjHandle {
  tjhandle h;
  explicit TjHandle(tjhandle handle) : h(handle) {}
  ~TjHandle() {
    if (h != nullptr) tjDestroy(h);
  }
  TjHandle(const TjHandle&) = delete;
  TjHandle& operator=(const TjHandle&) = delete;
};

// EXIF orientation 1..8 (1 when absent or unreadable).
int exifOrientation(std::span<const std::uint8_t> bytes) {
  ExifData* data = exif_data_new_from_data(bytes.data(), static_cast<unsigned int>(std::min<std::size_t>(bytes.size(), 1u << 20)));
  if (data == nullptr) return 1;
  int orientation = 1;
  if (ExifEntry* e = exif_content_get_entry(data->ifd[EXIF_IFD_0], EXIF_TAG_ORIENTATION);
      e != nullptr && e->format == EXIF_FORMAT_SHORT && e->size >= 2) {
    orientation = exif_get_short(e->data, exif_data_get_byte_order(data));
  }
  exif_data_unref(data);
  return orientation >= 1 && orientation <= 8 ? orientation : 1;
}

void applyOrientation(cv::Mat& image, int orientation) {
  switch (orientation) {
    case 2: cv::flip(image, image, 1); break;
    case 3: cv::rotate(image, image, cv::ROTATE_180); break;
    case 4: cv::flip(image, image, 0); break;
    case 5: cv::transpose(image, image); break;
    case 6: cv::rotate(image, image, cv::ROTATE_90_CLOCKWISE); break;
    case 7:
      cv::transpose(image, image);
      cv::flip(image, image, -1);
      break;
    case 8: cv::rotate(image, image, cv::ROTATE_90_COUNTERCLOCKWISE); break;
    default: break;
  }
}

Status decodeJpeg(std::span<const std::uint8_t> bytes, const ImageReadOptions& options, cv::Mat& out,
                  std::string_view name, ImageFileInfo& info) {
  const TjHandle tj(tjInitDecompress());
  if (tj.h == nullptr) return std::unexpected(makeError(Errc::kIo, "cannot start the JPEG decoder"));
  int width = 0, height = 0, subsampling = 0, colourspace = 0;
  auto* src = const_cast<unsigned char*>(bytes.data());  // TurboJPEG 2.1 takes non-const input it does not write
  const auto size = static_cast<unsigned long>(bytes.size());
  if (tjDecompressHeader3(tj.h, src, size, &width, &height, &subsampling, &colourspace) != 0) {
    return std::unexpected(makeError(Errc::kBadInput, "JPEG cannot be decoded", "%.*s: %s",
                                     static_cast<int>(name.size()), name.data(), tjGetErrorStr2(tj.h)));
  }
  if (width == 0 || height == 0) {  // TurboJPEG accepts a stream cut before its frame header, with no size
    return std::unexpected(makeError(Errc::kBadInput, "JPEG cannot be decoded", "%.*s: no frame header (truncated?)",
                                     static_cast<int>(name.size()), name.data()));
  }
  FOVEA_TRY(sizeCheck(width, height, options.max_pixels, name));
  const bool gray_file = colourspace == TJCS_GRAY;
  const bool want_gray = options.mode == ImageMode::kGray || (options.mode == ImageMode::kUnchanged && gray_file);
  if (colourspace == TJCS_CMYK || colourspace == TJCS_YCCK) {
    return std::unexpected(makeError(Errc::kUnsupported, "CMYK JPEG is not supported (grey or colour only)", "%.*s",
                                     static_cast<int>(name.size()), name.data()));
  }
  // The coarsest DCT scale whose longer side still reaches min_long_side_px (TurboJPEG rounds scaled sizes up).
  int denominator = 1;
  while (options.min_long_side_px > 0 && denominator < 8 &&
         (std::max(width, height) + 2 * denominator - 1) / (2 * denominator) >= options.min_long_side_px) {
    denominator *= 2;
  }
  info.scale_denominator = denominator;
  const int out_width = (width + denominator - 1) / denominator, out_height = (height + denominator - 1) / denominator;
  out.create(out_height, out_width, want_gray ? CV_8UC1 : CV_8UC3);
  if (tjDecompress2(tj.h, src, size, out.data, out_width, static_cast<int>(out.step[0]), out_height,
                    want_gray ? TJPF_GRAY : TJPF_BGR, TJFLAG_ACCURATEDCT) != 0 &&
      tjGetErrorCode(tj.h) != TJERR_WARNING) {  // a warning (e.g. extra bytes) still gave the whole picture
    out.release();
    return std::unexpected(makeError(Errc::kBadInput, "JPEG cannot be decoded", "%.*s: %s",
                                     static_cast<int>(name.size()), name.data(), tjGetErrorStr2(tj.h)));
  }
  const bool orient = options.apply_exif_orientation && options.mode != ImageMode::kUnchanged;
  const int orientation = orient ? exifOrientation(bytes) : 1;
  if (orient) applyOrientation(out, orientation);
  const bool turned = orientation >= 5 && orientation <= 8;  // a quarter turn swaps the sides
  info.source_width_px = turned ? height : width;
  info.source_height_px = turned ? width : height;
  return {};
}

// ---- PGM/PPM (binary P5/P6) ------------------------------------------------------------------------------

// The next header number, skipping white space and # comments; -1 when there is none.
long pnmNumber(std::span<const std::uint8_t> b, std::size_t& at) {
  for (;;) {
    while (at < b.size() && std::isspace(b[at]) != 0) ++at;
    if (at < b.size() && b[at] == '#') {
      while (at < b.size() && b[at] != '\n') ++at;
      continue;
    }
    break;
  }
  long value = 0;
  const std::size_t start = at;
  while (at < b.size() && b[at] >= '0' && b[at] <= '9' && at - start < 9) value = value * 10 + (b[at++] - '0');
  return at > start ? value : -1;
}

Status decodePnm(std::span<const std::uint8_t> b, const ImageReadOptions& options, cv::Mat& out,
                 std::string_view name) {
  const ImageMode mode = options.mode;
  std::size_t at = 2;
  const int channels = b[1] == '5' ? 1 : 3;
  const long width = pnmNumber(b, at), height = pnmNumber(b, at), maxval = pnmNumber(b, at);
  if (width < 0 || height < 0 || maxval < 1 || maxval > 65535 || at >= b.size() || std::isspace(b[at]) == 0) {
    return std::unexpected(makeError(Errc::kBadInput, "PNM header is malformed", "%.*s",
                                     static_cast<int>(name.size()), name.data()));
  }
  ++at;  // the single white-space byte before the samples
  FOVEA_TRY(sizeCheck(static_cast<int>(width), static_cast<int>(height), options.max_pixels, name));
  const int bytes_per_sample = maxval > 255 ? 2 : 1;
  const std::size_t row_bytes = static_cast<std::size_t>(width) * static_cast<std::size_t>(channels * bytes_per_sample);
  if (b.size() - at < row_bytes * static_cast<std::size_t>(height)) {
    return std::unexpected(makeError(Errc::kBadInput, "PNM file is truncated", "%.*s", static_cast<int>(name.size()),
                                     name.data()));
  }
  out.create(static_cast<int>(height), static_cast<int>(width), CV_MAKETYPE(bytes_per_sample == 2 ? CV_16U : CV_8U, channels));
  for (int y = 0; y < out.rows; ++y) {
    const std::uint8_t* src = b.data() + at + static_cast<std::size_t>(y) * row_bytes;
    if (bytes_per_sample == 1) {
      std::memcpy(out.ptr(y), src, row_bytes);
    } else {
      auto* dst = out.ptr<std::uint16_t>(y);
      for (std::size_t i = 0; i < row_bytes / 2; ++i) dst[i] = static_cast<std::uint16_t>(src[2 * i] << 8 | src[2 * i + 1]);
    }
  }
  if (channels == 3) cv::cvtColor(out, out, cv::COLOR_RGB2BGR);
  if (mode != ImageMode::kUnchanged && maxval != 255 && maxval != 65535) {
    out.convertTo(out, out.depth(), (bytes_per_sample == 2 ? 65535.0 : 255.0) / static_cast<double>(maxval));
  }
  return {};
}

Status writePnm(const std::string& path, const cv::Mat& image, bool ppm, std::vector<std::uint8_t>& bytes) {
  FOVEA_TRY(checkWritable(image, true, ppm ? 3 : 1));
  if (image.channels() != (ppm ? 3 : 1)) {
    return std::unexpected(makeError(Errc::kUnsupported, ppm ? "a PPM holds 3 channels" : "a PGM holds 1 channel",
                                     "%s: %d channels", path.c_str(), image.channels()));
  }
  cv::Mat rgb;  // a fresh Mat: converting into a copy of image's header would overwrite the caller's pixels
  if (ppm) {
    cv::cvtColor(image, rgb, cv::COLOR_BGR2RGB);
  } else {
    rgb = image;
  }
  const bool wide = image.depth() == CV_16U;
  char header[64];
  const int n = std::snprintf(header, sizeof(header), "P%c\n%d %d\n%d\n", ppm ? '6' : '5', image.cols, image.rows,
                              wide ? 65535 : 255);
  bytes.assign(header, header + n);
  for (int y = 0; y < rgb.rows; ++y) {
    const std::size_t samples = static_cast<std::size_t>(rgb.cols) * static_cast<std::size_t>(rgb.channels());
    if (!wide) {
      const std::uint8_t* row = rgb.ptr<std::uint8_t>(y);
      bytes.insert(bytes.end(), row, row + samples);
    } else {
      const std::uint16_t* row = rgb.ptr<std::uint16_t>(y);
      for (std::size_t i = 0; i < samples; ++i) {
        bytes.push_back(static_cast<std::uint8_t>(row[i] >> 8));
        bytes.push_back(static_cast<std::uint8_t>(row[i] & 0xFF));
      }
    }
  }
  return {};
}

std::string lowerExtension(std::string_view file_name) {
  std::string ext = std::filesystem::path(file_name).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

}  // namespace

Status decodeImage(std::span<const std::uint8_t> bytes, const ImageReadOptions& options, cv::Mat& out,
                   std::string_view name, ImageFileInfo* info) {
  Status decoded;
  ImageFileInfo scaled;  // set by the JPEG decoder, which alone scales
  switch (sniff(bytes)) {
    case Format::kPng: decoded = decodePng(bytes, options, out, name); break;
    case Format::kJpeg: decoded = decodeJpeg(bytes, options, out, name, scaled); break;
    case Format::kPnm: decoded = decodePnm(bytes, options, out, name); break;
    case Format::kUnknown: {
      out.release();
      if (bytes.empty()) {
        return std::unexpected(makeError(Errc::kBadInput, "image file is empty", "%.*s", static_cast<int>(name.size()),
                                         name.data()));
      }
      if (const char* other = otherFormatName(bytes)) {
        return std::unexpected(makeError(Errc::kUnsupported, "image format not supported (PNG, JPEG, PGM and PPM are)",
                                         "%.*s is %s", static_cast<int>(name.size()), name.data(), other));
      }
      return std::unexpected(makeError(Errc::kBadInput, "not an image (PNG, JPEG, PGM or PPM)", "%.*s",
                                       static_cast<int>(name.size()), name.data()));
    }
  }
  if (!decoded) {
    out.release();
    return decoded;
  }
  toMode(out, options.mode);
  if (info != nullptr) {
    *info = scaled.source_width_px > 0 ? scaled : ImageFileInfo{out.cols, out.rows, 1};  // only JPEG sets it
  }
  return {};
}

Expected<cv::Mat> readImageFile(const std::string& path, const ImageReadOptions& options, ImageFileInfo* info) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    return std::unexpected(makeError(Errc::kIo, "cannot open image", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  std::vector<std::uint8_t> bytes;
  std::uint8_t chunk[1 << 16];
  std::size_t got = 0;
  // Read in chunks: no trust in a size from fseek (pipes, /proc), and a cap before anything huge is held.
  constexpr std::size_t kMaxFileBytes = std::size_t{1} << 30;
  while ((got = std::fread(chunk, 1, sizeof chunk, f)) > 0 && bytes.size() <= kMaxFileBytes) {
    bytes.insert(bytes.end(), chunk, chunk + got);
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return std::unexpected(makeError(Errc::kIo, "cannot read image", "%s", path.c_str()));
  if (bytes.size() > kMaxFileBytes) {
    return std::unexpected(makeError(Errc::kBadInput, "image file is over 1 GiB", "%s", path.c_str()));
  }
  cv::Mat image;
  FOVEA_TRY(decodeImage(bytes, options, image, path, info));
  return image;
}

Status encodePng(const cv::Mat& image, std::vector<std::uint8_t>& out) {
  out.clear();
  PngContext ctx;
  ctx.out = &out;
  return encodePngTo(image, ctx);
}

Status encodeJpeg(const cv::Mat& image, int quality, std::vector<std::uint8_t>& out) {
  FOVEA_TRY(checkWritable(image, false, 3));
  if (image.channels() == 2) return std::unexpected(makeError(Errc::kUnsupported, "a JPEG holds 1 or 3 channels"));
  const TjHandle tj(tjInitCompress());
  if (tj.h == nullptr) return std::unexpected(makeError(Errc::kIo, "cannot start the JPEG encoder"));
  unsigned char* buffer = nullptr;
  unsigned long size = 0;
  const bool gray = image.channels() == 1;
  if (tjCompress2(tj.h, image.data, image.cols, static_cast<int>(image.step[0]), image.rows, gray ? TJPF_GRAY : TJPF_BGR,
                  &buffer, &size, gray ? TJSAMP_GRAY : TJSAMP_420, std::clamp(quality, 1, 100), TJFLAG_ACCURATEDCT) != 0) {
    tjFree(buffer);
    return std::unexpected(makeError(Errc::kIo, "JPEG cannot be encoded", "%s", tjGetErrorStr2(tj.h)));
  }
  out.assign(buffer, buffer + size);
  tjFree(buffer);
  return {};
}

Status writeImageFile(const std::string& path, const cv::Mat& image, int jpeg_quality) {
  const std::string ext = lowerExtension(path);
  std::vector<std::uint8_t> bytes;
  if (ext == ".png") {
    FOVEA_TRY(encodePng(image, bytes));
  } else if (ext == ".jpg" || ext == ".jpeg") {
    FOVEA_TRY(encodeJpeg(image, jpeg_quality, bytes));
  } else if (ext == ".pgm" || ext == ".ppm") {
    FOVEA_TRY(writePnm(path, image, ext == ".ppm", bytes));
  } else {
    return std::unexpected(makeError(Errc::kUnsupported, "cannot write this image format (.png, .jpg, .pgm, .ppm)",
                                     "%s", path.c_str()));
  }
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) {
    return std::unexpected(makeError(Errc::kIo, "cannot write image", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  const bool written = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  const int saved_errno = errno;
  const bool closed = std::fclose(f) == 0;
  if (!written || !closed) {
    std::remove(path.c_str());  // a partial image would look like a corrupt frame later
    return std::unexpected(makeError(Errc::kIo, "cannot write image", "%s: %s", path.c_str(),
                                     std::strerror(written ? errno : saved_errno)));
  }
  return {};
}

bool isReadableImageName(std::string_view file_name) {
  const std::string ext = lowerExtension(file_name);
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".pgm" || ext == ".ppm" || ext == ".pnm";
}

}  // namespace fovea::hal
