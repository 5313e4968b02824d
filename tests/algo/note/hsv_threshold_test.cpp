// Tests of the HSV classifier: exact agreement with OpenCV's 8-bit cvtColor + inRange, wrapped hues, bad ranges.
#include <catch2/catch.hpp>
#include <opencv2/imgproc.hpp>

#include "fovea/algo/note/hsv_threshold.hpp"

using fovea::note::HsvClassifier;
using fovea::note::HsvRange;

TEST_CASE("HSV conversion equals OpenCV's 8-bit BGR2HSV on a colour lattice", "[algo][note]") {
  // Every colour on a lattice of step 5 plus the extremes (52^3 = 140608 colours): the reference is OpenCV itself.
  std::vector<cv::Vec3b> colours;
  for (int b = 0; b <= 255; b += 5)
    for (int g = 0; g <= 255; g += 5)
      for (int r = 0; r <= 255; r += 5) colours.emplace_back(b, g, r);
  for (int v : {1, 2, 3, 254, 253}) colours.emplace_back(v, 0, 255), colours.emplace_back(255, v, 0);
  cv::Mat bgr(1, static_cast<int>(colours.size()), CV_8UC3, colours.data());
  cv::Mat hsv;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  const HsvClassifier c;
  int mismatches = 0;
  for (int i = 0; i < bgr.cols; ++i) {
    const auto p = colours[i];
    const auto ours = c.toHsv(p[0], p[1], p[2]);
    const auto ref = hsv.at<cv::Vec3b>(0, i);
    if (ours.h != ref[0] || ours.s != ref[1] || ours.v != ref[2]) ++mismatches;
  }
  CHECK(mismatches == 0);
}

TEST_CASE("HSV inRange agrees with OpenCV for the seed range and a wrapped red range", "[algo][note]") {
  cv::Mat bgr(64, 64, CV_8UC3);
  cv::RNG rng(639);
  rng.fill(bgr, cv::RNG::UNIFORM, 0, 256);
  cv::Mat hsv;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  for (const HsvRange range : {HsvRange{}, HsvRange{170, 80, 60, 8, 255, 255}}) {
    cv::Mat ref;
    if (range.h_low <= range.h_high) {
      cv::inRange(hsv, cv::Scalar(range.h_low, range.s_low, range.v_low),
                  cv::Scalar(range.h_high, range.s_high, range.v_high), ref);
    } else {  // the seed's inverted-hue trick for reds: the union of [low, 179] and [0, high]
      cv::Mat a, b;
      cv::inRange(hsv, cv::Scalar(range.h_low, range.s_low, range.v_low), cv::Scalar(179, range.s_high, range.v_high), a);
      cv::inRange(hsv, cv::Scalar(0, range.s_low, range.v_low), cv::Scalar(range.h_high, range.s_high, range.v_high), b);
      ref = a | b;
    }
    const HsvClassifier c(range);
    int mismatches = 0;
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 64; ++x) {
        const auto p = bgr.at<cv::Vec3b>(y, x);
        if (c.contains(p[0], p[1], p[2]) != (ref.at<std::uint8_t>(y, x) != 0)) ++mismatches;
      }
    CHECK(mismatches == 0);
  }
}

TEST_CASE("HSV ranges outside OpenCV's domain are refused", "[algo][note]") {
  CHECK(validate(HsvRange{}).has_value());
  CHECK(validate(HsvRange{170, 90, 111, 10, 255, 255}).has_value());  // wrapped hue is legal
  const auto bad_h = validate(HsvRange{3, 90, 111, 180, 255, 255});
  REQUIRE_FALSE(bad_h.has_value());
  CHECK(bad_h.error().code == fovea::Errc::kInvalidConfig);
  CHECK(std::string(bad_h.error().message).find("0-179") != std::string::npos);
  CHECK_FALSE(validate(HsvRange{-1, 90, 111, 17, 255, 255}).has_value());
  CHECK_FALSE(validate(HsvRange{3, 256, 111, 17, 255, 255}).has_value());
  CHECK_FALSE(validate(HsvRange{3, 90, -5, 17, 255, 255}).has_value());
  CHECK_FALSE(validate(HsvRange{3, 200, 111, 17, 100, 255}).has_value());  // empty saturation range
}
