// SfM benchmark rows for scripts/bench (docs/SFM.md):
//  - sfm_mapper_synthetic: the incremental mapper alone on projections of a synthetic ring (no images), in
//    process; no baseline (COLMAP has no equivalent entry point). This is the only row of --quick.
//  - sfm_match_3000x3000.*: matchFeatures on one pair of 3000 SIFT-sized uint8 descriptor sets, with the
//    kernel this CPU picks (AVX-512 VNNI where it has it) against OpenCV's brute-force matcher (knnMatch both
//    ways, the mutual ratio test's work) and against fovea's AVX2 float kernel, in the same process.
//  - sfm_sift_tile.vs_opencv: fovea's SIFT (sift.hpp) on one 384 x 304 tile (a 640x480 image's 2 x 2 tile with
//    its margin) against OpenCV's SIFT with the same settings, one thread, scale spaces warm.
//  - sfm_gaussian_blur.vs_opencv: fovea's Gaussian blur (gaussian_blur.hpp) against cv::GaussianBlur on one
//    SIFT octave's six blurs of a 768 x 608 float image, one thread.
//  - sfm_relative_pose.vs_opencv_magsac: the pair verification's two estimators on synthetic pairs with 60 %
//    chance matches: fovea's five-point LO-MSAC (relative_pose.hpp) against OpenCV's USAC MAGSAC++ and recoverPose,
//    both bounded at 300 iterations, one thread.
//  - the real rows (templeSparseRing, a simulated orbit) come from scripts/bench_sfm, which runs `fovea sfm` and
//    COLMAP 3.8 side by side; they are skipped in --quick (COLMAP takes tens of seconds per set) and say so.
#include <sys/resource.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <numeric>
#include <opencv2/features2d.hpp>
#include <random>
#include <string>
#include <vector>

#include "../tests/algo/sfm/mapper_input.hpp"
#include "../tests/algo/sfm/textured_image.hpp"
#include "bench_stats.hpp"
#include "fovea/algo/sfm/evaluation.hpp"
#include "fovea/algo/sfm/features.hpp"
#include "fovea/algo/sfm/gaussian_blur.hpp"
#include "fovea/algo/sfm/incremental_mapper.hpp"
#include "fovea/algo/sfm/relative_pose.hpp"
#include "fovea/algo/sfm/sift.hpp"
#include "fovea/algo/sfm/two_view.hpp"

namespace {

double peakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

using fovea::test::inputFrom;

void syntheticRow(bool quick) {
  const int cameras = quick ? 12 : 24, points = quick ? 400 : 1000;
  const auto pb = fovea::test::makeRingProblem(cameras, points, 0.5, 0.02, 3, 3.0);
  const auto in = inputFrom(pb);
  std::vector<double> ms;
  int registered = 0;
  double ate = 0, rot = 0;
  for (int run = 0; run < 3; ++run) {
    const auto t0 = std::chrono::steady_clock::now();
    auto rec = fovea::sfm::IncrementalMapper(in, fovea::sfm::MapperOptions{}).reconstruct();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    if (!rec) {
      std::fprintf(stderr, "sfm bench: synthetic mapper failed: %s\n", rec.error().message);
      return;
    }
    std::vector<fovea::geo::Pose3d> est, truth;
    for (int c = 0; c < cameras; ++c) {
      est.push_back(rec->T_camera_world[static_cast<std::size_t>(c)].inverse());
      truth.push_back(pb.T_camera_world[static_cast<std::size_t>(c)].inverse());
    }
    std::vector<std::uint8_t> reg(rec->registered.begin(), rec->registered.end()), correct(static_cast<std::size_t>(cameras));
    std::vector<Eigen::Vector3d> s1(static_cast<std::size_t>(cameras)), s2(static_cast<std::size_t>(cameras));
    auto score = fovea::sfm::scoreTrajectory(est, truth, reg, {}, s1, s2, correct);
    if (score) {
      registered = score->correct;
      ate = score->ate_fraction;
      rot = score->rotation_mean_rad * 180 / 3.14159265358979323846;
    }
  }
  std::sort(ms.begin(), ms.end());
  std::printf("{\"name\": \"sfm_mapper_synthetic_%dviews\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": "
              "\"none (mapper alone, no images)\", \"baseline_ms\": 0, \"ratio\": 0, \"peak_rss_mb\": %.1f, "
              "\"correct\": %d, \"ate_pct_radius\": %.4f, \"rot_mean_deg\": %.4f, \"inputs\": \"%d-camera ring, %d "
              "points, 0.5 px noise, 2 %% outliers, median of 3%s\"}\n",
              cameras, ms[1], ms[2] - ms[0], peakRssMb(), registered, 100 * ate, rot, cameras, points,
              quick ? "; --quick: the COLMAP rows (scripts/bench_sfm) are skipped" : "");
}

// One pair of 3000 x 128 uint8 descriptor sets (random, fixed seed: the products and the scan cost the same
// whatever the values), matched `runs` times by each contender.
void matchRows(bool quick) {
  using fovea::sfm::DotsKernel;
  const int n = 3000, runs = quick ? 3 : 15;
  cv::RNG rng(17);
  fovea::sfm::ImageFeatures a, b;
  a.descriptors.create(n, 128, CV_8U);
  b.descriptors.create(n, 128, CV_8U);
  rng.fill(a.descriptors, cv::RNG::UNIFORM, 0, 256);
  // b: a's rows shuffled, each value moved by up to +-6, so that most rows have a true match (a timing row that
  // also finds the matches it should).
  std::vector<int> perm(static_cast<std::size_t>(n));
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(17));
  for (int r = 0; r < n; ++r) {
    for (int k = 0; k < 128; ++k) {
      const int v = a.descriptors.at<std::uint8_t>(perm[static_cast<std::size_t>(r)], k) + rng.uniform(-6, 7);
      b.descriptors.at<std::uint8_t>(r, k) = static_cast<std::uint8_t>(std::clamp(v, 0, 255));
    }
  }
  const auto timeRuns = [&](auto&& once) {
    std::vector<double> ms;
    for (int r = 0; r < runs; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      once();
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    return ms;
  };
  std::size_t matches = 0;
  fovea::sfm::MatchScratch scratch;  // as each of fovea sfm's matching workers keeps one
  const auto ours =
      timeRuns([&] { matches = fovea::sfm::matchFeatures(a, b, 0.8, DotsKernel::kAuto, scratch).size(); });
  const DotsKernel used = fovea::sfm::resolveDotsKernel(DotsKernel::kAuto, a.descriptors, b.descriptors);
  const char* used_name = used == DotsKernel::kVnni ? "AVX-512 VNNI" : used == DotsKernel::kAvx2 ? "AVX2" : "cv::gemm";
  cv::Mat fa, fb;
  a.descriptors.convertTo(fa, CV_32F);
  b.descriptors.convertTo(fb, CV_32F);
  cv::BFMatcher bf(cv::NORM_L2);
  const auto opencv = timeRuns([&] {
    std::vector<std::vector<cv::DMatch>> ab, ba;
    bf.knnMatch(fa, fb, ab, 2);
    bf.knnMatch(fb, fa, ba, 1);
  });
  fovea::sfm::MatchScratch avx2_scratch;
  const auto avx2 = timeRuns([&] { (void)fovea::sfm::matchFeatures(a, b, 0.8, DotsKernel::kAvx2, avx2_scratch); });
  const double m = fovea::bench::median(ours);
  const auto row = [&](const char* name, const char* baseline, const std::vector<double>& base) {
    const double bm = fovea::bench::median(base);
    std::printf("{\"name\": \"%s\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": \"%s\", "
                "\"baseline_ms\": %.3f, \"ratio\": %.2f, \"peak_rss_mb\": %.1f, \"allocs_per_frame\": null, "
                "\"kernel\": \"%s\", \"inputs\": \"one pair of %d x 128 uint8 descriptors (uniform 0..255; the second a shuffled, "
                "noisy copy), ratio 0.8 + mutual, median of %d, one thread; %zu matches\"}\n",
                name, m, fovea::bench::spread(ours), baseline, bm, bm / m, peakRssMb(), used_name, n, runs, matches);
  };
  row("sfm_match_3000x3000.vs_opencv_bf", "cv::BFMatcher NORM_L2 on float: knnMatch k=2 a->b and k=1 b->a", opencv);
  row("sfm_match_3000x3000.vs_avx2", "fovea's AVX2 + FMA float kernel (DotsKernel::kAvx2)", avx2);
}

void siftRow(bool quick) {
  // Dense texture: 2788 keypoints on this tile (measured; the row prints its count).
  const cv::Mat tile = fovea::test::texturedImage(384, 304, 11, 700, 100);
  const int runs = quick ? 3 : 11;
  fovea::sfm::SiftExtractor sift;
  const fovea::sfm::SiftOptions options;  // fovea sfm's: contrast 0.01, 3 layers, upsampled first octave
  std::vector<fovea::sfm::SiftKeypoint> ours_kps;
  cv::Mat ours_desc;
  const cv::Ptr<cv::SIFT> opencv = cv::SIFT::create(0, 3, options.contrast, options.edge_ratio, options.sigma, CV_8U);
  std::vector<cv::KeyPoint> their_kps;
  cv::Mat their_desc;
  std::vector<double> ours, theirs;
  for (int r = 0; r <= runs; ++r) {  // run 0 warms both (their allocations, our scale space)
    auto t0 = std::chrono::steady_clock::now();
    if (!sift.extract(tile, cv::Rect(0, 0, tile.cols, tile.rows), options, ours_kps, ours_desc)) {
      std::fprintf(stderr, "sfm bench: fovea's SIFT failed\n");
      return;
    }
    auto t1 = std::chrono::steady_clock::now();
    opencv->detectAndCompute(tile, cv::noArray(), their_kps, their_desc);
    auto t2 = std::chrono::steady_clock::now();
    if (r == 0) continue;
    ours.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    theirs.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  const double m = fovea::bench::median(ours), bm = fovea::bench::median(theirs);
  std::printf("{\"name\": \"sfm_sift_tile.vs_opencv\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": "
              "\"cv::SIFT detectAndCompute, the same settings\", \"baseline_ms\": %.3f, \"ratio\": %.2f, \"peak_rss_mb\": %.1f, "
              "\"allocs_per_frame\": null, \"inputs\": \"one synthetic 384 x 304 tile, contrast %.2f, first octave -1, "
              "median of %d after a warm-up, one thread; %zu keypoints (OpenCV %zu)\"}\n",
              m, fovea::bench::spread(ours), bm, bm / m, peakRssMb(), options.contrast, runs, ours_kps.size(), their_kps.size());
}

void blurRow(bool quick) {
  // One octave's blurs of a 640x480 image's upsampled tile (768 x 608): the six steps SIFT's scale space makes
  // at sigma 1.6, 3 layers (1.25, 1.23, 1.55, 1.95, 2.45, 3.09), one thread, each layer from the one before.
  const cv::Mat tile = fovea::test::texturedImage(768, 608, 5);
  cv::Mat base;
  tile.convertTo(base, CV_32F, 1.0 / 255.0);
  const std::vector<double> sigmas = {1.249, 1.226, 1.545, 1.946, 2.452, 3.089};
  std::vector<cv::Mat> ours(sigmas.size() + 1), theirs(sigmas.size() + 1);
  for (auto* layers : {&ours, &theirs}) {
    (*layers)[0] = base;
    for (std::size_t i = 1; i < layers->size(); ++i) (*layers)[i].create(base.size(), CV_32F);
  }
  std::vector<float> scratch(static_cast<std::size_t>(base.cols + 2 * fovea::sfm::kGaussianMaxRadius));
  std::array<float, fovea::sfm::kGaussianMaxRadius + 1> taps{};
  const int runs = quick ? 3 : 11;
  std::vector<double> ours_ms, theirs_ms;
  for (int r = 0; r <= runs; ++r) {  // run 0 warms both
    auto t0 = std::chrono::steady_clock::now();
    for (std::size_t i = 0; i < sigmas.size(); ++i) {
      const int rad = fovea::sfm::gaussianHalfKernel(sigmas[i], taps);
      fovea::sfm::gaussianBlurRows(ours[i].ptr<float>(), ours[i + 1].ptr<float>(), base.cols, base.rows, 0, base.rows,
                                   taps.data(), rad, scratch.data());
    }
    auto t1 = std::chrono::steady_clock::now();
    for (std::size_t i = 0; i < sigmas.size(); ++i)
      cv::GaussianBlur(theirs[i], theirs[i + 1], cv::Size(), sigmas[i], sigmas[i]);
    auto t2 = std::chrono::steady_clock::now();
    if (r == 0) continue;
    ours_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    theirs_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  const double m = fovea::bench::median(ours_ms), bm = fovea::bench::median(theirs_ms);
  const double diff = cv::norm(ours.back(), theirs.back(), cv::NORM_INF);
  std::printf(
      "{\"name\": \"sfm_gaussian_blur.vs_opencv\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, \"baseline\": "
      "\"cv::GaussianBlur on CV_32F, the same sigmas\", \"baseline_ms\": %.3f, \"ratio\": %.2f, \"peak_rss_mb\": %.1f, "
      "\"allocs_per_frame\": null, \"inputs\": \"one synthetic 768 x 608 float image, six blurs in a chain (one SIFT "
      "octave), median of %d after a warm-up, one thread; largest difference of the last layer %.1e\"}\n",
      m, fovea::bench::spread(ours_ms), bm, bm / m, peakRssMb(), runs, diff);
}

// Pair verification's two estimators on synthetic pairs: 400 matches at 640x480 (f = 500 px), 60 % of them
// chance matches, 0.5 px noise on the rest; each bounded at 300 iterations, as the verification's first pass.
void relativePoseRow(bool quick) {
  const fovea::sfm::Pinhole<double> K{500.0, 500.0, 319.5, 239.5};
  const int problems = quick ? 3 : 9, matches = 400;
  std::mt19937 rng(21);
  std::normal_distribution<double> noise(0, 0.5);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<double> ours_ms, theirs_ms, ours_deg, theirs_deg;
  for (int problem = 0; problem <= problems; ++problem) {  // problem 0 warms both
    const Eigen::Vector3d axis = Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized();
    const fovea::geo::Pose3d T_2_1(
        Eigen::AngleAxisd((5 + 15 * u(rng)) * 3.14159265358979323846 / 180, axis).toRotationMatrix(),
        Eigen::Vector3d(u(rng) - 0.5, 0.2 * (u(rng) - 0.5), 0.3 * (u(rng) - 0.5)).normalized() * 0.5);
    std::vector<Eigen::Vector2d> p1, p2;
    while (static_cast<int>(p1.size()) < matches) {
      const Eigen::Vector3d ray((u(rng) * 640 - K.cx_px) / K.fx_px, (u(rng) * 480 - K.cy_px) / K.fy_px, 1.0);
      const Eigen::Vector3d X = (2 + 8 * u(rng)) * ray, Y = T_2_1 * X;
      if (Y.z() < 0.5) continue;
      const Eigen::Vector2d a(K.fx_px * ray.x() + K.cx_px, K.fy_px * ray.y() + K.cy_px);
      Eigen::Vector2d b(K.fx_px * Y.x() / Y.z() + K.cx_px, K.fy_px * Y.y() / Y.z() + K.cy_px);
      if (b.x() < 0 || b.x() >= 640 || b.y() < 0 || b.y() >= 480) continue;
      if (u(rng) < 0.6) b = {640 * u(rng), 480 * u(rng)};
      p1.push_back(a + Eigen::Vector2d(noise(rng), noise(rng)));
      p2.push_back(b + Eigen::Vector2d(noise(rng), noise(rng)));
    }
    std::vector<std::uint8_t> flags(p1.size());
    fovea::sfm::RelativePoseOptions ro;
    ro.threshold_px = 2.0;
    ro.confidence = 0.9999;
    ro.max_iterations = 300;
    auto t0 = std::chrono::steady_clock::now();
    const auto ours = fovea::sfm::estimateRelativePose(p1, p2, K, ro, flags);
    auto t1 = std::chrono::steady_clock::now();
    const int n = static_cast<int>(p1.size());
    const cv::Mat m1(n, 1, CV_64FC2, p1.data()), m2(n, 1, CV_64FC2, p2.data());
    const cv::Mat Km(cv::Matx33d(K.fx_px, 0, K.cx_px, 0, K.fy_px, K.cy_px, 0, 0, 1));
    cv::Mat mask, R, t;
    const cv::Mat E = fovea::sfm::magsacEssential(m1, m2, K, 2.0, 300, mask);  // as the verification runs it
    const bool theirs_ok = E.rows == 3 && E.cols == 3 && cv::recoverPose(E, m1, m2, Km, R, t, mask) > 0;
    auto t2 = std::chrono::steady_clock::now();
    if (problem == 0) continue;
    if (!ours || !theirs_ok) {
      std::fprintf(stderr, "sfm bench: relative pose failed (fovea %d, OpenCV %d)\n", ours.has_value() ? 1 : 0,
                   theirs_ok ? 1 : 0);
      return;
    }
    ours_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    theirs_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    Eigen::Matrix3d Rcv;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) Rcv(r, c) = R.at<double>(r, c);
    }
    ours_deg.push_back(Eigen::AngleAxisd(ours->T_2_1.R * T_2_1.R.transpose()).angle() * 180 / 3.14159265358979323846);
    theirs_deg.push_back(Eigen::AngleAxisd(Rcv * T_2_1.R.transpose()).angle() * 180 / 3.14159265358979323846);
  }
  const double m = fovea::bench::median(ours_ms), bm = fovea::bench::median(theirs_ms);
  std::printf(
      "{\"name\": \"sfm_relative_pose.vs_opencv_magsac\", \"fovea_ms\": %.3f, \"fovea_spread_ms\": %.3f, "
      "\"baseline\": \"cv::findEssentialMat USAC MAGSAC++ (the verification's UsacParams) and cv::recoverPose\", "
      "\"baseline_ms\": %.3f, \"ratio\": %.2f, \"peak_rss_mb\": %.1f, \"allocs_per_frame\": null, \"inputs\": "
      "\"%d synthetic pairs of %d matches (60 %% chance matches, 0.5 px noise, 640x480, f 500 px), both bounded at "
      "300 iterations, 2 px, one thread; rotation error median %.3f deg (OpenCV %.3f)\"}\n",
      m, fovea::bench::spread(ours_ms), bm, bm / m, peakRssMb(), problems, matches, fovea::bench::median(ours_deg),
      fovea::bench::median(theirs_deg));
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) quick = true;
  }
  syntheticRow(quick);
  cv::setNumThreads(1);  // the matcher rows: one thread, as each of fovea sfm's matching workers runs
  matchRows(quick);
  siftRow(quick);
  blurRow(quick);
  relativePoseRow(quick);
  std::fflush(stdout);
  if (quick) return 0;
  // The side-by-side rows: scripts/bench_sfm with this build's fovea (build/<preset>/bench/ -> ../firmware/fovea).
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path exe = fs::canonical(argv[0], ec);
  const fs::path fovea = exe.parent_path().parent_path() / "firmware" / "fovea";
  const fs::path root = exe.parent_path().parent_path().parent_path().parent_path();
  const fs::path script = root / "scripts" / "bench_sfm";
  if (!fs::exists(script, ec) || !fs::exists(fovea, ec)) {
    std::fprintf(stderr, "sfm bench: %s or %s missing: side-by-side rows skipped\n", script.c_str(), fovea.c_str());
    return 0;
  }
  const std::string cmd = "\"" + script.string() + "\" --fovea \"" + fovea.string() + "\"";
  return std::system(cmd.c_str()) == 0 ? 0 : 1;
}
