// fovea's Gaussian blur (gaussian_blur.hpp) against OpenCV's float GaussianBlur, which SIFT's scale space used
// before: the same kernel, the same borders, within float rounding; and stripes of rows give the whole blur.
#include "fovea/algo/sfm/gaussian_blur.hpp"

#include <catch2/catch.hpp>
#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace {

cv::Mat randomImage(int w, int h, std::uint64_t seed) {
  cv::Mat m(h, w, CV_32F);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0.0, 1.0);
  return m;
}

cv::Mat foveaBlur(const cv::Mat& src, double sigma, int stripes) {
  std::array<float, fovea::sfm::kGaussianMaxRadius + 1> taps{};
  const int r = fovea::sfm::gaussianHalfKernel(sigma, taps);
  cv::Mat dst(src.size(), CV_32F, cv::Scalar(-1));
  std::vector<float> row(static_cast<std::size_t>(src.cols + 2 * r));
  for (int k = 0; k < stripes; ++k) {
    const int y0 = src.rows * k / stripes, y1 = src.rows * (k + 1) / stripes;
    fovea::sfm::gaussianBlurRows(src.ptr<float>(), dst.ptr<float>(), src.cols, src.rows, y0, y1, taps.data(), r,
                                 row.data());
  }
  return dst;
}

}  // namespace

TEST_CASE("the half kernel is OpenCV's float Gaussian", "[algo][sfm]") {
  std::array<float, fovea::sfm::kGaussianMaxRadius + 1> taps{};
  for (const double sigma : {0.3, 1.226, 1.6, 3.09, 5.0, 32.0}) {
    const int r = fovea::sfm::gaussianHalfKernel(sigma, taps);
    const int ksize = cvRound(sigma * 4 * 2 + 1) | 1;
    REQUIRE(2 * r + 1 == ksize);
    const cv::Mat cvk = cv::getGaussianKernel(ksize, sigma, CV_64F);
    double sum = 0;
    for (int k = -r; k <= r; ++k) {
      sum += taps[static_cast<std::size_t>(std::abs(k))];
      CHECK(taps[static_cast<std::size_t>(std::abs(k))] == Approx(cvk.at<double>(k + r)).margin(1e-7));
    }
    CHECK(sum == Approx(1.0).margin(1e-6));
  }
}

TEST_CASE("fovea's blur matches OpenCV's float GaussianBlur, borders included", "[algo][sfm]") {
  // The radii SIFT's default scale space uses (5, 6, 8, 10, 13, compiled in) and others (1, 3, 7, 20: the general
  // path);
  // images down to narrower than the kernel (reflected more than once) and a single row or column.
  const std::vector<double> sigmas = {0.3, 0.8, 1.25, 1.226, 1.545, 1.8, 1.946, 2.452, 3.09, 5.0};
  const std::vector<cv::Size> sizes = {{203, 117}, {64, 48}, {17, 13}, {5, 4}, {1, 9}, {9, 1}};
  for (const cv::Size& size : sizes) {
    const cv::Mat src = randomImage(size.width, size.height, 7 + static_cast<std::uint64_t>(size.area()));
    for (const double sigma : sigmas) {
      cv::Mat want;
      cv::GaussianBlur(src, want, cv::Size(), sigma, sigma, cv::BORDER_REFLECT_101);
      const cv::Mat got = foveaBlur(src, sigma, 1);
      const double diff = cv::norm(got, want, cv::NORM_INF);
      INFO("size " << size.width << "x" << size.height << ", sigma " << sigma);
      CHECK(diff < 2e-6);
    }
  }
}

TEST_CASE("fovea's blur in stripes of rows is the whole-image blur to the bit", "[algo][sfm]") {
  const cv::Mat src = randomImage(150, 97, 3);
  for (const double sigma : {1.226, 3.09, 5.0}) {
    const cv::Mat whole = foveaBlur(src, sigma, 1);
    for (const int stripes : {2, 5, 97}) {
      const cv::Mat striped = foveaBlur(src, sigma, stripes);
      CHECK(cv::norm(striped, whole, cv::NORM_INF) == 0.0);
    }
  }
}
