// Streaming SfM speed (issue 7): per-keyframe map update and per-frame tracking of StreamMapper over a long
// synthetic sequence (tests/algo/sfm/stream_scene.hpp: a camera sliding past a textured wall and floor, exact
// truth), with the time curve in 100-frame buckets (flat as the sequence grows, since the pools are bounded and
// the oldest keyframes retire), and optionally over a `fovea sim` recording (--sim DIR, PNG/JPEG frames).
// Rows compare the medians with the targets (keyframe <= 30 ms, non-keyframe <= 10 ms); there is no
// external baseline for a streaming mapper here.
// Initialisation frames (before a map exists, and the one that makes it) are timed apart: their median and
// worst are reported, not scored against a target. Accuracy (score_final_map, the final map's frames against the
// truth): the scorer's trimmed fit and rule, the same frames after one Sim(3) over all of them (all_frames), and
// the rotation drift per 100 frames, which needs no alignment.
//   fovea_sfm_stream_bench [--quick] [--frames N] [--width W --height H] [--sim RECORDING --sim-hfov-deg D]
//                          [--curve FILE.csv] [--ba-scalar float|double]  (default: this build's, float on ARM)
//                          [--init five-point|magsac]  (the initialisation's relative pose: fovea's own, the
//                          default, or OpenCV's USAC_MAGSAC, which allocates; for comparison)
//                          [--blackout FRAME:COUNT]  (COUNT blank frames from FRAME on, a covered lens: the
//                          lost frames' relocalisation attempts and the relocalised frames get a row of their own)
//                          [--klt-fast]  (the KLT options for fast, blurred footage: the sfm pipeline's
//                          klt_min_eigen=1e-5, klt_skip_flat_coarse=true, klt_fb_px=0.5)
//                          [--gyro]  (a perfect gyro: each frame's rotation from the previous one, from the truth,
//                          as the rotation prior; its use and checks are counted, and the timings show their cost)
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "../tests/algo/sfm/stream_scene.hpp"
#include "bench_stats.hpp"
#include "fovea/algo/sfm/evaluation.hpp"
#include "fovea/algo/sfm/stream/stream_mapper.hpp"

namespace {

using namespace fovea;
using sfm::stream::StreamFrameResult;
using sfm::stream::TrackingState;

double peakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

// What a run varies: the local bundle adjustment's scalar (float is the ARM targets' build, double the host's)
// and the initialisation's relative-pose estimator.
struct RunConfig {
  bool ba_float = FOVEA_SFM_STREAM_BA_FLOAT != 0;
  int blackout_start = -1, blackout_frames = 0;  ///< frames [start, start + frames) blank
  sfm::EssentialMethod init = sfm::stream::StreamOptions{}.two_view.method;
  bool klt_fast = false;
  bool gyro = false;  ///< the truth's frame-to-frame rotation as process()'s rotation prior
};

struct Timed {
  std::vector<double> kf_ms, track_ms, init_ms, lost_ms, relocalised_ms;
  std::vector<std::vector<double>> bucket_kf, bucket_track;
  std::vector<int> bucket_landmarks, bucket_keyframes;
  std::vector<geo::Pose3d> est, truth;
  int lost = 0, resets = 0, fallbacks = 0, retired = 0, frames = 0, new_landmarks = 0, multiview_landmarks = 0,
      retriangulated_landmarks = 0, relocalisations = 0;
  int prior_used = 0, prior_distrusted = 0, prior_unchecked = 0, prior_checks = 0;
  double prior_check_max_deg = 0;
  std::size_t arena = 0;
};

template <class BaS, class Frames>
int runSequenceWith(const sfm::stream::StreamCapacity& cap, const geo::CameraIntrinsics& K, const RunConfig& config,
                    int frames, Frames&& frame, Timed& t, std::FILE* curve, const char* sequence) {
  sfm::stream::StreamOptions options;
  options.two_view.method = config.init;
  if (config.klt_fast) options = sfm::stream::withFastFootageKlt(options);
  auto mapper = sfm::stream::BasicStreamMapper<BaS>::create(cap, K, options);
  if (!mapper) {
    std::fprintf(stderr, "sfm_stream_bench: %s\n", mapper.error().message);
    return 1;
  }
  t.arena = mapper->arenaBytes();
  std::vector<std::uint8_t> gray;
  const int buckets = (frames + 99) / 100;
  t.bucket_kf.assign(static_cast<std::size_t>(buckets), {});
  t.bucket_track.assign(static_cast<std::size_t>(buckets), {});
  t.bucket_landmarks.assign(static_cast<std::size_t>(buckets), 0);
  t.bucket_keyframes.assign(static_cast<std::size_t>(buckets), 0);
  std::vector<int> map_of;
  geo::Pose3d truth_prev;
  for (int i = 0; i < frames; ++i) {
    geo::Pose3d truth;
    if (!frame(i, gray, truth)) break;
    // The camera's rotation since the previous frame, previous camera frame to this one's (T_world_camera truth).
    const Eigen::Matrix3d R_cur_prev = truth.R.transpose() * truth_prev.R;
    const Eigen::Matrix3d* prior = config.gyro && i > 0 ? &R_cur_prev : nullptr;
    truth_prev = truth;
    if (i >= config.blackout_start && i < config.blackout_start + config.blackout_frames) {
      std::fill(gray.begin(), gray.end(), std::uint8_t{128});
    }
    StreamFrameResult r;
    const auto t0 = std::chrono::steady_clock::now();
    const auto status = mapper->process(GrayView(gray.data(), cap.width_px, cap.height_px), i, r, prior);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (!status) {
      std::fprintf(stderr, "sfm_stream_bench: frame %d: %s\n", i, status.error().message);
      return 1;
    }
    ++t.frames;
    const auto b = static_cast<std::size_t>(i / 100);
    const bool initialising = r.state == TrackingState::kInitialising ||
                              (r.state == TrackingState::kTracking && (map_of.empty() || map_of.back() != r.map_id));
    if (r.state == TrackingState::kLost) ++t.lost;
    if (r.used_fallback) ++t.fallbacks;
    if (r.relocalised) ++t.relocalisations;
    t.prior_used += r.rotation_prior_use == sfm::stream::PriorUse::kUsed ? 1 : 0;
    t.prior_distrusted += r.rotation_prior_use == sfm::stream::PriorUse::kDistrusted ? 1 : 0;
    t.prior_unchecked += r.rotation_prior_use == sfm::stream::PriorUse::kUnchecked ? 1 : 0;
    if (r.rotation_prior_checked) {
      ++t.prior_checks;
      t.prior_check_max_deg = std::max(t.prior_check_max_deg, r.rotation_prior_error_rad * 180 / 3.14159265358979323846);
    }
    t.retired += r.retired_keyframes;
    t.new_landmarks += r.new_landmarks;
    t.multiview_landmarks += r.multiview_landmarks;
    t.retriangulated_landmarks += r.retriangulated_landmarks;
    if (r.state == TrackingState::kLost) {
      t.lost_ms.push_back(ms);
    } else if (r.relocalised) {
      t.relocalised_ms.push_back(ms);
    } else if (initialising) {
      t.init_ms.push_back(ms);
    } else if (r.state == TrackingState::kTracking) {
      (r.keyframe ? t.kf_ms : t.track_ms).push_back(ms);
      (r.keyframe ? t.bucket_kf : t.bucket_track)[b].push_back(ms);
    }
    if (r.state == TrackingState::kTracking) {
      t.est.push_back(r.T_world_camera);
      t.truth.push_back(truth);
      map_of.push_back(r.map_id);
    }
    t.bucket_landmarks[b] = r.landmarks;
    t.bucket_keyframes[b] = r.keyframes;
    t.resets = r.map_id;
    if (curve != nullptr) {
      std::fprintf(curve, "%s,%d,%s,%d,%.3f,%d,%d,%d,%d\n", sequence, i, sfm::stream::trackingStateName(r.state),
                   r.keyframe ? 1 : 0, ms, r.keyframes, r.landmarks, r.inliers, r.tracked_landmarks);
    }
  }
  // Score only the final map's frames (each map has its own frame and scale).
  std::vector<geo::Pose3d> est, truth;
  for (std::size_t k = 0; k < t.est.size(); ++k) {
    if (map_of[k] == t.resets) {
      est.push_back(t.est[k]);
      truth.push_back(t.truth[k]);
    }
  }
  t.est = std::move(est);
  t.truth = std::move(truth);
  return 0;
}

template <class Frames>
int runSequence(const sfm::stream::StreamCapacity& cap, const geo::CameraIntrinsics& K, const RunConfig& config,
                int frames, Frames&& frame, Timed& t, std::FILE* curve, const char* sequence) {
  return config.ba_float ? runSequenceWith<float>(cap, K, config, frames, frame, t, curve, sequence)
                         : runSequenceWith<double>(cap, K, config, frames, frame, t, curve, sequence);
}

nlohmann::json rowsFor(const std::string& prefix, const std::string& inputs, const RunConfig& config, const Timed& t) {
  nlohmann::json score = nullptr;
  const std::size_t n = t.est.size();
  if (n >= 3) {
    std::vector<Eigen::Vector3d> se(n), st(n);
    std::vector<std::uint8_t> reg(n, 1), correct(n, 0);
    auto s = sfm::scoreTrajectory(t.est, t.truth, reg, sfm::RegistrationRule{}, se, st, correct);
    if (s) {
      score = {{"frames_scored", n},
               {"correct", s->correct},
               {"ate_rmse_m", s->ate_rmse_m},
               {"ate_fraction_of_radius", s->ate_fraction},
               {"rotation_mean_deg", s->rotation_mean_rad * 180 / 3.14159265358979323846},
               {"rpe_translation_rmse_m", s->rpe_translation_rmse_m}};
    }
    // The same frames after one Sim(3) fitted on all of them: the drift the trimmed score above leaves out (it
    // scores only the frames its alignment accepts, nothing when none is within the rule). A rule nothing
    // breaks keeps every frame in the scorer's fit.
    constexpr double kInf = std::numeric_limits<double>::infinity();
    auto all = sfm::scoreTrajectory(t.est, t.truth, reg, sfm::RegistrationRule{kInf, kInf}, se, st, correct);
    if (s && all) {
      score["all_frames"] = {{"ate_rmse_m", all->ate_rmse_m},
                             {"ate_fraction_of_radius", all->ate_fraction},
                             {"rotation_mean_deg", all->rotation_mean_rad * 180 / 3.14159265358979323846}};
    }
    // Drift without any alignment: the error of the relative rotation between frames 100 apart (a map's frames
    // are consecutive: a lost frame starts a new map).
    constexpr std::size_t kDriftFrames = 100;
    if (n > kDriftFrames) {
      double sum = 0;
      for (std::size_t i = 0; i + kDriftFrames < n; ++i) {
        const Eigen::Matrix3d rel_est = t.est[i].R.transpose() * t.est[i + kDriftFrames].R;
        const Eigen::Matrix3d rel_truth = t.truth[i].R.transpose() * t.truth[i + kDriftFrames].R;
        sum += geo::rotationAngleRad<double>(rel_truth.transpose() * rel_est);
      }
      if (score.is_null()) score = nlohmann::json::object();
      score["rotation_drift_per_100_frames_mean_deg"] =
          sum / static_cast<double>(n - kDriftFrames) * 180 / 3.14159265358979323846;
    }
  }
  nlohmann::json kf_curve = nlohmann::json::array(), track_curve = nlohmann::json::array();
  nlohmann::json lm_curve = nlohmann::json::array(), kfs_curve = nlohmann::json::array();
  for (std::size_t b = 0; b < t.bucket_kf.size(); ++b) {
    kf_curve.push_back(t.bucket_kf[b].empty() ? nlohmann::json(nullptr) : nlohmann::json(bench::median(t.bucket_kf[b])));
    track_curve.push_back(t.bucket_track[b].empty() ? nlohmann::json(nullptr)
                                                    : nlohmann::json(bench::median(t.bucket_track[b])));
    lm_curve.push_back(t.bucket_landmarks[b]);
    kfs_curve.push_back(t.bucket_keyframes[b]);
  }
  const double kf = t.kf_ms.empty() ? 0 : bench::median(t.kf_ms);
  const double tr = t.track_ms.empty() ? 0 : bench::median(t.track_ms);
  nlohmann::json common = {{"peak_rss_mb", peakRssMb()},
                           {"inputs", inputs},
                           {"ba_scalar", config.ba_float ? "float" : "double"},
                           {"init", config.init == sfm::EssentialMethod::kFivePoint ? "five-point" : "magsac"},
                           {"klt", config.klt_fast ? "fast" : "default"},
                           {"gyro", config.gyro ? nlohmann::json{{"frames_used", t.prior_used},
                                                                 {"distrusted", t.prior_distrusted},
                                                                 {"unchecked", t.prior_unchecked},
                                                                 {"checks", t.prior_checks},
                                                                 {"check_error_max_deg", t.prior_check_max_deg}}
                                                : nlohmann::json(nullptr)},
                           {"init_frames_timed", t.init_ms.size()},
                           {"init_median_ms", t.init_ms.empty() ? 0 : bench::median(t.init_ms)},
                           {"init_max_ms", t.init_ms.empty() ? 0 : *std::max_element(t.init_ms.begin(), t.init_ms.end())},
                           {"frames", t.frames},
                           {"lost_frames", t.lost},
                           {"map_resets", t.resets},
                           {"pnp_fallbacks", t.fallbacks},
                           {"relocalisations", t.relocalisations},
                           {"retired_keyframes", t.retired},
                           {"new_landmarks", t.new_landmarks},
                           {"multiview_landmarks", t.multiview_landmarks},
                           {"retriangulated_landmarks", t.retriangulated_landmarks},
                           {"arena_bytes", t.arena},
                           {"score_final_map", score},
                           {"curve_bucket_frames", 100},
                           {"curve_keyframe_median_ms", kf_curve},
                           {"curve_track_median_ms", track_curve},
                           {"curve_landmarks", lm_curve},
                           {"curve_keyframes", kfs_curve}};
  // One row per timed kind of frame against its target.
  const auto row = [&](const char* suffix, double median_ms, const std::vector<double>& samples_ms,
                       const char* count_key, const char* target, double target_ms) {
    nlohmann::json r = common;
    r["name"] = prefix + suffix;
    r["fovea_ms"] = median_ms;
    r["fovea_spread_ms"] = samples_ms.empty() ? 0 : bench::spread(samples_ms);
    r["fovea_p95_ms"] = samples_ms.empty() ? 0 : bench::quantile(samples_ms, 0.95);
    r[count_key] = samples_ms.size();
    r["baseline"] = target;
    r["baseline_ms"] = target_ms;
    r["ratio"] = median_ms > 0 ? target_ms / median_ms : 0;
    return r;
  };
  nlohmann::json rows = nlohmann::json::array();
  rows.push_back(
      row("_keyframe", kf, t.kf_ms, "keyframes_timed", "issue 7 target: keyframe map update <= 30 ms", 30.0));
  rows.push_back(
      row("_track", tr, t.track_ms, "frames_timed", "issue 7 target: non-keyframe tracking <= 10 ms", 10.0));
  if (config.blackout_frames > 0) {
    // No target of its own: a lost frame's relocalisation attempt, shown against the tracking budget.
    nlohmann::json r = row("_lost", t.lost_ms.empty() ? 0 : bench::median(t.lost_ms), t.lost_ms, "lost_frames_timed",
                           "no target; the non-keyframe tracking budget, 10 ms", 10.0);
    r["blackout"] = {{"first_frame", config.blackout_start}, {"frames", config.blackout_frames}};
    r["relocalised_frames_ms"] = t.relocalised_ms;
    rows.push_back(r);
  }
  return rows;
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  int frames = 1000, width = 640, height = 480;
  double sim_hfov_deg = 70;
  std::string sim_dir, curve_path;
  RunConfig config;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : std::string(); };
    if (a == "--quick") quick = true;
    else if (a == "--frames") frames = std::atoi(next().c_str());
    else if (a == "--width") width = std::atoi(next().c_str());
    else if (a == "--height") height = std::atoi(next().c_str());
    else if (a == "--sim") sim_dir = next();
    else if (a == "--sim-hfov-deg") sim_hfov_deg = std::atof(next().c_str());
    else if (a == "--curve") curve_path = next();
    else if (a == "--ba-scalar") {
      const std::string v = next();
      if (v != "float" && v != "double") {
        std::fprintf(stderr, "sfm_stream_bench: --ba-scalar is float or double, not '%s'\n", v.c_str());
        return 2;
      }
      config.ba_float = v == "float";
    } else if (a == "--init") {
      const std::string v = next();
      if (v != "five-point" && v != "magsac") {
        std::fprintf(stderr, "sfm_stream_bench: --init is five-point or magsac, not '%s'\n", v.c_str());
        return 2;
      }
      config.init = v == "magsac" ? sfm::EssentialMethod::kMagsac : sfm::EssentialMethod::kFivePoint;
    } else if (a == "--gyro") {
      config.gyro = true;
    } else if (a == "--klt-fast") {
      config.klt_fast = true;
    } else if (a == "--blackout") {
      const std::string v = next();
      if (std::sscanf(v.c_str(), "%d:%d", &config.blackout_start, &config.blackout_frames) != 2 ||
          config.blackout_start < 0 || config.blackout_frames < 1) {
        std::fprintf(stderr, "sfm_stream_bench: --blackout is FRAME:COUNT (FRAME >= 0, COUNT >= 1), not '%s'\n",
                     v.c_str());
        return 2;
      }
    } else {
      std::fprintf(stderr, "usage: fovea_sfm_stream_bench [--quick] [--frames N] [--width W --height H] "
                           "[--sim RECORDING] [--sim-hfov-deg D] [--curve FILE.csv] [--ba-scalar float|double] "
                           "[--init five-point|magsac] [--blackout FRAME:COUNT] [--klt-fast] [--gyro]\n");
      return 2;
    }
  }
  if (quick) {
    frames = std::min(frames, 150);
    width = 320;
    height = 240;
  }
  std::FILE* curve = curve_path.empty() ? nullptr : std::fopen(curve_path.c_str(), "w");
  if (curve != nullptr) {
    std::fprintf(curve, "sequence,frame,state,keyframe,ms,keyframes,landmarks,inliers,tracked_landmarks\n");
  }

  test::StreamScene scene;
  scene.width_px = width;
  scene.height_px = height;
  sfm::stream::StreamCapacity cap;
  cap.width_px = width;
  cap.height_px = height;
  Timed synthetic;
  const int rc = runSequence(cap, scene.intrinsics(), config, frames,
                             [&](int i, std::vector<std::uint8_t>& gray, geo::Pose3d& truth) {
                               scene.render(i, gray);
                               truth = scene.T_world_camera(i);
                               return true;
                             },
                             synthetic, curve, "synthetic");
  if (rc != 0) return rc;
  char inputs[256];
  std::snprintf(inputs, sizeof inputs,
                "synthetic wall+floor sequence (tests/algo/sfm/stream_scene.hpp), %d frames %dx%d, default "
                "StreamCapacity (64 keyframes, 8192 landmarks, 300 features), one thread",
                synthetic.frames, width, height);
  for (const auto& row : rowsFor("sfm_stream_synthetic", inputs, config, synthetic)) std::printf("%s\n", row.dump().c_str());

  if (!sim_dir.empty()) {
    // A fovea sim recording: frames/ in name order, truth from trajectory.tum rows in the same order.
    std::vector<std::filesystem::path> files;
    for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(sim_dir) / "frames")) {
      files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    std::vector<geo::Pose3d> truth_poses;
    std::ifstream tum(std::filesystem::path(sim_dir) / "trajectory.tum");
    for (std::string line; std::getline(tum, line);) {
      if (line.empty() || line[0] == '#') continue;
      double ts, x, y, z, qx, qy, qz, qw;
      if (std::sscanf(line.c_str(), "%lf %lf %lf %lf %lf %lf %lf %lf", &ts, &x, &y, &z, &qx, &qy, &qz, &qw) == 8) {
        truth_poses.push_back(geo::Pose3d::fromQuaternion(qw, qx, qy, qz, Eigen::Vector3d(x, y, z)));
      }
    }
    const cv::Mat first = files.empty() ? cv::Mat() : cv::imread(files[0].string(), cv::IMREAD_GRAYSCALE);
    if (first.empty()) {
      std::fprintf(stderr, "sfm_stream_bench: no readable frames in %s/frames\n", sim_dir.c_str());
      return 1;
    }
    sfm::stream::StreamCapacity sc = cap;
    sc.width_px = first.cols;
    sc.height_px = first.rows;
    const geo::CameraIntrinsics K =
        geo::intrinsicsFromHfov(first.cols, first.rows, sim_hfov_deg * 3.14159265358979323846 / 180.0);
    Timed sim;
    const int n = static_cast<int>(std::min(files.size(), truth_poses.size()));
    const int rc2 = runSequence(sc, K, config, n,
                                [&](int i, std::vector<std::uint8_t>& gray, geo::Pose3d& truth) {
                                  const cv::Mat g = cv::imread(files[static_cast<std::size_t>(i)].string(),
                                                               cv::IMREAD_GRAYSCALE);
                                  if (g.empty() || g.cols != sc.width_px || g.rows != sc.height_px) return false;
                                  gray.assign(g.datastart, g.dataend);
                                  truth = truth_poses[static_cast<std::size_t>(i)];
                                  return true;
                                },
                                sim, curve, "sim");
    if (rc2 != 0) return rc2;
    std::snprintf(inputs, sizeof inputs, "fovea sim recording %s, %d frames %dx%d (hfov %.0f deg, no distortion)",
                  sim_dir.c_str(), sim.frames, sc.width_px, sc.height_px, sim_hfov_deg);
    for (const auto& row : rowsFor("sfm_stream_sim", inputs, config, sim)) std::printf("%s\n", row.dump().c_str());
  }
  if (curve != nullptr) std::fclose(curve);
  return 0;
}
