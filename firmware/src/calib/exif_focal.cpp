// EXIF focal length (libexif) to pinhole intrinsics.
#include "calib/exif_focal.hpp"

#include <libexif/exif-data.h>
#include <libexif/exif-utils.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include "fovea/hal/image_file.hpp"

namespace fovea::fw::calib {
namespace {

struct ExifDataDeleter {
  void operator()(ExifData* d) const { exif_data_unref(d); }
};

// A rational, short or long entry as a double (nullopt when absent, malformed or zero-denominator).
std::optional<double> numberOf(ExifData* data, ExifIfd ifd, ExifTag tag) {
  ExifEntry* e = exif_content_get_entry(data->ifd[ifd], tag);
  if (e == nullptr || e->data == nullptr || e->components < 1) return std::nullopt;
  const ExifByteOrder order = exif_data_get_byte_order(data);
  switch (e->format) {
    case EXIF_FORMAT_RATIONAL: {
      if (e->size < 8) return std::nullopt;
      const ExifRational r = exif_get_rational(e->data, order);
      if (r.denominator == 0) return std::nullopt;
      return static_cast<double>(r.numerator) / r.denominator;
    }
    case EXIF_FORMAT_SHORT:
      if (e->size < 2) return std::nullopt;
      return static_cast<double>(exif_get_short(e->data, order));
    case EXIF_FORMAT_LONG:
      if (e->size < 4) return std::nullopt;
      return static_cast<double>(exif_get_long(e->data, order));
    default: return std::nullopt;
  }
}

std::string textOf(ExifData* data, ExifTag tag) {
  ExifEntry* e = exif_content_get_entry(data->ifd[EXIF_IFD_0], tag);
  if (e == nullptr) return {};
  char buffer[128] = {};
  exif_entry_get_value(e, buffer, sizeof(buffer));
  return buffer;
}

}  // namespace

Expected<ExifFocal> readExifFocal(const std::string& path) {
  ExifFocal out;
  // The sensor's size as stored: the EXIF focal-plane fields refer to it, not to the rotated picture.
  auto read = hal::readImageFile(path, {.mode = hal::ImageMode::kGray, .apply_exif_orientation = false});
  if (!read) {
    return std::unexpected(makeError(Errc::kNotFound, "cannot read image", "%s (%s)", path.c_str(),
                                     read.error().message));
  }
  const cv::Mat& image = *read;
  out.width_px = image.cols;
  out.height_px = image.rows;
  std::unique_ptr<ExifData, ExifDataDeleter> data(exif_data_new_from_file(path.c_str()));
  if (!data) return std::unexpected(makeError(Errc::kBadInput, "no EXIF data in image", "%s", path.c_str()));
  out.focal_mm = numberOf(data.get(), EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH);
  out.focal_35mm = numberOf(data.get(), EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM);
  const auto res = numberOf(data.get(), EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_X_RESOLUTION);
  const auto unit = numberOf(data.get(), EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT);
  if (res && *res > 0) {
    // Units per EXIF 2.3: 2 inch (the default), 3 cm, 4 mm, 5 um.
    const double mm_per_unit = !unit || *unit == 2 ? 25.4 : *unit == 3 ? 10.0 : *unit == 4 ? 1.0 : *unit == 5 ? 1e-3 : 0;
    if (mm_per_unit > 0) out.plane_px_per_mm = *res / mm_per_unit;
  }
  if (auto w = numberOf(data.get(), EXIF_IFD_EXIF, EXIF_TAG_PIXEL_X_DIMENSION); w && *w > 0) {
    out.exif_width_px = static_cast<int>(*w);
  }
  out.make = textOf(data.get(), EXIF_TAG_MAKE);
  out.model = textOf(data.get(), EXIF_TAG_MODEL);
  return out;
}

Expected<geo::CameraIntrinsics> intrinsicsFromExif(const ExifFocal& exif, std::optional<double> sensor_width_mm,
                                                   std::string* rule) {
  const int w = exif.width_px, h = exif.height_px;
  char text[160];
  if (exif.focal_mm && *exif.focal_mm > 0 && sensor_width_mm && *sensor_width_mm > 0) {
    std::snprintf(text, sizeof(text), "EXIF focal length %.3g mm over the given sensor width %.3g mm",
                  *exif.focal_mm, *sensor_width_mm);
    if (rule != nullptr) *rule = text;
    return geo::intrinsicsFromFocalMm(w, h, *exif.focal_mm, *sensor_width_mm);
  }
  if (exif.focal_mm && *exif.focal_mm > 0 && exif.plane_px_per_mm) {
    const double resized = exif.exif_width_px ? static_cast<double>(w) / *exif.exif_width_px : 1.0;
    // The implied sensor width tells a photo resized after capture whose PixelXDimension was rewritten too: the
    // focal plane resolution still counts the original pixels, so the sensor comes out too small by the resize
    // factor (measured: a 718 px Canon EOS 60D photo implies 3.18 mm, where the sensor is 22.3 mm wide).
    const double sensor_mm = static_cast<double>(exif.exif_width_px ? *exif.exif_width_px : w) / *exif.plane_px_per_mm;
    std::snprintf(text, sizeof(text),
                  "EXIF focal length %.3g mm x focal plane resolution %.4g px/mm, implied sensor width %.3g mm",
                  *exif.focal_mm, *exif.plane_px_per_mm, sensor_mm);
    if (rule != nullptr) *rule = text;
    geo::CameraIntrinsics k = geo::intrinsicsFromFocalMm(w, h, 1.0, 1.0);
    k.fx = k.fy = *exif.focal_mm * *exif.plane_px_per_mm * resized;
    return k;
  }
  if (exif.focal_35mm && *exif.focal_35mm > 0) {
    std::snprintf(text, sizeof(text), "EXIF 35 mm equivalent focal length %.3g mm over the 43.27 mm diagonal",
                  *exif.focal_35mm);
    if (rule != nullptr) *rule = text;
    geo::CameraIntrinsics k = geo::intrinsicsFromFocalMm(w, h, 1.0, 1.0);
    k.fx = k.fy = *exif.focal_35mm / 43.27 * std::hypot(w, h);
    return k;
  }
  return fail(Errc::kNotFound,
              "EXIF has no usable focal length (needs FocalLength with --sensor-width-mm or FocalPlaneXResolution, "
              "or FocalLengthIn35mmFilm)");
}

}  // namespace fovea::fw::calib
