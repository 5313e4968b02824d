// Tests for `fovea sfm-tracks` (firmware/src/sfm/tracks_sfm.cpp) and the tracks reader (hal/sfm_io.hpp): a
// synthetic sequence written in OpenCV's tracks format (exact truth, 0.3 px noise, tracks entering and leaving)
// is reconstructed by the geometry back-end alone, every frame correct by the scoring rule; every malformed file
// or missing intrinsic is an error naming it; OpenCV's own samples reconstruct (when FOVEA_DATA has them).
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <string>

#include "fovea/hal/sfm_io.hpp"
#include "sfm/offline_sfm.hpp"
#include "sfm/tracks_sfm.hpp"
#include "support/data.hpp"
#include "support/temp_dir.hpp"

namespace fs = std::filesystem;
using fovea::Errc;
using fovea::test::TempDir;
using fovea::fw::sfm::runTracksSfm;
using fovea::fw::sfm::TracksSfmOptions;

namespace {

bool says(const fovea::Error& e, const char* text) { return std::strstr(e.message, text) != nullptr; }

void writeText(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

constexpr double kF = 800, kCx = 320, kCy = 240;

// 40 frames on a 90-degree arc of radius 4 m around 80 points in a 2 m cube, every camera looking at the
// centre. A track is seen only while its point projects inside the 640x480 image and within its own window of
// frames (tracks start and end along the sequence; every frame sees 15 or more). Writes the file; returns the true T_camera_world per frame.
std::vector<fovea::geo::Pose3d> writeSyntheticTracks(const fs::path& file) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> cube(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.3);
  std::uniform_int_distribution<int> start(-15, 25), length(15, 40);
  constexpr int kFrames = 40;
  std::vector<fovea::geo::Pose3d> T_camera_world;
  for (int k = 0; k < kFrames; ++k) {
    const double a = 0.5 * std::numbers::pi * k / (kFrames - 1);
    const Eigen::Vector3d centre(4 * std::sin(a), 0.3 * std::sin(3 * a), -4 * std::cos(a));
    const Eigen::Vector3d z = (-centre).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    Eigen::Matrix3d R_world_camera;
    R_world_camera << x, z.cross(x), z;
    T_camera_world.push_back(fovea::geo::Pose3d(R_world_camera, centre).inverse());
  }
  std::ofstream out(file);
  out.precision(10);
  for (int t = 0; t < 80; ++t) {
    const Eigen::Vector3d p(cube(rng), cube(rng), cube(rng));
    const int first = start(rng), last = first + length(rng);
    for (int k = 0; k < kFrames; ++k) {
      const Eigen::Vector3d pc = T_camera_world[static_cast<std::size_t>(k)] * p;
      const double u = kF * pc.x() / pc.z() + kCx + noise(rng), v = kF * pc.y() / pc.z() + kCy + noise(rng);
      const bool seen = k >= first && k <= last && u >= 0 && u < 640 && v >= 0 && v < 480;
      out << (k ? " " : "") << (seen ? u : -1.0) << ' ' << (seen ? v : -1.0);
    }
    out << '\n';
  }
  return T_camera_world;
}

TracksSfmOptions optionsFor(const fs::path& tracks, const fs::path& out) {
  TracksSfmOptions o;
  o.tracks = tracks;
  o.out = out;
  o.focal_px = kF;
  o.principal_point_px = Eigen::Vector2d(kCx, kCy);
  return o;
}

}  // namespace

TEST_CASE("fovea sfm-tracks reconstructs a synthetic sequence from its tracks alone", "[fw][sfm]") {
  TempDir dir("tracks_synthetic");
  const auto truth_poses = writeSyntheticTracks(dir.path / "tracks.txt");
  auto r = runTracksSfm(optionsFor(dir.path / "tracks.txt", dir.path / "out"));
  REQUIRE(r);
  CHECK(r->frames == 40);
  CHECK(r->tracks == 80);
  CHECK(r->stats.registered == 40);
  CHECK(r->stats.rmse_px < 0.6);  // 0.3 px noise per axis: ~0.42 px expected
  auto model = fovea::hal::readColmapText(dir.path / "out");
  REQUIRE(model);
  std::vector<fovea::hal::TruthCamera> truth;
  for (std::size_t k = 0; k < truth_poses.size(); ++k) {
    fovea::hal::TruthCamera c;
    char name[32];
    std::snprintf(name, sizeof name, "frame%04zu", k);
    c.name = name;
    c.T_camera_world = truth_poses[k];
    truth.push_back(c);
  }
  auto score = fovea::fw::sfm::scoreModel(*model, truth, {});
  REQUIRE(score);
  INFO("ATE " << score->trajectory.ate_fraction * 100 << " % of the radius, rotation "
              << score->trajectory.rotation_mean_rad * 180 / std::numbers::pi << " deg");
  CHECK(score->trajectory.correct == 40);
  CHECK(score->trajectory.ate_fraction < 0.005);
  CHECK(score->trajectory.rotation_mean_rad * 180 / std::numbers::pi < 0.2);
  CHECK(fs::exists(dir.path / "out" / "points.ply"));
  auto tum = fovea::hal::readTum(dir.path / "out" / "trajectory.tum");
  REQUIRE(tum);
  CHECK(tum->size() == 40);
}

TEST_CASE("the tracks reader and fovea sfm-tracks name each bad input", "[fw][sfm]") {
  TempDir dir("tracks_bad");
  const fs::path f = dir.path / "t.txt", out = dir.path / "out";
  SECTION("odd count of numbers") {
    writeText(f, "1 2 3 4\n1 2 3\n");
    auto t = fovea::hal::readFeatureTracks(f);
    REQUIRE_FALSE(t);
    CHECK(says(t.error(), "even count"));
    CHECK(t.error().contextView().ends_with(":2"));  // the line
  }
  SECTION("half-missing observation") {
    writeText(f, "1 2 -1 4\n");
    auto t = fovea::hal::readFeatureTracks(f);
    REQUIRE_FALSE(t);
    CHECK(says(t.error(), "half-missing"));
  }
  SECTION("not a number") {
    writeText(f, "1 2 x 4\n");
    REQUIRE_FALSE(fovea::hal::readFeatureTracks(f));
  }
  SECTION("no track") {
    writeText(f, "# nothing\n\n");
    auto t = fovea::hal::readFeatureTracks(f);
    REQUIRE_FALSE(t);
    CHECK(says(t.error(), "no track"));
  }
  SECTION("a short last line is unseen after its end, and counted") {
    writeText(f, "1 2 3 4 5 6\n7 8\n");
    auto t = fovea::hal::readFeatureTracks(f);
    REQUIRE(t);
    CHECK(t->frames == 3);
    CHECK(t->short_tracks == 1);
    CHECK(t->seen(1, 0));
    CHECK_FALSE(t->seen(1, 1));
  }
  SECTION("missing file") {
    auto r = runTracksSfm(optionsFor(dir.path / "nope.txt", out));
    REQUIRE_FALSE(r);
    CHECK(r.error().code == Errc::kNotFound);
  }
  SECTION("no intrinsics") {
    writeText(f, "1 2 3 4\n");
    TracksSfmOptions o = optionsFor(f, out);
    o.focal_px.reset();
    auto r = runTracksSfm(o);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == Errc::kInvalidConfig);
    CHECK(says(r.error(), "no intrinsics"));
  }
  SECTION("no image size") {
    writeText(f, "1 2 3 4\n");
    TracksSfmOptions o = optionsFor(f, out);
    o.principal_point_px.reset();
    auto r = runTracksSfm(o);
    REQUIRE_FALSE(r);
    CHECK(says(r.error(), "no image size"));
  }
  SECTION("one frame") {
    writeText(f, "1 2\n3 4\n");
    auto r = runTracksSfm(optionsFor(f, out));
    REQUIRE_FALSE(r);
    CHECK(r.error().code == Errc::kDegenerate);
  }
  SECTION("frames that share too few tracks") {
    writeText(f, "1 2 3 4\n5 6 7 8\n");
    auto r = runTracksSfm(optionsFor(f, out));
    REQUIRE_FALSE(r);
    CHECK(says(r.error(), "share enough tracks"));
  }
  CHECK_FALSE(fs::exists(out / "images.txt"));
}

TEST_CASE("fovea sfm-tracks reconstructs OpenCV's backyard sample", "[fw][sfm]") {
  FOVEA_REQUIRE_DATA(samples, "opencv-sfm-samples/backyard_tracks.txt");
  TempDir dir("tracks_backyard");
  TracksSfmOptions o = optionsFor(samples, dir.path / "out");
  o.focal_px = 1914;  // the tutorial's intrinsics (f 1914, principal point 640, 360)
  o.principal_point_px = Eigen::Vector2d(640, 360);
  auto r = runTracksSfm(o);
  REQUIRE(r);
  // No truth ships with the sample (the cameras are inside a .blend file): registration and the fit are checked.
  CHECK(r->stats.registered >= 95);
  CHECK(r->stats.points >= r->tracks * 9 / 10);  // the mapper splits a track where an observation fails a pair
  CHECK(r->stats.rmse_px < 1.5);
}
