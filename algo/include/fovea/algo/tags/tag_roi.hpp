// Region-of-interest tag search: the image boxes where the layout's tags should be, predicted from the last
// field pose, so the detector can search them at full resolution instead of scanning the whole (decimated) frame.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/core/image_view.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/algo/tags/ippe_square.hpp"
#include "fovea/algo/tags/tag_detection.hpp"

namespace fovea::tags {

/// ROI mode settings (`--set tags.roi=true`, `tags.roi_*`).
struct RoiConfig {
  bool enabled = false;
  int full_every = 10;        ///< a full decimated scan every this many frames (1: every frame, ROI mode off)
  double margin = 0.6;        ///< each predicted box grows by this fraction of its larger side on every side
  int min_margin_px = 24;     ///< and by at least this many pixels (motion between frames)
  float decimate = 1.0F;      ///< libapriltag's quad decimation inside the regions (1: full resolution)
  int max_regions = 8;        ///< regions searched per frame; more predicted tags than this: a full scan
  /// A frame whose predicted view holds no tag is not searched at all (until the next full scan) when the pose
  /// behind the prediction is at most this old; older, it gets a full scan. 0: always scan. Short by default:
  /// an empty prediction from a stale pose must not hide a tag the robot has since turned towards.
  double skip_max_age_s = 0.1;
  /// Tags predicted smaller than this (the larger side of their box, pixels) are not predicted: no detector
  /// finds a 36h11 tag under ~2 px per cell, so such a tag neither needs a region nor forces a full scan.
  int min_tag_px = 12;
  /// The skip may also come from the newest robot pose of any camera (the daemon shares it), not only this one's.
  bool shared_pose = true;
  /// With no fresh pose at all, once two full scans in a row found no tag, only every this many frames is
  /// scanned (1: every frame): six cameras facing nothing would otherwise all run libapriltag's dearest call on
  /// every frame. A tag coming into such a view is found at most idle_every - 1 frames later.
  int idle_every = 3;

  friend bool operator==(const RoiConfig&, const RoiConfig&) = default;
};

[[nodiscard]] inline Status validate(const RoiConfig& c) {
  if (c.full_every < 1 || c.full_every > 1000) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.roi_full_every must be 1..1000", "%d", c.full_every));
  }
  if (!(c.margin >= 0 && c.margin <= 10)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.roi_margin must be 0..10", "%g", c.margin));
  }
  if (c.min_margin_px < 0 || c.min_margin_px > 1000) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "tags.roi_min_margin_px must be 0..1000", "%d", c.min_margin_px));
  }
  if (!(c.decimate >= 1.0F) || !std::isfinite(c.decimate)) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "tags.roi_decimate must be >= 1", "%g", static_cast<double>(c.decimate)));
  }
  if (c.idle_every < 1 || c.idle_every > 1000) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.roi_idle_every must be 1..1000", "%d", c.idle_every));
  }
  if (c.max_regions < 1 || c.max_regions > 64) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.roi_max_regions must be 1..64", "%d", c.max_regions));
  }
  if (c.min_tag_px < 0 || c.min_tag_px > 1000) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.roi_min_tag_px must be 0..1000", "%d", c.min_tag_px));
  }
  if (!(c.skip_max_age_s >= 0 && c.skip_max_age_s <= 10)) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "tags.roi_skip_max_age_s must be 0..10", "%g", c.skip_max_age_s));
  }
  return {};
}

/// True when two boxes overlap or touch.
[[nodiscard]] constexpr bool touches(const PixelRect& a, const PixelRect& b) {
  return a.x <= b.x + b.width && b.x <= a.x + a.width && a.y <= b.y + b.height && b.y <= a.y + a.height;
}

[[nodiscard]] constexpr PixelRect unite(const PixelRect& a, const PixelRect& b) {
  const int x0 = std::min(a.x, b.x), y0 = std::min(a.y, b.y);
  const int x1 = std::max(a.x + a.width, b.x + b.width), y1 = std::max(a.y + a.height, b.y + b.height);
  return {x0, y0, x1 - x0, y1 - y0};
}

/// Grows the box [x0, x1] x [y0, y1] (a tag's corners) by the margins, clamps it to the frame, and adds it to
/// `out`, merged with every box it touches (so no tag is searched, or found, twice). A box that is only a sliver
/// of the frame is dropped. False when more than `out`'s capacity or `config.max_regions` would be needed.
inline bool addTagRegion(double x0, double y0, double x1, double y1, int width, int height, const RoiConfig& config,
                         FixedVector<PixelRect>& out) {
  const double grow = std::max(config.margin * std::max(x1 - x0, y1 - y0), static_cast<double>(config.min_margin_px));
  const int bx0 = static_cast<int>(std::floor(std::max(0.0, x0 - grow)));
  const int by0 = static_cast<int>(std::floor(std::max(0.0, y0 - grow)));
  const int bx1 = static_cast<int>(std::ceil(std::min(static_cast<double>(width), x1 + grow + 1)));
  const int by1 = static_cast<int>(std::ceil(std::min(static_cast<double>(height), y1 + grow + 1)));
  if (bx1 - bx0 < 8 || by1 - by0 < 8) return true;  // outside the frame (or a sliver of it)
  PixelRect box{bx0, by0, bx1 - bx0, by1 - by0};
  // Merge with every box it touches, repeatedly (a merged box may reach further ones).
  bool merged = true;
  while (merged) {
    merged = false;
    for (std::size_t j = 0; j < out.size(); ++j) {
      if (touches(box, out[j])) {
        box = unite(box, out[j]);
        out[j] = out.back();
        out.pop_back();
        merged = true;
        break;
      }
    }
  }
  return static_cast<int>(out.size()) < config.max_regions && out.push_back(box);
}

/// Full resolution over more than a quarter of the frame costs more than a decimated full scan.
[[nodiscard]] inline bool regionsWorthIt(const FixedVector<PixelRect>& regions, int width, int height) {
  std::int64_t area_px = 0;
  for (const PixelRect& r : regions) area_px += static_cast<std::int64_t>(r.width) * r.height;
  return 4 * area_px <= static_cast<std::int64_t>(width) * height;
}

/// The boxes of a `width` x `height` frame where the layout's tags project from `T_field_camera` (OpenCV camera
/// frame): each facing tag in front of the camera with a corner in the image, its corners' bounding box grown by
/// the margins, clamped to the frame; overlapping boxes merged (so no tag is searched, or found, twice); tags
/// with a corner well outside the field of view, or smaller than `config.min_tag_px`, skipped. Returns false when more than `out`'s capacity (or
/// `config.max_regions`) would be needed, or the regions cover more than a quarter of the frame: the caller
/// scans the whole frame. Allocation-free.
inline bool predictTagRegions(const geo::CameraIntrinsics& k, const geo::Pose3d& T_field_camera,
                              const geo::FieldLayout& layout, double tag_size_m, int width, int height,
                              const RoiConfig& config, FixedVector<PixelRect>& out) {
  out.clear();
  const geo::Pose3d T_camera_field = T_field_camera.inverse();
  // Corners well outside the field of view are skipped before projecting: the distortion polynomial folds
  // back out there and would put them anywhere in the image.
  const double max_xn = 1.5 * std::max(k.cx, width - 1 - k.cx) / k.fx;
  const double max_yn = 1.5 * std::max(k.cy, height - 1 - k.cy) / k.fy;
  for (const geo::FieldTag& tag : layout.tags) {
    // Facing the camera: the tag's +X (out of its face) points toward the camera's side.
    const geo::Vec3<double> to_camera = T_field_camera.t - tag.T_field_tag.t;
    if (tag.T_field_tag.R.col(0).dot(to_camera) <= 0) continue;
    double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
    bool behind = false;
    for (int i = 0; i < 4; ++i) {
      const geo::Vec3<double> p = T_camera_field * (tag.T_field_tag * tagCorner(i, tag_size_m));
      if (p.z() < 0.05 || std::abs(p.x() / p.z()) > max_xn || std::abs(p.y() / p.z()) > max_yn) {
        behind = true;
        break;
      }
      const geo::Vec2<double> px = geo::project<double>(k, p);
      x0 = std::min(x0, px.x());
      y0 = std::min(y0, px.y());
      x1 = std::max(x1, px.x());
      y1 = std::max(y1, px.y());
    }
    if (behind || !std::isfinite(x0) || !std::isfinite(y0) || !std::isfinite(x1) || !std::isfinite(y1)) continue;
    if (std::max(x1 - x0, y1 - y0) < config.min_tag_px) continue;  // too small to detect
    if (!addTagRegion(x0, y0, x1, y1, width, height, config, out)) return false;
  }
  return regionsWorthIt(out, width, height);
}

/// A tag seen in a frame: its corners' bounding box and how fast that box moved in the image (from the same tag
/// in the frame before; zero when it was not there).
struct SeenTag {
  int id = -1;
  double x0_px = 0, y0_px = 0, x1_px = 0, y1_px = 0;
  double vx_px_per_s = 0, vy_px_per_s = 0;
};

/// A frame's detections as SeenTags (their corners' bounding boxes), with velocities from `before` (the previous
/// frame's, `dt_s` earlier; none when dt_s is not in (0, max_dt_s]: a velocity from a stale frame predicts
/// nothing). Allocation-free.
inline void trackSeenTags(std::span<const TagDetection> detections, std::span<const SeenTag> before, double dt_s,
                          double max_dt_s, FixedVector<SeenTag>& out) {
  out.clear();
  for (const TagDetection& d : detections) {
    SeenTag t;
    t.id = d.id;
    t.x0_px = t.x1_px = d.corners_px[0].x();
    t.y0_px = t.y1_px = d.corners_px[0].y();
    for (const auto& p : d.corners_px) {
      t.x0_px = std::min(t.x0_px, p.x());
      t.y0_px = std::min(t.y0_px, p.y());
      t.x1_px = std::max(t.x1_px, p.x());
      t.y1_px = std::max(t.y1_px, p.y());
    }
    if (dt_s > 0 && dt_s <= max_dt_s) {
      for (const SeenTag& b : before) {
        if (b.id != t.id) continue;
        t.vx_px_per_s = 0.5 * ((t.x0_px + t.x1_px) - (b.x0_px + b.x1_px)) / dt_s;
        t.vy_px_per_s = 0.5 * ((t.y0_px + t.y1_px) - (b.y0_px + b.y1_px)) / dt_s;
        break;
      }
    }
    (void)out.push_back(t);
  }
}

/// Where `t` is expected `dt_s` after it was seen, moving on at its image velocity.
[[nodiscard]] inline SeenTag extrapolated(const SeenTag& t, double dt_s) {
  SeenTag e = t;
  const double dx = t.vx_px_per_s * dt_s, dy = t.vy_px_per_s * dt_s;
  e.x0_px += dx;
  e.x1_px += dx;
  e.y0_px += dy;
  e.y1_px += dy;
  return e;
}

/// Adds, for each tag seen `dt_s` ago (the last frame's), the box covering both where it was and where its
/// velocity takes it, grown by the margins and merged like predicted ones: at 30 fps a tag is found next near
/// where it was, whether or not a pose came of it (a lone tag whose pose was refused) and whatever a stale or
/// wrong pose predicts; a wrong velocity (a robot that stopped) still leaves where it was covered. Same return
/// as predictTagRegions.
inline bool addSeenTagRegions(std::span<const SeenTag> seen, double dt_s, int width, int height,
                              const RoiConfig& config, FixedVector<PixelRect>& out) {
  for (const SeenTag& t : seen) {
    const SeenTag e = extrapolated(t, dt_s);
    if (!addTagRegion(std::min(t.x0_px, e.x0_px), std::min(t.y0_px, e.y0_px), std::max(t.x1_px, e.x1_px),
                      std::max(t.y1_px, e.y1_px), width, height, config, out)) {
      return false;
    }
  }
  return regionsWorthIt(out, width, height);
}

}  // namespace fovea::tags
