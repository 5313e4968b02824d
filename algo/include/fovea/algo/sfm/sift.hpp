// fovea's SIFT (Lowe, "Distinctive image features from scale-invariant keypoints", IJCV 2004): a float
// difference-of-Gaussians scale space, its extrema refined to sub-pixel and sub-scale, one keypoint per dominant
// gradient orientation, and the 4 x 4 x 8 gradient-histogram descriptor as bytes.
//
// Why not OpenCV's: with the low contrast threshold offline SfM needs (0.01), OpenCV's integer pre-filter rounds
// to 0, so every pixel of every DoG layer goes through its scalar 26-neighbour test, and every extremum gets an
// orientation before the keypoint cap drops most of them; its scale space is allocated afresh for every call.
// Here the neighbour test is a vectorised row scan behind the pre-filter Lowe describes (half the contrast
// threshold, a block of samples at a time), only the caller's `keep` rectangle (and the few samples a
// refinement can move) is searched, keypoints outside it are dropped before their orientation, only the capped
// strongest are described, the scale space lives in one buffer reused across calls, and its blurs are fovea's
// own (gaussian_blur.hpp: OpenCV 4.6's float row filter chains each output's taps on one accumulator).
//
// Coordinates: pixel centres at integers. The 2x upsampled first octave's pixel u is input pixel u / 2 - 0.25
// (linear interpolation that keeps pixel centres), and each octave takes every second pixel of the one before,
// so octave o's pixel u is input pixel u * 2^o / 2 - 0.25, exactly; keypoints are reported in input pixels.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::sfm {

struct SiftOptions {
  int octave_layers = 3;     ///< S: DoG layers searched per octave (S + 3 Gaussian images)
  double sigma = 1.6;        ///< the first octave's base blur, in its own pixels
  double contrast = 0.01;    ///< |DoG| at the refined extremum, intensities in [0, 1], times S, must reach this
  double edge_ratio = 10.0;  ///< principal-curvature ratio above which an extremum is an edge and dropped
  bool upsample = true;      ///< first octave -1 (the image upsampled 2x) or 0 (the image itself)
  int max_keypoints = 0;     ///< keep and describe at most this many, the strongest; 0: all
};

struct SiftKeypoint {
  float x_px = 0, y_px = 0;  ///< in the input image's pixels
  float sigma_px = 0;        ///< the keypoint's scale (the blur it was found at), in input pixels
  float angle_rad = 0;       ///< dominant gradient orientation, counter-clockwise with y up, [0, 2 pi)
  float response = 0;        ///< |DoG| at the refined extremum
  // Where it was found, for its descriptor: octave, integer layer, octave pixels, octave scale.
  std::int16_t octave = 0, layer = 0;
  float x_oct = 0, y_oct = 0, sigma_oct = 0;
};

/// Detects and describes; holds the scale space between calls, so a second call on an image no larger
/// allocates no scale space (it is the memory: ~15 MB for a 640x480 image's tile). The job list, the keypoint
/// lists and the descriptor rows are small and allocated per call: it is for `fovea sfm`; the streaming path
/// does not use SIFT.
class SiftExtractor {
 public:
  /// Keypoints of an 8-bit grey image whose position (floored) lies in `keep` (image pixels), the
  /// options.max_keypoints strongest of them, each with a 128-byte descriptor row in `descriptors`.
  [[nodiscard]] Status extract(const cv::Mat& gray, const cv::Rect& keep, const SiftOptions& options,
                               std::vector<SiftKeypoint>& keypoints, cv::Mat& descriptors);

  /// Floats the scale space holds now (for the arena report and tests).
  [[nodiscard]] std::size_t scaleSpaceFloats() const { return storage_.size(); }

  static constexpr int kDescriptorBytes = 128;

 private:
  struct Octave {
    int w = 0, h = 0;
    std::size_t gauss = 0;  // offset into storage_ of its Gaussian layer 0 (S + 3 layers; the DoG is not stored)
  };
  [[nodiscard]] float* gauss(int o, int layer) {
    return storage_.data() + octaves_[static_cast<std::size_t>(o)].gauss +
           static_cast<std::size_t>(layer) * area(o);
  }
  [[nodiscard]] std::size_t area(int o) const {
    const Octave& oc = octaves_[static_cast<std::size_t>(o)];
    return static_cast<std::size_t>(oc.w) * static_cast<std::size_t>(oc.h);
  }
  void buildScaleSpace(const cv::Mat& gray, const SiftOptions& options);
  void findExtrema(const cv::Rect& keep, const SiftOptions& options);

  std::vector<float> storage_;
  cv::Mat input_;  // the input in float, before the upsampling
  std::vector<Octave> octaves_;
  std::vector<std::vector<SiftKeypoint>> found_;  // per scan job, merged in job order (deterministic)
  std::vector<SiftKeypoint> all_;
};

}  // namespace fovea::sfm
