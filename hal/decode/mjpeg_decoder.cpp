// MjpegDecoder: libjpeg decompression straight into the caller's planes, its working memory in a fixed arena,
// corrupt data reported, never shown.
//
// Why not TurboJPEG's tjDecompress2: it cannot take a memory manager, and libjpeg mallocs its per-image pools in
// every call (7 allocations per frame at 320x240, measured), breaking the frame path's no-allocation rule. The
// libjpeg API lets the caller replace the functions of `cinfo->mem` after jpeg_create_decompress(): every later
// allocation of the library goes through them. fovea's replacements hand out bump allocations from one arena,
// permanent objects from its bottom (quantisation and Huffman tables, made once) and per-image objects from its
// top, which free_pool(JPOOL_IMAGE) resets at the end of each frame.
#include "fovea/hal/decode/mjpeg_decoder.hpp"

#include <algorithm>
#include <csetjmp>
#include <cstdio>  // jpeglib.h uses FILE without including it
#include <cstring>
#include <vector>

#include <jpeglib.h>

namespace fovea::hal::decode {
namespace {

// libjpeg-turbo's SIMD code wants 32-byte aligned blocks and rows padded to 64 bytes (its jmemmgr rounds
// sample rows up to 2 * ALIGN_SIZE): do at least that.
constexpr std::size_t kAlign = 64;

std::size_t alignUp(std::size_t n) { return (n + kAlign - 1) / kAlign * kAlign; }

}  // namespace

struct MjpegDecoder::State {
  // The replacement memory manager, and the original one that made libjpeg's first objects.
  struct Memory {
    jpeg_memory_mgr pub;
    jpeg_memory_mgr* original = nullptr;
  };

  jpeg_decompress_struct cinfo{};
  jpeg_error_mgr error{};
  std::jmp_buf jump{};
  char message[JMSG_LENGTH_MAX] = {};
  Memory memory{};
  std::vector<std::byte> arena;
  std::size_t bottom = 0;      // permanent objects: [0, bottom)
  std::size_t top = 0;         // per-image objects: [top, size)
  std::size_t peak = 0;        // most bytes in use at once
  bool created = false;

  ~State() {
    if (created) jpeg_destroy_decompress(&cinfo);  // restores and destroys the original manager (selfDestruct)
  }

  static State& of(j_common_ptr cinfo) { return *static_cast<State*>(cinfo->client_data); }

  // Errors and warnings leave libjpeg by longjmp; the message is kept for the error value. A warning (a
  // truncated stream, "Premature end of JPEG file") is an error here: the frame would be partly grey.
  static void errorExit(j_common_ptr cinfo) {
    State& s = of(cinfo);
    (*cinfo->err->format_message)(cinfo, s.message);
    std::longjmp(s.jump, 1);
  }
  static void emitMessage(j_common_ptr cinfo, int level) {
    if (level < 0) errorExit(cinfo);  // warnings; trace messages (level >= 0) are dropped
  }

  void* take(int pool, std::size_t bytes) {
    bytes = alignUp(bytes);
    if (bytes > top - bottom) {
      std::snprintf(message, sizeof message, "JPEG needs more working memory than the decoder's %zu-byte arena",
                    arena.size());
      std::longjmp(jump, 1);
    }
    void* p = nullptr;
    if (pool == JPOOL_PERMANENT) {
      p = arena.data() + bottom;
      bottom += bytes;
    } else {
      top -= bytes;
      p = arena.data() + top;
    }
    peak = std::max(peak, bottom + (arena.size() - top));
    return p;
  }

  // Small and large objects alike (libjpeg's distinction is about its pool chunking, which the arena has not).
  static void* alloc(j_common_ptr cinfo, int pool, std::size_t bytes) { return of(cinfo).take(pool, bytes); }
  static JSAMPARRAY allocSarray(j_common_ptr cinfo, int pool, JDIMENSION samples_per_row, JDIMENSION rows) {
    State& s = of(cinfo);
    auto* table = static_cast<JSAMPARRAY>(s.take(pool, rows * sizeof(JSAMPROW)));
    const std::size_t row_bytes = alignUp(samples_per_row * sizeof(JSAMPLE));
    auto* block = static_cast<JSAMPLE*>(s.take(pool, row_bytes * rows));
    for (JDIMENSION r = 0; r < rows; ++r) table[r] = block + r * row_bytes;
    return table;
  }
  static JBLOCKARRAY allocBarray(j_common_ptr cinfo, int pool, JDIMENSION blocks_per_row, JDIMENSION rows) {
    State& s = of(cinfo);
    auto* table = static_cast<JBLOCKARRAY>(s.take(pool, rows * sizeof(JBLOCKROW)));
    const std::size_t row_bytes = alignUp(blocks_per_row * sizeof(JBLOCK));
    auto* block = static_cast<std::byte*>(s.take(pool, row_bytes * rows));
    for (JDIMENSION r = 0; r < rows; ++r) table[r] = reinterpret_cast<JBLOCKROW>(block + r * row_bytes);
    return table;
  }
  // Whole-image (virtual) arrays serve multi-scan streams only, which decode() refuses before they are
  // requested; should libjpeg ask anyway, it is an error, not a silent malloc.
  static void refuseVirtual(j_common_ptr cinfo) {
    State& s = of(cinfo);
    std::snprintf(s.message, sizeof s.message, "multi-scan JPEG (needs whole-image buffers): not supported");
    std::longjmp(s.jump, 1);
  }
  static jvirt_sarray_ptr requestVirtSarray(j_common_ptr cinfo, int, boolean, JDIMENSION, JDIMENSION, JDIMENSION) {
    refuseVirtual(cinfo);
    return nullptr;
  }
  static jvirt_barray_ptr requestVirtBarray(j_common_ptr cinfo, int, boolean, JDIMENSION, JDIMENSION, JDIMENSION) {
    refuseVirtual(cinfo);
    return nullptr;
  }
  static void realizeVirtArrays(j_common_ptr) {}  // nothing was requested
  static void freePool(j_common_ptr cinfo, int pool) {
    State& s = of(cinfo);
    if (pool == JPOOL_IMAGE) s.top = s.arena.size();
    // JPOOL_PERMANENT is only freed by jpeg_destroy, which goes through selfDestruct.
  }
  static void selfDestruct(j_common_ptr cinfo) {
    State& s = of(cinfo);
    cinfo->mem = s.memory.original;  // the original manager frees what libjpeg made before the swap
    (*cinfo->mem->self_destruct)(cinfo);
  }
};

Expected<MjpegDecoder> MjpegDecoder::create(std::size_t arena_bytes) {
  auto state = std::make_unique<State>();
  State& s = *state;
  s.arena.resize(arena_bytes);
  s.top = arena_bytes;
  s.cinfo.err = jpeg_std_error(&s.error);
  s.error.error_exit = &State::errorExit;
  s.error.emit_message = &State::emitMessage;
  s.cinfo.client_data = &s;
  if (setjmp(s.jump) != 0) {
    return std::unexpected(makeError(Errc::kIo, "cannot create a JPEG decompressor", "%s", s.message));
  }
  jpeg_create_decompress(&s.cinfo);
  s.created = true;
  // From here on every allocation of libjpeg comes from the arena.
  s.memory.original = s.cinfo.mem;
  jpeg_memory_mgr& m = s.memory.pub;
  m = *s.cinfo.mem;  // max_memory_to_use, max_alloc_chunk
  m.alloc_small = &State::alloc;
  m.alloc_large = &State::alloc;
  m.alloc_sarray = &State::allocSarray;
  m.alloc_barray = &State::allocBarray;
  m.request_virt_sarray = &State::requestVirtSarray;
  m.request_virt_barray = &State::requestVirtBarray;
  m.realize_virt_arrays = &State::realizeVirtArrays;
  m.free_pool = &State::freePool;
  m.self_destruct = &State::selfDestruct;
  s.cinfo.mem = &m;
  return MjpegDecoder(std::move(state));
}

MjpegDecoder::MjpegDecoder(std::unique_ptr<State> state) : state_(std::move(state)) {}
MjpegDecoder::MjpegDecoder(MjpegDecoder&& other) noexcept = default;
MjpegDecoder& MjpegDecoder::operator=(MjpegDecoder&& other) noexcept = default;
MjpegDecoder::~MjpegDecoder() = default;

std::size_t MjpegDecoder::arenaPeakBytes() const { return state_ ? state_->peak : 0; }

namespace {

// TurboJPEG's TJSAMP_* from the luma component's sampling factors (chroma at 1x1), -1 when none fits.
int subsamplingOf(const jpeg_decompress_struct& c) {
  if (c.num_components == 1) return 3;
  if (c.num_components != 3 || c.comp_info[1].h_samp_factor != 1 || c.comp_info[1].v_samp_factor != 1 ||
      c.comp_info[2].h_samp_factor != 1 || c.comp_info[2].v_samp_factor != 1) {
    return -1;
  }
  const int h = c.comp_info[0].h_samp_factor, v = c.comp_info[0].v_samp_factor;
  if (h == 1 && v == 1) return 0;
  if (h == 2 && v == 1) return 1;
  if (h == 2 && v == 2) return 2;
  if (h == 1 && v == 2) return 4;
  if (h == 4 && v == 1) return 5;
  return -1;
}

// SOI + EOI at the least; anything shorter is not worth handing to libjpeg.
constexpr std::size_t kMinJpegBytes = 4;

Error tooShort(std::size_t bytes) {
  return makeError(Errc::kBadInput, "not a decodable JPEG frame (header)", "%zu bytes: too short", bytes);
}

}  // namespace

Expected<JpegHeader> MjpegDecoder::header(std::span<const std::uint8_t> jpeg) {
  State& s = *state_;
  if (jpeg.size() < kMinJpegBytes) return std::unexpected(tooShort(jpeg.size()));
  if (setjmp(s.jump) != 0) {
    jpeg_abort_decompress(&s.cinfo);
    return std::unexpected(makeError(Errc::kBadInput, "not a decodable JPEG frame (header)", "%zu bytes: %s",
                                     jpeg.size(), s.message));
  }
  jpeg_mem_src(&s.cinfo, jpeg.data(), static_cast<unsigned long>(jpeg.size()));
  jpeg_read_header(&s.cinfo, TRUE);
  JpegHeader header{static_cast<int>(s.cinfo.image_width), static_cast<int>(s.cinfo.image_height), subsamplingOf(s.cinfo)};
  jpeg_abort_decompress(&s.cinfo);
  return header;
}

Status MjpegDecoder::decode(std::span<const std::uint8_t> jpeg, std::uint8_t* out, int width, int height,
                            std::ptrdiff_t stride, bool gray) {
  State& s = *state_;
  if (jpeg.size() < kMinJpegBytes) return std::unexpected(tooShort(jpeg.size()));
  // Nothing with a destructor lives between setjmp and a longjmp out of libjpeg.
  if (setjmp(s.jump) != 0) {
    jpeg_abort_decompress(&s.cinfo);  // back to a clean state for the next frame; frees the image pool
    return std::unexpected(makeError(Errc::kBadInput, "corrupt or truncated JPEG frame", "%zu bytes: %s",
                                     jpeg.size(), s.message));
  }
  jpeg_mem_src(&s.cinfo, jpeg.data(), static_cast<unsigned long>(jpeg.size()));
  jpeg_read_header(&s.cinfo, TRUE);
  if (static_cast<int>(s.cinfo.image_width) != width || static_cast<int>(s.cinfo.image_height) != height) {
    const int w = static_cast<int>(s.cinfo.image_width), h = static_cast<int>(s.cinfo.image_height);
    jpeg_abort_decompress(&s.cinfo);
    return std::unexpected(makeError(Errc::kBadInput, "JPEG frame size differs from the camera mode",
                                     "frame %dx%d, mode %dx%d", w, h, width, height));
  }
  if (jpeg_has_multiple_scans(&s.cinfo)) {
    jpeg_abort_decompress(&s.cinfo);
    return std::unexpected(makeError(Errc::kBadInput, "multi-scan (progressive) JPEG frame: not supported",
                                     "%zu bytes: UVC cameras send baseline frames", jpeg.size()));
  }
  // Grey from a YCbCr JPEG keeps the Y component only: libjpeg skips the chroma IDCT and upsampling.
  s.cinfo.out_color_space = gray ? JCS_GRAYSCALE : JCS_EXT_BGR;
  s.cinfo.dct_method = JDCT_ISLOW;  // TurboJPEG's default: exact, and SIMD-accelerated
  jpeg_start_decompress(&s.cinfo);
  while (s.cinfo.output_scanline < s.cinfo.output_height) {
    JSAMPROW row = out + static_cast<std::ptrdiff_t>(s.cinfo.output_scanline) * stride;
    jpeg_read_scanlines(&s.cinfo, &row, 1);
  }
  jpeg_finish_decompress(&s.cinfo);
  return {};
}

Status MjpegDecoder::decodeGray(std::span<const std::uint8_t> jpeg, MutableGrayView out) {
  return decode(jpeg, out.data(), out.width(), out.height(), out.strideBytes(), true);
}

Status MjpegDecoder::decodeBgr(std::span<const std::uint8_t> jpeg, MutableBgrView out) {
  return decode(jpeg, reinterpret_cast<std::uint8_t*>(out.data()), out.width(), out.height(), out.strideBytes(),
                false);
}

}  // namespace fovea::hal::decode
