// SfM benchmark rows for scripts/bench (docs/SFM.md):
//  - sfm_mapper_synthetic: the incremental mapper alone on projections of a synthetic ring (no images), in
//    process; no baseline (COLMAP has no equivalent entry point). This is the only row of --quick.
//  - the real rows (templeSparseRing, a simulated orbit) come from scripts/bench_sfm, which runs `fovea sfm` and
//    COLMAP 3.8 side by side; they are skipped in --quick (COLMAP takes tens of seconds per set) and say so.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "../tests/algo/sfm/mapper_input.hpp"
#include "fovea/algo/sfm/evaluation.hpp"
#include "fovea/algo/sfm/incremental_mapper.hpp"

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

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) quick = true;
  }
  syntheticRow(quick);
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
