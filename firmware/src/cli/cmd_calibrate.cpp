// `fovea calibrate`: camera intrinsics from chessboard or ChArUco views, from an image folder or a live V4L2
// camera; writes the calibration JSON and, with --report, the per-view table and the coverage PNG.
#include <poll.h>
#include <unistd.h>

#include <cstdio>
#include <memory>
#include <string>

#include "calib/calibrate_tool.hpp"
#include "cli/commands.hpp"
#include "fovea/hal/v4l2/v4l2_camera.hpp"

namespace fovea::fw::cli {
namespace cmd_calibrate {  // named after the file, not anonymous (commands.hpp)

struct Options {
  std::string pattern;
  int cols = 0;
  int rows = 0;
  double square_m = 0;
  double marker_m = 0;
  std::string dict = "DICT_4X4_1000";
  std::string out;
  std::string report;
  std::string folder;
  std::string model = "radtan5";
  bool fix_principal_point = false;
  bool fix_aspect = false;
  bool zero_tangent = false;
  int min_views = 6;
  double max_blur_px = 6.0;
  double min_corner_fraction = 0.5;
  double outlier_factor = 3.0;
  std::string camera;
  // Live capture.
  std::string device;
  int width = 640;
  int height = 480;
  double fps = 30;
  std::string format = "MJPG";
  int views = 20;
};

// True once per line typed on stdin (Enter captures the current frame in live mode). Never blocks.
bool enterPressed() {
  pollfd p{STDIN_FILENO, POLLIN, 0};
  if (::poll(&p, 1, 0) <= 0 || (p.revents & POLLIN) == 0) return false;
  char buffer[256];
  return ::read(STDIN_FILENO, buffer, sizeof(buffer)) > 0;
}

int run(const Options& o) {
  calib::CalibrateRequest request;
  request.board.pattern = o.pattern == "charuco" ? calib::Pattern::kCharuco : calib::Pattern::kChessboard;
  request.board.cols = o.cols;
  request.board.rows = o.rows;
  request.board.square_m = o.square_m;
  request.board.marker_m = o.marker_m;
  request.board.dictionary = o.dict;
  request.detector.max_edge_width_px = o.max_blur_px;
  request.detector.min_corner_fraction = o.min_corner_fraction;
  request.calibration.fix_principal_point = o.fix_principal_point;
  request.calibration.fix_aspect_ratio = o.fix_aspect;
  request.calibration.zero_tangent = o.zero_tangent;
  request.calibration.min_views = o.min_views;
  request.calibration.outlier_factor = o.outlier_factor;
  for (auto m : {geo::DistortionModel::kNone, geo::DistortionModel::kRadTan5, geo::DistortionModel::kRational8,
                 geo::DistortionModel::kThinPrism12, geo::DistortionModel::kTilted14}) {
    if (o.model == geo::modelName(m)) request.calibration.model = m;
  }
  request.camera = !o.camera.empty() ? o.camera : o.device;
  if (request.board.pattern == calib::Pattern::kCharuco && !(o.marker_m > 0)) {
    printError("calibrate", makeError(Errc::kInvalidArgument, "--marker-m is required for a ChArUco board"));
    return 2;
  }
  auto detector = calib::BoardDetector::create(request.board, request.detector);
  if (!detector) {
    printError("calibrate", detector.error());
    return 2;
  }

  Expected<calib::CalibrateOutcome> outcome = std::unexpected(makeError(Errc::kState, "nothing ran"));
  if (!o.folder.empty()) {
    auto source = calib::FolderSource::open(o.folder);
    if (!source) {
      printError("calibrate", source.error());
      return 2;
    }
    std::printf("calibrating from %zu images in %s (%s)\n", (*source)->size(), o.folder.c_str(),
                request.board.describe().c_str());
    outcome = calib::runCalibration(**source, *detector, request);
  } else {
    hal::v4l2::V4l2Config config;
    config.name = "calibrate";
    config.identity = o.device;
    config.pixel_format = o.format;
    config.width_px = o.width;
    config.height_px = o.height;
    config.fps = o.fps;
    config.output = hal::v4l2::FrameOutput::kGray;
    hal::v4l2::V4l2Camera camera(config);
    if (auto s = camera.open(); !s) {
      printError("calibrate", s.error());
      return 2;
    }
    if (auto s = camera.start(); !s) {
      printError("calibrate", s.error());
      return 2;
    }
    std::printf("live capture from %s at %dx%d: hold %s steady in %d different places (Enter captures now)\n",
                o.device.c_str(), camera.mode().width_px, camera.mode().height_px, request.board.describe().c_str(),
                o.views);
    calib::CameraSource source(camera, *detector, {}, camera.mode().width_px, camera.mode().height_px, o.views,
                               &enterPressed);
    // Print each capture as it happens so the user knows to move the board on.
    struct Progress final : calib::ViewSource {
      calib::CameraSource& inner;
      explicit Progress(calib::CameraSource& s) : inner(s) {}
      Expected<std::optional<calib::SourceImage>> next() override {
        auto image = inner.next();
        if (image && image->has_value()) {
          std::printf("  captured %s (%zu corners), move the board\n", (*image)->name.c_str(),
                      (*image)->detection ? (*image)->detection->image.size() : 0);
          std::fflush(stdout);
        }
        return image;
      }
    } progress(source);
    outcome = calib::runCalibration(progress, *detector, request);
    camera.stop();
    camera.close();
  }
  if (!outcome) {
    printError("calibrate", outcome.error());
    return 2;
  }
  std::printf("%s", calib::viewTable(*outcome).c_str());
  const auto& k = outcome->result.intrinsics;
  std::printf("RMS %.4f px over %d of %zu views (%d rounds)\n", outcome->result.rms_px, outcome->result.used_views,
              outcome->views.size(), outcome->result.rounds);
  std::printf("%dx%d  fx %.3f  fy %.3f  cx %.3f  cy %.3f  model %s  distortion", k.width_px, k.height_px, k.fx, k.fy,
              k.cx, k.cy, geo::modelName(k.model));
  for (int i = 0; i < geo::coefficientCount(k.model); ++i) std::printf(" %.6g", k.dist[static_cast<std::size_t>(i)]);
  std::printf("\ncoverage: %.0f %% of the %dx%d grid cells have corners\n", 100 * outcome->coverage.covered_fraction,
              outcome->coverage.cols, outcome->coverage.rows);
  for (const char* w : outcome->coverage.warnings) std::fprintf(stderr, "fovea calibrate: warning: %s\n", w);
  if (auto s = hal::writeCalibration(o.out, outcome->calibration); !s) {
    printError("calibrate", s.error());
    return 2;
  }
  std::printf("wrote %s\n", o.out.c_str());
  if (!o.report.empty()) {
    if (auto s = calib::writeReport(o.report, *outcome); !s) {
      printError("calibrate", s.error());
      return 2;
    }
    std::printf("wrote %s/views.csv, report.json, coverage.png\n", o.report.c_str());
  }
  return 0;
}

Command addCalibrateCommand(CLI::App& app) {
  auto o = std::make_shared<Options>();
  CLI::App* sub = app.add_subcommand(
      "calibrate", "Calibrate a camera from chessboard or ChArUco views (an image folder or a live V4L2 camera)");
  sub->add_option("--pattern", o->pattern, "board type")->required()->check(CLI::IsMember({"chessboard", "charuco"}));
  sub->add_option("--cols", o->cols, "chessboard: inner corners across; charuco: squares across")->required();
  sub->add_option("--rows", o->rows, "chessboard: inner corners down; charuco: squares down")->required();
  sub->add_option("--square-m", o->square_m, "square side in metres")->required();
  sub->add_option("--marker-m", o->marker_m, "ChArUco marker side in metres");
  sub->add_option("--dict", o->dict, "ChArUco dictionary (OpenCV name)")->capture_default_str();
  sub->add_option("--out", o->out, "calibration JSON to write")->required();
  sub->add_option("--report", o->report, "folder for views.csv, report.json and coverage.png");
  sub->add_option("--model", o->model, "distortion model")
      ->check(CLI::IsMember({"none", "radtan5", "rational8", "thinprism12", "tilted14"}))
      ->capture_default_str();
  sub->add_flag("--fix-principal-point", o->fix_principal_point, "keep the principal point at the image centre");
  sub->add_flag("--fix-aspect", o->fix_aspect, "keep fx = fy");
  sub->add_flag("--zero-tangent", o->zero_tangent, "fix the tangential coefficients p1 = p2 = 0");
  sub->add_option("--min-views", o->min_views, "fewest usable views to calibrate from")->capture_default_str();
  sub->add_option("--max-blur-px", o->max_blur_px, "reject views whose edge width estimate exceeds this (px)")
      ->capture_default_str();
  sub->add_option("--min-corner-fraction", o->min_corner_fraction,
                  "ChArUco: reject views with fewer of the board's corners than this fraction")
      ->capture_default_str();
  sub->add_option("--outlier-factor", o->outlier_factor,
                  "drop views whose RMS exceeds this many times the median (and 1 px), then re-calibrate")
      ->capture_default_str();
  sub->add_option("--camera", o->camera, "camera identity to record in the calibration");
  auto* folder = sub->add_option("folder", o->folder, "folder of calibration images");
  auto* device = sub->add_option("--device", o->device, "live capture from this V4L2 device instead of a folder");
  folder->excludes(device);
  sub->add_option("--width", o->width, "live: capture width")->capture_default_str();
  sub->add_option("--height", o->height, "live: capture height")->capture_default_str();
  sub->add_option("--fps", o->fps, "live: frame rate")->capture_default_str();
  sub->add_option("--format", o->format, "live: V4L2 pixel format (MJPG, YUYV, GREY, ...)")->capture_default_str();
  sub->add_option("--views", o->views, "live: views to capture")->capture_default_str();
  sub->callback([sub] {
    if (sub->count("folder") == 0 && sub->count("--device") == 0) {
      throw CLI::RequiredError("an image folder or --device");
    }
  });
  return {sub, [o] { return run(*o); }};
}

const Registration kRegistration{"calibrate", &addCalibrateCommand};

}  // namespace cmd_calibrate

}  // namespace fovea::fw::cli
