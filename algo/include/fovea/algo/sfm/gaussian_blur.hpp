// A separable Gaussian blur of float images, by rows of the output, for SIFT's scale space (sift.cpp).
// Why fovea's own: OpenCV 4.6's float row filter runs each output vector's taps on one accumulator, a
// multiply-add's latency apart, and was most of the scale space's time; this one keeps the kernel's symmetry and
// the taps of a pass in registers (docs/SFM.md, "Session 19": a 640x480 image's SIFT 31.5 -> 27.5 ms).
#pragma once

#include <array>

namespace fovea::sfm {

/// The largest kernel radius gaussianHalfKernel() gives (sigma up to 32).
inline constexpr int kGaussianMaxRadius = 128;

/// OpenCV's size rule for a float image's Gaussian (cv::GaussianBlur: 4 sigma each side, odd) and the kernel's
/// half: taps[0] the centre, taps[k] the weight at +-k, summing to 1 over the whole kernel. Returns the radius
/// r, taps[0..r] written; sigma must be in (0, 32].
int gaussianHalfKernel(double sigma, std::array<float, kGaussianMaxRadius + 1>& taps);

/// Rows [y0, y1) of `dst` = `src` blurred by the kernel of radius r (taps[0..r], gaussianHalfKernel), both
/// dense w x h float images and distinct; rows outside [y0, y1) of src are read as the blur needs them, so
/// stripes of rows on several threads give the whole-image blur to the bit. Borders reflect without repeating
/// the edge (BORDER_REFLECT_101, OpenCV's default). `row`: scratch of at least w + 2 r floats. Allocates
/// nothing; on x86-64 an AVX2 build of it runs where the CPU has AVX2 (the same bits: no FMA contraction).
void gaussianBlurRows(const float* src, float* dst, int w, int h, int y0, int y1, const float* taps, int r, float* row);

}  // namespace fovea::sfm
