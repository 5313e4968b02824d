// When to take a calibration view from a live camera: the board has been steady for a while and sits in a
// place (position, size or tilt) unlike every view taken so far.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <opencv2/core/types.hpp>
#include <vector>

namespace fovea::calib {

/// Thresholds of the capture policy (defaults for 30 fps and a hand-held board).
struct CapturePolicyConfig {
  int steady_frames = 6;         ///< consecutive still frames before a capture (0.2 s at 30 fps)
  double steady_px = 1.0;        ///< mean corner motion between frames that still counts as still
  double new_position = 0.08;    ///< centroid moved by this fraction of the image diagonal
  double new_size = 0.2;         ///< or the board's apparent size changed by this fraction
  double new_tilt = 0.15;        ///< or its foreshortening (axis ratio of the corner spread) by this much
  int min_corners = 8;           ///< fewer detected corners is "no board"

  friend bool operator==(const CapturePolicyConfig&, const CapturePolicyConfig&) = default;
};

/// What the policy says about a frame.
enum class CaptureDecision : std::uint8_t {
  kNoBoard,     ///< too few corners
  kMoving,      ///< the board moves (or has not been still for long enough)
  kSeenBefore,  ///< still, but too much like a view already taken
  kCapture,     ///< take this frame
};

/// Position, size and foreshortening of a board in one view, for comparing views.
struct BoardFootprint {
  double cx = 0, cy = 0;  ///< centroid, fraction of the diagonal
  double size = 0;        ///< sqrt of the corner spread's covariance determinant, fraction of the diagonal
  double axis_ratio = 1;  ///< minor / major axis of the corner spread (1 = square on, small = tilted)
};

/// The footprint of `corners` in a `width_px` x `height_px` image (corners non-empty).
inline BoardFootprint footprintOf(const std::vector<cv::Point2f>& corners, int width_px, int height_px) {
  const double diag = std::hypot(width_px, height_px);
  double mx = 0, my = 0;
  for (const auto& p : corners) {
    mx += p.x;
    my += p.y;
  }
  const double n = static_cast<double>(corners.size());
  mx /= n;
  my /= n;
  double sxx = 0, syy = 0, sxy = 0;
  for (const auto& p : corners) {
    sxx += (p.x - mx) * (p.x - mx);
    syy += (p.y - my) * (p.y - my);
    sxy += (p.x - mx) * (p.y - my);
  }
  sxx /= n;
  syy /= n;
  sxy /= n;
  // Eigenvalues of the 2x2 covariance.
  const double tr = sxx + syy, det = std::max(0.0, sxx * syy - sxy * sxy);
  const double disc = std::sqrt(std::max(0.0, 0.25 * tr * tr - det));
  const double l1 = 0.5 * tr + disc, l2 = std::max(0.0, 0.5 * tr - disc);
  BoardFootprint f;
  f.cx = mx / diag;
  f.cy = my / diag;
  f.size = std::sqrt(std::sqrt(det)) / diag;
  f.axis_ratio = l1 > 0 ? std::sqrt(l2 / l1) : 1;
  return f;
}

/// Decides, frame by frame, when to capture. Feed every frame's detected corners (in a fixed order, so the
/// same index is the same board corner from frame to frame: chessboard order or ChArUco ids sorted);
/// call accept() when a kCapture frame was kept. Start-up allocation only: the previous corners and the
/// footprints of taken views are held in vectors reserved by the constructor.
class CapturePolicy {
 public:
  CapturePolicy(int width_px, int height_px, CapturePolicyConfig config = {}, std::size_t max_views = 64)
      : width_px_(width_px), height_px_(height_px), config_(config) {
    taken_.reserve(max_views);
    previous_.reserve(1024);
    previous_ids_.reserve(1024);
  }

  /// Classifies a frame with `corners` (and their `ids`, empty for a chessboard).
  CaptureDecision update(const std::vector<cv::Point2f>& corners, const std::vector<int>& ids = {}) {
    if (static_cast<int>(corners.size()) < config_.min_corners) {
      still_frames_ = 0;
      previous_.clear();
      previous_ids_.clear();
      return CaptureDecision::kNoBoard;
    }
    const double motion = meanMotion(corners, ids);
    if (motion <= config_.steady_px) {
      ++still_frames_;
    } else {
      still_frames_ = 0;
    }
    previous_.assign(corners.begin(), corners.end());
    previous_ids_.assign(ids.begin(), ids.end());
    if (still_frames_ < config_.steady_frames) return CaptureDecision::kMoving;
    const BoardFootprint f = footprintOf(corners, width_px_, height_px_);
    for (const BoardFootprint& t : taken_) {
      const bool moved = std::hypot(f.cx - t.cx, f.cy - t.cy) > config_.new_position;
      const bool resized = std::abs(f.size - t.size) > config_.new_size * std::max(t.size, 1e-9);
      const bool tilted = std::abs(f.axis_ratio - t.axis_ratio) > config_.new_tilt;
      if (!moved && !resized && !tilted) return CaptureDecision::kSeenBefore;
    }
    return CaptureDecision::kCapture;
  }

  /// Records that the last kCapture frame was taken (its footprint now blocks look-alikes).
  void accept(const std::vector<cv::Point2f>& corners) {
    if (taken_.size() < taken_.capacity()) taken_.push_back(footprintOf(corners, width_px_, height_px_));
    still_frames_ = 0;
  }

  [[nodiscard]] std::size_t taken() const { return taken_.size(); }

 private:
  // Mean displacement of the corners present in both this and the previous frame (infinite when none are).
  double meanMotion(const std::vector<cv::Point2f>& corners, const std::vector<int>& ids) const {
    double sum = 0;
    int n = 0;
    if (ids.empty()) {
      if (previous_.size() != corners.size() || !previous_ids_.empty()) return INFINITY;
      for (std::size_t i = 0; i < corners.size(); ++i) {
        sum += std::hypot(corners[i].x - previous_[i].x, corners[i].y - previous_[i].y);
        ++n;
      }
    } else {
      for (std::size_t i = 0; i < ids.size(); ++i) {
        const auto it = std::find(previous_ids_.begin(), previous_ids_.end(), ids[i]);
        if (it == previous_ids_.end()) continue;
        const auto& q = previous_[static_cast<std::size_t>(it - previous_ids_.begin())];
        sum += std::hypot(corners[i].x - q.x, corners[i].y - q.y);
        ++n;
      }
    }
    return n > 0 ? sum / n : INFINITY;
  }

  int width_px_, height_px_;
  CapturePolicyConfig config_;
  std::vector<BoardFootprint> taken_;
  std::vector<cv::Point2f> previous_;
  std::vector<int> previous_ids_;
  int still_frames_ = 0;
};

}  // namespace fovea::calib
