// The NT4 publisher: triple-buffered hand-over from capture threads, topic registration per set, and the
// per-frame encoding of fovea's, the seed team's, Limelight's and PhotonVision's topics.
#include "fovea/fw/nt4/publisher.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>

#include "fovea/hal/clock.hpp"

namespace fovea::fw::nt4 {

void SnapshotSlot::write(const CameraSnapshot& snapshot, std::int64_t enqueue_us) {
  buffers_[back_] = snapshot;
  enqueue_us_[back_] = enqueue_us;
  const std::uint8_t previous = middle_.exchange(static_cast<std::uint8_t>(back_ | kFresh), std::memory_order_acq_rel);
  if ((previous & kFresh) != 0) replaced_.fetch_add(1, std::memory_order_relaxed);
  back_ = static_cast<std::uint8_t>(previous & 0x3);
}

const CameraSnapshot* SnapshotSlot::take(std::int64_t& enqueue_us) {
  if ((middle_.load(std::memory_order_acquire) & kFresh) == 0) return nullptr;
  const std::uint8_t previous = middle_.exchange(front_, std::memory_order_acq_rel);
  front_ = static_cast<std::uint8_t>(previous & 0x3);
  enqueue_us = enqueue_us_[front_];
  return &buffers_[front_];
}

namespace {

/// Encoded size of a double array of n elements: type 1 + array header 3 + 9 per double, plus margin.
constexpr std::size_t doublesBytes(std::size_t n) { return 16 + 9 * n; }

}  // namespace

struct Publisher::CameraState {
  PublisherCamera config;
  SnapshotSlot slot;
  std::int64_t heartbeat = 0;
  int input_orientation = -1;

  // fovea's set
  int f_has_pose = -1, f_pose = -1, f_pose2d = -1, f_std = -1, f_tag_count = -1, f_tag_ids = -1, f_tags = -1;
  int f_note_count = -1, f_notes = -1, f_note_best = -1, f_sfm_state = -1, f_sfm_points = -1, f_sfm_pose = -1;
  int f_fps = -1;
  int f_latency = -1, f_heartbeat = -1, f_capture_local = -1;
  // seed set (fps shared with fovea's)
  int s_rx = -1, s_ry = -1, s_theta = -1, s_ntags = -1, s_fps = -1, s_time = -1;
  // Limelight
  int l_tv = -1, l_tx = -1, l_ty = -1, l_txnc = -1, l_tync = -1, l_ta = -1, l_tid = -1, l_tl = -1, l_cl = -1;
  int l_hb = -1, l_botpose = -1, l_blue = -1, l_red = -1, l_target_cam = -1, l_cam_target = -1, l_raw = -1;
  // PhotonVision
  int p_raw = -1, p_heartbeat = -1, p_latency = -1, p_has = -1, p_yaw = -1, p_pitch = -1, p_area = -1;
  int p_skew = -1, p_pose = -1;

  // Scratch, sized once.
  std::array<double, 8 * CameraSnapshot::kMaxTags> tags_scratch{};
  std::array<std::int64_t, CameraSnapshot::kMaxTags> ids_scratch{};
  std::array<double, 5 * CameraSnapshot::kMaxNotes> notes_scratch{};
  std::array<double, kLimelightBotposeMax> botpose_scratch{};
  std::array<std::uint8_t, kPhotonResultMaxBytes> photon_scratch{};
};

Publisher::Publisher(PublisherOptions options) : options_(std::move(options)) {}

Publisher::~Publisher() { stop(); }

Expected<std::unique_ptr<Publisher>> Publisher::create(PublisherOptions options) {
  if (options.cameras.empty()) return fail(Errc::kInvalidConfig, "NT4 publisher needs at least one camera");
  std::set<std::string> names;
  for (const PublisherCamera& c : options.cameras) {
    if (c.name.empty()) return fail(Errc::kInvalidConfig, "NT4 publisher camera with an empty name");
    if (!names.insert(c.name).second) {
      return std::unexpected(
          makeError(Errc::kInvalidConfig, "NT4 publisher camera name used twice", "camera '%s'", c.name.c_str()));
    }
  }
  std::unique_ptr<Publisher> p(new Publisher(std::move(options)));
  p->client_ = std::make_unique<Client>(p->options_.client);
  p->registerTopics();
  Publisher* raw = p.get();
  p->client_->setPump([raw](ClientCore& core, std::int64_t now) { raw->pump(core, now); });
  return p;
}

void Publisher::registerTopics() {
  ClientCore& core = client_->core();
  auto add = [&](const std::string& name, std::string_view type, std::size_t bytes,
                 nlohmann::json props = nlohmann::json::object()) {
    return core.addTopic(TopicSpec{name, std::string(type), std::move(props), bytes});
  };
  bool any_photon = false;
  for (const PublisherCamera& config : options_.cameras) {
    auto cam = std::make_unique<CameraState>();
    cam->config = config;
    CameraState& c = *cam;
    const std::string f = "/fovea/" + config.name + "/";
    if (config.sets.fovea) {
      c.f_has_pose = add(f + "has_pose", "boolean", 8);
      c.f_pose = add(f + "robot_pose", "double[]", doublesBytes(7));
      c.f_pose2d = add(f + "robot_pose2d", "double[]", doublesBytes(3));
      c.f_std = add(f + "std_devs", "double[]", doublesBytes(6));
      c.f_tag_count = add(f + "tag_count", "int", 16);
      c.f_tag_ids = add(f + "tag_ids", "int[]", 16 + 9 * CameraSnapshot::kMaxTags);
      c.f_tags = add(f + "tags", "double[]", doublesBytes(8 * CameraSnapshot::kMaxTags));
      c.f_note_count = add(f + "note_count", "int", 16);
      c.f_notes = add(f + "notes", "double[]", doublesBytes(5 * CameraSnapshot::kMaxNotes));
      c.f_note_best = add(f + "note_best", "double[]", doublesBytes(4));
      c.f_sfm_state = add(f + "sfm_state", "int", 16);
      c.f_sfm_points = add(f + "sfm_map_points", "int", 16);
      c.f_sfm_pose = add(f + "sfm_robot_pose", "double[]", doublesBytes(7));
      c.f_latency = add(f + "latency_ms", "double", 16);
      c.f_heartbeat = add(f + "heartbeat", "int", 16);
      c.f_capture_local = add(f + "capture_local_us", "int", 16);
    }
    if (config.sets.fovea || config.sets.seed) c.f_fps = add(f + "fps", "double", 16);
    if (config.sets.seed) {
      c.s_rx = add(f + "rx", "double", 16);
      c.s_ry = add(f + "ry", "double", 16);
      c.s_theta = add(f + "theta", "double", 16);
      c.s_ntags = add(f + "ntags", "int", 16);
      c.s_time = add(f + "time", "double", 16);
    }
    const std::string l =
        "/limelight-" + (config.sets.limelight_name.empty() ? config.name : config.sets.limelight_name) + "/";
    if (config.robot_inputs) c.input_orientation = core.addInput(l + "robot_orientation_set");
    if (config.sets.limelight) {
      c.l_tv = add(l + "tv", "double", 16);
      c.l_tx = add(l + "tx", "double", 16);
      c.l_ty = add(l + "ty", "double", 16);
      c.l_txnc = add(l + "txnc", "double", 16);
      c.l_tync = add(l + "tync", "double", 16);
      c.l_ta = add(l + "ta", "double", 16);
      c.l_tid = add(l + "tid", "double", 16);
      c.l_tl = add(l + "tl", "double", 16);
      c.l_cl = add(l + "cl", "double", 16);
      c.l_hb = add(l + "hb", "double", 16);
      c.l_botpose = add(l + "botpose", "double[]", doublesBytes(kLimelightBotposeMax));
      c.l_blue = add(l + "botpose_wpiblue", "double[]", doublesBytes(kLimelightBotposeMax));
      c.l_red = add(l + "botpose_wpired", "double[]", doublesBytes(kLimelightBotposeMax));
      c.l_target_cam = add(l + "targetpose_cameraspace", "double[]", doublesBytes(6));
      c.l_cam_target = add(l + "camerapose_targetspace", "double[]", doublesBytes(6));
      c.l_raw = add(l + "rawfiducials", "double[]", doublesBytes(7 * CameraSnapshot::kMaxTags));
    }
    if (config.sets.photonvision) {
      any_photon = true;
      const std::string p =
          "/photonvision/" + (config.sets.photon_name.empty() ? config.name : config.sets.photon_name) + "/";
      c.p_raw = add(p + "rawBytes", "photonstruct:PhotonPipelineResult:" + std::string(kPhotonResultUuid),
                    kPhotonResultMaxBytes + 16, nlohmann::json{{"message_uuid", std::string(kPhotonResultUuid)}});
      c.p_heartbeat = add(p + "heartbeat", "int", 16);
      c.p_latency = add(p + "latencyMillis", "double", 16);
      c.p_has = add(p + "hasTarget", "boolean", 8);
      c.p_yaw = add(p + "targetYaw", "double", 16);
      c.p_pitch = add(p + "targetPitch", "double", 16);
      c.p_area = add(p + "targetArea", "double", 16);
      c.p_skew = add(p + "targetSkew", "double", 16);
      c.p_pose = add(p + "targetPose", "double[]", doublesBytes(7));
    }
    cameras_.push_back(std::move(cam));
  }
  if (any_photon) {
    // Static values, set once with the start-up time; republished on every connection.
    const std::int64_t now = hal::monotonicUs();
    const int version = add("/photonvision/version", "string", 16 + options_.version.size());
    core.setValue(version, ValueRef::ofString(options_.version), now);
    static_topics_.push_back(version);
    for (const SchemaEntry& e : photonSchemas()) {
      const int h = add("/.schema/" + std::string(e.name), e.type, 16 + e.schema.size());
      const std::span bytes(reinterpret_cast<const std::uint8_t*>(e.schema.data()), e.schema.size());
      core.setValue(h, ValueRef::ofRaw(bytes), now);
      static_topics_.push_back(h);
    }
  }
}

Status Publisher::start() {
  const bool photon = std::any_of(options_.cameras.begin(), options_.cameras.end(),
                                  [](const PublisherCamera& c) { return c.sets.photonvision; });
  if (photon && options_.tsp && !tsp_) {
    const std::uint16_t port = options_.tsp_port != 0 ? options_.tsp_port : options_.client.port;
    tsp_ = std::make_unique<tsp::Client>(tsp::ClientOptions{options_.client.host, port});
    FOVEA_TRY(tsp_->start());
  }
  return client_->start();
}

void Publisher::stop() {
  if (tsp_) tsp_->stop();
  if (client_) client_->stop();
}

void Publisher::publish(std::size_t camera, const CameraSnapshot& snapshot) {
  if (camera >= cameras_.size()) return;
  cameras_[camera]->slot.write(snapshot, hal::monotonicUs());
  client_->wake();
}

InputSlot::Sample Publisher::robotOrientation(std::size_t camera) const {
  if (camera >= cameras_.size() || cameras_[camera]->input_orientation < 0) return {};
  return client_->core().input(cameras_[camera]->input_orientation).read();
}

std::uint64_t Publisher::replaced(std::size_t camera) const {
  return camera < cameras_.size() ? cameras_[camera]->slot.replaced() : 0;
}

void Publisher::pump(ClientCore& core, std::int64_t now_us) {
  // Before the clock is synced nothing may be published (and server times cannot be computed): leave the
  // newest results in their slots.
  if (!core.ready()) return;
  for (auto& cam : cameras_) {
    std::int64_t enqueue_us = 0;
    if (const CameraSnapshot* s = cam->slot.take(enqueue_us)) encode(core, *cam, *s, enqueue_us, now_us);
  }
}

void Publisher::encode(ClientCore& core, CameraState& c, const CameraSnapshot& s, std::int64_t enq,
                       std::int64_t now_us) {
  const std::int64_t ts = s.capture_us;
  const std::size_t n_tags = std::min<std::size_t>(s.tag_count, CameraSnapshot::kMaxTags);
  const std::size_t n_notes = std::min<std::size_t>(s.note_count, CameraSnapshot::kMaxNotes);
  const double latency_ms = static_cast<double>(s.capture_latency_us + s.processing_latency_us) / 1000.0;
  const TimeSync& sync = core.timeSync();
  ++c.heartbeat;
  double roll = 0, pitch = 0, yaw = 0;
  rollPitchYaw(s.T_field_robot, roll, pitch, yaw);
  const Transform3& P = s.T_field_robot;
  auto set = [&](int h, const ValueRef& v, std::int64_t t) {
    if (h >= 0) core.setValue(h, v, t, enq);
  };

  if (c.config.sets.fovea) {
    const std::array<double, 7> pose = {P.x_m, P.y_m, P.z_m, P.qw, P.qx, P.qy, P.qz};
    const std::array<double, 3> pose2d = {P.x_m, P.y_m, yaw};
    set(c.f_has_pose, ValueRef::ofBoolean(s.has_pose), ts);
    // Without a pose the pose arrays are empty, not zeros that look like data.
    set(c.f_pose, ValueRef::ofDoubles(s.has_pose ? std::span<const double>(pose) : std::span<const double>()), ts);
    set(c.f_pose2d, ValueRef::ofDoubles(s.has_pose ? std::span<const double>(pose2d) : std::span<const double>()), ts);
    set(c.f_std, ValueRef::ofDoubles(s.has_pose ? std::span<const double>(s.std_devs) : std::span<const double>()), ts);
    set(c.f_tag_count, ValueRef::ofInt(static_cast<std::int64_t>(n_tags)), ts);
    for (std::size_t i = 0; i < n_tags; ++i) {
      const TagObservation& t = s.tags[i];
      c.ids_scratch[i] = t.id;
      double* row = &c.tags_scratch[8 * i];
      row[0] = t.id;
      row[1] = t.tx_deg;
      row[2] = t.ty_deg;
      row[3] = t.area_percent;
      row[4] = t.distance_camera_m;
      row[5] = t.distance_robot_m;
      row[6] = t.ambiguity;
      row[7] = t.used_in_pose ? 1.0 : 0.0;
    }
    set(c.f_tag_ids, ValueRef::ofInts(std::span<const std::int64_t>(c.ids_scratch).first(n_tags)), ts);
    set(c.f_tags, ValueRef::ofDoubles(std::span<const double>(c.tags_scratch).first(8 * n_tags)), ts);
    set(c.f_note_count, ValueRef::ofInt(static_cast<std::int64_t>(n_notes)), ts);
    for (std::size_t i = 0; i < n_notes; ++i) {
      const NoteObservation& nt = s.notes[i];
      double* row = &c.notes_scratch[5 * i];
      row[0] = nt.x_m;
      row[1] = nt.y_m;
      row[2] = nt.distance_m;
      row[3] = nt.bearing_rad;
      row[4] = nt.score;
    }
    set(c.f_notes, ValueRef::ofDoubles(std::span<const double>(c.notes_scratch).first(5 * n_notes)), ts);
    set(c.f_note_best, ValueRef::ofDoubles(std::span<const double>(c.notes_scratch).first(n_notes > 0 ? 4 : 0)), ts);
    set(c.f_sfm_state, ValueRef::ofInt(s.sfm_state), ts);
    set(c.f_sfm_points, ValueRef::ofInt(s.sfm_map_points), ts);
    const Transform3& M = s.T_field_robot_sfm;
    const std::array<double, 7> sfm_pose = {M.x_m, M.y_m, M.z_m, M.qw, M.qx, M.qy, M.qz};
    set(c.f_sfm_pose,
        ValueRef::ofDoubles(s.has_sfm_pose ? std::span<const double>(sfm_pose) : std::span<const double>()), ts);
    set(c.f_latency, ValueRef::ofDouble(latency_ms), ts);
    set(c.f_heartbeat, ValueRef::ofInt(c.heartbeat), ts);
    set(c.f_capture_local, ValueRef::ofInt(s.capture_us), ts);
  }
  set(c.f_fps, ValueRef::ofDouble(s.fps), ts);
  if (c.config.sets.seed && s.has_pose) {
    // The seed team's flat values: only with a pose (their robot code read them as a valid pose).
    set(c.s_rx, ValueRef::ofDouble(P.x_m), ts);
    set(c.s_ry, ValueRef::ofDouble(P.y_m), ts);
    set(c.s_theta, ValueRef::ofDouble(yaw * 180.0 / std::numbers::pi), ts);
    set(c.s_ntags, ValueRef::ofInt(static_cast<std::int64_t>(n_tags)), ts);
    set(c.s_time, ValueRef::ofDouble(static_cast<double>(sync.toServer(ts).value_or(0)) / 1e6), ts);
  } else if (c.config.sets.seed) {
    set(c.s_ntags, ValueRef::ofInt(static_cast<std::int64_t>(n_tags)), ts);
  }

  if (c.config.sets.limelight) {
    // LimelightHelpers takes the value's NT timestamp minus (tl + cl) as the exposure time, so these topics are
    // stamped when the result was ready: capture + processing latency.
    const std::int64_t lts = s.capture_us + s.processing_latency_us;
    const int primary = primaryTag(s);
    const TagObservation* pt = primary >= 0 ? &s.tags[static_cast<std::size_t>(primary)] : nullptr;
    set(c.l_tv, ValueRef::ofDouble(pt != nullptr ? 1.0 : 0.0), lts);
    set(c.l_tx, ValueRef::ofDouble(pt != nullptr ? pt->tx_deg : 0.0), lts);
    set(c.l_ty, ValueRef::ofDouble(pt != nullptr ? pt->ty_deg : 0.0), lts);
    set(c.l_txnc, ValueRef::ofDouble(pt != nullptr ? pt->tx_deg : 0.0), lts);
    set(c.l_tync, ValueRef::ofDouble(pt != nullptr ? pt->ty_deg : 0.0), lts);
    set(c.l_ta, ValueRef::ofDouble(pt != nullptr ? pt->area_percent : 0.0), lts);
    set(c.l_tid, ValueRef::ofDouble(pt != nullptr ? pt->id : -1.0), lts);
    set(c.l_tl, ValueRef::ofDouble(static_cast<double>(s.processing_latency_us) / 1000.0), lts);
    set(c.l_cl, ValueRef::ofDouble(static_cast<double>(s.capture_latency_us) / 1000.0), lts);
    set(c.l_hb, ValueRef::ofDouble(static_cast<double>(c.heartbeat)), lts);
    const std::span<double> bp(c.botpose_scratch);
    const std::array<std::pair<int, LimelightOrigin>, 3> poses = {{{c.l_botpose, LimelightOrigin::kFieldCenter},
                                                                  {c.l_blue, LimelightOrigin::kBlue},
                                                                  {c.l_red, LimelightOrigin::kRed}}};
    for (const auto& [handle, origin] : poses) {
      const std::size_t n = limelightBotpose(s, origin, options_.field, bp);
      set(handle, ValueRef::ofDoubles(bp.first(n)), lts);
    }
    std::array<double, 6> target_cam{}, cam_target{};
    if (pt != nullptr) {
      toLimelightSpace(pt->T_camera_tag_best, target_cam);
      toLimelightSpace(inverse(pt->T_camera_tag_best), cam_target);
    }
    set(c.l_target_cam, ValueRef::ofDoubles(pt != nullptr ? std::span<const double>(target_cam) : std::span<const double>()), lts);
    set(c.l_cam_target, ValueRef::ofDoubles(pt != nullptr ? std::span<const double>(cam_target) : std::span<const double>()), lts);
    const std::size_t nraw = limelightRawFiducials(s, bp);
    set(c.l_raw, ValueRef::ofDoubles(bp.first(nraw)), lts);
  }

  if (c.config.sets.photonvision) {
    PhotonMetadata meta;
    meta.sequence = static_cast<std::int64_t>(s.sequence);
    // PhotonVision stamps its results with the TSP offset and PhotonLib warns when the last TSP pong is more
    // than 5 s old. With a TSP server answering, fovea does the same; without one (a robot program without
    // PhotonLib), the NT4 sync stands in for both (docs/NT4.md).
    const tsp::ClientStatus ts_sync = tsp_ ? tsp_->status() : tsp::ClientStatus{};
    if (ts_sync.synced) {
      meta.capture_us = s.capture_us + ts_sync.offset_us;
      meta.publish_us = now_us + ts_sync.offset_us;
      meta.since_last_pong_us = now_us - ts_sync.last_pong_local_us;
    } else {
      meta.capture_us = sync.toServer(s.capture_us).value_or(0);
      meta.publish_us = sync.toServer(now_us).value_or(0);
      meta.since_last_pong_us = now_us - sync.lastReplyLocalUs().value_or(now_us);
    }
    set(c.p_heartbeat, ValueRef::ofInt(c.heartbeat), ts);
    set(c.p_latency, ValueRef::ofDouble(latency_ms), ts);
    const int primary = primaryTag(s);
    const TagObservation* pt = primary >= 0 ? &s.tags[static_cast<std::size_t>(primary)] : nullptr;
    set(c.p_has, ValueRef::ofBoolean(pt != nullptr), ts);
    set(c.p_yaw, ValueRef::ofDouble(pt != nullptr ? pt->tx_deg : 0.0), ts);
    set(c.p_pitch, ValueRef::ofDouble(pt != nullptr ? pt->ty_deg : 0.0), ts);
    set(c.p_area, ValueRef::ofDouble(pt != nullptr ? pt->area_percent : 0.0), ts);
    set(c.p_skew, ValueRef::ofDouble(pt != nullptr ? pt->skew_deg : 0.0), ts);
    std::array<double, 7> tp{};
    if (pt != nullptr) {
      const Transform3& b = pt->T_camera_tag_best;
      tp = {b.x_m, b.y_m, b.z_m, b.qw, b.qx, b.qy, b.qz};
    }
    set(c.p_pose, ValueRef::ofDoubles(pt != nullptr ? std::span<const double>(tp) : std::span<const double>()), ts);
    // The packed result last, after the scalars of the same frame (the interop server cross-checks them).
    const std::size_t n = packPhotonResult(s, meta, c.photon_scratch);
    set(c.p_raw, ValueRef::ofRaw(std::span<const std::uint8_t>(c.photon_scratch).first(n)), ts);
  }
}

}  // namespace fovea::fw::nt4
