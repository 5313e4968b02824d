// MjpegDecoder: TurboJPEG decompression straight into the caller's planes, corrupt data reported, never shown.
#include "fovea/hal/decode/mjpeg_decoder.hpp"

#include <turbojpeg.h>

#include <utility>

namespace fovea::hal::decode {

Expected<MjpegDecoder> MjpegDecoder::create() {
  tjhandle handle = tjInitDecompress();
  if (handle == nullptr) {
    return std::unexpected(makeError(Errc::kIo, "cannot create a JPEG decompressor", "%s", tjGetErrorStr2(nullptr)));
  }
  return MjpegDecoder(handle);
}

MjpegDecoder::MjpegDecoder(MjpegDecoder&& other) noexcept : handle_(std::exchange(other.handle_, nullptr)) {}

MjpegDecoder& MjpegDecoder::operator=(MjpegDecoder&& other) noexcept {
  if (this != &other) {
    if (handle_ != nullptr) tjDestroy(handle_);
    handle_ = std::exchange(other.handle_, nullptr);
  }
  return *this;
}

MjpegDecoder::~MjpegDecoder() {
  if (handle_ != nullptr) tjDestroy(handle_);
}

Expected<JpegHeader> MjpegDecoder::header(std::span<const std::uint8_t> jpeg) {
  JpegHeader header;
  int colorspace = 0;
  // TurboJPEG 2.1 takes a non-const buffer pointer but only reads it.
  auto* data = const_cast<unsigned char*>(jpeg.data());
  if (jpeg.size() < 4) {
    return std::unexpected(makeError(Errc::kBadInput, "not a decodable JPEG frame (header)", "%zu bytes: too short",
                                     jpeg.size()));
  }
  if (tjDecompressHeader3(handle_, data, static_cast<unsigned long>(jpeg.size()), &header.width_px, &header.height_px,
                          &header.subsampling, &colorspace) != 0) {
    auto error = makeError(Errc::kBadInput, "not a decodable JPEG frame (header)", "%zu bytes: %s", jpeg.size(),
                           tjGetErrorStr2(handle_));
    reset();
    return std::unexpected(error);
  }
  return header;
}

Status MjpegDecoder::decode(std::span<const std::uint8_t> jpeg, std::uint8_t* out, int width, int height,
                            std::ptrdiff_t stride, int pixel_format) {
  auto head = header(jpeg);
  if (!head) return std::unexpected(head.error());
  if (head->width_px != width || head->height_px != height) {
    return std::unexpected(makeError(Errc::kBadInput, "JPEG frame size differs from the camera mode",
                                     "frame %dx%d, mode %dx%d", head->width_px, head->height_px, width, height));
  }
  // STOPONWARNING: a truncated or damaged stream is a warning to libjpeg (it pads the image with grey); here it
  // is a dropped frame. LIMITSCANS bounds the work a hostile progressive stream can cause.
  const int flags = TJFLAG_STOPONWARNING | TJFLAG_LIMITSCANS;
  auto* data = const_cast<unsigned char*>(jpeg.data());
  if (tjDecompress2(handle_, data, static_cast<unsigned long>(jpeg.size()), out, width, static_cast<int>(stride),
                    height, pixel_format, flags) != 0) {
    auto error = makeError(Errc::kBadInput, "corrupt or truncated JPEG frame", "%zu bytes: %s", jpeg.size(),
                           tjGetErrorStr2(handle_));
    reset();
    return std::unexpected(error);
  }
  return {};
}

void MjpegDecoder::reset() {
  // libjpeg-turbo 2.1 leaves a decompressor that failed inside a header (e.g. "Bogus Huffman table definition")
  // unable to read the next, good frame; a fresh one costs an allocation, on the error path only.
  tjhandle fresh = tjInitDecompress();
  if (fresh == nullptr) return;  // keep the old handle: later frames fail loudly instead of crashing here
  tjDestroy(handle_);
  handle_ = fresh;
}

Status MjpegDecoder::decodeGray(std::span<const std::uint8_t> jpeg, MutableGrayView out) {
  // TJPF_GRAY from a YCbCr JPEG keeps the Y component only; libjpeg skips the chroma IDCT and upsampling.
  return decode(jpeg, out.data(), out.width(), out.height(), out.strideBytes(), TJPF_GRAY);
}

Status MjpegDecoder::decodeBgr(std::span<const std::uint8_t> jpeg, MutableBgrView out) {
  return decode(jpeg, reinterpret_cast<std::uint8_t*>(out.data()), out.width(), out.height(), out.strideBytes(),
                TJPF_BGR);
}

}  // namespace fovea::hal::decode
