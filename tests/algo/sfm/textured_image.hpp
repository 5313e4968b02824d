// A synthetic textured image for the feature tests (features_test.cpp, sift_test.cpp) and the SIFT benchmark row
// (bench/sfm_bench.cpp): `blobs` discs and `lines` lines of random grey levels on a mid-grey ground, lightly
// blurred, so that keypoints appear at many scales. The same seed and counts give the same image.
#pragma once

#include <opencv2/imgproc.hpp>
#include <random>

namespace fovea::test {

inline cv::Mat texturedImage(int w, int h, unsigned seed, int blobs = 400, int lines = 60) {
  cv::Mat img(h, w, CV_8UC1, cv::Scalar(128));
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> x(0, w - 1), y(0, h - 1), r(2, 14), g(0, 255);
  for (int k = 0; k < blobs; ++k) cv::circle(img, {x(rng), y(rng)}, r(rng), cv::Scalar(g(rng)), cv::FILLED);
  for (int k = 0; k < lines; ++k) cv::line(img, {x(rng), y(rng)}, {x(rng), y(rng)}, cv::Scalar(g(rng)), 2);
  cv::GaussianBlur(img, img, {0, 0}, 0.8);
  return img;
}

}  // namespace fovea::test
