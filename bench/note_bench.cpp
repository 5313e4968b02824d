// Benchmark of the Note pipeline against the seed team's OpenCV chain, same 1280x720 frames, one core, JSON rows.
//
// fovea: note::NoteDetector (half-resolution threshold, majority filter, runs, hull + Halir-Flusser fit).
// baseline: the seed's chain: medianBlur 21, cvtColor BGR2HSV, inRange, findContours, fitEllipse per contour.
// Inputs: the pv-2024-field photos (when the data folder is there) and synthetic frames with Notes drawn as
// projected tori on the floor (so recall can be measured on both sides); with --sim, recordings of `fovea sim`
// too (their truth.json gives the Notes wholly in view, unoccluded, within 4 m: one more row per recording).
// Usage: fovea_note_bench [--quick] [--sim RECORDING_DIR]...
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <new>
#include <nlohmann/json.hpp>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "bench_stats.hpp"

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/note/note_detector.hpp"

// The replacement below pairs malloc with free, as it should; GCC's check cannot see that once it inlines the
// replacement into library code (nlohmann's allocators) and reports a mismatch.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

namespace {

// Counts operator new calls, for allocs_per_frame (malloc from C libraries is not seen here).
std::size_t g_news = 0;

}  // namespace

void* operator new(std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace {

using namespace fovea;
using Clock = std::chrono::steady_clock;

struct TruthNote {
  double cx, cy, width;  // projected centre and width in pixels
  bool visible;          // wholly inside the frame and clear of the bumper strip: counted for recall
};
struct BenchFrame {
  cv::Mat bgr;
  std::string name;
  std::vector<TruthNote> truth;  // empty for real photos (no pixel truth)
  bool synthetic = false;
  std::vector<TruthNote> others;  // simulated Notes not counted for recall (partly in view, beyond 4 m)
};

// A 1280x720 camera like a robot's: f = 914 px (hfov 70 deg), 0.5 m up, 15 deg down, 0.3 m forward.
geo::CameraIntrinsics benchCamera() { return geo::intrinsicsFromHfov(1280, 720, 2 * std::atan(640.0 / 914.0)); }
geo::Pose3d benchMount() { return geo::T_robot_cameraFromMount<double>(0.3, 0, 0.5, 0, 15.0 * std::numbers::pi / 180, 0); }

constexpr int kBumperTopPx = 690;  // the synthetic frames' red bumper strip covers rows 690-719

// Draws a Note (torus R 6 in, r 1 in) on the floor at robot (x, y): projected surface points splatted 2x2.
TruthNote drawNote(cv::Mat& img, double x_m, double y_m) {
  const auto k = benchCamera();
  const geo::Pose3d T_camera_robot = benchMount().inverse();
  double xmin = 1e9, xmax = -1e9;
  bool visible = true;
  const geo::Vec3<double> c_cam = T_camera_robot * geo::Vec3<double>(x_m, y_m, 0.0254);
  const auto c_px = geo::project<double>(k, c_cam);
  for (int i = 0; i < 1440; ++i) {
    const double u = 2 * std::numbers::pi * i / 1440;
    for (int j = 0; j < 48; ++j) {
      const double v = 2 * std::numbers::pi * j / 48;
      const geo::Vec3<double> p(x_m + (0.1524 + 0.0254 * std::cos(v)) * std::cos(u),
                                y_m + (0.1524 + 0.0254 * std::cos(v)) * std::sin(u), 0.0254 + 0.0254 * std::sin(v));
      const auto px = geo::project<double>(k, T_camera_robot * p);
      const int x = static_cast<int>(std::lround(px.x())), y = static_cast<int>(std::lround(px.y()));
      if (x < 0 || y < 0 || x + 1 >= img.cols || y + 1 >= kBumperTopPx) visible = false;
      if (x < 0 || y < 0 || x + 1 >= img.cols || y + 1 >= img.rows) continue;
      xmin = std::min(xmin, px.x());
      xmax = std::max(xmax, px.x());
      cv::rectangle(img, cv::Rect(x, y, 2, 2), cv::Scalar(0, 90, 230), cv::FILLED);
    }
  }
  return {c_px.x(), c_px.y(), xmax - xmin, visible};
}

std::vector<BenchFrame> makeFrames() {
  std::vector<BenchFrame> frames;
  const char* data = std::getenv("FOVEA_DATA");
  const std::filesystem::path root = data != nullptr && *data ? data : "../shared/data";
  for (const char* f : {"Loading_83in", "GeneralField1", "GeneralField3", "Amp_42in", "SpeakerCenter_19in",
                        "SpeakerCenter_63in", "StageLeft_51in"}) {
    cv::Mat m = cv::imread((root / "pv-2024-field" / (std::string(f) + ".jpg")).string(), cv::IMREAD_COLOR);
    if (!m.empty() && m.cols == 1280 && m.rows == 720) frames.push_back({m, f, {}, false, {}});
  }
  // Synthetic: a grey floor with texture noise, one to three Notes between 0.8 m and 4 m, and distractors
  // (a red bumper strip along the bottom, a red tape line, a skin-coloured disc).
  cv::RNG rng(639);
  const double layouts[][6] = {{1.0, 0.0, 0, 0, 0, 0},   {2.0, 0.5, 3.5, -0.8, 0, 0}, {1.5, -0.4, 0, 0, 0, 0},
                               {3.0, 0.0, 1.2, 0.3, 0, 0}, {4.0, 1.0, 2.5, -0.2, 0, 0}, {0.8, 0.1, 0, 0, 0, 0},
                               {2.8, -1.0, 1.8, 0.8, 3.8, 0.0}, {1.2, 0.4, 0, 0, 0, 0}};
  int index = 0;
  for (const auto& l : layouts) {
    cv::Mat m(720, 1280, CV_8UC3, cv::Scalar(70, 70, 75));
    cv::Mat noise(720, 1280, CV_8UC3);
    rng.fill(noise, cv::RNG::NORMAL, 0, 6);
    m += noise;
    cv::rectangle(m, cv::Rect(0, kBumperTopPx, 1280, 720 - kBumperTopPx), cv::Scalar(30, 30, 200), cv::FILLED);                   // bumper
    cv::line(m, cv::Point(100, 500 + 20 * index), cv::Point(1200, 470 + 10 * index), cv::Scalar(40, 40, 210), 6);  // tape
    cv::circle(m, cv::Point(1100 - 60 * index, 200), 35, cv::Scalar(120, 150, 210), cv::FILLED);        // skin
    BenchFrame f{m, "synthetic_" + std::to_string(index), {}, true, {}};
    for (int n = 0; n < 3; ++n) {
      if (l[2 * n] <= 0) continue;
      const TruthNote t = drawNote(f.bgr, l[2 * n], l[2 * n + 1]);
      if (t.visible) f.truth.push_back(t);  // partly hidden Notes are drawn but not counted
    }
    frames.push_back(std::move(f));
    ++index;
  }
  return frames;
}

struct Detection {
  double cx, cy;
};

// The seed's chain (FRC 639, 2024): every contour's fitted ellipse is a candidate.
void seedChain(const cv::Mat& bgr, cv::Mat& blurred, cv::Mat& hsv, cv::Mat& mask, std::vector<Detection>& out) {
  cv::medianBlur(bgr, blurred, 21);
  cv::cvtColor(blurred, hsv, cv::COLOR_BGR2HSV);
  cv::inRange(hsv, cv::Scalar(3, 90, 111), cv::Scalar(17, 255, 255), mask);
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  out.clear();
  for (const auto& c : contours) {
    if (c.size() < 5) continue;
    const cv::RotatedRect e = cv::fitEllipse(c);
    if (cv::contourArea(c) < 150) continue;  // the seed's "blobs of 150 px and more"
    out.push_back({e.center.x, e.center.y});
  }
}

using fovea::bench::median;
using fovea::bench::spread;

int countMatched(const BenchFrame& f, const std::vector<Detection>& dets) {
  int matched = 0;
  for (const auto& t : f.truth) {
    for (const auto& d : dets) {
      if (std::hypot(d.cx - t.cx, d.cy - t.cy) <= 0.2 * t.width + 3) { ++matched; break; }
    }
  }
  return matched;
}

// Detections near no Note of the frame, counted or not.
int onNoNote(const BenchFrame& f, const std::vector<Detection>& dets) {
  int n = 0;
  for (const auto& d : dets) {
    bool near = false;
    for (const auto* list : {&f.truth, &f.others}) {
      for (const auto& t : *list) near = near || std::hypot(d.cx - t.cx, d.cy - t.cy) <= 0.2 * t.width + 3;
    }
    n += near ? 0 : 1;
  }
  return n;
}

// One row for a simulated recording: both chains on its frames (at most 24), recall in pixels against the
// truth (a detection within 0.2 x the Note's width + 3 px of its centre; one detection per Note).
int simRow(const std::string& dir, int runs) {
  std::ifstream cam_in(dir + "/camera.json"), truth_in(dir + "/truth.json");
  if (!cam_in || !truth_in) {
    std::fprintf(stderr, "note bench: %s is not a recording with truth.json\n", dir.c_str());
    return 1;
  }
  const auto cam = nlohmann::json::parse(cam_in, nullptr, false);
  const auto truth = nlohmann::json::parse(truth_in, nullptr, false);
  if (cam.is_discarded() || truth.is_discarded()) return 1;
  geo::CameraIntrinsics k;
  k.width_px = cam["width"];
  k.height_px = cam["height"];
  k.fx = cam["fx"];
  k.fy = cam["fy"];
  k.cx = cam["cx"];
  k.cy = cam["cy"];
  if (cam.value("model", "") == "radtan5") {
    k.model = geo::DistortionModel::kRadTan5;
    for (int i = 0; i < 5; ++i) k.dist[i] = cam["distortion"][i];
  }
  const auto& m = cam["mount"];
  constexpr double kDeg = std::numbers::pi / 180;
  const geo::Pose3d mount = geo::T_robot_cameraFromMount<double>(m["x_m"], m["y_m"], m["z_m"], double(m["roll_deg"]) * kDeg,
                                                                 double(m["pitch_deg"]) * kDeg, double(m["yaw_deg"]) * kDeg);
  std::vector<BenchFrame> frames;
  int notes = 0;
  for (const auto& f : truth["frames"]) {
    if (frames.size() >= 24) break;
    BenchFrame bf{cv::imread(dir + "/" + f["file"].get<std::string>(), cv::IMREAD_COLOR), f["file"], {}, true, {}};
    if (bf.bgr.empty() || bf.bgr.cols != k.width_px || bf.bgr.rows != k.height_px) return 1;
    for (const auto& n : f["notes"]) {
      const TruthNote t{n["ellipse_outer"]["center_px"][0], n["ellipse_outer"]["center_px"][1],
                        n["ellipse_outer"]["axes_px"][0], true};
      const bool counted = n["in_image"].get<bool>() && n["occluded_fraction"].get<double>() == 0 &&
                           n["distance_m"].get<double>() <= 4.0;
      (counted ? bf.truth : bf.others).push_back(t);
    }
    notes += static_cast<int>(bf.truth.size());
    frames.push_back(std::move(bf));
  }
  note::Config config;
  config.max_notes = note::kMaxNotes;  // the recall sets show up to 9 Notes at once
  auto det = note::NoteDetector::make(config, {k, mount});
  if (!det) return 1;
  note::NoteResult result;
  cv::Mat blurred, hsv, mask;
  std::vector<Detection> seed_dets, fovea_dets;
  std::vector<double> fovea_ms, seed_ms;
  int fovea_matched = 0, seed_matched = 0, fovea_fp = 0, seed_fp = 0;
  for (int run = -1; run < runs; ++run) {
    for (const auto& f : frames) {
      const BgrView view(reinterpret_cast<const Bgr8*>(f.bgr.data), f.bgr.cols, f.bgr.rows,
                         static_cast<std::ptrdiff_t>(f.bgr.step));
      const auto t0 = Clock::now();
      if (!det->process(view, result)) return 1;
      const auto t1 = Clock::now();
      seedChain(f.bgr, blurred, hsv, mask, seed_dets);
      const auto t2 = Clock::now();
      if (run < 0) continue;
      fovea_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      seed_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
      if (run == 0) {
        fovea_dets.clear();
        for (int i = 0; i < result.count; ++i) fovea_dets.push_back({result.notes[i].ellipse.cx, result.notes[i].ellipse.cy});
        const int fm = countMatched(f, fovea_dets), sm = countMatched(f, seed_dets);
        fovea_matched += fm;
        seed_matched += sm;
        // Detections on Notes not counted (partly in view, farther than 4 m) are not false: only those on no Note.
        fovea_fp += onNoNote(f, fovea_dets);
        seed_fp += onNoNote(f, seed_dets);
      }
    }
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  const double fm = median(fovea_ms), sm = median(seed_ms);
  const std::string name = std::filesystem::path(dir).filename().string();
  std::printf(
      "{\"name\": \"note.sim.%s\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"seed OpenCV chain (as note.1280x720)\", "
      "\"baseline_ms\": %.3f, \"ratio\": %.2f, \"peak_rss_mb\": %.1f, \"runs\": %d, \"frames\": %zu, "
      "\"inputs\": \"fovea sim recording %s (%dx%d), median per frame\", "
      "\"recall_sim\": {\"notes\": %d, \"fovea\": %.3f, \"seed\": %.3f}, "
      "\"false_detections_sim\": {\"fovea\": %d, \"seed\": %d}}\n",
      name.c_str(), fm, spread(fovea_ms), sm, sm / fm, ru.ru_maxrss / 1024.0, runs, frames.size(), dir.c_str(), k.width_px, k.height_px,
      notes, notes ? double(fovea_matched) / notes : 0.0, notes ? double(seed_matched) / notes : 0.0, fovea_fp, seed_fp);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::vector<std::string> sims;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      quick = true;
    } else if (std::strcmp(argv[i], "--sim") == 0 && i + 1 < argc) {
      sims.emplace_back(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: fovea_note_bench [--quick] [--sim RECORDING_DIR]...\n");
      return 2;
    }
  }
  cv::setNumThreads(1);  // one core for both sides
  const int runs = quick ? 2 : 9;
  const auto frames = makeFrames();
  int real_frames = 0, truth_notes = 0;
  for (const auto& f : frames) {
    real_frames += f.synthetic ? 0 : 1;
    truth_notes += static_cast<int>(f.truth.size());
  }

  note::Config config;  // the defaults: the one configuration of docs/NOTES.md
  auto det = note::NoteDetector::make(config, {benchCamera(), benchMount()});
  if (!det) {
    std::fprintf(stderr, "note bench: %s\n", det.error().message);
    return 1;
  }
  note::NoteResult result;
  cv::Mat blurred(720, 1280, CV_8UC3), hsv(720, 1280, CV_8UC3), mask(720, 1280, CV_8UC1);
  std::vector<Detection> seed_dets, fovea_dets;
  seed_dets.reserve(4096);
  fovea_dets.reserve(16);

  std::vector<double> fovea_ms, seed_ms;
  std::size_t fovea_news = 0, fovea_calls = 0;
  int fovea_matched = 0, seed_matched = 0, fovea_fp_synth = 0, seed_fp_synth = 0;
  for (int run = -1; run < runs; ++run) {  // run -1 is the warm-up
    for (const auto& f : frames) {
      const BgrView view(reinterpret_cast<const Bgr8*>(f.bgr.data), f.bgr.cols, f.bgr.rows,
                         static_cast<std::ptrdiff_t>(f.bgr.step));
      const std::size_t news_before = g_news;
      const auto t0 = Clock::now();
      const auto status = det->process(view, result);
      const auto t1 = Clock::now();
      const std::size_t news = g_news - news_before;
      if (!status) {
        std::fprintf(stderr, "note bench: %s\n", status.error().message);
        return 1;
      }
      const auto s0 = Clock::now();
      seedChain(f.bgr, blurred, hsv, mask, seed_dets);
      const auto s1 = Clock::now();
      if (run < 0) continue;
      fovea_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      seed_ms.push_back(std::chrono::duration<double, std::milli>(s1 - s0).count());
      fovea_news += news;
      ++fovea_calls;
      if (run == 0 && f.synthetic) {
        fovea_dets.clear();
        for (int i = 0; i < result.count; ++i) fovea_dets.push_back({result.notes[i].ellipse.cx, result.notes[i].ellipse.cy});
        const int fm = countMatched(f, fovea_dets), sm = countMatched(f, seed_dets);
        fovea_matched += fm;
        seed_matched += sm;
        fovea_fp_synth += static_cast<int>(fovea_dets.size()) - fm;
        seed_fp_synth += static_cast<int>(seed_dets.size()) - sm;
      }
    }
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  const double fm = median(fovea_ms), sm = median(seed_ms);
  std::printf(
      "{\"name\": \"note.1280x720\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"seed OpenCV chain (medianBlur 21, cvtColor, "
      "inRange, findContours, fitEllipse per contour), cv::setNumThreads(1)\", \"baseline_ms\": %.3f, \"ratio\": %.2f, "
      "\"peak_rss_mb\": %.1f, \"allocs_per_frame\": %.3f, \"runs\": %d, \"frames\": %zu, "
      "\"inputs\": \"%d pv-2024-field photos + %zu synthetic 1280x720 frames (Notes as projected tori 0.8-4 m, recall over those wholly in view, bumper, "
      "tape and skin distractors), median per frame over all frames and runs\", "
      "\"recall_synthetic\": {\"notes\": %d, \"fovea\": %.3f, \"seed\": %.3f}, "
      "\"false_detections_synthetic\": {\"fovea\": %d, \"seed\": %d}, \"quick\": %s}\n",
      fm, spread(fovea_ms), sm, sm / fm, ru.ru_maxrss / 1024.0, fovea_calls ? double(fovea_news) / fovea_calls : 0.0, runs, frames.size(),
      real_frames, frames.size() - real_frames, truth_notes, truth_notes ? double(fovea_matched) / truth_notes : 0.0,
      truth_notes ? double(seed_matched) / truth_notes : 0.0, fovea_fp_synth, seed_fp_synth, quick ? "true" : "false");
  for (const auto& dir : sims) {
    if (simRow(dir, runs) != 0) {
      std::fprintf(stderr, "note bench: cannot use the recording %s\n", dir.c_str());
      return 1;
    }
  }
  return 0;
}
