// The libapriltag detector, created once at start-up, wrapping fovea's gray views without copying them.
#pragma once

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag36h11.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string_view>
#include <utility>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/core/image_view.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/algo/tags/tag_detection.hpp"

namespace fovea::tags {

/// The tag families fovea reads: FRC fields use tag36h11 (2024 on) and tag16h5 (2023).
enum class TagFamily : std::uint8_t { k36h11, k16h5 };

/// "36h11" or "tag36h11", "16h5" or "tag16h5" (the layout's and the board's spelling); kInvalidConfig otherwise.
[[nodiscard]] inline Expected<TagFamily> parseTagFamily(std::string_view name) {
  if (name.starts_with("tag")) name.remove_prefix(3);
  if (name == "36h11") return TagFamily::k36h11;
  if (name == "16h5") return TagFamily::k16h5;
  return std::unexpected(makeError(Errc::kInvalidConfig, "unknown tag family (36h11 or 16h5)", "'%.*s'",
                                   static_cast<int>(name.size()), name.data()));
}

[[nodiscard]] constexpr std::string_view familyName(TagFamily family) {
  return family == TagFamily::k36h11 ? "tag36h11" : "tag16h5";
}

/// Bytes of libapriltag's quick-decode table for `family` with `bits_corrected` bits: one 16-byte entry per
/// code and per code at Hamming distance <= bits, times 3 for the open-addressing load factor (apriltag 3.x
/// quick_decode_init). tag36h11 (587 codes, 36 bits): 36.5 MB at 2 bits, 1.24 GB at 3.
[[nodiscard]] constexpr std::uint64_t quickDecodeTableBytes(TagFamily family, int bits_corrected) {
  const std::uint64_t ncodes = family == TagFamily::k36h11 ? 587 : 30;
  const std::uint64_t nbits = family == TagFamily::k36h11 ? 36 : 16;
  std::uint64_t capacity = ncodes;
  if (bits_corrected >= 1) capacity += ncodes * nbits;
  if (bits_corrected >= 2) capacity += ncodes * nbits * (nbits - 1);
  if (bits_corrected >= 3) capacity += ncodes * nbits * (nbits - 1) * (nbits - 2);
  return capacity * 3 * 16;
}

/// Detector settings (the board file's "tags" block). Defaults follow the seed team's experience: no bits
/// accepted as corrected by default (no phantom tags), edges refined, decimation 2.
struct DetectorConfig {
  TagFamily family = TagFamily::k36h11;
  int bits_corrected = 2;          ///< decode-table size (memory: quickDecodeTableBytes); 0..3
  int threads = 1;                 ///< libapriltag worker threads
  float decimate = 2.0F;           ///< quad detection on a 1/decimate image (>= 1)
  float sigma = 0.0F;              ///< Gaussian blur before quad detection, pixels (>= 0)
  bool refine_edges = true;        ///< snap quad edges to gradients (matters when decimating)
  double sharpening = 0.25;        ///< decode sharpening (>= 0)
  int max_hamming = 0;             ///< accept detections with at most this many bits corrected (<= bits_corrected)
  float min_decision_margin = 0.0F;  ///< reject weaker decodes
  double edge_margin_px = 2.0;     ///< reject tags with a corner closer than this to the frame edge (clipped)
  /// Detection table size. 32: the 2024 field has 16 tags and a camera sees at most ~8; the rest is room for
  /// repeated IDs on practice fields. PhotonVision caps at 127.
  int capacity = 32;

  friend bool operator==(const DetectorConfig&, const DetectorConfig&) = default;
};

/// Checks a detector configuration; kInvalidConfig names the field and the value.
[[nodiscard]] inline Status validate(const DetectorConfig& c) {
  if (c.bits_corrected < 0 || c.bits_corrected > 3) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.bits_corrected must be 0..3 (3 costs > 1 GiB)",
                                     "%d", c.bits_corrected));
  }
  if (c.threads < 1 || c.threads > 64) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.threads must be 1..64", "%d", c.threads));
  }
  if (!(c.decimate >= 1.0F) || !std::isfinite(c.decimate)) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "tags.decimate must be >= 1", "%g", static_cast<double>(c.decimate)));
  }
  if (!(c.sigma >= 0.0F) || !std::isfinite(c.sigma)) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "tags.sigma must be >= 0", "%g", static_cast<double>(c.sigma)));
  }
  if (!(c.sharpening >= 0.0) || !std::isfinite(c.sharpening)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.sharpening must be >= 0", "%g", c.sharpening));
  }
  if (c.max_hamming < 0 || c.max_hamming > c.bits_corrected) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.max_hamming must be 0..bits_corrected",
                                     "max_hamming %d, bits_corrected %d", c.max_hamming, c.bits_corrected));
  }
  if (!(c.edge_margin_px >= 0.0) || !std::isfinite(c.edge_margin_px)) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "tags.edge_margin_px must be >= 0", "%g", c.edge_margin_px));
  }
  if (!std::isfinite(c.min_decision_margin)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.min_decision_margin must be finite"));
  }
  if (c.capacity < 1 || c.capacity > 4096) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tags.capacity must be 1..4096", "%d", c.capacity));
  }
  return {};
}

/// One libapriltag family object per (family, bits corrected) in the process, shared by every detector. The
/// quick-decode table lives in the family (36.5 MB for tag36h11 at 2 bits) and is read-only while detecting, so
/// six cameras need one table, not six. libapriltag frees the table when a detector holding the family is
/// destroyed; so an owner detector holds it for the family's lifetime and the users drop the family from
/// their lists before they are destroyed.
class SharedTagFamily {
 public:
  SharedTagFamily(const SharedTagFamily&) = delete;
  SharedTagFamily& operator=(const SharedTagFamily&) = delete;
  ~SharedTagFamily() {
    if (owner_ != nullptr) apriltag_detector_destroy(owner_);  // frees the quick-decode table
    if (family_ != nullptr) {
      if (kind_ == TagFamily::k36h11) {
        tag36h11_destroy(family_);
      } else {
        tag16h5_destroy(family_);
      }
    }
  }

  /// The process's family for (kind, bits), made (and its table built) on first use. Null when libapriltag
  /// cannot allocate. Start-up only: it locks and may allocate.
  [[nodiscard]] static std::shared_ptr<SharedTagFamily> get(TagFamily kind, int bits_corrected) {
    static std::mutex mutex;
    static std::map<std::pair<int, int>, std::weak_ptr<SharedTagFamily>> families;
    const std::lock_guard lock(mutex);
    auto& slot = families[{static_cast<int>(kind), bits_corrected}];
    if (auto existing = slot.lock()) return existing;
    std::shared_ptr<SharedTagFamily> made(new SharedTagFamily(kind));
    made->family_ = kind == TagFamily::k36h11 ? tag36h11_create() : tag16h5_create();
    made->owner_ = apriltag_detector_create();
    if (made->family_ == nullptr || made->owner_ == nullptr) return nullptr;
    apriltag_detector_add_family_bits(made->owner_, made->family_, bits_corrected);
    slot = made;
    return made;
  }

  [[nodiscard]] apriltag_family_t* family() const { return family_; }

 private:
  explicit SharedTagFamily(TagFamily kind) : kind_(kind) {}
  TagFamily kind_;
  apriltag_family_t* family_ = nullptr;
  apriltag_detector_t* owner_ = nullptr;
};

/// libapriltag's detector and family, owned. Two phases: create() allocates the decode table (the only large
/// allocation, see quickDecodeTableBytes) and may fail; detect() then runs per frame. fovea's own part of
/// detect() (wrapping the view, filtering, filling the table) allocates nothing; libapriltag allocates inside
/// apriltag_detector_detect and frees it all before returning (measured in tests and the benchmark).
class TagDetector {
 public:
  TagDetector() = default;
  TagDetector(const TagDetector&) = delete;
  TagDetector& operator=(const TagDetector&) = delete;
  TagDetector(TagDetector&& other) noexcept { swap(other); }
  TagDetector& operator=(TagDetector&& other) noexcept {
    if (this != &other) {
      TagDetector gone(std::move(*this));
      swap(other);
    }
    return *this;
  }
  ~TagDetector() { destroy(); }

  /// Makes a detector (kInvalidConfig for a bad configuration).
  [[nodiscard]] static Expected<TagDetector> create(const DetectorConfig& config) {
    FOVEA_TRY(validate(config));
    TagDetector d;
    d.config_ = config;
    d.family_ = SharedTagFamily::get(config.family, config.bits_corrected);
    d.td_ = apriltag_detector_create();
    if (d.family_ == nullptr || d.td_ == nullptr) return fail(Errc::kCapacity, "libapriltag could not allocate");
    // The table exists already (the owner built it): adding the family only lists it.
    apriltag_detector_add_family_bits(d.td_, d.family_->family(), config.bits_corrected);
    d.td_->nthreads = config.threads;
    d.td_->quad_decimate = config.decimate;
    d.td_->quad_sigma = config.sigma;
    d.td_->refine_edges = config.refine_edges;
    d.td_->decode_sharpening = config.sharpening;
    return d;
  }

  [[nodiscard]] const DetectorConfig& config() const { return config_; }
  [[nodiscard]] bool valid() const { return td_ != nullptr; }

  /// libapriltag's own detection on `gray` (its pixels are read, never written or copied). Allocates inside
  /// libapriltag; the caller hands the array to collect() and then to release().
  [[nodiscard]] zarray_t* detectRaw(GrayView gray) const { return detectRaw(gray, config_.decimate); }

  /// The same with another quad decimation for this call (ROI mode searches regions at full resolution with
  /// the same detector, so there is one decode table). libapriltag reads quad_decimate afresh on every call.
  [[nodiscard]] zarray_t* detectRaw(GrayView gray, float decimate) const {
    FOVEA_ASSERT(td_ != nullptr, "detector not created");
    td_->quad_decimate = decimate;
    // image_u8_t has a non-const buffer pointer; apriltag_detector_detect only reads it (a blurred or
    // decimated image is always a new buffer).
    image_u8_t im{gray.width(), gray.height(), static_cast<std::int32_t>(gray.strideBytes()),
                  const_cast<std::uint8_t*>(gray.data())};
    return apriltag_detector_detect(td_, &im);
  }

  /// Filters libapriltag's detections of a `width` x `height` frame into `out` (cleared first): Hamming,
  /// decision margin, frame-edge margin, IDs absent from `layout` (when not null), then capacity (drops
  /// counted). Corners move into OpenCV's pixel convention here. Never allocates.
  void collect(const zarray_t* raw, int width, int height, const geo::FieldLayout* layout,
               FixedVector<TagDetection>& out, DetectionCounts& counts) const {
    out.clear();
    counts = {};
    collectRegion(raw, PixelRect{0, 0, width, height}, width, height, layout, out, counts);
  }

  /// collect() for the detections of a sub-view `region` of a `width` x `height` frame, appended to `out`
  /// (counts added to): corners move by the region's offset into frame coordinates; the edge margin applies to
  /// the region's edges too (a tag the region cuts is as clipped as one the frame cuts), and a detection whose
  /// ID is already in `out` (from another region) is not added twice. Never allocates.
  void collectRegion(const zarray_t* raw, const PixelRect& region, int width, int height,
                     const geo::FieldLayout* layout, FixedVector<TagDetection>& out, DetectionCounts& counts) const {
    const int n = zarray_size(raw);
    counts.raw += n;
    const double margin = config_.edge_margin_px;
    const double ox = region.x, oy = region.y;
    const double lo_x = std::max(0.0, ox) + margin, lo_y = std::max(0.0, oy) + margin;
    const double hi_x = std::min<double>(width, ox + region.width) - 1 - margin;
    const double hi_y = std::min<double>(height, oy + region.height) - 1 - margin;
    for (int i = 0; i < n; ++i) {
      apriltag_detection_t* det = nullptr;
      zarray_get(raw, i, &det);
      if (det->hamming > config_.max_hamming) {
        ++counts.rejected_hamming;
        continue;
      }
      if (det->decision_margin < config_.min_decision_margin) {
        ++counts.rejected_margin;
        continue;
      }
      TagDetection d;
      d.id = det->id;
      d.hamming = det->hamming;
      d.decision_margin = det->decision_margin;
      bool inside = true;
      for (int c = 0; c < 4; ++c) {
        const double x = det->p[c][0] - kApriltagPixelOffsetPx + ox;
        const double y = det->p[c][1] - kApriltagPixelOffsetPx + oy;
        d.corners_px[static_cast<std::size_t>(c)] = geo::Vec2<double>(x, y);
        inside = inside && x >= lo_x && y >= lo_y && x <= hi_x && y <= hi_y;
      }
      d.center_px = geo::Vec2<double>(det->c[0] - kApriltagPixelOffsetPx + ox, det->c[1] - kApriltagPixelOffsetPx + oy);
      if (!inside) {
        ++counts.rejected_edge;
        continue;
      }
      if (layout != nullptr && layout->find(d.id) == nullptr) {
        ++counts.rejected_unknown_id;
        continue;
      }
      bool duplicate = false;
      if (region.x != 0 || region.y != 0 || region.width != width || region.height != height) {
        for (const TagDetection& o : out) duplicate = duplicate || (o.id == d.id && (o.center_px - d.center_px).norm() < 2.0);
      }
      if (duplicate) continue;
      if (!out.push_back(d)) ++counts.dropped_capacity;
    }
    counts.kept = static_cast<int>(out.size());
  }

  /// Frees what detectRaw returned (frees only: no allocation).
  static void release(zarray_t* raw) {
    if (raw != nullptr) apriltag_detections_destroy(raw);
  }

  /// detectRaw + collect + release.
  void detect(GrayView gray, const geo::FieldLayout* layout, FixedVector<TagDetection>& out,
              DetectionCounts& counts) const {
    zarray_t* raw = detectRaw(gray);
    collect(raw, gray.width(), gray.height(), layout, out, counts);
    release(raw);
  }

  /// The libapriltag objects, for tests that cross-check against libapriltag itself.
  [[nodiscard]] apriltag_detector_t* raw() const { return td_; }

 private:
  void swap(TagDetector& other) noexcept {
    std::swap(td_, other.td_);
    std::swap(family_, other.family_);
    std::swap(config_, other.config_);
  }
  void destroy() {
    if (td_ != nullptr) {
      zarray_clear(td_->tag_families);  // so destroying this detector leaves the shared table alone
      apriltag_detector_destroy(td_);
    }
    td_ = nullptr;
    family_.reset();
  }

  apriltag_detector_t* td_ = nullptr;
  std::shared_ptr<SharedTagFamily> family_;
  DetectorConfig config_{};
};

}  // namespace fovea::tags
