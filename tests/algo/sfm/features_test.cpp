// Tests for fovea/algo/sfm/features.hpp on a synthetic textured image: SIFT on 2 x 2 tiles finds nearly the same
// keypoints as one pass over the whole image, keypoints sit on blob centres to 0.05 px at either first octave,
// descriptors are uint8 rows (one per keypoint), every keypoint lies
// in the image, a shifted copy of the image matches at the shift, and bad options are refused.
#include <catch2/catch.hpp>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "fovea/algo/sfm/features.hpp"
#include "textured_image.hpp"

using fovea::sfm::detectFeatures;
using fovea::sfm::FeatureOptions;
using fovea::sfm::matchFeatures;
using fovea::test::texturedImage;

namespace {

// Gaussian blobs (sigma 2.5 px) on a 40 px grid, each centre jittered to a random sub-pixel position (`centres`).
cv::Mat blobImage(int w, int h, std::vector<Eigen::Vector2d>& centres) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> jitter(-5, 5);
  for (int gy = 30; gy < h - 20; gy += 40) {
    for (int gx = 30; gx < w - 20; gx += 40) centres.emplace_back(gx + jitter(rng), gy + jitter(rng));
  }
  cv::Mat f(h, w, CV_32F, cv::Scalar(0.5));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (const Eigen::Vector2d& c : centres) {
        const double r2 = (Eigen::Vector2d(static_cast<double>(x), static_cast<double>(y)) - c).squaredNorm();
        if (r2 < 400) f.at<float>(y, x) += static_cast<float>(0.4 * std::exp(-r2 / (2 * 2.5 * 2.5)));
      }
    }
  }
  cv::Mat img;
  f.convertTo(img, CV_8U, 255);
  return img;
}

}  // namespace

TEST_CASE("SIFT keypoints sit on the blob centres, at either first octave", "[algo][sfm]") {
  // A keypoint 0.25 px off in x and y (OpenCV's SIFT's, from its upsampling) is a principal point error for the
  // whole model: fovea's SIFT maps its octaves to the image exactly, at either first octave.
  std::vector<Eigen::Vector2d> centres;
  const cv::Mat img = blobImage(320, 240, centres);
  for (const int octave : {-1, 0}) {
    FeatureOptions o;
    o.max_features = 2000;
    o.tiles_x = o.tiles_y = 1;
    o.sift_first_octave = octave;
    auto f = detectFeatures(img, o);
    REQUIRE(f);
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    int found = 0;
    for (const Eigen::Vector2d& c : centres) {
      double best = 2.0;
      Eigen::Vector2d at = c;
      for (const Eigen::Vector2d& p : f->px) {
        if ((p - c).norm() < best) {
          best = (p - c).norm();
          at = p;
        }
      }
      if (best < 2.0) {
        sum += at - c;
        ++found;
      }
    }
    INFO("first octave " << octave << ": " << found << " of " << centres.size() << " blobs, mean offset "
                         << (sum / std::max(1, found)).transpose() << " px");
    REQUIRE(found >= static_cast<int>(0.9 * static_cast<double>(centres.size())));
    const Eigen::Vector2d mean = sum / found;
    CHECK(std::abs(mean.x()) < 0.05);
    CHECK(std::abs(mean.y()) < 0.05);
  }
}

TEST_CASE("tiled SIFT finds the keypoints of one pass, uint8 descriptors, within the image", "[algo][sfm]") {
  const cv::Mat img = texturedImage(320, 240, 5);
  FeatureOptions one;
  one.max_features = 600;
  one.tiles_x = one.tiles_y = 1;
  FeatureOptions tiled = one;
  tiled.tiles_x = tiled.tiles_y = 2;
  tiled.tile_margin_px = 32;
  auto a = detectFeatures(img, one);
  auto b = detectFeatures(img, tiled);
  REQUIRE(a);
  REQUIRE(b);
  REQUIRE(b->px.size() > 300);
  REQUIRE(b->px.size() <= 600);
  for (const auto* f : {&*a, &*b}) {
    CHECK(f->descriptors.type() == CV_8UC1);
    CHECK(f->descriptors.cols == 128);
    CHECK(f->descriptors.rows == static_cast<int>(f->px.size()));
    for (const Eigen::Vector2d& p : f->px) {
      CHECK(p.x() >= -0.5);
      CHECK(p.x() <= img.cols - 0.5);
      CHECK(p.y() >= -0.5);
      CHECK(p.y() <= img.rows - 0.5);
    }
  }
  // Most tiled keypoints are one-pass keypoints (the coarsest scales near tile edges may differ).
  int same = 0;
  for (const Eigen::Vector2d& p : b->px) {
    for (const Eigen::Vector2d& q : a->px) {
      if ((p - q).norm() < 0.1) {
        ++same;
        break;
      }
    }
  }
  CHECK(same >= static_cast<int>(0.8 * static_cast<double>(b->px.size())));
}

TEST_CASE("tiled SIFT features of a shifted image match at the shift", "[algo][sfm]") {
  const cv::Mat img = texturedImage(336, 256, 9);
  const cv::Mat a_img = img(cv::Rect(0, 0, 320, 240)).clone();
  const cv::Mat b_img = img(cv::Rect(7, 5, 320, 240)).clone();  // b(x, y) = a(x + 7, y + 5)
  FeatureOptions o;
  o.max_features = 500;
  auto a = detectFeatures(a_img, o);
  auto b = detectFeatures(b_img, o);
  REQUIRE(a);
  REQUIRE(b);
  const auto matches = matchFeatures(*a, *b, 0.8);
  REQUIRE(matches.size() > 100);
  int at_shift = 0;
  for (const auto& m : matches) {
    const Eigen::Vector2d d = a->px[static_cast<std::size_t>(m.a)] - b->px[static_cast<std::size_t>(m.b)];
    at_shift += (std::abs(d.x() - 7) < 0.5 && std::abs(d.y() - 5) < 0.5) ? 1 : 0;
  }
  CHECK(at_shift >= static_cast<int>(0.9 * static_cast<double>(matches.size())));
}

TEST_CASE("every matching kernel gives the same matches", "[algo][sfm]") {
  // The kernels compute exact integer products (descriptor_dots*.hpp), so the matches must be identical, not
  // merely close; kernels this CPU lacks fall back and are compared all the same (and said so).
  const cv::Mat img = texturedImage(336, 256, 4);
  FeatureOptions o;
  o.max_features = 700;
  auto a = detectFeatures(img(cv::Rect(0, 0, 320, 240)).clone(), o);
  auto b = detectFeatures(img(cv::Rect(9, 4, 320, 240)).clone(), o);
  REQUIRE(a);
  REQUIRE(b);
  using fovea::sfm::DotsKernel;
  const auto reference = matchFeatures(*a, *b, 0.8, DotsKernel::kGemm);
  REQUIRE(reference.size() > 100);
  for (const DotsKernel k : {DotsKernel::kAvx2, DotsKernel::kVnni, DotsKernel::kAuto}) {
    const DotsKernel runs = fovea::sfm::resolveDotsKernel(k, a->descriptors, b->descriptors);
    if (runs != k && k != DotsKernel::kAuto) WARN("kernel " << static_cast<int>(k) << " not on this CPU: ran " << static_cast<int>(runs));
    const auto got = matchFeatures(*a, *b, 0.8, k);
    REQUIRE(got.size() == reference.size());
    int differ = 0;
    for (std::size_t i = 0; i < got.size(); ++i) differ += (got[i].a != reference[i].a || got[i].b != reference[i].b) ? 1 : 0;
    CHECK(differ == 0);
  }
  // One scratch reused across pairs of other sizes and kernels (what a matching worker does): the matches of
  // fresh scratch, whatever the pair before left in it.
  {
    fovea::sfm::MatchScratch scratch;
    fovea::sfm::ImageFeatures small_a = *a, small_b = *b;
    small_a.descriptors = a->descriptors.rowRange(0, 37).clone();
    small_b.descriptors = b->descriptors.rowRange(0, 101).clone();
    for (const DotsKernel k : {DotsKernel::kVnni, DotsKernel::kAvx2, DotsKernel::kGemm, DotsKernel::kAuto}) {
      for (const auto* pair : {&small_a, &*a, &small_a}) {
        const fovea::sfm::ImageFeatures& pa = *pair;
        const fovea::sfm::ImageFeatures& pb = pair == &small_a ? small_b : *b;
        const auto fresh = matchFeatures(pa, pb, 0.8, k);
        const auto reused = matchFeatures(pa, pb, 0.8, k, scratch);
        REQUIRE(reused.size() == fresh.size());
        int differ = 0;
        for (std::size_t i = 0; i < fresh.size(); ++i)
          differ += (reused[i].a != fresh[i].a || reused[i].b != fresh[i].b) ? 1 : 0;
        CHECK(differ == 0);
      }
    }
  }
  // Sets smaller than a kernel's blocks (8 rows, 32 columns): the padding must not produce matches.
  for (const int rows : {2, 5, 9, 33}) {
    fovea::sfm::ImageFeatures sa = *a, sb = *b;
    sa.descriptors = a->descriptors.rowRange(0, rows).clone();
    sb.descriptors = b->descriptors.rowRange(0, rows + 3).clone();
    const auto ref = matchFeatures(sa, sb, 0.8, DotsKernel::kGemm);
    for (const DotsKernel k : {DotsKernel::kAvx2, DotsKernel::kVnni}) {
      const auto got = matchFeatures(sa, sb, 0.8, k);
      REQUIRE(got.size() == ref.size());
      for (std::size_t i = 0; i < got.size(); ++i) {
        CHECK(got[i].a == ref[i].a);
        CHECK(got[i].b == ref[i].b);
      }
    }
  }
}

TEST_CASE("feature detection refuses bad tiles and non-grey images", "[algo][sfm]") {
  const cv::Mat img = texturedImage(64, 48, 1);
  FeatureOptions o;
  o.tiles_x = 0;
  auto r = detectFeatures(img, o);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == fovea::Errc::kInvalidConfig);
  o.tiles_x = 2;
  o.tile_margin_px = -1;
  REQUIRE_FALSE(detectFeatures(img, o));
  o.tile_margin_px = 8;
  o.sift_first_octave = 1;
  auto octave = detectFeatures(img, o);
  REQUIRE_FALSE(octave);
  CHECK(octave.error().code == fovea::Errc::kInvalidConfig);
  cv::Mat colour(48, 64, CV_8UC3, cv::Scalar(1, 2, 3));
  auto c = detectFeatures(colour, FeatureOptions{});
  REQUIRE_FALSE(c);
  CHECK(c.error().code == fovea::Errc::kInvalidArgument);
}
