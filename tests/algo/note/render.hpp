// Test fixtures for the Note tests: BGR images with Notes drawn as projected tori (no image files).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

#include "fovea/algo/core/image_view.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::test {

/// An owned BGR image for tests.
struct BgrImage {
  int width = 0, height = 0;
  std::vector<Bgr8> pixels;
  BgrImage(int w, int h, Bgr8 fill = {60, 60, 60}) : width(w), height(h), pixels(static_cast<std::size_t>(w) * h, fill) {}
  [[nodiscard]] BgrView view() const { return {pixels.data(), width, height}; }
  Bgr8& at(int x, int y) { return pixels[static_cast<std::size_t>(y) * width + x]; }
};

inline constexpr Bgr8 kNoteOrange{0, 90, 230};  // OpenCV HSV (12, 255, 230): inside the seed's range

/// Fills the silhouette of a 2024 Note (torus: centre-line radius 6 in, tube radius 1 in, lying flat on the floor)
/// centred at robot-frame (x_m, y_m) as the camera sees it: surface points projected with geo::project and splatted
/// 2x2. Returns false when part of the ring falls outside the image or behind the camera (not fully in view).
inline bool drawNote(BgrImage& img, const geo::CameraIntrinsics& k, const geo::Pose3d& T_robot_camera, double x_m,
                     double y_m, Bgr8 colour = kNoteOrange) {
  const geo::Pose3d T_camera_robot = T_robot_camera.inverse();
  constexpr double kR = 0.1524, kr = 0.0254;
  bool fully = true;
  const int nu = 900, nv = 32;  // dense enough for 2x2 splats at 640x480 from 0.5 m
  for (int i = 0; i < nu; ++i) {
    const double u = 2 * std::numbers::pi * i / nu;
    for (int j = 0; j < nv; ++j) {
      const double v = 2 * std::numbers::pi * j / nv;
      const geo::Vec3<double> p_robot(x_m + (kR + kr * std::cos(v)) * std::cos(u),
                                      y_m + (kR + kr * std::cos(v)) * std::sin(u), kr + kr * std::sin(v));
      const geo::Vec3<double> p_cam = T_camera_robot * p_robot;
      if (p_cam.z() <= 0.05) { fully = false; continue; }
      const auto px = geo::project<double>(k, p_cam);
      const int x = static_cast<int>(std::lround(px.x())), y = static_cast<int>(std::lround(px.y()));
      if (x < 1 || y < 1 || x + 1 >= img.width - 1 || y + 1 >= img.height - 1) { fully = false; continue; }
      img.at(x, y) = img.at(x + 1, y) = img.at(x, y + 1) = img.at(x + 1, y + 1) = colour;
    }
  }
  return fully;
}

/// Fills an axis-aligned ellipse ring (outer semi-axes a, b; hole scaled by `hole`) directly in pixels.
inline void drawRing(BgrImage& img, double cx, double cy, double a, double b, double hole, Bgr8 colour = kNoteOrange) {
  for (int y = std::max(0, int(cy - b - 1)); y < std::min(img.height, int(cy + b + 2)); ++y)
    for (int x = std::max(0, int(cx - a - 1)); x < std::min(img.width, int(cx + a + 2)); ++x) {
      const double u = (x - cx) / a, v = (y - cy) / b;
      const double r2 = u * u + v * v;
      if (r2 <= 1.0 && r2 >= hole * hole) img.at(x, y) = colour;
    }
}

}  // namespace fovea::test
