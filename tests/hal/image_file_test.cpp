// Tests of fovea's image files (hal/image_file): checked against OpenCV's imgcodecs (linked into the tests only)
// on the files OpenCV writes, round trips of every type, EXIF orientation, and bad files refused with their
// reason.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <string>
#include <vector>

#include "fovea/hal/image_file.hpp"

using namespace fovea;
using namespace fovea::hal;

namespace {

cv::Mat randomImage(int rows, int cols, int type, unsigned seed) {
  cv::Mat m(rows, cols, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, m.depth() == CV_16U ? 65536 : 256);
  // Smooth parts too, so JPEG is tested on something like a picture and not only noise.
  m(cv::Rect(0, 0, cols / 2, rows / 2)).setTo(cv::Scalar::all(m.depth() == CV_16U ? 30000 : 120));
  return m;
}

std::vector<std::uint8_t> encodeWithOpenCv(const char* ext, const cv::Mat& m, std::vector<int> params = {}) {
  std::vector<std::uint8_t> bytes;
  REQUIRE(cv::imencode(ext, m, bytes, params));
  return bytes;
}

double maxDiff(const cv::Mat& a, const cv::Mat& b) {
  REQUIRE(a.size() == b.size());
  REQUIRE(a.type() == b.type());
  return cv::norm(a, b, cv::NORM_INF);
}

cv::Mat decode(const std::vector<std::uint8_t>& bytes, ImageMode mode) {
  cv::Mat out;
  const auto done = decodeImage(bytes, {.mode = mode}, out, "test");
  INFO((done ? std::string() : std::string(done.error().message) + " " + std::string(done.error().contextView())));
  REQUIRE(done.has_value());
  return out;
}

int openCvFlags(ImageMode mode) {
  switch (mode) {
    case ImageMode::kUnchanged: return cv::IMREAD_UNCHANGED;
    case ImageMode::kGray: return cv::IMREAD_GRAYSCALE;
    case ImageMode::kBgr: return cv::IMREAD_COLOR;
  }
  return cv::IMREAD_UNCHANGED;
}

std::filesystem::path tempDir(const char* name) {
  auto dir = std::filesystem::temp_directory_path() / (std::string("fovea-image-") + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// A JPEG with an APP1 EXIF block whose IFD0 holds only Orientation = `orientation` (little-endian TIFF).
std::vector<std::uint8_t> withExifOrientation(const std::vector<std::uint8_t>& jpeg, std::uint16_t orientation) {
  const std::uint8_t tiff[] = {'I', 'I', 42, 0, 8, 0, 0, 0,  // header, IFD0 at 8
                               1, 0,                         // one entry
                               0x12, 0x01, 3, 0, 1, 0, 0, 0, static_cast<std::uint8_t>(orientation), 0, 0, 0,
                               0, 0, 0, 0};  // no next IFD
  std::vector<std::uint8_t> app1 = {0xFF, 0xE1, 0, 0, 'E', 'x', 'i', 'f', 0, 0};
  app1.insert(app1.end(), std::begin(tiff), std::end(tiff));
  const std::size_t length = app1.size() - 2;
  app1[2] = static_cast<std::uint8_t>(length >> 8);
  app1[3] = static_cast<std::uint8_t>(length & 0xFF);
  std::vector<std::uint8_t> out(jpeg.begin(), jpeg.begin() + 2);  // SOI
  out.insert(out.end(), app1.begin(), app1.end());
  out.insert(out.end(), jpeg.begin() + 2, jpeg.end());
  return out;
}

}  // namespace

TEST_CASE("PNGs OpenCV writes decode to the same pixels as cv::imdecode in every mode", "[image]") {
  for (const int type : {CV_8UC1, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC3}) {
    const cv::Mat original = randomImage(37, 53, type, static_cast<unsigned>(type) + 1);
    const auto bytes = encodeWithOpenCv(".png", original);
    for (const ImageMode mode : {ImageMode::kUnchanged, ImageMode::kGray, ImageMode::kBgr}) {
      INFO("type " << type << " mode " << static_cast<int>(mode));
      const cv::Mat ours = decode(bytes, mode);
      const cv::Mat theirs = cv::imdecode(bytes, openCvFlags(mode));
      // Colour to grey and 16 to 8 bits are computed differently by libpng and OpenCV: one level apart at most.
      const bool converted = mode != ImageMode::kUnchanged &&
                             ((mode == ImageMode::kGray && original.channels() > 1) || original.depth() == CV_16U);
      CHECK(maxDiff(ours, theirs) <= (converted ? 1.0 : 0.0));
    }
    CHECK(maxDiff(decode(bytes, ImageMode::kUnchanged), original) == 0);
  }
}

TEST_CASE("PNGs fovea writes read back exactly, through fovea and through OpenCV", "[image]") {
  for (const int type : {CV_8UC1, CV_8UC2, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC4}) {
    INFO("type " << type);
    const cv::Mat original = randomImage(19, 23, type, 7);
    std::vector<std::uint8_t> bytes;
    REQUIRE(encodePng(original, bytes).has_value());
    CHECK(maxDiff(decode(bytes, ImageMode::kUnchanged), original) == 0);
    // OpenCV expands grey + alpha to BGRA; fovea keeps the two channels as stored.
    if (type != CV_8UC2) CHECK(maxDiff(cv::imdecode(bytes, cv::IMREAD_UNCHANGED), original) == 0);
  }
}

TEST_CASE("JPEGs decode as cv::imdecode decodes them, and fovea's JPEGs are faithful", "[image]") {
  for (const int type : {CV_8UC1, CV_8UC3}) {
    const cv::Mat original = randomImage(48, 64, type, 3);
    const auto bytes = encodeWithOpenCv(".jpg", original, {cv::IMWRITE_JPEG_QUALITY, 90});
    for (const ImageMode mode : {ImageMode::kUnchanged, ImageMode::kGray, ImageMode::kBgr}) {
      INFO("type " << type << " mode " << static_cast<int>(mode));
      // The same libjpeg-turbo underneath: identical pixels, but OpenCV converts colour to grey itself.
      const bool converted = mode == ImageMode::kGray && type == CV_8UC3;
      CHECK(maxDiff(decode(bytes, mode), cv::imdecode(bytes, openCvFlags(mode))) <= (converted ? 1.0 : 0.0));
    }
    std::vector<std::uint8_t> ours;
    REQUIRE(encodeJpeg(original, 95, ours).has_value());
    const cv::Mat back = cv::imdecode(ours, cv::IMREAD_UNCHANGED);
    REQUIRE(back.type() == type);
    // Quality 95 on the smooth quarter's first 16x16 MCU (4:2:0 chroma blurs across MCU edges): a few levels.
    const cv::Rect smooth(0, 0, 16, 16);
    CHECK(maxDiff(back(smooth), original(smooth)) <= 4);
  }
}

TEST_CASE("A JPEG's EXIF orientation is applied for grey and colour reads, as cv::imdecode does", "[image]") {
  const cv::Mat original = randomImage(16, 40, CV_8UC3, 11);
  const auto plain = encodeWithOpenCv(".jpg", original);
  for (const std::uint16_t orientation : {1, 2, 3, 4, 5, 6, 7, 8}) {
    INFO("orientation " << orientation);
    const auto bytes = withExifOrientation(plain, orientation);
    const cv::Mat ours = decode(bytes, ImageMode::kBgr);
    CHECK(maxDiff(ours, cv::imdecode(bytes, cv::IMREAD_COLOR)) == 0);
    CHECK(ours.rows == (orientation >= 5 ? 40 : 16));
    cv::Mat kept;
    REQUIRE(decodeImage(bytes, {.mode = ImageMode::kGray, .apply_exif_orientation = false}, kept, "t").has_value());
    CHECK(kept.rows == 16);
  }
}

TEST_CASE("A JPEG decodes at a DCT scale that keeps the asked size, as cv::IMREAD_REDUCED_* does", "[image]") {
  const cv::Mat original = randomImage(203, 301, CV_8UC3, 5);  // odd sizes: scaled sides round up
  const auto bytes = encodeWithOpenCv(".jpg", original, {cv::IMWRITE_JPEG_QUALITY, 92});
  struct Case {
    int min_long_side_px, denominator, cv_flag;
  };
  for (const Case c : {Case{0, 1, cv::IMREAD_COLOR}, Case{301, 1, cv::IMREAD_COLOR}, Case{150, 2, cv::IMREAD_REDUCED_COLOR_2},
                       Case{151, 2, cv::IMREAD_REDUCED_COLOR_2}, Case{76, 4, cv::IMREAD_REDUCED_COLOR_4},
                       Case{20, 8, cv::IMREAD_REDUCED_COLOR_8}}) {
    INFO("min_long_side_px " << c.min_long_side_px);
    cv::Mat ours;
    ImageFileInfo info;
    REQUIRE(decodeImage(bytes, {.mode = ImageMode::kBgr, .min_long_side_px = c.min_long_side_px}, ours, "t", &info)
                .has_value());
    CHECK(info.scale_denominator == c.denominator);
    CHECK(info.source_width_px == 301);
    CHECK(info.source_height_px == 203);
    CHECK(ours.cols == (301 + c.denominator - 1) / c.denominator);
    CHECK(ours.rows == (203 + c.denominator - 1) / c.denominator);
    CHECK(std::max(ours.cols, ours.rows) >= c.min_long_side_px);
    CHECK(maxDiff(ours, cv::imdecode(bytes, c.cv_flag)) == 0);  // the same libjpeg-turbo scaling underneath
  }
  // PNG ignores the hint and reports its own size.
  cv::Mat png;
  ImageFileInfo info;
  REQUIRE(decodeImage(encodeWithOpenCv(".png", original), {.min_long_side_px = 20}, png, "t", &info).has_value());
  CHECK(png.cols == 301);
  CHECK(info.scale_denominator == 1);
  CHECK(info.source_width_px == 301);
}

TEST_CASE("PGM and PPM read as OpenCV reads them and round-trip", "[image]") {
  const auto dir = tempDir("pnm");
  for (const int type : {CV_8UC1, CV_8UC3, CV_16UC1, CV_16UC3}) {
    INFO("type " << type);
    const cv::Mat original = randomImage(9, 13, type, 5);
    const std::string path = (dir / (original.channels() == 1 ? "a.pgm" : "a.ppm")).string();
    REQUIRE(writeImageFile(path, original).has_value());
    auto back = readImageFile(path, {.mode = ImageMode::kUnchanged});
    REQUIRE(back.has_value());
    CHECK(maxDiff(*back, original) == 0);
    CHECK(maxDiff(*back, cv::imread(path, cv::IMREAD_UNCHANGED)) == 0);
  }
  // A comment in the header and a maxval under 255 (scaled to the full range for grey and colour reads).
  const std::string text = "P5\n# made by hand\n2 1\n15\n";
  std::vector<std::uint8_t> bytes(text.begin(), text.end());
  bytes.push_back(0);
  bytes.push_back(15);
  const cv::Mat gray = decode(bytes, ImageMode::kGray);
  CHECK(gray.at<std::uint8_t>(0, 0) == 0);
  CHECK(gray.at<std::uint8_t>(0, 1) == 255);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Bad image files are refused with what was wrong, and leave no picture behind", "[image]") {
  const cv::Mat original = randomImage(30, 40, CV_8UC3, 9);
  cv::Mat out = original.clone();  // a previous frame in the buffer must not survive a failed decode
  auto expectError = [&](const std::vector<std::uint8_t>& bytes, Errc code, const char* text) {
    out = original.clone();
    const auto done = decodeImage(bytes, {}, out, "bad.file");
    REQUIRE_FALSE(done.has_value());
    CHECK(done.error().code == code);
    const std::string message = std::string(done.error().message) + " " + std::string(done.error().contextView());
    INFO(message);
    CHECK(message.find(text) != std::string::npos);
    CHECK(out.empty());
  };
  auto png = encodeWithOpenCv(".png", original);
  expectError({png.begin(), png.begin() + static_cast<long>(png.size() / 2)}, Errc::kBadInput, "bad.file: file is truncated");
  auto damaged = png;
  damaged[png.size() / 2] ^= 0x55;  // a flipped byte in the compressed data: the chunk's CRC says so
  expectError(damaged, Errc::kBadInput, "PNG cannot be decoded");
  auto jpeg = encodeWithOpenCv(".jpg", original);
  expectError({jpeg.begin(), jpeg.begin() + 20}, Errc::kBadInput, "JPEG cannot be decoded");
  expectError({}, Errc::kBadInput, "image file is empty");
  expectError(encodeWithOpenCv(".bmp", original), Errc::kUnsupported, "bad.file is BMP");
  expectError({'h', 'e', 'l', 'l', 'o'}, Errc::kBadInput, "not an image");
  const std::string pnm = "P6\n40 30\n255\n";
  expectError({pnm.begin(), pnm.end()}, Errc::kBadInput, "PNM file is truncated");
  // A header claiming more pixels than allowed is refused before pixel memory is taken.
  std::vector<std::uint8_t> small;
  REQUIRE(encodePng(original, small).has_value());
  out = original.clone();
  const auto capped = decodeImage(small, {.max_pixels = 1000}, out, "big.png");
  REQUIRE_FALSE(capped.has_value());
  CHECK(std::string(capped.error().contextView()).find("40x30") != std::string::npos);
  CHECK(out.empty());
}

TEST_CASE("Writing an image says why it cannot, and removes a partial file", "[image]") {
  const auto dir = tempDir("write");
  const cv::Mat bgr = randomImage(4, 4, CV_8UC3, 1);
  CHECK(writeImageFile((dir / "a.tiff").string(), bgr).error().code == Errc::kUnsupported);
  CHECK(writeImageFile((dir / "a.pgm").string(), bgr).error().code == Errc::kUnsupported);
  CHECK(writeImageFile((dir / "a.png").string(), cv::Mat()).error().code == Errc::kInvalidArgument);
  CHECK(writeImageFile((dir / "a.jpg").string(), cv::Mat(4, 4, CV_16UC1, cv::Scalar(1))).error().code ==
        Errc::kUnsupported);
  const auto missing = writeImageFile((dir / "no-such-dir" / "a.png").string(), bgr);
  REQUIRE_FALSE(missing.has_value());
  CHECK(missing.error().code == Errc::kIo);
  if (std::filesystem::exists("/dev/full")) {  // a full disk: the error, and nothing left that looks like an image
    const auto full = dir / "full.png";
    std::filesystem::create_symlink("/dev/full", full);
    const auto written = writeImageFile(full.string(), randomImage(64, 64, CV_8UC3, 2));
    REQUIRE_FALSE(written.has_value());
    CHECK(written.error().code == Errc::kIo);
    CHECK_FALSE(std::filesystem::is_symlink(full));
  }
  REQUIRE(writeImageFile((dir / "b.JPG").string(), bgr, 90).has_value());  // the extension in any case
  CHECK(readImageFile((dir / "b.JPG").string()).has_value());
  CHECK(readImageFile((dir / "none.png").string()).error().code == Errc::kIo);
  CHECK(isReadableImageName("x.PNG"));
  CHECK(isReadableImageName("x.jpeg"));
  CHECK_FALSE(isReadableImageName("x.bmp"));
  std::filesystem::remove_all(dir);
}
