// Tests of MJPG decoding: JPEGs made here with TurboJPEG's compressor, then decoded, truncated and corrupted.
#include "fovea/hal/decode/mjpeg_decoder.hpp"

#include <turbojpeg.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"

namespace {

using fovea::Bgr8;
using fovea::Errc;
using fovea::hal::decode::MjpegDecoder;

// A smooth colour test card (gradients and a few blocks): compresses well and decodes close to itself.
std::vector<std::uint8_t> testCard(int width, int height) {
  std::vector<std::uint8_t> bgr(static_cast<std::size_t>(width) * height * 3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      auto* p = &bgr[(static_cast<std::size_t>(y) * width + x) * 3];
      const bool block = ((x / 40) + (y / 40)) % 5 == 0;
      p[0] = static_cast<std::uint8_t>(block ? 30 : 255 * x / width);
      p[1] = static_cast<std::uint8_t>(255 * y / height);
      p[2] = static_cast<std::uint8_t>(block ? 220 : 128);
    }
  }
  return bgr;
}

// Compresses interleaved BGR to a 4:2:2 JPEG, the subsampling UVC webcams send.
std::vector<std::uint8_t> compress(const std::vector<std::uint8_t>& bgr, int width, int height, int quality = 90) {
  tjhandle handle = tjInitCompress();
  REQUIRE(handle != nullptr);
  unsigned char* out = nullptr;
  unsigned long size = 0;
  const int rc = tjCompress2(handle, bgr.data(), width, 0, height, TJPF_BGR, &out, &size, TJSAMP_422, quality, 0);
  REQUIRE(rc == 0);
  std::vector<std::uint8_t> jpeg(out, out + size);
  tjFree(out);
  tjDestroy(handle);
  return jpeg;
}

double luma601(const std::uint8_t* bgr) { return 0.114 * bgr[0] + 0.587 * bgr[1] + 0.299 * bgr[2]; }

}  // namespace

TEST_CASE("MJPG decodes to luma and to BGR close to the source", "[hal][decode]") {
  constexpr int kW = 320, kH = 240;
  const auto source = testCard(kW, kH);
  const auto jpeg = compress(source, kW, kH);
  auto decoder = MjpegDecoder::create();
  REQUIRE(decoder);
  auto header = decoder->header(jpeg);
  REQUIRE(header);
  CHECK(header->width_px == kW);
  CHECK(header->height_px == kH);
  CHECK(header->subsampling == TJSAMP_422);

  // Padded rows, as a driver or a pipeline buffer may have: the decoder must honour the stride.
  std::vector<std::uint8_t> gray(static_cast<std::size_t>(kW + 16) * kH, 0xAB);
  REQUIRE(decoder->decodeGray(jpeg, fovea::MutableGrayView(gray.data(), kW, kH, kW + 16)));
  std::vector<std::uint8_t> bgr(static_cast<std::size_t>(kW) * kH * 3);
  REQUIRE(decoder->decodeBgr(jpeg, fovea::MutableBgrView(reinterpret_cast<Bgr8*>(bgr.data()), kW, kH)));
  // Tolerance: quality-90 JPEG of smooth gradients; mean absolute error a few grey levels (JFIF luma is BT.601).
  double gray_error = 0, bgr_error = 0;
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * kW + x;
      gray_error += std::abs(gray[static_cast<std::size_t>(y) * (kW + 16) + x] - luma601(&source[i * 3]));
      for (int c = 0; c < 3; ++c) bgr_error += std::abs(int(bgr[i * 3 + c]) - int(source[i * 3 + c]));
    }
  }
  CHECK(gray_error / (kW * kH) < 2.0);
  CHECK(bgr_error / (kW * kH * 3) < 4.0);
  CHECK(gray[kW] == 0xAB);  // the padding after row 0 is untouched
}

TEST_CASE("Truncated and damaged MJPG frames are errors and never crash", "[hal][decode]") {
  constexpr int kW = 160, kH = 120;
  const auto jpeg = compress(testCard(kW, kH), kW, kH);
  auto decoder = MjpegDecoder::create();
  REQUIRE(decoder);
  std::vector<std::uint8_t> gray(static_cast<std::size_t>(kW) * kH);
  const fovea::MutableGrayView out(gray.data(), kW, kH);

  SECTION("truncated at every tenth of its length") {
    for (int tenth = 0; tenth < 10; ++tenth) {
      const std::span<const std::uint8_t> part(jpeg.data(), jpeg.size() * tenth / 10);
      auto result = decoder->decodeGray(part, out);
      REQUIRE_FALSE(result);
      CHECK(result.error().code == Errc::kBadInput);
    }
  }
  SECTION("not a JPEG") {
    std::vector<std::uint8_t> junk(1000, 0x55);
    auto result = decoder->decodeBgr(junk, fovea::MutableBgrView(nullptr, 0, 0));
    REQUIRE_FALSE(result);
    CHECK(result.error().code == Errc::kBadInput);
  }
  SECTION("a frame of another size than the mode") {
    std::vector<std::uint8_t> small(80 * 60);
    auto result = decoder->decodeGray(jpeg, fovea::MutableGrayView(small.data(), 80, 60));
    REQUIRE_FALSE(result);
    CHECK(result.error().code == Errc::kBadInput);
  }
  SECTION("an end-of-image marker in the middle of the scan (a USB transfer cut short)") {
    auto cut = jpeg;
    cut[cut.size() / 2] = 0xFF;
    cut[cut.size() / 2 + 1] = 0xD9;
    auto result = decoder->decodeGray(cut, out);
    REQUIRE_FALSE(result);
    CHECK(result.error().code == Errc::kBadInput);
  }
  SECTION("random bytes damaged: decoded or refused, the decoder stays usable") {
    std::mt19937 rng(42);
    int refused = 0;
    for (int trial = 0; trial < 40; ++trial) {
      auto damaged = jpeg;
      for (int k = 0; k < 8; ++k) damaged[20 + rng() % (damaged.size() - 20)] = static_cast<std::uint8_t>(rng());
      auto result = decoder->decodeGray(damaged, out);
      if (!result) {
        CHECK(result.error().code == Errc::kBadInput);
        ++refused;
      }
    }
    CHECK(refused > 0);  // most damage is detected (marker, Huffman or header errors stop the decoder)
    CHECK(decoder->decodeGray(jpeg, out));
  }
}

TEST_CASE("MJPG decoding allocates nothing per frame, good or corrupt", "[hal][decode][nomalloc]") {
  constexpr int kW = 1280, kH = 720;
  const auto jpeg = compress(testCard(kW, kH), kW, kH);
  auto truncated = jpeg;
  truncated.resize(jpeg.size() / 2);
  auto decoder = MjpegDecoder::create();
  REQUIRE(decoder);
  std::vector<std::uint8_t> gray(static_cast<std::size_t>(kW) * kH);
  std::vector<fovea::Bgr8> bgr(static_cast<std::size_t>(kW) * kH);
  const fovea::MutableGrayView gray_view(gray.data(), kW, kH);
  const fovea::MutableBgrView bgr_view(bgr.data(), kW, kH);
  // Warm-up: the first frame makes libjpeg's quantisation and Huffman tables (permanent, in the arena).
  REQUIRE(decoder->decodeGray(jpeg, gray_view));
  REQUIRE(decoder->decodeBgr(jpeg, bgr_view));
  int decoded = 0, refused = 0;
  fovea::test::AllocCounts counts;
  {
    fovea::test::AllocGuard guard;
    for (int frame = 0; frame < 100; ++frame) {
      decoded += decoder->decodeGray(jpeg, gray_view).has_value() ? 1 : 0;
      decoded += decoder->decodeBgr(jpeg, bgr_view).has_value() ? 1 : 0;
      if (frame % 10 == 0) refused += decoder->decodeGray(truncated, gray_view).has_value() ? 0 : 1;
      (void)decoder->header(jpeg);
    }
    counts = guard.counts();
  }
  CHECK(decoded == 200);
  CHECK(refused == 10);
  CHECK(counts.allocations == 0);
  INFO("arena bytes used by a 1280x720 4:2:2 frame: " << decoder->arenaPeakBytes());
  CHECK(decoder->arenaPeakBytes() > 0);
  CHECK(decoder->arenaPeakBytes() < MjpegDecoder::kDefaultArenaBytes / 4);
  WARN("MJPG 1280x720 4:2:2 working memory (arena peak): " << decoder->arenaPeakBytes() << " bytes");
}

TEST_CASE("A JPEG that needs more working memory than the arena is a clear error, and the decoder recovers", "[hal][decode]") {
  constexpr int kW = 640, kH = 480;
  const auto jpeg = compress(testCard(kW, kH), kW, kH);
  std::vector<std::uint8_t> gray(static_cast<std::size_t>(kW) * kH);
  auto tiny = MjpegDecoder::create(16 * 1024);
  REQUIRE(tiny);
  auto result = tiny->decodeGray(jpeg, fovea::MutableGrayView(gray.data(), kW, kH));
  REQUIRE_FALSE(result);
  CHECK(std::string(result.error().contextView()).find("arena") != std::string::npos);
  auto roomy = MjpegDecoder::create();
  REQUIRE(roomy);
  CHECK(roomy->decodeGray(jpeg, fovea::MutableGrayView(gray.data(), kW, kH)));
}
