// Test fixture: renders AprilTags into gray images at exactly known corners (OpenCV pixel convention).
#pragma once

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag36h11.h>

#include <array>
#include <cstdlib>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <utility>
#include <vector>

#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/tags/ippe_square.hpp"

namespace fovea::test {

/// A family's tag images, made once (libapriltag's apriltag_to_image).
class TagImages {
 public:
  explicit TagImages(bool family_16h5 = false)
      : fam_(family_16h5 ? tag16h5_create() : tag36h11_create()), is16h5_(family_16h5) {}
  ~TagImages() {
    if (is16h5_) {
      tag16h5_destroy(fam_);
    } else {
      tag36h11_destroy(fam_);
    }
  }
  TagImages(const TagImages&) = delete;
  TagImages& operator=(const TagImages&) = delete;

  /// The tag as an 8-bit image, white margin included (total_width square).
  [[nodiscard]] cv::Mat image(int id) const {
    image_u8_t* im = apriltag_to_image(fam_, id);
    cv::Mat out(im->height, im->width, CV_8UC1);
    for (int y = 0; y < im->height; ++y) {
      for (int x = 0; x < im->width; ++x) out.at<std::uint8_t>(y, x) = im->buf[y * im->stride + x];
    }
    // image_u8_destroy is not exported by Debian's libapriltag 3.3; it is these two frees.
    std::free(im->buf);
    std::free(im);
    return out;
  }
  [[nodiscard]] int borderOffset() const { return (fam_->total_width - fam_->width_at_border) / 2; }
  [[nodiscard]] int totalWidth() const { return fam_->total_width; }

 private:
  apriltag_family_t* fam_;
  bool is16h5_;
};

/// Draws `tag` (from TagImages::image, possibly edited) into `canvas` so that its outer black-border corners
/// land exactly on `corners_px` (libapriltag order: bottom-left, bottom-right, top-right, top-left of the
/// upright tag; OpenCV pixel convention). Antialiased by 4x supersampling and area averaging.
inline void drawTag(cv::Mat& canvas, const cv::Mat& tag, int border_offset,
                    const std::array<geo::Vec2<double>, 4>& corners_px) {
  constexpr int kS = 4;
  const double lo = border_offset - 0.5, hi = tag.cols - border_offset - 0.5;
  const std::array<cv::Point2f, 4> src = {cv::Point2f(float(lo), float(hi)), cv::Point2f(float(hi), float(hi)),
                                          cv::Point2f(float(hi), float(lo)), cv::Point2f(float(lo), float(lo))};
  // Bounding box of the tag (with its white margin) in the canvas, rendered at kS x.
  const double margin = (tag.cols / double(tag.cols - 2 * border_offset));
  double minx = 1e9, miny = 1e9, maxx = -1e9, maxy = -1e9;
  geo::Vec2<double> c = (corners_px[0] + corners_px[1] + corners_px[2] + corners_px[3]) / 4.0;
  for (const auto& p : corners_px) {
    const geo::Vec2<double> q = c + (p - c) * margin * 1.2;
    minx = std::min(minx, q.x());
    miny = std::min(miny, q.y());
    maxx = std::max(maxx, q.x());
    maxy = std::max(maxy, q.y());
  }
  const int x0 = std::max(0, int(std::floor(minx)) - 2), y0 = std::max(0, int(std::floor(miny)) - 2);
  const int x1 = std::min(canvas.cols, int(std::ceil(maxx)) + 3), y1 = std::min(canvas.rows, int(std::ceil(maxy)) + 3);
  if (x1 <= x0 || y1 <= y0) return;
  std::array<cv::Point2f, 4> dst;
  for (int i = 0; i < 4; ++i) {
    dst[std::size_t(i)] = cv::Point2f(float(kS * (corners_px[std::size_t(i)].x() - x0) + (kS - 1) / 2.0),
                                      float(kS * (corners_px[std::size_t(i)].y() - y0) + (kS - 1) / 2.0));
  }
  const cv::Mat H = cv::getPerspectiveTransform(src.data(), dst.data());
  cv::Mat roi = canvas(cv::Rect(x0, y0, x1 - x0, y1 - y0));
  cv::Mat big;
  cv::resize(roi, big, cv::Size(roi.cols * kS, roi.rows * kS), 0, 0, cv::INTER_NEAREST);
  cv::warpPerspective(tag, big, H, big.size(), cv::INTER_NEAREST, cv::BORDER_TRANSPARENT);
  cv::resize(big, roi, roi.size(), 0, 0, cv::INTER_AREA);
}

/// Projects the corners of a tag of edge `size_m` at T_camera_tag (WPILib tag frame) into pixels.
inline std::array<geo::Vec2<double>, 4> projectTag(const geo::CameraIntrinsics& k, const geo::Pose3d& T_camera_tag,
                                                    double size_m) {
  std::array<geo::Vec2<double>, 4> out;
  for (int i = 0; i < 4; ++i) out[std::size_t(i)] = geo::project<double>(k, T_camera_tag * tags::tagCorner(i, size_m));
  return out;
}

/// An OpenCV-axes camera at `eye` looking at `target`, level (its x axis horizontal), in the frame both are in.
inline geo::Pose3d lookingAt(const geo::Vec3<double>& eye, const geo::Vec3<double>& target) {
  const geo::Vec3<double> z = (target - eye).normalized();
  const geo::Vec3<double> x = z.cross(geo::Vec3<double>(0, 0, 1)).normalized();
  geo::Mat3<double> R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return geo::Pose3d(R, eye);
}

}  // namespace fovea::test
