// The focal length of a photo from its EXIF data (libexif), turned into pinhole intrinsics for SfM and quick
// estimates: phones and cameras record the lens focal length and usually its 35 mm equivalent.
#pragma once

#include <optional>
#include <string>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"

namespace fovea::fw::calib {

/// What a photo's EXIF says about its optics, and the stored image size.
struct ExifFocal {
  int width_px = 0;   ///< the image as stored (decoded size, EXIF orientation not applied)
  int height_px = 0;
  std::optional<double> focal_mm;           ///< FocalLength
  std::optional<double> focal_35mm;         ///< FocalLengthIn35mmFilm
  std::optional<double> plane_px_per_mm;    ///< FocalPlaneXResolution over FocalPlaneResolutionUnit
  std::optional<int> exif_width_px;         ///< PixelXDimension (the size the focal plane resolution refers to)
  std::string make, model;
};

/// Reads the EXIF focal data of the image at `path` and its size. kNotFound when the file cannot be read or
/// decoded; kBadInput when it has no EXIF block.
[[nodiscard]] Expected<ExifFocal> readExifFocal(const std::string& path);

/// Intrinsics from EXIF, by the first rule that has its data: (1) focal_mm and the given `sensor_width_mm`:
/// f = focal_mm / sensor_width_mm * width; (2) focal_mm and the focal plane resolution: f = focal_mm *
/// px_per_mm, scaled when the image was resized since (width / PixelXDimension); (3) the 35 mm equivalent,
/// defined on the diagonal (CIPA DC-008): f = focal_35mm / 43.27 mm * image diagonal in pixels. Principal
/// point at the centre, square pixels. `rule` receives which rule was used. kNotFound when none applies.
[[nodiscard]] Expected<geo::CameraIntrinsics> intrinsicsFromExif(const ExifFocal& exif,
                                                                 std::optional<double> sensor_width_mm,
                                                                 std::string* rule = nullptr);

}  // namespace fovea::fw::calib
