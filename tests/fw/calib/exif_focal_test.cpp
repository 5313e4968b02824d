// Tests of the EXIF focal length reader: JPEGs made here with an EXIF block (libexif) and each estimation rule,
// then real photos of two cameras from the data folder (skipped, visibly, without it).
#include "../../../firmware/src/calib/exif_focal.hpp"

#include <libexif/exif-data.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "support/data.hpp"

namespace {

// Adds an entry of `format` with one component to the EXIF IFD of `data`.
ExifEntry* addEntry(ExifData* data, ExifMem* mem, ExifTag tag, ExifFormat format) {
  ExifEntry* e = exif_entry_new_mem(mem);
  e->tag = tag;
  e->format = format;
  e->components = 1;
  e->size = exif_format_get_size(format);
  e->data = static_cast<unsigned char*>(exif_mem_alloc(mem, e->size));
  exif_content_add_entry(data->ifd[EXIF_IFD_EXIF], e);
  exif_entry_unref(e);
  return e;
}

// Writes a 400x300 JPEG at `path` with FocalLength 4.25 mm, FocalLengthIn35mmFilm 26 mm and, when
// `plane_res` > 0, FocalPlaneXResolution plane_res per mm (unit 4).
void writeJpegWithExif(const std::string& path, double plane_res) {
  ExifMem* mem = exif_mem_new_default();
  ExifData* data = exif_data_new_mem(mem);
  exif_data_set_byte_order(data, EXIF_BYTE_ORDER_INTEL);
  const ExifByteOrder order = EXIF_BYTE_ORDER_INTEL;
  exif_set_rational(addEntry(data, mem, EXIF_TAG_FOCAL_LENGTH, EXIF_FORMAT_RATIONAL)->data, order, {425, 100});
  exif_set_short(addEntry(data, mem, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, EXIF_FORMAT_SHORT)->data, order, 26);
  if (plane_res > 0) {
    exif_set_rational(addEntry(data, mem, EXIF_TAG_FOCAL_PLANE_X_RESOLUTION, EXIF_FORMAT_RATIONAL)->data, order,
                      {static_cast<ExifLong>(plane_res * 1000), 1000});
    exif_set_short(addEntry(data, mem, EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT, EXIF_FORMAT_SHORT)->data, order, 4);
  }
  unsigned char* blob = nullptr;
  unsigned int blob_size = 0;
  exif_data_save_data(data, &blob, &blob_size);
  std::vector<unsigned char> jpeg;
  cv::imencode(".jpg", cv::Mat(300, 400, CV_8UC1, cv::Scalar(128)), jpeg);
  // APP1 right after SOI: FF E1, big-endian length (including itself), "Exif\0\0" + TIFF data.
  std::vector<unsigned char> out = {0xFF, 0xD8, 0xFF, 0xE1, static_cast<unsigned char>((blob_size + 2) >> 8),
                                    static_cast<unsigned char>((blob_size + 2) & 0xFF)};
  out.insert(out.end(), blob, blob + blob_size);
  out.insert(out.end(), jpeg.begin() + 2, jpeg.end());
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(out.data()), static_cast<std::streamsize>(out.size()));
  exif_mem_free(mem, blob);
  exif_data_unref(data);
  exif_mem_unref(mem);
}

}  // namespace

TEST_CASE("EXIF focal lengths become intrinsics by the documented rules", "[fw][calib]") {
  const auto dir = std::filesystem::temp_directory_path() / ("fovea_exif_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string with_plane = (dir / "plane.jpg").string(), without = (dir / "noplane.jpg").string();
  writeJpegWithExif(with_plane, 80.0);
  writeJpegWithExif(without, 0);

  auto exif = fovea::fw::calib::readExifFocal(with_plane);
  REQUIRE(exif.has_value());
  CHECK(exif->width_px == 400);
  CHECK(exif->height_px == 300);
  REQUIRE(exif->focal_mm.has_value());
  CHECK(*exif->focal_mm == Approx(4.25));
  REQUIRE(exif->focal_35mm.has_value());
  CHECK(*exif->focal_35mm == 26);
  REQUIRE(exif->plane_px_per_mm.has_value());
  CHECK(*exif->plane_px_per_mm == Approx(80.0));

  std::string rule;
  // Rule 1: a given sensor width wins. 4.25 / 6.4 * 400 = 265.6 px.
  auto k1 = fovea::fw::calib::intrinsicsFromExif(*exif, 6.4, &rule);
  REQUIRE(k1.has_value());
  CHECK(k1->fx == Approx(4.25 / 6.4 * 400));
  CHECK_THAT(rule, Catch::Matchers::Contains("sensor width"));
  // Rule 2: focal plane resolution, 4.25 mm x 80 px/mm = 340 px.
  auto k2 = fovea::fw::calib::intrinsicsFromExif(*exif, std::nullopt, &rule);
  REQUIRE(k2.has_value());
  CHECK(k2->fx == Approx(340.0));
  CHECK(k2->cx == 199.5);
  // Rule 3: 35 mm equivalent over the diagonal: 26 / 43.27 * 500 px.
  auto plain = fovea::fw::calib::readExifFocal(without);
  REQUIRE(plain.has_value());
  CHECK_FALSE(plain->plane_px_per_mm.has_value());
  auto k3 = fovea::fw::calib::intrinsicsFromExif(*plain, std::nullopt, &rule);
  REQUIRE(k3.has_value());
  CHECK(k3->fx == Approx(26.0 / 43.27 * 500.0));
  CHECK_THAT(rule, Catch::Matchers::Contains("35 mm"));

  // A JPEG without EXIF and a missing file are errors naming the file.
  const std::string bare = (dir / "bare.jpg").string();
  cv::imwrite(bare, cv::Mat(30, 40, CV_8UC1, cv::Scalar(9)));
  auto none = fovea::fw::calib::readExifFocal(bare);
  REQUIRE_FALSE(none.has_value());
  CHECK_THAT(std::string(none.error().contextView()), Catch::Matchers::Contains("bare.jpg"));
  CHECK_FALSE(fovea::fw::calib::readExifFocal((dir / "absent.jpg").string()).has_value());
  std::filesystem::remove_all(dir);
}

TEST_CASE("EXIF intrinsics of real photos: a Kodak's 35 mm equivalent, a resized Canon's focal plane resolution",
          "[fw][calib][data]") {
  // sceaux-castle: 11 photos of a Kodak Z612 (FocalLength 5.85 mm, FocalLengthIn35mmFilm 35, no focal plane
  // resolution) with the set's own K. The 35 mm rule lands within 2 % of its focal length on every photo
  // (measured: 2865.4 px against 2905.88, -1.4 %).
  FOVEA_REQUIRE_DATA(sceaux, "sceaux-castle/images");
  std::ifstream kf(sceaux / "K.txt");
  double K[9] = {};
  for (double& v : K) kf >> v;
  REQUIRE(kf);
  int photos = 0;
  for (const auto& entry : std::filesystem::directory_iterator(sceaux)) {
    if (entry.path().extension() != ".JPG") continue;
    INFO(entry.path().filename().string());
    auto exif = fovea::fw::calib::readExifFocal(entry.path().string());
    REQUIRE(exif.has_value());
    CHECK(exif->width_px == 2832);
    CHECK(exif->height_px == 2128);
    CHECK_FALSE(exif->plane_px_per_mm.has_value());
    std::string rule;
    auto k = fovea::fw::calib::intrinsicsFromExif(*exif, std::nullopt, &rule);
    REQUIRE(k.has_value());
    CHECK_THAT(rule, Catch::Matchers::Contains("35 mm"));
    CHECK(std::abs(k->fx / K[0] - 1.0) < 0.02);
    CHECK(std::abs(k->cx - K[2]) < 1.0);
    CHECK(std::abs(k->cy - K[5]) < 1.0);
    ++photos;
  }
  CHECK(photos == 11);

  // opencv-sfm-samples: Canon EOS 60D photos resized to 718 x 480 with PixelXDimension rewritten, FocalLength 19
  // mm, FocalPlaneXResolution 5184000/905 per inch (225.5 px/mm of the original 5184 px). Rule 2 then implies a
  // 3.18 mm sensor, which the rule's text reports so that a user sees the resize; with the sensor's real width
  // given (22.3 mm) rule 1 gives the focal length of the resized photo.
  FOVEA_REQUIRE_DATA(canon, "opencv-sfm-samples/images/resized_IMG_2889.jpg");
  auto exif = fovea::fw::calib::readExifFocal(canon.string());
  REQUIRE(exif.has_value());
  CHECK(exif->width_px == 718);
  REQUIRE(exif->plane_px_per_mm.has_value());
  CHECK(*exif->plane_px_per_mm == Approx(5184000.0 / 905.0 / 25.4));
  REQUIRE(exif->exif_width_px.has_value());
  CHECK(*exif->exif_width_px == 718);
  std::string rule;
  auto k2 = fovea::fw::calib::intrinsicsFromExif(*exif, std::nullopt, &rule);
  REQUIRE(k2.has_value());
  CHECK(k2->fx == Approx(19.0 * 5184000.0 / 905.0 / 25.4));
  CHECK_THAT(rule, Catch::Matchers::Contains("implied sensor width 3.18 mm"));
  auto k1 = fovea::fw::calib::intrinsicsFromExif(*exif, 22.3, &rule);
  REQUIRE(k1.has_value());
  CHECK(k1->fx == Approx(19.0 / 22.3 * 718));
}
