// Benchmark of the tag stack: fovea's detection + poses + field solve against bare apriltag_detector_detect
// with the same settings, and against the seed team's way (libapriltag defaults + cv::solvePnP per tag).
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "fovea/algo/tags/field_pose.hpp"
#include "fovea/algo/tags/tag_detector.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/field_layout_io.hpp"

using namespace fovea;

namespace {

double peakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

template <class F>
double medianMs(int runs, const std::vector<cv::Mat>& frames, F&& f) {
  for (const auto& m : frames) f(m);  // warm-up
  std::vector<double> per_frame;
  for (int r = 0; r < runs; ++r) {
    for (const auto& m : frames) {
      const auto t0 = std::chrono::steady_clock::now();
      f(m);
      per_frame.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  std::nth_element(per_frame.begin(), per_frame.begin() + static_cast<long>(per_frame.size() / 2), per_frame.end());
  return per_frame[per_frame.size() / 2];
}

GrayView viewOf(const cv::Mat& m) { return GrayView(m.ptr<std::uint8_t>(), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)); }

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const char* env = std::getenv("FOVEA_DATA");
  const std::filesystem::path data = env != nullptr ? std::filesystem::path(env) : std::filesystem::path("../shared/data");
  const std::filesystem::path dir = data / "pv-2024-field";
  auto calib = hal::loadCalibration((data / "pv-calibration/reference_calibrations/lifecam_1280_intrinsics_excerpt.json").string());
  auto layout = hal::loadFieldLayout((data / "frc-field-layouts/2024-crescendo.json").string());
  if (!calib || !layout) {
    std::fprintf(stderr, "tags_bench: data not found under %s (set FOVEA_DATA)\n", data.string().c_str());
    return 1;
  }
  std::vector<cv::Mat> frames;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ".jpg") frames.push_back(cv::imread(e.path().string(), cv::IMREAD_GRAYSCALE));
  }
  std::sort(frames.begin(), frames.end(), [](const cv::Mat& a, const cv::Mat& b) { return a.data < b.data; });
  const int runs = quick ? 2 : 10;
  const auto& k = calib->intrinsics;

  auto detector = tags::TagDetector::create({});
  FixedVector<tags::TagDetection> table(32);
  FixedVector<tags::TagObservation> obs(32);
  tags::FieldSolver solver(32, 1);
  tags::DetectionCounts counts;
  int fovea_tags = 0;
  const double fovea_ms = medianMs(runs, frames, [&](const cv::Mat& m) {
    detector->detect(viewOf(m), &*layout, table, counts);
    tags::solveTagPoses(k, table.span(), &*layout, 0.1651, obs);
    const tags::CameraTags view{&k, geo::Pose3d(), 0, obs.span()};
    fovea_tags += solver.solve(std::span<const tags::CameraTags>(&view, 1), {}, {}).tags_used;
  });
  const double bare_ms = medianMs(runs, frames, [&](const cv::Mat& m) {
    image_u8_t im{m.cols, m.rows, static_cast<std::int32_t>(m.step), m.data};
    apriltag_detections_destroy(apriltag_detector_detect(detector->raw(), &im));
  });
  // The seed's way: libapriltag defaults (decimate 2, 2 bits, no filter) and cv::solvePnP per tag.
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  std::vector<double> dist(k.dist.begin(), k.dist.begin() + geo::coefficientCount(k.model));
  const double h = 0.1651 / 2;
  const std::vector<cv::Point3d> object = {{-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}};
  const double seed_ms = medianMs(runs, frames, [&](const cv::Mat& m) {
    image_u8_t im{m.cols, m.rows, static_cast<std::int32_t>(m.step), m.data};
    zarray_t* dets = apriltag_detector_detect(detector->raw(), &im);
    for (int i = 0; i < zarray_size(dets); ++i) {
      apriltag_detection_t* d = nullptr;
      zarray_get(dets, i, &d);
      std::vector<cv::Point2d> image;
      for (int c = 0; c < 4; ++c) image.emplace_back(d->p[c][0], d->p[c][1]);
      cv::Mat rvec, tvec;
      cv::solvePnP(object, image, K, dist, rvec, tvec);
    }
    apriltag_detections_destroy(dets);
  });
  const char* inputs = "pv-2024-field: 7 LifeCam 1280x720 photos, tag36h11, decimate 2, 1 thread";
  std::printf("{\"name\": \"tags.1280x720.vs_bare\", \"fovea_ms\": %.3f, \"baseline\": \"apriltag_detector_detect (same settings)\", "
              "\"baseline_ms\": %.3f, \"ratio\": %.3f, \"overhead_pct\": %.1f, \"peak_rss_mb\": %.1f, \"inputs\": \"%s\"}\n",
              fovea_ms, bare_ms, bare_ms / fovea_ms, 100.0 * (fovea_ms - bare_ms) / bare_ms, peakRssMb(), inputs);
  std::printf("{\"name\": \"tags.1280x720.vs_seed\", \"fovea_ms\": %.3f, \"baseline\": \"libapriltag defaults + cv::solvePnP per tag\", "
              "\"baseline_ms\": %.3f, \"ratio\": %.3f, \"peak_rss_mb\": %.1f, \"inputs\": \"%s\"}\n",
              fovea_ms, seed_ms, seed_ms / fovea_ms, peakRssMb(), inputs);
  return fovea_tags > 0 ? 0 : 1;
}
