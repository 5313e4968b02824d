// Multi-camera tag fusion (see tag_fusion.hpp). One mutex: an offer copies at most a few dozen observations and
// solves a few tags, well under a millisecond, and camera threads offer at most once per frame each.
#include "fovea/fw/daemon/tag_fusion.hpp"

#include <algorithm>
#include <cstdlib>

namespace fovea::fw {

namespace {
constexpr std::size_t kMaxCameras = 32;  // camera_mask is 32 bits
}

TagFusion::TagFusion(std::size_t cameras, int max_tags, std::int64_t window_us, const tags::EstimatorConfig& config)
    : cameras_(std::min(cameras, kMaxCameras)),
      slots_(cameras_ * kHistory),
      next_slot_(cameras_, 0),
      solver_(max_tags * static_cast<int>(std::min(cameras, kMaxCameras)),
              static_cast<int>(std::min(cameras, kMaxCameras))),
      config_(config),
      window_us_(window_us) {
  for (Slot& slot : slots_) slot.observations = FixedVector<tags::TagObservation>(static_cast<std::size_t>(max_tags));
  views_.reserve(cameras_);
  view_camera_.reserve(cameras_);
}

std::optional<FusedPose> TagFusion::offer(std::size_t camera, const tags::CameraTags& view) {
  if (camera >= cameras_ || view.intrinsics == nullptr) return std::nullopt;
  const std::lock_guard lock(mutex_);
  ++stats_.offers;
  Slot& mine = slots_[camera * kHistory + next_slot_[camera]];
  next_slot_[camera] = static_cast<std::uint8_t>((next_slot_[camera] + 1) % kHistory);
  mine.observations.clear();
  for (const tags::TagObservation& o : view.observations) {
    if (!mine.observations.push_back(o)) break;
  }
  mine.intrinsics = view.intrinsics;
  mine.T_robot_camera = view.T_robot_camera;
  mine.capture_us = view.capture_us;
  mine.has = true;

  // The set: this frame, and of every other camera the frame nearest to it within the window that saw a layout
  // tag. Either side of this frame: a slower camera offers its frame of an instant after a faster one's newer
  // frames.
  auto seesLayoutTag = [](const Slot& s) {
    return std::any_of(s.observations.begin(), s.observations.end(),
                       [](const tags::TagObservation& o) { return o.field_tag != nullptr && o.pose_valid; });
  };
  auto gap = [&](const Slot& s) { return std::abs(s.capture_us - view.capture_us); };
  views_.clear();
  view_camera_.clear();
  std::int64_t oldest_us = view.capture_us, newest_us = view.capture_us;
  for (std::size_t i = 0; i < cameras_; ++i) {
    Slot* best = nullptr;
    if (i == camera) {
      best = &mine;
    } else {
      for (std::size_t h = 0; h < kHistory; ++h) {
        Slot& s = slots_[i * kHistory + h];
        if (s.has && gap(s) <= window_us_ && (best == nullptr || gap(s) < gap(*best))) best = &s;
      }
    }
    if (best == nullptr || !seesLayoutTag(*best)) continue;
    views_.push_back({best->intrinsics, best->T_robot_camera, best->capture_us, best->observations.span()});
    view_camera_.push_back(static_cast<std::uint8_t>(i));
    oldest_us = std::min(oldest_us, best->capture_us);
    newest_us = std::max(newest_us, best->capture_us);
  }
  // Only a set this frame completes: it must take part, and one camera alone is that camera's own pose.
  if (views_.size() < 2 || std::find(view_camera_.begin(), view_camera_.end(), camera) == view_camera_.end()) {
    return std::nullopt;
  }
  ++stats_.solves;
  const tags::FieldPose pose = solver_.solve(views_, config_, tags::PosePrior{}, 2 * window_us_);
  if (!pose.valid) return std::nullopt;
  ++stats_.fused;
  FusedPose fused;
  fused.capture_us = newest_us;
  fused.spread_us = newest_us - oldest_us;
  for (std::uint8_t c : view_camera_) fused.camera_mask |= 1U << c;
  fused.cameras = pose.cameras_used;
  fused.tags_used = pose.tags_used;
  fused.tags_dropped = pose.tags_dropped;
  fused.T_field_robot = pose.T_field_robot;
  fused.std_devs = pose.std_devs;
  if (ring_count_ == kRing) {  // the logger fell behind: the oldest goes
    ring_head_ = (ring_head_ + 1) % kRing;
    --ring_count_;
    ++stats_.dropped;
  }
  ring_[(ring_head_ + ring_count_) % kRing] = fused;
  ++ring_count_;
  return fused;
}

void TagFusion::take(std::vector<FusedPose>& out) {
  const std::lock_guard lock(mutex_);
  for (; ring_count_ > 0; --ring_count_) {
    out.push_back(ring_[ring_head_]);
    ring_head_ = (ring_head_ + 1) % kRing;
  }
}

FusionStats TagFusion::stats() const {
  const std::lock_guard lock(mutex_);
  return stats_;
}

}  // namespace fovea::fw
