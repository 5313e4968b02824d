// A tiny ray-cast scene for the streaming SfM tests and benchmark: a camera sliding sideways (with a slow yaw
// sway) in front of a textured back wall and above a textured floor. Exact truth, no simulator dependency, and
// fast enough (a few ms per 320x240 frame) for tests that also run under qemu.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::test {

struct StreamScene {
  int width_px = 320;
  int height_px = 240;
  double hfov_deg = 70;
  double speed_m = 0.04;      ///< sideways travel per frame
  double sway_deg = 4;        ///< yaw amplitude
  double sway_period = 60;    ///< frames
  double wall_z_m = 6;        ///< back wall plane z = wall_z_m (world, OpenCV axes: x right, y down, z forward)
  double floor_y_m = 1.2;     ///< floor plane y = floor_y_m
  bool rotate_only = false;   ///< the camera stays at the origin and only yaws (no parallax: nothing to map)
  // A whip turn on top of the sway: from frame turn_start, turn_deg_per_frame more yaw each frame for
  // turn_frames frames, all of it at once (no ramp: the constant-velocity prediction is wrong at its first frame).
  int turn_start = -1;
  int turn_frames = 0;
  double turn_deg_per_frame = 0;

  [[nodiscard]] geo::CameraIntrinsics intrinsics() const {
    return geo::intrinsicsFromHfov(width_px, height_px, hfov_deg * 3.14159265358979323846 / 180.0);
  }

  /// Camera -> world of frame i.
  [[nodiscard]] geo::Pose3d T_world_camera(int i) const {
    const double turned = turn_start < 0 ? 0.0 : turn_deg_per_frame * std::clamp(i - turn_start, 0, turn_frames);
    const double yaw =
        sway_deg * 3.14159265358979323846 / 180.0 * std::sin(2 * 3.14159265358979323846 * i / sway_period) +
        turned * 3.14159265358979323846 / 180.0;
    const Eigen::Matrix3d R = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).toRotationMatrix();
    const Eigen::Vector3d c = rotate_only ? Eigen::Vector3d::Zero()
                                          : Eigen::Vector3d(speed_m * i, 0.05 * std::sin(0.1 * i), 0.3 * std::sin(0.02 * i));
    return geo::Pose3d(R, c);
  }

  static double hashNoise(int x, int y, int seed) {
    std::uint32_t h = static_cast<std::uint32_t>(x) * 374761393u + static_cast<std::uint32_t>(y) * 668265263u +
                      static_cast<std::uint32_t>(seed) * 2246822519u;
    h = (h ^ (h >> 13)) * 1274126177u;
    h ^= h >> 16;
    return static_cast<double>(h & 0xffffu) / 65535.0;
  }

  // Value noise (bilinear between hashed lattice values), two octaves: blobs with corners at every scale.
  static double texture(double u, double v, int seed) {
    double sum = 0, amp = 1, norm = 0;
    for (int octave = 0; octave < 2; ++octave) {
      const double fu = std::floor(u), fv = std::floor(v);
      const int iu = static_cast<int>(fu), iv = static_cast<int>(fv);
      const double au = u - fu, av = v - fv;
      const double a = hashNoise(iu, iv, seed + octave), b = hashNoise(iu + 1, iv, seed + octave);
      const double c = hashNoise(iu, iv + 1, seed + octave), d = hashNoise(iu + 1, iv + 1, seed + octave);
      sum += amp * ((a * (1 - au) + b * au) * (1 - av) + (c * (1 - au) + d * au) * av);
      norm += amp;
      amp *= 0.5;
      u *= 2.3;
      v *= 2.3;
    }
    return sum / norm;
  }

  /// Renders frame i into `gray` (width x height, resized on first use).
  void render(int i, std::vector<std::uint8_t>& gray) const {
    gray.resize(static_cast<std::size_t>(width_px) * static_cast<std::size_t>(height_px));
    const geo::CameraIntrinsics k = intrinsics();
    const geo::Pose3d T = T_world_camera(i);
    // Plain doubles in the loop: Eigen expressions are ~30x slower in the debug builds the tests run in.
    double R[9], c[3];
    for (int r = 0; r < 3; ++r) {
      for (int q = 0; q < 3; ++q) R[3 * r + q] = T.R(r, q);
      c[r] = T.t(r);
    }
    for (int y = 0; y < height_px; ++y) {
      const double ry = (y - k.cy) / k.fy;
      std::uint8_t* row = gray.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width_px);
      for (int x = 0; x < width_px; ++x) {
        const double rx = (x - k.cx) / k.fx;
        const double dx = R[0] * rx + R[1] * ry + R[2], dy = R[3] * rx + R[4] * ry + R[5],
                     dz = R[6] * rx + R[7] * ry + R[8];
        double best = 1e30, value = 0.5;
        if (dz > 1e-9) {
          const double t = (wall_z_m - c[2]) / dz;
          if (t > 0 && t < best) {
            best = t;
            value = texture((c[0] + t * dx) / 0.22, (c[1] + t * dy) / 0.22, 1);
          }
        }
        if (dy > 1e-9) {
          const double t = (floor_y_m - c[1]) / dy;
          if (t > 0 && t < best) {
            best = t;
            value = texture((c[0] + t * dx) / 0.12, (c[2] + t * dz) / 0.12, 7);
          }
        }
        row[x] = static_cast<std::uint8_t>(std::clamp(20.0 + 215.0 * value, 0.0, 255.0));
      }
    }
  }
};

}  // namespace fovea::test
