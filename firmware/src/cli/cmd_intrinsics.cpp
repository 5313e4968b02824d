// `fovea intrinsics`: a quick pinhole estimate for an uncalibrated camera, from the field of view, from the
// lens focal length and sensor width, or from a photo's EXIF; optionally written as a calibration JSON.
#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <optional>
#include <string>

#include "calib/exif_focal.hpp"
#include "cli/commands.hpp"
#include "fovea/hal/calibration_io.hpp"

namespace fovea::fw::cli {
namespace cmd_intrinsics {  // named after the file, not anonymous (commands.hpp)

struct Options {
  int width = 0;
  int height = 0;
  double hfov_deg = 0;
  double focal_mm = 0;
  double sensor_width_mm = 0;
  std::string exif;
  std::string out;
};

int run(const Options& o) {
  geo::CameraIntrinsics k;
  std::string how;
  char text[200];
  if (!o.exif.empty()) {
    auto exif = calib::readExifFocal(o.exif);
    if (!exif) {
      printError("intrinsics", exif.error());
      return 2;
    }
    auto estimate = calib::intrinsicsFromExif(
        *exif, o.sensor_width_mm > 0 ? std::optional<double>(o.sensor_width_mm) : std::nullopt, &how);
    if (!estimate) {
      printError("intrinsics", makeError(estimate.error().code, estimate.error().message, "%s", o.exif.c_str()));
      return 2;
    }
    k = *estimate;
    if (!exif->make.empty() || !exif->model.empty()) how += " (" + exif->make + " " + exif->model + ")";
  } else {
    if (o.width <= 0 || o.height <= 0) {
      printError("intrinsics", makeError(Errc::kInvalidArgument, "--width and --height are required and positive",
                                         "%dx%d", o.width, o.height));
      return 2;
    }
    if (o.hfov_deg > 0) {
      if (!(o.hfov_deg < 180)) {
        printError("intrinsics", makeError(Errc::kInvalidArgument, "--hfov must be below 180 degrees", "%g", o.hfov_deg));
        return 2;
      }
      k = geo::intrinsicsFromHfov(o.width, o.height, o.hfov_deg * std::numbers::pi / 180);
      std::snprintf(text, sizeof(text), "horizontal field of view %.4g deg", o.hfov_deg);
      how = text;
    } else if (o.focal_mm > 0 && o.sensor_width_mm > 0) {
      k = geo::intrinsicsFromFocalMm(o.width, o.height, o.focal_mm, o.sensor_width_mm);
      std::snprintf(text, sizeof(text), "focal length %.4g mm over sensor width %.4g mm", o.focal_mm, o.sensor_width_mm);
      how = text;
    } else {
      printError("intrinsics", makeError(Errc::kInvalidArgument,
                                         "give --hfov, or --focal-mm with --sensor-width-mm, or --exif"));
      return 2;
    }
  }
  if (auto valid = geo::validateIntrinsics(k); !valid) {
    printError("intrinsics", valid.error());
    return 2;
  }
  const double hfov = 2 * std::atan(0.5 * k.width_px / k.fx) * 180 / std::numbers::pi;
  std::printf("%dx%d  fx %.3f  fy %.3f  cx %.3f  cy %.3f  (hfov %.2f deg; from %s)\n", k.width_px, k.height_px, k.fx,
              k.fy, k.cx, k.cy, hfov, how.c_str());
  if (!o.out.empty()) {
    hal::Calibration c;
    c.intrinsics = k;
    c.board = "none: estimate from " + how;
    if (auto s = hal::writeCalibration(o.out, c); !s) {
      printError("intrinsics", s.error());
      return 2;
    }
    std::printf("wrote %s\n", o.out.c_str());
  }
  return 0;
}

Command addIntrinsicsCommand(CLI::App& app) {
  auto o = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand(
      "intrinsics", "Estimate pinhole intrinsics (no distortion) from the field of view, the lens, or EXIF");
  sub->add_option("--width", o->width, "image width in pixels");
  sub->add_option("--height", o->height, "image height in pixels");
  auto* hfov = sub->add_option("--hfov", o->hfov_deg, "horizontal field of view in degrees");
  auto* focal = sub->add_option("--focal-mm", o->focal_mm, "lens focal length in mm");
  sub->add_option("--sensor-width-mm", o->sensor_width_mm, "sensor width in mm (with --focal-mm or --exif)");
  auto* exif = sub->add_option("--exif", o->exif, "photo whose EXIF focal length to use (size from the image)");
  hfov->excludes(focal);
  exif->excludes(hfov);
  exif->excludes(focal);
  sub->add_option("--out", o->out, "write the estimate as a fovea calibration JSON");
  return {sub, [o] { return run(*o); }};
}

const Registration kRegistration{"intrinsics", &addIntrinsicsCommand};

}  // namespace cmd_intrinsics

}  // namespace fovea::fw::cli
