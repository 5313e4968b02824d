// Tests for `fovea sfm` (firmware/src/sfm/offline_sfm.cpp): every bad input ends in an error that says what is
// wrong (never a crash or an empty model), and, on the real templeSparseRing set (hidden: [.][sfm-data]), the
// reconstruction registers at least 15 of 16 images by the scoring rule.
#include <catch2/catch.hpp>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "sfm/offline_sfm.hpp"
#include "support/data.hpp"
#include "support/temp_dir.hpp"

namespace fs = std::filesystem;
using fovea::Errc;
using fovea::test::TempDir;
using fovea::fw::sfm::OfflineSfmOptions;
using fovea::fw::sfm::runOfflineSfm;

namespace {

cv::Mat noiseImage(int w, int h, std::uint32_t seed) {
  cv::Mat m(h, w, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

OfflineSfmOptions optionsFor(const fs::path& images, const fs::path& out) {
  OfflineSfmOptions o;
  o.images = images;
  o.out = out;
  o.focal_px = 200;
  o.threads = 1;
  o.features.max_features = 300;
  return o;
}

bool says(const fovea::Error& e, const char* text) { return std::strstr(e.message, text) != nullptr; }

}  // namespace

TEST_CASE("fovea sfm names each bad input", "[fw][sfm]") {
  TempDir dir("sfm_bad");
  const fs::path out = dir.path / "out";
  SECTION("missing folder") {
    auto r = runOfflineSfm(optionsFor(dir.path / "nope", out));
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kNotFound);
    CHECK(says(r.error(), "image folder not found"));
  }
  SECTION("no images in the folder") {
    std::ofstream(dir.path / "notes.txt") << "no photos here\n";
    auto r = runOfflineSfm(optionsFor(dir.path, out));
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kBadInput);
    CHECK(says(r.error(), "no image files"));
  }
  SECTION("one image") {
    cv::imwrite((dir.path / "a.png").string(), noiseImage(160, 120, 1));
    auto r = runOfflineSfm(optionsFor(dir.path, out));
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kDegenerate);
    CHECK(says(r.error(), "one image"));
  }
  SECTION("no intrinsics") {
    cv::imwrite((dir.path / "a.png").string(), noiseImage(160, 120, 1));
    cv::imwrite((dir.path / "b.png").string(), noiseImage(160, 120, 2));
    auto o = optionsFor(dir.path, out);
    o.focal_px.reset();
    auto r = runOfflineSfm(o);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kInvalidConfig);
    CHECK(says(r.error(), "no intrinsics"));
  }
  SECTION("an undecodable image") {
    cv::imwrite((dir.path / "a.png").string(), noiseImage(160, 120, 1));
    std::ofstream(dir.path / "b.png") << "not a png";
    auto r = runOfflineSfm(optionsFor(dir.path, out));
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kBadInput);
    CHECK(says(r.error(), "cannot decode"));
  }
  SECTION("images of different sizes") {
    cv::imwrite((dir.path / "a.png").string(), noiseImage(160, 120, 1));
    cv::imwrite((dir.path / "b.png").string(), noiseImage(200, 120, 2));
    auto r = runOfflineSfm(optionsFor(dir.path, out));
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kBadInput);
    CHECK(says(r.error(), "differ in size"));
  }
  SECTION("no overlap: unrelated images") {
    for (int i = 0; i < 3; ++i) cv::imwrite((dir.path / ("n" + std::to_string(i) + ".png")).string(), noiseImage(160, 120, 10 + i));
    auto r = runOfflineSfm(optionsFor(dir.path, out));
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kDegenerate);
    CHECK(says(r.error(), "no image pair survives"));
  }
  SECTION("identical images") {
    const cv::Mat m = noiseImage(160, 120, 7);
    for (int i = 0; i < 3; ++i) cv::imwrite((dir.path / ("s" + std::to_string(i) + ".png")).string(), m);
    auto r = runOfflineSfm(optionsFor(dir.path, out));
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kDegenerate);
  }
  CHECK_FALSE(fs::exists(out / "points3D.txt"));
}

TEST_CASE("fovea sfm shortlists pairs from 30 images up unless told", "[fw][sfm]") {
  OfflineSfmOptions o;
  CHECK(o.shortlist_features == -1);  // auto is the default
  CHECK(fovea::fw::sfm::effectiveShortlistFeatures(o, 2) == 0);
  CHECK(fovea::fw::sfm::effectiveShortlistFeatures(o, o.shortlist_auto_min_images - 1) == 0);
  CHECK(fovea::fw::sfm::effectiveShortlistFeatures(o, o.shortlist_auto_min_images) == OfflineSfmOptions::kAutoShortlistFeatures);
  o.shortlist_features = 0;  // --shortlist 0: every pair in full, whatever the size
  CHECK(fovea::fw::sfm::effectiveShortlistFeatures(o, 500) == 0);
  o.shortlist_features = 200;  // an explicit shortlist, whatever the size
  CHECK(fovea::fw::sfm::effectiveShortlistFeatures(o, 5) == 200);
}

TEST_CASE("fovea sfm registers templeSparseRing by the scoring rule", "[.][sfm-data]") {
  FOVEA_REQUIRE_DATA(set, "middlebury-templeSparseRing");
  TempDir dir("sfm_temple");
  const fs::path cal = dir.path / "temple.json";
  std::ofstream(cal) << R"({"format": "fovea-camera", "width": 640, "height": 480, "fx": 1520.4, "fy": 1525.9,
                          "cx": 302.32, "cy": 246.87, "model": "none", "distortion": []})";
  OfflineSfmOptions o;
  o.images = set;
  o.out = dir.path / "model";
  o.calibration = cal.string();
  auto r = runOfflineSfm(o);
  REQUIRE(r.has_value());
  auto model = fovea::hal::readColmapText(o.out);
  REQUIRE(model.has_value());
  auto truth = fovea::fw::sfm::loadTruth(set / "templeSR_par.txt", {});
  REQUIRE(truth.has_value());
  auto score = fovea::fw::sfm::scoreModel(*model, *truth, {});
  REQUIRE(score.has_value());
  CHECK(score->trajectory.correct >= 15);
  CHECK(score->trajectory.rotation_mean_rad < 0.5 * 3.14159265358979323846 / 180);
  CHECK(score->reprojection_rmse_px < 0.8);
  CHECK(fs::exists(o.out / "points.ply"));
  CHECK(fs::exists(o.out / "trajectory.tum"));
}
