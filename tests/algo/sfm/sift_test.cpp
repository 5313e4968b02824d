// Tests for fovea's SIFT (fovea/algo/sfm/sift.hpp): its descriptors survive a 90-degree rotation, it matches a
// rotated and scaled view at least as well as OpenCV's SIFT does (the oracle), it keeps the strongest keypoints
// inside the keep rectangle and the same ones on one thread or two, and it takes tiny, flat and bad inputs
// without a crash.
#include <catch2/catch.hpp>
#include <cmath>
#include <functional>
#include <opencv2/core/utility.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "fovea/algo/sfm/features.hpp"
#include "fovea/algo/sfm/sift.hpp"
#include "textured_image.hpp"

using fovea::Errc;
using fovea::sfm::ImageFeatures;
using fovea::sfm::SiftExtractor;
using fovea::sfm::SiftKeypoint;
using fovea::sfm::SiftOptions;

namespace {

// The tests' texture: denser than features_test's (500 blobs, 80 lines), for more keypoints per image.
cv::Mat texturedImage(int w, int h, unsigned seed) { return fovea::test::texturedImage(w, h, seed, 500, 80); }

struct Extracted {
  std::vector<SiftKeypoint> keypoints;
  ImageFeatures features;
};

Extracted extract(const cv::Mat& img, const SiftOptions& o = SiftOptions{}) {
  Extracted e;
  SiftExtractor sift;
  const auto status = sift.extract(img, cv::Rect(0, 0, img.cols, img.rows), o, e.keypoints, e.features.descriptors);
  REQUIRE(status.has_value());
  for (const SiftKeypoint& k : e.keypoints) e.features.px.emplace_back(k.x_px, k.y_px);
  return e;
}

// Matches of a and b (Lowe's ratio, mutual) that land within tol_px of where `map` sends a's keypoint.
int correctMatches(const ImageFeatures& a, const ImageFeatures& b, const std::function<cv::Point2d(cv::Point2d)>& map,
                   double tol_px, int* total = nullptr) {
  const auto matches = fovea::sfm::matchFeatures(a, b, 0.8);
  int good = 0;
  for (const auto& m : matches) {
    const Eigen::Vector2d& pa = a.px[static_cast<std::size_t>(m.a)];
    const Eigen::Vector2d& pb = b.px[static_cast<std::size_t>(m.b)];
    const cv::Point2d want = map({pa.x(), pa.y()});
    if (std::hypot(want.x - pb.x(), want.y - pb.y()) < tol_px) ++good;
  }
  if (total) *total = static_cast<int>(matches.size());
  return good;
}

}  // namespace

TEST_CASE("fovea's SIFT descriptors survive a 90-degree rotation", "[algo][sfm]") {
  const cv::Mat img = texturedImage(320, 240, 3);
  cv::Mat rotated;
  cv::rotate(img, rotated, cv::ROTATE_90_CLOCKWISE);  // rotated(x', y') = img(x = y', y = h - 1 - x')
  const Extracted a = extract(img), b = extract(rotated);
  REQUIRE(a.keypoints.size() > 300);
  int total = 0;
  const int good = correctMatches(
      a.features, b.features, [&](cv::Point2d p) { return cv::Point2d(img.rows - 1 - p.y, p.x); }, 1.0, &total);
  INFO(good << " of " << total << " matches at the rotated position, " << a.keypoints.size() << " keypoints");
  CHECK(total > 200);
  CHECK(good >= 0.9 * total);
}

TEST_CASE("fovea's SIFT matches a rotated, scaled view at least as well as OpenCV's", "[algo][sfm]") {
  const cv::Mat img = texturedImage(400, 300, 5);
  // 25 degrees and 0.8x about the centre: a similarity, so the truth is the same map for every pixel.
  const cv::Mat A = cv::getRotationMatrix2D(cv::Point2f(200, 150), 25.0, 0.8);
  cv::Mat view;
  cv::warpAffine(img, view, A, img.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(128));
  auto map = [&](cv::Point2d p) {
    return cv::Point2d(A.at<double>(0, 0) * p.x + A.at<double>(0, 1) * p.y + A.at<double>(0, 2),
                       A.at<double>(1, 0) * p.x + A.at<double>(1, 1) * p.y + A.at<double>(1, 2));
  };
  const Extracted a = extract(img), b = extract(view);
  const int ours = correctMatches(a.features, b.features, map, 1.5);
  // OpenCV's SIFT with the same settings; its keypoints are 0.25 px off (features.hpp), well inside 1.5 px.
  auto opencv = [](const cv::Mat& m) {
    ImageFeatures f;
    std::vector<cv::KeyPoint> kps;
    cv::SIFT::create(0, 3, 0.01, 10.0, 1.6, CV_8U)->detectAndCompute(m, cv::noArray(), kps, f.descriptors);
    for (const cv::KeyPoint& k : kps) f.px.emplace_back(k.pt.x - 0.25, k.pt.y - 0.25);
    return f;
  };
  const int theirs = correctMatches(opencv(img), opencv(view), map, 1.5);
  INFO("correct matches: fovea " << ours << ", OpenCV " << theirs);
  CHECK(theirs > 100);
  CHECK(ours >= 0.9 * theirs);
}

TEST_CASE("fovea's SIFT keeps the strongest in the keep rectangle, the same on one thread or two", "[algo][sfm]") {
  const cv::Mat img = texturedImage(320, 240, 7);
  const cv::Rect keep(40, 30, 200, 150);
  SiftOptions o;
  SiftExtractor sift;
  std::vector<SiftKeypoint> all, capped;
  cv::Mat all_d, capped_d;
  REQUIRE(sift.extract(img, keep, o, all, all_d).has_value());
  REQUIRE(all.size() > 60);
  for (std::size_t i = 0; i < all.size(); ++i) {
    CHECK(keep.contains(cv::Point(static_cast<int>(std::floor(all[i].x_px)), static_cast<int>(std::floor(all[i].y_px)))));
    if (i > 0) CHECK(all[i - 1].response >= all[i].response);
  }
  const std::size_t floats = sift.scaleSpaceFloats();
  o.max_keypoints = 50;
  REQUIRE(sift.extract(img, keep, o, capped, capped_d).has_value());
  CHECK(sift.scaleSpaceFloats() == floats);  // the same image reuses the scale space
  REQUIRE(capped.size() == 50);
  REQUIRE(capped_d.rows == 50);
  CHECK(cv::norm(capped_d, all_d.rowRange(0, 50), cv::NORM_INF) == 0);  // the 50 strongest, described alike
  // One worker or two: the same keypoints in the same order, the same descriptor bytes.
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  std::vector<SiftKeypoint> one;
  cv::Mat one_d;
  o.max_keypoints = 0;
  const bool ran = sift.extract(img, keep, o, one, one_d).has_value();
  cv::setNumThreads(threads);
  REQUIRE(ran);
  REQUIRE(one.size() == all.size());
  for (std::size_t i = 0; i < one.size(); ++i) {
    CHECK(one[i].x_px == all[i].x_px);
    CHECK(one[i].angle_rad == all[i].angle_rad);
  }
  CHECK(cv::norm(one_d, all_d, cv::NORM_INF) == 0);
}

TEST_CASE("fovea's SIFT takes tiny, flat and bad inputs without a crash", "[algo][sfm]") {
  SiftExtractor sift;
  std::vector<SiftKeypoint> kps;
  cv::Mat d;
  const SiftOptions o;
  SECTION("an image too small for one octave has no keypoints") {
    const cv::Mat tiny(6, 7, CV_8UC1, cv::Scalar(90));
    REQUIRE(sift.extract(tiny, cv::Rect(0, 0, 7, 6), o, kps, d).has_value());
    CHECK(kps.empty());
    CHECK(d.rows == 0);
  }
  SECTION("a flat image has no keypoints") {
    const cv::Mat flat(240, 320, CV_8UC1, cv::Scalar(128));
    REQUIRE(sift.extract(flat, cv::Rect(0, 0, 320, 240), o, kps, d).has_value());
    CHECK(kps.empty());
  }
  SECTION("an empty keep rectangle keeps none") {
    REQUIRE(sift.extract(texturedImage(160, 120, 1), cv::Rect(), o, kps, d).has_value());
    CHECK(kps.empty());
  }
  SECTION("a colour image is refused") {
    const cv::Mat colour(120, 160, CV_8UC3, cv::Scalar(1, 2, 3));
    auto r = sift.extract(colour, cv::Rect(0, 0, 160, 120), o, kps, d);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kInvalidArgument);
  }
  SECTION("options out of range are refused") {
    SiftOptions bad;
    bad.octave_layers = 0;
    auto r = sift.extract(texturedImage(160, 120, 1), cv::Rect(0, 0, 160, 120), bad, kps, d);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kInvalidConfig);
    bad = SiftOptions{};
    bad.edge_ratio = 1.0;
    CHECK_FALSE(sift.extract(texturedImage(160, 120, 1), cv::Rect(0, 0, 160, 120), bad, kps, d).has_value());
    // A sigma past 4 would need blur kernels wider than gaussian_blur.hpp's.
    bad = SiftOptions{};
    bad.sigma = 4.5;
    auto wide = sift.extract(texturedImage(160, 120, 1), cv::Rect(0, 0, 160, 120), bad, kps, d);
    REQUIRE_FALSE(wide.has_value());
    CHECK(wide.error().code == Errc::kInvalidConfig);
    bad.sigma = 4.0;  // the largest accepted
    CHECK(sift.extract(texturedImage(160, 120, 1), cv::Rect(0, 0, 160, 120), bad, kps, d).has_value());
  }
}
