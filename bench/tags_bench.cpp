// Benchmark of the tag stack, same frames, same run:
//  - on a simulated speaker drive-by (1280x720, noise, blur, JPEG; rendered here with hal/sim, or a recording
//    given with --sim DIR): fovea's `tags` pipeline against bare apriltag_detector_detect with the same
//    settings, the seed team's way (libapriltag defaults + cv::solvePnP per tag), OpenCV 4.6 aruco
//    DICT_APRILTAG_36h11 + IPPE-square, and fovea's ROI mode; each with recall and corner error against truth;
//  - on the 2024 field photos: the pipeline's algorithm against bare libapriltag and the seed's way;
//  - with --callgrind (under valgrind, scripts/bench_callgrind): fovea's pipeline and bare libapriltag alone on
//    frames rendered beforehand (--render-to DIR, natively), counted only over the measured pass.
#include <malloc.h>
#include <sys/resource.h>
// valgrind's header comes with the valgrind package (scripts/setup --bench); the cross sysroots and a machine set
// up without --bench lack it, and only --callgrind needs it.
#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#define FOVEA_HAVE_CALLGRIND 1
#else
#define FOVEA_HAVE_CALLGRIND 0
#endif

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "bench_stats.hpp"

#include "fovea/algo/tags/field_pose.hpp"
#include "fovea/algo/tags/tag_detector.hpp"
#include "fovea/fw/pipeline.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/recording_truth.hpp"
#include "fovea/hal/sim/simulate.hpp"

using namespace fovea;

namespace {

double peakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

using fovea::bench::median;
using fovea::bench::spread;

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / static_cast<double>(v.size());
}

GrayView viewOf(const cv::Mat& m) { return GrayView(m.ptr<std::uint8_t>(), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step)); }

/// A detection as a method reports it: id and four corners (any order the method uses).
struct Found {
  int id;
  std::array<std::array<double, 2>, 4> corners;
};

/// Recall and corner error of one method's detections over the frames, against truth. Corner error: the mean
/// distance over the four corners after the best of the 8 cyclic orders (methods order corners differently).
struct Accuracy {
  std::int64_t expected = 0, found = 0, false_positives = 0;
  std::vector<double> corner_px;
  void add(const hal::FrameTruth& truth, const std::vector<Found>& found_here) {
    for (const auto& t : truth.tags) expected += t.in_image && t.occluded_fraction == 0 ? 1 : 0;
    for (const Found& f : found_here) {
      const hal::TruthTag* match = nullptr;
      for (const auto& t : truth.tags) {
        if (t.id == f.id) match = &t;
      }
      if (match == nullptr) {
        ++false_positives;
        continue;
      }
      if (match->in_image && match->occluded_fraction == 0) ++found;
      double best = INFINITY;
      for (int dir : {1, -1}) {
        for (int shift = 0; shift < 4; ++shift) {
          double sum = 0;
          for (int c = 0; c < 4; ++c) {
            const auto& p = f.corners[static_cast<std::size_t>((shift + dir * c + 8) % 4)];
            sum += std::hypot(p[0] - match->corners_px[static_cast<std::size_t>(c)].x(),
                              p[1] - match->corners_px[static_cast<std::size_t>(c)].y());
          }
          best = std::min(best, sum / 4);
        }
      }
      corner_px.push_back(best);
    }
  }
  [[nodiscard]] double recall() const { return expected > 0 ? static_cast<double>(found) / static_cast<double>(expected) : 0; }
};

std::string accuracyJson(const char* prefix, const Accuracy& a) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "\"%srecall\": %.4f, \"%scorner_error_px_median\": %.3f, \"%sfalse_positives\": %lld",
                prefix, a.recall(), prefix, median(a.corner_px), prefix, static_cast<long long>(a.false_positives));
  return buf;
}

std::vector<Found> fromLibapriltag(const zarray_t* dets, double offset_px) {
  std::vector<Found> out;
  for (int i = 0; i < zarray_size(dets); ++i) {
    apriltag_detection_t* d = nullptr;
    zarray_get(dets, i, &d);
    if (d->hamming > 0) continue;
    Found f{d->id, {}};
    for (int c = 0; c < 4; ++c) f.corners[static_cast<std::size_t>(c)] = {d->p[c][0] - offset_px, d->p[c][1] - offset_px};
    out.push_back(f);
  }
  return out;
}

std::vector<Found> fromPipeline(const fw::FramePipeline& p) {
  nlohmann::json j;
  p.resultJson(j);
  std::vector<Found> out;
  for (const auto& d : j["detections"]) {
    Found f{d["id"].get<int>(), {}};
    for (std::size_t c = 0; c < 4; ++c) f.corners[c] = {d["corners_px"][c][0].get<double>(), d["corners_px"][c][1].get<double>()};
    out.push_back(f);
  }
  return out;
}

struct SimSet {
  std::vector<cv::Mat> frames;
  hal::Truth truth;
  hal::RecordingCamera camera;
  std::string inputs;
};

/// Renders the speaker drive-by (tests/fw/tags/speaker_driveby.path), `frames` frames over 10 s, into the
/// recording `dir` (replaced).
bool renderSimSet(const std::string& dir, int frames) {
  std::filesystem::remove_all(dir);
  hal::sim::SimConfig config;
  config.path_name = "speaker-drive-by";
  config.path.name = "speaker-drive-by";
  config.path.keys = {{0.0, 4.8, 3.0, 2.60}, {2.5, 3.6, 4.0, 2.95}, {5.0, 2.2, 5.0, 3.25}, {7.5, 2.0, 6.2, 3.60}, {10.0, 3.8, 7.0, 3.70}};
  config.frames = frames;
  config.camera.fps = frames / 10.0;
  config.camera.T_robot_camera = geo::T_robot_cameraFromMount(0.3, 0.0, 0.5, 0.0, -20.0 * 3.14159265358979 / 180, 0.0);
  config.camera.has_mounting = true;
  auto layout = hal::builtinFieldLayout("2024-crescendo");
  if (!layout) return false;
  config.layout = *layout;
  const auto t0 = Clock::now();
  auto summary = hal::sim::simulateRecording(config, dir);
  if (!summary) {
    std::fprintf(stderr, "tags_bench: simulation failed: %s\n", summary.error().message);
    return false;
  }
  std::fprintf(stderr, "tags_bench: rendered %d frames in %.1f s\n", frames, msSince(t0) / 1000);
  return true;
}

/// The speaker drive-by: rendered into a temporary recording, or read from `dir_arg` when given.
bool loadSimSet(const std::string& dir_arg, int frames, SimSet& set) {
  std::string dir = dir_arg;
  if (dir.empty()) {
    dir = (std::filesystem::temp_directory_path() / "fovea_tags_bench_sim").string();
    if (!renderSimSet(dir, frames)) return false;
  }
  auto truth = hal::readTruth(dir + "/truth.json");
  auto camera = hal::readCameraJson(dir + "/camera.json");
  if (!truth || !camera) return false;
  set.truth = std::move(*truth);
  set.camera = std::move(*camera);
  for (const auto& f : set.truth.frames) set.frames.push_back(cv::imread(dir + "/" + f.file, cv::IMREAD_GRAYSCALE));
  char buf[256];
  std::snprintf(buf, sizeof buf, "simulated speaker drive-by, %zu frames 1280x720 (noise, blur, JPEG 90), %s",
                set.frames.size(), dir_arg.empty() ? "rendered by the bench" : dir_arg.c_str());
  set.inputs = buf;
  return !set.frames.empty() && !set.frames[0].empty();
}

hal::Frame frameOf(const cv::Mat& m, std::int64_t capture_us) {
  hal::Frame f;
  f.planes = grayPlanes(viewOf(m));
  f.info.capture_us = capture_us;
  return f;
}

#if FOVEA_HAVE_CALLGRIND
// The per-frame calls callgrind counts (scripts/bench_callgrind matches these names): never inlined, so each
// frame is one call whose inclusive cost is the whole frame's.
[[gnu::noinline]] bool foveaTagsFrame(fw::FramePipeline& pipeline, const hal::Frame& frame) {
  return pipeline.process(frame).has_value();
}

[[gnu::noinline]] int bareTagsFrame(apriltag_detector_t* td, const cv::Mat& m) {
  image_u8_t im{m.cols, m.rows, static_cast<std::int32_t>(m.step), m.data};
  zarray_t* dets = apriltag_detector_detect(td, &im);
  const int n = zarray_size(dets);
  apriltag_detections_destroy(dets);
  return n;
}

/// --callgrind: fovea's tags pipeline and bare apriltag_detector_detect (same settings) over the frames of
/// `sim_dir`, once to warm up (caches, the pipeline's first-frame set-up, libapriltag's pools) and once measured
/// with callgrind's instrumentation on (run with --instr-atstart=no: loading and warm-up are not counted).
int callgrindRun(const std::string& sim_dir) {
  SimSet set;
  if (sim_dir.empty() || !loadSimSet(sim_dir, 0, set)) {
    std::fprintf(stderr, "tags_bench: --callgrind needs --sim DIR with rendered frames (--render-to DIR)\n");
    return 1;
  }
  auto layout = hal::builtinFieldLayout("2024-crescendo");
  fw::PipelineSetup setup;
  setup.camera_name = "front";
  setup.intrinsics = set.camera.intrinsics;
  setup.T_robot_camera = set.camera.T_robot_camera;
  setup.layout = &*layout;
  auto pipeline = fw::makePipeline("tags", setup);
  auto detector = tags::TagDetector::create({});
  if (!pipeline || !detector) return 1;
  std::vector<hal::Frame> frames;
  for (std::size_t i = 0; i < set.frames.size(); ++i) frames.push_back(frameOf(set.frames[i], set.truth.frames[i].capture_us));
  int fovea_ok = 0, bare_tags = 0;
  for (int pass = 0; pass < 2; ++pass) {
    if (pass == 1) CALLGRIND_START_INSTRUMENTATION;
    for (std::size_t i = 0; i < frames.size(); ++i) {
      fovea_ok += foveaTagsFrame(**pipeline, frames[i]) ? 1 : 0;
      bare_tags += bareTagsFrame(detector->raw(), set.frames[i]);
    }
    if (pass == 1) CALLGRIND_STOP_INSTRUMENTATION;
  }
  std::printf("{\"name\": \"tags.sim1280.callgrind_run\", \"frames\": %zu, \"fovea_frames_ok\": %d, \"bare_tags\": %d, "
              "\"inputs\": \"%s\"}\n", frames.size(), fovea_ok, bare_tags, set.inputs.c_str());
  return fovea_ok == 2 * static_cast<int>(frames.size()) && bare_tags > 0 ? 0 : 1;
}
#else
int callgrindRun(const std::string& /*sim_dir*/) {
  std::fprintf(stderr, "tags_bench: --callgrind: this build has no valgrind/callgrind.h (install valgrind, e.g. "
                       "scripts/setup --bench, and rebuild)\n");
  return 2;
}
#endif

void simRows(bool quick, const std::string& sim_dir, const std::vector<std::pair<std::string, std::string>>& roi_options) {
  SimSet set;
  if (!loadSimSet(sim_dir, quick ? 30 : 150, set)) {
    std::fprintf(stderr, "tags_bench: no simulated set\n");
    return;
  }
  const int runs = quick ? 1 : 3;
  const auto& k = set.camera.intrinsics;
  auto layout = hal::builtinFieldLayout("2024-crescendo");
  fw::PipelineSetup setup;
  setup.camera_name = "front";
  setup.intrinsics = k;
  setup.T_robot_camera = set.camera.T_robot_camera;
  setup.layout = &*layout;

  Accuracy fovea_acc, roi_acc, bare_acc, seed_acc, aruco_acc;
  fw::PipelineSetup roi_setup = setup;
  roi_setup.options = {{"roi", "true"}};
  for (const auto& o : roi_options) roi_setup.options.push_back(o);

  auto detector = tags::TagDetector::create({});
  std::size_t bare_index = 0, seed_index = 0, aruco_index = 0;
  auto bare_fn = [&](const cv::Mat& m) {
    image_u8_t im{m.cols, m.rows, static_cast<std::int32_t>(m.step), m.data};
    zarray_t* dets = apriltag_detector_detect(detector->raw(), &im);
    if (bare_index < set.frames.size()) bare_acc.add(set.truth.frames[bare_index++], fromLibapriltag(dets, 0.0));
    apriltag_detections_destroy(dets);
  };
  // The seed: libapriltag's defaults (decimate 2, 2 bits) via a fresh detector, cv::solvePnP per tag and the
  // inversion to the camera in the tag's frame; corners as libapriltag gives them.
  apriltag_family_t* fam = tag36h11_create();
  apriltag_detector_t* seed_td = apriltag_detector_create();
  apriltag_detector_add_family_bits(seed_td, fam, 2);
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  const std::vector<double> dist(k.dist.begin(), k.dist.begin() + geo::coefficientCount(k.model));
  const double h = 0.1651 / 2;
  const std::vector<cv::Point3d> object = {{-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}};
  auto seed_fn = [&](const cv::Mat& m) {
    image_u8_t im{m.cols, m.rows, static_cast<std::int32_t>(m.step), m.data};
    zarray_t* dets = apriltag_detector_detect(seed_td, &im);
    for (int i = 0; i < zarray_size(dets); ++i) {
      apriltag_detection_t* d = nullptr;
      zarray_get(dets, i, &d);
      std::vector<cv::Point2d> image;
      for (int c = 0; c < 4; ++c) image.emplace_back(d->p[c][0], d->p[c][1]);
      cv::Mat rvec, tvec, R;
      cv::solvePnP(object, image, K, dist, rvec, tvec);
      cv::Rodrigues(rvec, R);
      const cv::Mat camera_in_tag = -R.t() * tvec;
      (void)camera_in_tag;
    }
    if (seed_index < set.frames.size()) seed_acc.add(set.truth.frames[seed_index++], fromLibapriltag(dets, 0.0));
    apriltag_detections_destroy(dets);
  };
  // OpenCV 4.6 aruco with its AprilTag 36h11 dictionary, sub-pixel corner refinement, IPPE-square per marker.
  const cv::Ptr<cv::aruco::Dictionary> dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  const cv::Ptr<cv::aruco::DetectorParameters> params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  const std::vector<cv::Point3f> square = {{-float(h), float(h), 0}, {float(h), float(h), 0}, {float(h), -float(h), 0}, {-float(h), -float(h), 0}};
  auto aruco_fn = [&](const cv::Mat& m) {
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    cv::aruco::detectMarkers(m, dict, corners, ids, params);
    std::vector<Found> found;
    for (std::size_t i = 0; i < ids.size(); ++i) {
      cv::Mat rvec, tvec;
      cv::solvePnP(square, corners[i], K, dist, rvec, tvec, false, cv::SOLVEPNP_IPPE_SQUARE);
      Found f{ids[i], {}};
      for (std::size_t c = 0; c < 4; ++c) f.corners[c] = {corners[i][c].x, corners[i][c].y};
      found.push_back(f);
    }
    if (aruco_index < set.frames.size()) aruco_acc.add(set.truth.frames[aruco_index++], found);
  };


  // Every method on every frame in one interleaved loop, so the machine's load (shared cores) hits them alike.
  // Run 0 is the warm-up and gives the accuracy; fresh pipelines per run so priors and ROI state start clean.
  std::vector<double> t_fovea, t_roi, t_bare, t_seed, t_aruco;
  for (int r = 0; r <= runs; ++r) {
    auto fovea = fw::makePipeline("tags", setup);
    auto roi = fw::makePipeline("tags", roi_setup);
    if (!fovea || !roi) {
      std::fprintf(stderr, "tags_bench: pipeline: %s\n", (!fovea ? fovea.error() : roi.error()).message);
      return;
    }
    for (std::size_t i = 0; i < set.frames.size(); ++i) {
      const hal::Frame frame = frameOf(set.frames[i], set.truth.frames[i].capture_us);
      // The order rotates from frame to frame: whichever method runs right after aruco pays for the memory
      // aruco handed back to the system (measured: about +10 ms at 1280x720), so each method takes that slot
      // equally often.
      double ms[5] = {0, 0, 0, 0, 0};
      for (std::size_t j = 0; j < 5; ++j) {
        const std::size_t m = (i + j) % 5;
        const auto t0 = Clock::now();
        switch (m) {
          case 0: (void)(*fovea)->process(frame); break;
          case 1: (void)(*roi)->process(frame); break;
          case 2: bare_fn(set.frames[i]); break;
          case 3: seed_fn(set.frames[i]); break;
          default: aruco_fn(set.frames[i]); break;
        }
        ms[m] = msSince(t0);
      }
      const double a_ms = ms[0], b_ms = ms[1], c_ms = ms[2], d_ms = ms[3], e_ms = ms[4];
      if (r == 0) {
        fovea_acc.add(set.truth.frames[i], fromPipeline(**fovea));
        roi_acc.add(set.truth.frames[i], fromPipeline(**roi));
        continue;
      }
      t_fovea.push_back(a_ms);
      t_roi.push_back(b_ms);
      t_bare.push_back(c_ms);
      t_seed.push_back(d_ms);
      t_aruco.push_back(e_ms);
    }
  }
  apriltag_detector_destroy(seed_td);
  tag36h11_destroy(fam);
  const double fovea_ms = mean(t_fovea), roi_ms = mean(t_roi), bare_ms = mean(t_bare), seed_ms = mean(t_seed),
               aruco_ms = mean(t_aruco);
  const std::string fovea_a = accuracyJson("fovea_", fovea_acc);
  std::printf("{\"name\": \"tags.sim1280.vs_bare\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"apriltag_detector_detect (same settings)\", "
              "\"baseline_ms\": %.3f, \"ratio\": %.3f, \"overhead_pct\": %.1f, %s, %s, \"note\": \"baseline corners in libapriltag's convention (+0.5 px)\", "
              "\"peak_rss_mb\": %.1f, \"inputs\": \"%s\"}\n",
              fovea_ms, spread(t_fovea), bare_ms, bare_ms / fovea_ms, 100.0 * (fovea_ms - bare_ms) / bare_ms, fovea_a.c_str(),
              accuracyJson("baseline_", bare_acc).c_str(), peakRssMb(), set.inputs.c_str());
  std::printf("{\"name\": \"tags.sim1280.vs_seed\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"libapriltag defaults + cv::solvePnP per tag\", "
              "\"baseline_ms\": %.3f, \"ratio\": %.3f, %s, %s, \"peak_rss_mb\": %.1f, \"inputs\": \"%s\"}\n",
              fovea_ms, spread(t_fovea), seed_ms, seed_ms / fovea_ms, fovea_a.c_str(), accuracyJson("baseline_", seed_acc).c_str(),
              peakRssMb(), set.inputs.c_str());
  std::printf("{\"name\": \"tags.sim1280.vs_aruco\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"OpenCV %s aruco DICT_APRILTAG_36h11 (subpix, 1 thread) + IPPE-square\", "
              "\"baseline_ms\": %.3f, \"ratio\": %.3f, %s, %s, \"peak_rss_mb\": %.1f, \"inputs\": \"%s\"}\n",
              fovea_ms, spread(t_fovea), CV_VERSION, aruco_ms, aruco_ms / fovea_ms, fovea_a.c_str(), accuracyJson("baseline_", aruco_acc).c_str(),
              peakRssMb(), set.inputs.c_str());
  std::printf("{\"name\": \"tags.sim1280.roi\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"fovea tags pipeline, full-frame detection\", "
              "\"baseline_ms\": %.3f, \"ratio\": %.3f, %s, %s, \"peak_rss_mb\": %.1f, \"inputs\": \"%s; ROI mode defaults (full scan every 10 frames)\"}\n",
              roi_ms, spread(t_roi), fovea_ms, fovea_ms / roi_ms, accuracyJson("fovea_", roi_acc).c_str(), accuracyJson("baseline_", fovea_acc).c_str(),
              peakRssMb(), set.inputs.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false, callgrind = false;
  std::string sim_dir, render_to;
  std::vector<std::pair<std::string, std::string>> roi_options;  // --roi-set key=value (tags.roi_* options)
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) quick = true;
    if (std::strcmp(argv[i], "--sim") == 0 && i + 1 < argc) sim_dir = argv[++i];
    if (std::strcmp(argv[i], "--render-to") == 0 && i + 1 < argc) render_to = argv[++i];
    if (std::strcmp(argv[i], "--callgrind") == 0) callgrind = true;
    if (std::strcmp(argv[i], "--roi-set") == 0 && i + 1 < argc) {
      const std::string kv = argv[++i];
      const auto eq = kv.find('=');
      if (eq != std::string::npos) roi_options.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
    }
  }
  // One thread for every method (libapriltag runs with 1): OpenCV's pool would otherwise run aruco on both
  // cores and keep spinning into the next method's time.
  cv::setNumThreads(1);
  // Freed memory stays in the process (no trimming, no per-buffer mmap): otherwise each method pays page faults
  // for the buffers the one before it handed back, and the order of the methods shows in their times.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  // The frames for a callgrind run, rendered natively (the renderer is far too slow under valgrind): the quick set.
  if (!render_to.empty()) return renderSimSet(render_to, quick ? 30 : 150) ? 0 : 1;
  if (callgrind) return callgrindRun(sim_dir);
  simRows(quick, sim_dir, roi_options);

  const char* env = std::getenv("FOVEA_DATA");
  const std::filesystem::path data = env != nullptr ? std::filesystem::path(env) : std::filesystem::path("../shared/data");
  const std::filesystem::path dir = data / "pv-2024-field";
  auto calib = hal::loadCalibration((data / "pv-calibration/reference_calibrations/lifecam_1280_intrinsics_excerpt.json").string());
  auto layout = hal::loadFieldLayout((data / "frc-field-layouts/2024-crescendo.json").string());
  if (!calib || !layout) {
    // The simulated rows above stand on their own; the field-photo rows are skipped, visibly, without the data.
    std::fprintf(stderr, "tags_bench: SKIPPED the field-photo rows: data not found under %s (set FOVEA_DATA)\n",
                 data.string().c_str());
    return 0;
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
  auto fovea_fn = [&](const cv::Mat& m) {
    detector->detect(viewOf(m), &*layout, table, counts);
    tags::solveTagPoses(k, table.span(), &*layout, 0.1651, obs);
    const tags::CameraTags view{&k, geo::Pose3d(), 0, obs.span()};
    fovea_tags += solver.solve(std::span<const tags::CameraTags>(&view, 1), {}, {}).tags_used;
  };
  auto bare_fn = [&](const cv::Mat& m) {
    image_u8_t im{m.cols, m.rows, static_cast<std::int32_t>(m.step), m.data};
    apriltag_detections_destroy(apriltag_detector_detect(detector->raw(), &im));
  };
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  std::vector<double> dist(k.dist.begin(), k.dist.begin() + geo::coefficientCount(k.model));
  const double h = 0.1651 / 2;
  const std::vector<cv::Point3d> object = {{-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}};
  auto seed_fn = [&](const cv::Mat& m) {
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
  };
  // Interleaved per frame, order rotating (as for the simulated set); medians per method, first pass warm-up.
  std::vector<double> t_fovea, t_bare, t_seed;
  for (int r = 0; r <= runs; ++r) {
    for (std::size_t i = 0; i < frames.size(); ++i) {
      for (std::size_t j = 0; j < 3; ++j) {
        const std::size_t m = (i + j + static_cast<std::size_t>(r)) % 3;
        const auto t0 = Clock::now();
        if (m == 0) fovea_fn(frames[i]);
        if (m == 1) bare_fn(frames[i]);
        if (m == 2) seed_fn(frames[i]);
        if (r > 0) (m == 0 ? t_fovea : m == 1 ? t_bare : t_seed).push_back(msSince(t0));
      }
    }
  }
  const double fovea_ms = median(t_fovea), bare_ms = median(t_bare), seed_ms = median(t_seed);
  const char* inputs = "pv-2024-field: 7 LifeCam 1280x720 photos, tag36h11, decimate 2, 1 thread";
  std::printf("{\"name\": \"tags.1280x720.vs_bare\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"apriltag_detector_detect (same settings)\", "
              "\"baseline_ms\": %.3f, \"ratio\": %.3f, \"overhead_pct\": %.1f, \"peak_rss_mb\": %.1f, \"inputs\": \"%s\"}\n",
              fovea_ms, spread(t_fovea), bare_ms, bare_ms / fovea_ms, 100.0 * (fovea_ms - bare_ms) / bare_ms, peakRssMb(), inputs);
  std::printf("{\"name\": \"tags.1280x720.vs_seed\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"libapriltag defaults + cv::solvePnP per tag\", "
              "\"baseline_ms\": %.3f, \"ratio\": %.3f, \"peak_rss_mb\": %.1f, \"inputs\": \"%s\"}\n",
              fovea_ms, spread(t_fovea), seed_ms, seed_ms / fovea_ms, peakRssMb(), inputs);
  return fovea_tags > 0 ? 0 : 1;
}
