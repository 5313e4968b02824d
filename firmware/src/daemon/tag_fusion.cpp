// Multi-camera tag fusion (see tag_fusion.hpp). One mutex: an offer copies at most a few dozen observations and
// solves a few tags, well under a millisecond, and camera threads offer at most once per frame each.
#include "fovea/fw/daemon/tag_fusion.hpp"

#include <algorithm>

namespace fovea::fw {

namespace {
constexpr std::size_t kMaxCameras = 32;  // camera_mask is 32 bits
}

TagFusion::TagFusion(std::size_t cameras, int max_tags, std::int64_t window_us, const tags::EstimatorConfig& config)
    : slots_(std::min(cameras, kMaxCameras)),
      solver_(max_tags * static_cast<int>(std::min(cameras, kMaxCameras)), static_cast<int>(std::min(cameras, kMaxCameras))),
      config_(config),
      window_us_(window_us) {
  for (Slot& slot : slots_) slot.observations = FixedVector<tags::TagObservation>(static_cast<std::size_t>(max_tags));
  views_.reserve(slots_.size());
  view_camera_.reserve(slots_.size());
}

std::optional<FusedPose> TagFusion::offer(std::size_t camera, const tags::CameraTags& view) {
  if (camera >= slots_.size() || view.intrinsics == nullptr) return std::nullopt;
  const std::lock_guard lock(mutex_);
  ++stats_.offers;
  Slot& mine = slots_[camera];
  mine.observations.clear();
  for (const tags::TagObservation& o : view.observations) {
    if (!mine.observations.push_back(o)) break;
  }
  mine.intrinsics = view.intrinsics;
  mine.T_robot_camera = view.T_robot_camera;
  mine.capture_us = view.capture_us;
  mine.has = true;

  // The set: every camera whose latest frame lies within the window of this one and saw a layout tag.
  auto seesLayoutTag = [](const Slot& s) {
    return std::any_of(s.observations.begin(), s.observations.end(),
                       [](const tags::TagObservation& o) { return o.field_tag != nullptr && o.pose_valid; });
  };
  views_.clear();
  view_camera_.clear();
  // Either side of this frame: a slower camera may offer an older frame after a faster one's newer frame.
  std::int64_t oldest_us = view.capture_us, newest_us = view.capture_us;
  for (std::size_t i = 0; i < slots_.size(); ++i) {
    Slot& s = slots_[i];
    const std::int64_t delta_us = s.capture_us - view.capture_us;
    if (!s.has || delta_us > window_us_ || -delta_us > window_us_ || !seesLayoutTag(s)) continue;
    views_.push_back({s.intrinsics, s.T_robot_camera, s.capture_us, s.observations.span()});
    view_camera_.push_back(static_cast<std::uint8_t>(i));
    oldest_us = std::min(oldest_us, s.capture_us);
    newest_us = std::max(newest_us, s.capture_us);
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
