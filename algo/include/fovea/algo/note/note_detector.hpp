// The Note pipeline: orange rings found by colour, blob shape and ellipse evidence, placed on the floor, ranked.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <numbers>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/core/image_view.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/note/blobs.hpp"
#include "fovea/algo/note/ellipse_fit.hpp"
#include "fovea/algo/note/floor_placement.hpp"
#include "fovea/algo/note/hsv_threshold.hpp"
#include "fovea/algo/note/mask.hpp"

namespace fovea::note {

/// Capacity of a result: PhotonVision returns up to 5 targets (the default max_notes); 32 lets a log or a test
/// see every note of a crowded view (the NT4 record carries the best 8).
inline constexpr int kMaxNotes = 32;
/// Exclusion regions per camera: a bumper, an intake and a few mounting bars.
inline constexpr int kMaxExclusions = 8;

/// How the mask is cleaned before labelling.
enum class BlurMode : std::uint8_t {
  kNone,      ///< the raw threshold
  kMajority,  ///< binary median (majority) of the thresholded mask: the cheap equivalent of the seed's blur
  kClean,     ///< the majority filter ANDed with the mask: only clears pixels, never bridges a gap between blobs
};

/// Which placement a note's reported x, y, distance and bearing come from.
enum class PlacementMethod : std::uint8_t {
  kRay,   ///< (b) calibrated ray to the plane at the Note's centre height
  kSize,  ///< the ray does not reach the floor (a Note on a shelf or above the horizon): range from the ring's size
  kNone,  ///< no calibration: pixel data only
};

/// Everything the Note pipeline can be told. Sizes in full-resolution pixels.
struct Config {
  int width_px = 1280;
  int height_px = 720;
  HsvRange hsv{};                 ///< the seed's (3, 90, 111) - (17, 255, 255)
  int downsample = 2;             ///< 1 or 2: the mask is built at full or half resolution
  BlurMode blur = BlurMode::kMajority;
  int blur_radius_px = 6;         ///< full-resolution radius (3 at half resolution); the seed's 21 px median (radius
                                  ///< 10) erases rings thinner than 10 px, i.e. Notes beyond ~5 m (docs/NOTES.md)
  int open_iterations = 0;        ///< 3x3 erosions then dilations (at mask resolution)
  int close_iterations = 0;       ///< 3x3 dilations then erosions
  std::array<ExclusionRegion, kMaxExclusions> exclusions{};
  int exclusion_count = 0;

  // Blob and shape filters.
  int min_area_px = 300;          ///< full-resolution pixels of mask; a Note at 5 m from 0.5 m up covers ~1200
  double max_area_fraction = 0.5; ///< of the frame: a blob filling half the view is a wall, not a ring
  double min_axis_ratio = 0.08;   ///< minor / major of the outer ellipse: a ring seen edge-on is 2 in / 14 in
  double max_axis_ratio = 0.97;
  double max_tilt_rad = 0.5;      ///< major axis from horizontal: a ring lying flat looks wide, not tall
  double min_inlier_fraction = 0.65; ///< boundary points near the outer ellipse, among those on the convex hull
  double min_coverage = 0.55;     ///< fraction of the outer ellipse's perimeter with boundary support
  double max_runs_per_row = 2.0;  ///< a ring crosses a row at most twice; torn texture (reflections) more often
  double min_ring_match = 0.55;   ///< agreement with the ring model inside the ellipse (ringMatch)
  double max_range_m = 8.0;       ///< camera-to-Note range from the ring's apparent size; farther is noise
                                  ///< (needs a calibration; a 14 in ring at 8 m is 51 px wide at f = 1144 px)
  double inlier_tolerance = 0.08; ///< of the semi-minor axis, at least one mask pixel
  double min_fill = 0.3;          ///< blob area over outer-ellipse area (a ring face-on fills 1 - (10/14)^2 = 0.49)
  double max_fill = 1.1;
  bool reject_border = true;      ///< drop blobs touching the frame edge (their ellipse is a guess)
  /// The split pass: a blob the filters turn down is looked at again in the unblurred mask (threshold AND blur),
  /// where the blur cannot weld neighbours together; its pieces replace it when they pass every filter and cover
  /// at least this share of its area (two touching Notes: ~1; a Note-sized patch of a roof: a few percent).
  /// 0 turns the pass off; it needs a blur.
  double split_min_explained = 0.5;
  int blob_capacity = 128;        ///< components of at least min_area_px per frame; more are dropped and counted
  int boundary_capacity = 512;    ///< boundary points per blob for the fit (subsampled evenly above it)
  int max_notes = 5;              ///< PhotonVision's default target count

  // Geometry.
  bool ring_correction = false;   ///< the seed's 12/14: report the centre-line ellipse of the torus
  double note_outer_diameter_m = 0.3556;  ///< 14 in
  double note_center_height_m = 0.0254;   ///< 1 in: half the 2 in thickness
  double max_size_ratio = 1.5;    ///< observed / predicted ring size at the floor position, either way; 0: off

  friend bool operator==(const Config&, const Config&) = default;
};

/// kInvalidConfig naming the first bad field.
[[nodiscard]] inline Status validate(const Config& c) {
  if (c.width_px <= 0 || c.height_px <= 0 || c.width_px > 8192 || c.height_px > 8192) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "frame size must be 1-8192 pixels each way",
                                     "%dx%d", c.width_px, c.height_px));
  }
  FOVEA_TRY(validate(c.hsv));
  if (c.downsample != 1 && c.downsample != 2) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "downsample must be 1 or 2", "%d", c.downsample));
  }
  if (c.width_px < 2 * c.downsample || c.height_px < 2 * c.downsample) {
    return fail(Errc::kInvalidConfig, "frame too small for the mask resolution");
  }
  const auto negative = [](const char* what, double v) -> Status {
    if (!(v >= 0)) return std::unexpected(makeError(Errc::kInvalidConfig, "a size or count in the note config is negative", "%s = %g", what, v));
    return {};
  };
  FOVEA_TRY(negative("blur_radius_px", c.blur_radius_px));
  FOVEA_TRY(negative("open_iterations", c.open_iterations));
  FOVEA_TRY(negative("close_iterations", c.close_iterations));
  FOVEA_TRY(negative("min_area_px", c.min_area_px));
  FOVEA_TRY(negative("blob_capacity", c.blob_capacity));
  FOVEA_TRY(negative("boundary_capacity", c.boundary_capacity));
  FOVEA_TRY(negative("max_notes", c.max_notes));
  FOVEA_TRY(negative("max_size_ratio", c.max_size_ratio));
  FOVEA_TRY(negative("max_range_m", c.max_range_m));
  FOVEA_TRY(negative("max_runs_per_row", c.max_runs_per_row));
  FOVEA_TRY(negative("min_ring_match", c.min_ring_match));
  if (c.blur_radius_px > 64 || c.open_iterations > 8 || c.close_iterations > 8) {
    return fail(Errc::kInvalidConfig, "blur radius above 64 or morphology above 8 iterations");
  }
  if (c.max_notes > kMaxNotes) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "max_notes is above the result capacity",
                                     "%d > %d", c.max_notes, kMaxNotes));
  }
  if (c.boundary_capacity < 16) return fail(Errc::kInvalidConfig, "boundary_capacity below 16 points");
  if (c.exclusion_count < 0 || c.exclusion_count > kMaxExclusions) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "exclusion count must be 0-8", "%d", c.exclusion_count));
  }
  for (int i = 0; i < c.exclusion_count; ++i) FOVEA_TRY(validate(c.exclusions[i]));
  if (!(c.min_axis_ratio >= 0 && c.min_axis_ratio <= c.max_axis_ratio && c.max_axis_ratio <= 1)) {
    return fail(Errc::kInvalidConfig, "axis ratio bounds must satisfy 0 <= min <= max <= 1");
  }
  if (!(c.max_area_fraction > 0 && c.max_area_fraction <= 1)) {
    return fail(Errc::kInvalidConfig, "max_area_fraction must be in (0, 1]");
  }
  if (!(c.min_fill >= 0 && c.min_fill <= c.max_fill) || !(c.min_inlier_fraction >= 0 && c.min_inlier_fraction <= 1) ||
      !(c.min_coverage >= 0 && c.min_coverage <= 1) || !(c.inlier_tolerance > 0) || !(c.max_tilt_rad >= 0)) {
    return fail(Errc::kInvalidConfig, "shape filter bounds out of range");
  }
  if (!(c.split_min_explained >= 0 && c.split_min_explained <= 1)) {
    return fail(Errc::kInvalidConfig, "split_min_explained must be in [0, 1]");
  }
  if (!(c.note_outer_diameter_m > 0) || !(c.note_center_height_m >= 0)) {
    return fail(Errc::kInvalidConfig, "note dimensions must be positive");
  }
  return {};
}

/// The camera the pipeline places notes with. Without a calibration (fx = 0) notes carry pixel data only.
struct CameraGeometry {
  geo::CameraIntrinsics intrinsics{};
  geo::Pose3d T_robot_camera{};  ///< OpenCV camera frame in the robot frame
};

/// Shape evidence of a candidate (reported, so thresholds can be tuned from logs).
struct ShapeEvidence {
  double axis_ratio = 0;        ///< b / a of the outer ellipse
  double tilt_rad = 0;          ///< |major-axis angle| from horizontal
  double inlier_fraction = 0;
  double coverage = 0;
  double fill = 0;
  double runs_per_row = 0;      ///< mask runs per blob row: a ring crosses a row at most twice; torn texture more
  double ring_match = 0;        ///< agreement of the mask with a ring model inside the outer ellipse, 0-1
  bool fitted = false;          ///< false: the moments fallback gave the ellipse
};

/// One found Note.
struct Note {
  Ellipse ellipse{};            ///< full-resolution pixels; the centre-line ellipse when ring_correction is on
  double area_px = 0;           ///< mask area in full-resolution pixels
  ShapeEvidence shape{};
  PlacementMethod method = PlacementMethod::kNone;
  FloorPosition position{};     ///< the reported placement (method above)
  FloorPosition ray{};          ///< method (b), when the ray reaches the plane
  FloorPosition seed{};         ///< method (a)
  double score = 0;             ///< area / distance (the seed's rule), larger is better
};

/// Why candidates were turned down, per frame.
struct RejectCounts {
  std::int32_t border = 0, area = 0, fit = 0, axis_ratio = 0, tilt = 0, inliers = 0, coverage = 0, fill = 0,
               runs = 0, ring = 0, range = 0, size = 0;
  std::int32_t split = 0;  ///< turned-down blobs replaced by their accepted pieces (not a rejection of a Note)
};

/// Why one blob was turned down (the first filter it failed), or kAccepted, or kSplit.
enum class Verdict : std::uint8_t {
  kAccepted, kBorder, kArea, kFit, kAxisRatio, kTilt, kInliers, kCoverage, kFill, kRuns, kRing, kRange, kSize,
  kSplit,  ///< a blob the blur had welded from Notes: its pieces in the unblurred mask were accepted instead
};

/// The verdict on one blob of the last frame, for logs and tuning (NoteDetector::lastVerdicts()).
struct BlobVerdict {
  Verdict verdict = Verdict::kAccepted;
  std::int32_t area_px = 0;                           ///< full-resolution pixels
  std::int32_t x_min = 0, y_min = 0, x_max = 0, y_max = 0;  ///< full-resolution bounds, inclusive
  Ellipse ellipse{};                                  ///< full resolution (zero when not fitted)
  ShapeEvidence shape{};
  bool piece = false;  ///< a component of the unblurred mask inside a blob the filters turned down (the split pass)
};

/// One frame's answer. `count == 0` is the explicit "no note" (never zeros that look like a note).
struct NoteResult {
  std::array<Note, kMaxNotes> notes{};
  int count = 0;
  int best = -1;                ///< index of the best note (notes are sorted, so 0), -1 when none
  BlobStats blobs{};
  BlobStats split_blobs{};      ///< the split pass's labelling of the unblurred mask (all zero when it did not run)
  RejectCounts rejected{};
  std::int32_t candidates = 0;  ///< blobs that passed every filter (more than max_notes are cut)
  std::int32_t dropped_notes = 0;
};

/// Buffers sized once from a Config. Construction allocates; process() never does.
class Workspace {
 public:
  Workspace() = default;
  /// Allocates for `config` (which must have passed validate()).
  explicit Workspace(const Config& config)
      : mask_w_(config.width_px / config.downsample),
        mask_h_(config.height_px / config.downsample),
        mask_(std::make_unique<std::uint8_t[]>(static_cast<std::size_t>(mask_w_) * mask_h_)),
        scratch_(std::make_unique<std::uint8_t[]>(static_cast<std::size_t>(mask_w_) * mask_h_)),
        keep_(config.exclusion_count > 0 ? std::make_unique<std::uint8_t[]>(static_cast<std::size_t>(mask_w_) * mask_h_)
                                         : nullptr),
        column_counts_(static_cast<std::size_t>(mask_w_)),
        labeler_(mask_w_, mask_h_, static_cast<std::size_t>(config.blob_capacity)),
        split_mask_(config.split_min_explained > 0
                        ? std::make_unique<std::uint8_t[]>(static_cast<std::size_t>(mask_w_) * mask_h_)
                        : nullptr),
        split_labeler_(config.split_min_explained > 0 ? BlobLabeler(mask_w_, mask_h_, static_cast<std::size_t>(config.blob_capacity))
                                                      : BlobLabeler()),
        row_lo_(static_cast<std::size_t>(mask_h_)),
        row_hi_(static_cast<std::size_t>(mask_h_)),
        col_lo_(static_cast<std::size_t>(mask_w_)),
        col_hi_(static_cast<std::size_t>(mask_w_)),
        points_(static_cast<std::size_t>(config.boundary_capacity) + 8),  // + the rounding of the even stride
        sorted_(static_cast<std::size_t>(config.boundary_capacity) + 8),
        hull_(static_cast<std::size_t>(config.boundary_capacity) + 9),
        near_hull_(static_cast<std::size_t>(config.boundary_capacity) + 8),
        fit_points_(static_cast<std::size_t>(config.boundary_capacity) + 8),
        // Split pieces come from a second table of the same capacity: room for both.
        candidates_(static_cast<std::size_t>(config.blob_capacity) * (config.split_min_explained > 0 ? 2 : 1)),
        verdicts_(static_cast<std::size_t>(config.blob_capacity) * (config.split_min_explained > 0 ? 2 : 1)),
        split_notes_(config.split_min_explained > 0 ? static_cast<std::size_t>(config.blob_capacity) : 0),
        split_verdicts_(config.split_min_explained > 0 ? static_cast<std::size_t>(config.blob_capacity) : 0) {
    for (std::size_t i = 0; i < column_counts_.capacity(); ++i) column_counts_.push_back(0);
    for (std::size_t i = 0; i < row_lo_.capacity(); ++i) {
      row_lo_.push_back(0);
      row_hi_.push_back(0);
    }
    for (std::size_t i = 0; i < col_lo_.capacity(); ++i) {
      col_lo_.push_back(0);
      col_hi_.push_back(0);
    }
    if (keep_) {
      rasterizeKeep(std::span<const ExclusionRegion>(config.exclusions.data(), config.exclusion_count),
                    config.downsample, keepView());
    }
  }

  [[nodiscard]] MutableGrayView maskView() { return {mask_.get(), mask_w_, mask_h_}; }
  [[nodiscard]] MutableGrayView scratchView() { return {scratch_.get(), mask_w_, mask_h_}; }
  [[nodiscard]] MutableGrayView keepView() { return keep_ ? MutableGrayView{keep_.get(), mask_w_, mask_h_} : MutableGrayView{}; }
  /// The mask the last process() labelled (for debugging views and the blur measurement).
  [[nodiscard]] GrayView finalMask() const { return final_mask_; }

 private:
  friend class NoteDetector;
  int mask_w_ = 0, mask_h_ = 0;
  std::unique_ptr<std::uint8_t[]> mask_, scratch_, keep_;
  FixedVector<std::uint16_t> column_counts_;
  BlobLabeler labeler_;
  std::unique_ptr<std::uint8_t[]> split_mask_;
  BlobLabeler split_labeler_;
  FixedVector<std::int32_t> row_lo_, row_hi_, col_lo_, col_hi_;
  FixedVector<Point2d> points_, sorted_, hull_, near_hull_, fit_points_;
  FixedVector<Note> candidates_;
  FixedVector<BlobVerdict> verdicts_;
  FixedVector<Note> split_notes_;          // pieces of one turned-down blob that passed
  FixedVector<BlobVerdict> split_verdicts_;
  GrayView final_mask_{};
};

/// The Note detector: make() checks the config and sizes everything; process() runs one frame.
class NoteDetector {
 public:
  /// kInvalidConfig for a bad config (validate()).
  [[nodiscard]] static Expected<NoteDetector> make(const Config& config, const CameraGeometry& camera = {}) {
    FOVEA_TRY(validate(config));
    if (camera.intrinsics.fx > 0 &&
        (camera.intrinsics.width_px != config.width_px || camera.intrinsics.height_px != config.height_px)) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "calibration size differs from the note frame size",
                                       "calibration %dx%d, config %dx%d", camera.intrinsics.width_px,
                                       camera.intrinsics.height_px, config.width_px, config.height_px));
    }
    return NoteDetector(config, camera);
  }

  [[nodiscard]] const Config& config() const { return config_; }
  [[nodiscard]] const Workspace& workspace() const { return ws_; }
  /// Every candidate of the last frame that passed the filters, best first (before the cut to max_notes).
  [[nodiscard]] std::span<const Note> lastCandidates() const { return ws_.candidates_.span(); }
  /// The verdict on every blob of the last frame that entered the blob table, in table order.
  [[nodiscard]] std::span<const BlobVerdict> lastVerdicts() const { return ws_.verdicts_.span(); }

  /// Finds Notes in a BGR frame of the configured size. kBadInput for an empty view or a frame whose size
  /// differs from the configuration (the mask, exclusions included, is built for that size). Nothing found is a
  /// normal result with count 0.
  [[nodiscard]] Status process(BgrView bgr, NoteResult& out) {
    out.count = 0;
    out.best = -1;
    out.candidates = 0;
    out.dropped_notes = 0;
    out.rejected = {};
    out.blobs = {};
    out.split_blobs = {};
    if (bgr.empty()) return fail(Errc::kBadInput, "note pipeline got an empty image");
    if (bgr.width() != config_.width_px || bgr.height() != config_.height_px) {
      return std::unexpected(makeError(Errc::kBadInput, "frame size differs from the note pipeline's configured size",
                                       "frame %dx%d, configured %dx%d", bgr.width(), bgr.height(),
                                       config_.width_px, config_.height_px));
    }
    const int ds = config_.downsample;
    MutableGrayView a = ws_.maskView(), b = ws_.scratchView();
    thresholdBgr(bgr, classifier_, ds, ws_.keepView(), a);
    const GrayView threshold = a;
    const int radius = (config_.blur_radius_px + ds / 2) / ds;
    if (config_.blur != BlurMode::kNone && radius > 0) {
      majorityFilter(a, radius, ws_.column_counts_.span(), b, config_.blur == BlurMode::kClean);
      std::swap(a, b);
    }
    for (int i = 0; i < config_.open_iterations; ++i) { morph3x3(a, false, b); std::swap(a, b); }
    for (int i = 0; i < config_.open_iterations; ++i) { morph3x3(a, true, b); std::swap(a, b); }
    for (int i = 0; i < config_.close_iterations; ++i) { morph3x3(a, true, b); std::swap(a, b); }
    for (int i = 0; i < config_.close_iterations; ++i) { morph3x3(a, false, b); std::swap(a, b); }
    ws_.final_mask_ = a;
    // The split pass reads the threshold; the morphology passes above may have written over its buffer.
    const bool threshold_intact = config_.open_iterations == 0 && config_.close_iterations == 0;

    const auto min_area_mask = static_cast<std::int32_t>(std::ceil(config_.min_area_px / double(ds * ds)));
    out.blobs = ws_.labeler_.label(a, std::max<std::int32_t>(1, min_area_mask));

    ws_.candidates_.clear();
    ws_.verdicts_.clear();
    const double max_area = config_.max_area_fraction * ws_.mask_w_ * ws_.mask_h_;
    const bool split = ws_.split_mask_ != nullptr && threshold_intact && a.data() != threshold.data();
    bool split_labelled = false;
    const auto& blobs = ws_.labeler_.blobs();
    for (std::size_t i = 0; i < blobs.size(); ++i) {
      const Blob& blob = blobs[i];
      Note note;
      Verdict v = Verdict::kAccepted;
      if (blob.area_px > max_area) v = Verdict::kArea;
      else if (config_.reject_border && blob.touches_border) v = Verdict::kBorder;
      else v = evaluate(a, ws_.labeler_, blob, note);
      if (split && v != Verdict::kAccepted && v != Verdict::kArea) {
        if (!split_labelled) {
          // The unblurred mask: the threshold AND the cleaned mask (specks stay removed, no gap is bridged).
          const MutableGrayView c{ws_.split_mask_.get(), ws_.mask_w_, ws_.mask_h_};
          for (int y = 0; y < c.height(); ++y) {
            const std::uint8_t* t = threshold.row(y);
            const std::uint8_t* m = a.row(y);
            std::uint8_t* o = c.row(y);
            for (int x = 0; x < c.width(); ++x) o[x] = t[x] & m[x];
          }
          out.split_blobs = ws_.split_labeler_.label(c, std::max<std::int32_t>(1, min_area_mask));
          split_labelled = true;
        }
        if (splitBlob(static_cast<std::int32_t>(i), blob)) {
          v = Verdict::kSplit;
          for (const Note& piece : ws_.split_notes_) ws_.candidates_.push_back(piece);
        }
      }
      count(v, out.rejected);
      ws_.verdicts_.push_back(verdictOf(v, blob, note, false));
      if (v == Verdict::kSplit) {
        for (const BlobVerdict& pv : ws_.split_verdicts_) ws_.verdicts_.push_back(pv);
      }
      if (v == Verdict::kAccepted) ws_.candidates_.push_back(note);
    }
    out.candidates = static_cast<std::int32_t>(ws_.candidates_.size());
    std::sort(ws_.candidates_.begin(), ws_.candidates_.end(),
              [](const Note& x, const Note& y) { return x.score > y.score; });
    const int keep = std::min<int>(config_.max_notes, static_cast<int>(ws_.candidates_.size()));
    for (int i = 0; i < keep; ++i) out.notes[i] = ws_.candidates_[i];
    out.count = keep;
    out.dropped_notes = static_cast<std::int32_t>(ws_.candidates_.size()) - keep;
    out.best = keep > 0 ? 0 : -1;
    return {};
  }

 private:
  NoteDetector(const Config& config, const CameraGeometry& camera)
      : config_(config), camera_(camera), classifier_(config.hsv), ws_(config) {
    if (camera.intrinsics.fx > 0) seed_ = seedGeometryFrom(camera.intrinsics, camera.T_robot_camera);
  }

  /// Boundary points of `blob` (mask pixels, pixel-edge positions): the extreme pixel edges of every row and
  /// every column, evenly subsampled to the capacity.
  void boundaryPoints(const BlobLabeler& labeler, const Blob& blob) {
    auto& lo_r = ws_.row_lo_;
    auto& hi_r = ws_.row_hi_;
    auto& lo_c = ws_.col_lo_;
    auto& hi_c = ws_.col_hi_;
    const int h = blob.height(), w = blob.width();
    for (int i = 0; i < h; ++i) { lo_r[i] = INT32_MAX; hi_r[i] = INT32_MIN; }
    for (int i = 0; i < w; ++i) { lo_c[i] = INT32_MAX; hi_c[i] = INT32_MIN; }
    for (std::int32_t r = blob.first_run; r >= 0; r = labeler.run(r).next) {
      const MaskRun& run = labeler.run(r);
      const int yi = run.y - blob.y_min;
      lo_r[yi] = std::min(lo_r[yi], run.x0);
      hi_r[yi] = std::max(hi_r[yi], run.x1 - 1);
      for (int x = run.x0; x < run.x1; ++x) {
        const int xi = x - blob.x_min;
        lo_c[xi] = std::min(lo_c[xi], run.y);
        hi_c[xi] = std::max(hi_c[xi], run.y);
      }
    }
    auto& pts = ws_.points_;
    pts.clear();
    const int total = 2 * (h + w);
    const int cap = static_cast<int>(pts.capacity());
    const int stride = (total + cap - 1) / cap;
    for (int i = 0; i < h; i += stride) {
      if (lo_r[i] == INT32_MAX) continue;
      pts.push_back(Point2d(lo_r[i] - 0.5, blob.y_min + i));
      pts.push_back(Point2d(hi_r[i] + 0.5, blob.y_min + i));
    }
    for (int i = 0; i < w; i += stride) {
      if (lo_c[i] == INT32_MAX) continue;
      pts.push_back(Point2d(blob.x_min + i, lo_c[i] - 0.5));
      pts.push_back(Point2d(blob.x_min + i, hi_c[i] + 0.5));
    }
  }

  /// Convex hull (Andrew's monotone chain) of ws_.points_ into ws_.hull_ (counter-clockwise, no repeat).
  void convexHull() {
    auto& s = ws_.sorted_;
    s.clear();
    for (const auto& p : ws_.points_) s.push_back(p);
    std::sort(s.begin(), s.end(), [](const Point2d& p, const Point2d& q) {
      return p.x() < q.x() || (p.x() == q.x() && p.y() < q.y());
    });
    auto& hull = ws_.hull_;
    hull.clear();
    const auto cross = [](const Point2d& o, const Point2d& p, const Point2d& q) {
      return (p.x() - o.x()) * (q.y() - o.y()) - (p.y() - o.y()) * (q.x() - o.x());
    };
    const int n = static_cast<int>(s.size());
    for (int i = 0; i < n; ++i) {
      while (hull.size() >= 2 && cross(hull[hull.size() - 2], hull.back(), s[i]) <= 0) hull.pop_back();
      hull.push_back(s[i]);
    }
    const std::size_t lower = hull.size() + 1;
    for (int i = n - 2; i >= 0; --i) {
      while (hull.size() >= lower && cross(hull[hull.size() - 2], hull.back(), s[i]) <= 0) hull.pop_back();
      hull.push_back(s[i]);
    }
    if (hull.size() > 1) hull.pop_back();
  }

  /// Distance from p to the hull polygon's boundary (plain doubles: this runs hull size x point count times).
  [[nodiscard]] double hullDistance(const Point2d& p) const {
    const auto& hull = ws_.hull_;
    double best2 = 1e300;
    const std::size_t n = hull.size();
    const double px = p.x(), py = p.y();
    for (std::size_t i = 0; i < n; ++i) {
      const double ax = hull[i].x(), ay = hull[i].y();
      const std::size_t j = i + 1 == n ? 0 : i + 1;
      const double abx = hull[j].x() - ax, aby = hull[j].y() - ay;
      const double len2 = abx * abx + aby * aby;
      double t = len2 > 0 ? ((px - ax) * abx + (py - ay) * aby) / len2 : 0.0;
      t = t < 0 ? 0 : (t > 1 ? 1 : t);
      const double dx = px - (ax + t * abx), dy = py - (ay + t * aby);
      best2 = std::min(best2, dx * dx + dy * dy);
    }
    return std::sqrt(best2);
  }

  [[nodiscard]] BlobVerdict verdictOf(Verdict v, const Blob& blob, const Note& note, bool piece) const {
    const int ds = config_.downsample;
    BlobVerdict bv;
    bv.verdict = v;
    bv.area_px = blob.area_px * ds * ds;
    bv.x_min = blob.x_min * ds;
    bv.y_min = blob.y_min * ds;
    bv.x_max = blob.x_max * ds + ds - 1;
    bv.y_max = blob.y_max * ds + ds - 1;
    bv.ellipse = note.ellipse;
    bv.shape = note.shape;
    bv.piece = piece;
    return bv;
  }

  /// The split pass for blob `index` of the blurred mask: evaluates the components of the unblurred mask that
  /// lie in it; true (pieces in ws_.split_notes_, their verdicts in ws_.split_verdicts_) when the accepted ones
  /// cover at least split_min_explained of its area; the blob's own verdict stands otherwise.
  bool splitBlob(std::int32_t index, const Blob& blob) {
    ws_.split_notes_.clear();
    ws_.split_verdicts_.clear();
    const GrayView c{ws_.split_mask_.get(), ws_.mask_w_, ws_.mask_h_};
    std::int64_t accepted_area = 0;
    for (const Blob& piece : ws_.split_labeler_.blobs()) {
      if (piece.x_min < blob.x_min || piece.x_max > blob.x_max || piece.y_min < blob.y_min || piece.y_max > blob.y_max) {
        continue;
      }
      const MaskRun& first = ws_.split_labeler_.run(piece.first_run);
      if (ws_.labeler_.blobAt(first.x0, first.y) != index) continue;  // a piece of a neighbouring blob
      Note note;
      const Verdict v = piece.touches_border && config_.reject_border ? Verdict::kBorder
                                                                       : evaluate(c, ws_.split_labeler_, piece, note);
      ws_.split_verdicts_.push_back(verdictOf(v, piece, note, true));
      if (v != Verdict::kAccepted) continue;
      accepted_area += piece.area_px;
      ws_.split_notes_.push_back(note);
    }
    return !ws_.split_notes_.empty() &&
           static_cast<double>(accepted_area) >= config_.split_min_explained * blob.area_px;
  }

  static void count(Verdict v, RejectCounts& r) {
    switch (v) {
      case Verdict::kAccepted: break;
      case Verdict::kBorder: ++r.border; break;
      case Verdict::kArea: ++r.area; break;
      case Verdict::kFit: ++r.fit; break;
      case Verdict::kAxisRatio: ++r.axis_ratio; break;
      case Verdict::kTilt: ++r.tilt; break;
      case Verdict::kInliers: ++r.inliers; break;
      case Verdict::kCoverage: ++r.coverage; break;
      case Verdict::kFill: ++r.fill; break;
      case Verdict::kRuns: ++r.runs; break;
      case Verdict::kRing: ++r.ring; break;
      case Verdict::kRange: ++r.range; break;
      case Verdict::kSize: ++r.size; break;
      case Verdict::kSplit: ++r.split; break;
    }
  }

  /// Fits, measures and filters one blob; fills `note` (its ellipse and evidence as far as they were measured)
  /// and returns kAccepted when it is a Note, else the first filter it failed.
  Verdict evaluate(GrayView mask, const BlobLabeler& labeler, const Blob& blob, Note& note) {
    boundaryPoints(labeler, blob);
    convexHull();
    // Points on (or within a pixel of) the convex hull: the outer silhouette. An occluder cutting a ring (a tag
    // in front, the frame of a rack) leaves a concave or straight cut whose points are off the ellipse; the
    // hull keeps the cut's two ends only, so the fit sees the ring's outer arc (the reason the seed fit ellipses).
    auto& near = ws_.near_hull_;
    near.clear();
    if (ws_.hull_.size() >= 3) {
      for (const auto& p : ws_.points_) {
        if (hullDistance(p) <= 1.0) near.push_back(p);
      }
    }
    auto& fit = ws_.fit_points_;
    fit.clear();
    for (const auto& p : near) fit.push_back(p);
    Expected<Ellipse> e = fitEllipseDirect(fit.span());
    const double tol_floor = 1.0;
    double inlier_fraction = 0;
    if (e) {
      // One robust refit: drop points far from the first ellipse (pieces of straight occluder edges), fit again.
      for (int iter = 0; iter < 2; ++iter) {
        const double tol = std::max(tol_floor, config_.inlier_tolerance * e->b);
        std::size_t kept = 0;
        for (std::size_t i = 0; i < fit.size(); ++i) {
          if (ellipseDistance(*e, fit[i]) <= 2.0 * tol) fit[kept++] = fit[i];
        }
        if (kept == fit.size() || kept < 6) break;
        fit.truncate(kept);
        auto refit = fitEllipseDirect(fit.span());
        if (!refit) break;
        e = refit;
      }
    }
    const bool fitted = e.has_value() && e->a < 4.0 * std::max(blob.width(), blob.height());
    if (fitted) {
      // Support: hull points within tolerance of the final ellipse, and the share of its perimeter they cover.
      const double tol = std::max(tol_floor, config_.inlier_tolerance * e->b);
      constexpr int kBins = 24;  // 15 degrees of the ellipse parameter each
      std::uint32_t bins = 0;
      int inliers = 0;
      const int near_hull = static_cast<int>(near.size());
      for (const auto& p : near) {
        if (ellipseDistance(*e, p) > tol) continue;
        ++inliers;
        const double t = ellipseParameter(*e, p);
        int bin = static_cast<int>((t + std::numbers::pi) / (2 * std::numbers::pi) * kBins);
        bin = std::clamp(bin, 0, kBins - 1);
        bins |= 1u << bin;
      }
      inlier_fraction = near_hull > 0 ? double(inliers) / near_hull : 0;
      note.shape.coverage = double(__builtin_popcount(bins)) / kBins;
    } else {
      auto m = ellipseFromMoments(blob.area_px, blob.sum_x, blob.sum_y, blob.sum_xx, blob.sum_xy, blob.sum_yy);
      if (!m) return Verdict::kFit;
      e = m;
    }
    note.shape.fitted = fitted;
    note.shape.inlier_fraction = inlier_fraction;
    Ellipse el = *e;
    note.shape.axis_ratio = el.b / el.a;
    note.shape.tilt_rad = std::abs(el.angle_rad);
    note.shape.fill = blob.area_px / std::max(el.area(), 1e-9);
    int run_count = 0;
    for (std::int32_t r = blob.first_run; r >= 0; r = labeler.run(r).next) ++run_count;
    note.shape.runs_per_row = double(run_count) / blob.height();
    note.shape.ring_match = ringMatch(mask, el);

    // Mask coordinates to full resolution: mask pixel i covers [ds i, ds i + ds), centre ds i + (ds - 1) / 2.
    const double ds = config_.downsample;
    el.cx = ds * el.cx + 0.5 * (ds - 1);
    el.cy = ds * el.cy + 0.5 * (ds - 1);
    el.a *= ds;
    el.b *= ds;
    note.area_px = blob.area_px * ds * ds;

    note.ellipse = el;
    if (!fitted) return Verdict::kFit;
    if (note.shape.axis_ratio < config_.min_axis_ratio || note.shape.axis_ratio > config_.max_axis_ratio) {
      return Verdict::kAxisRatio;
    }
    if (note.shape.tilt_rad > config_.max_tilt_rad) return Verdict::kTilt;
    if (inlier_fraction < config_.min_inlier_fraction) return Verdict::kInliers;
    if (note.shape.coverage < config_.min_coverage) return Verdict::kCoverage;
    if (note.shape.fill < config_.min_fill || note.shape.fill > config_.max_fill) return Verdict::kFill;
    if (note.shape.runs_per_row > config_.max_runs_per_row) return Verdict::kRuns;
    if (note.shape.ring_match < config_.min_ring_match) return Verdict::kRing;
    if (camera_.intrinsics.fx > 0 && config_.max_range_m > 0) {
      const double range = camera_.intrinsics.fx * 0.5 * config_.note_outer_diameter_m / el.a;  // el: outer ellipse
      if (range > config_.max_range_m) return Verdict::kRange;
    }

    if (config_.ring_correction) {
      // The seed's correction: the torus centre line is 12/14 of the outer diameter; the same pixel count
      // comes off the minor axis.
      const double shrink = el.a * (1.0 - 12.0 / 14.0);
      el.a -= shrink;
      el.b = std::max(el.b - shrink, 0.5);
    }
    note.ellipse = el;
    place(note);
    if (note.method == PlacementMethod::kRay && config_.max_size_ratio > 0 && note.ray.range_m > 0) {
      // A ring on the floor at this range has a known size; a red blob of the wrong size there is not a Note.
      const double outer_a = config_.ring_correction ? el.a * 14.0 / 12.0 : el.a;
      const double predicted = camera_.intrinsics.fx * 0.5 * config_.note_outer_diameter_m / note.ray.range_m;
      const double ratio = outer_a / predicted;
      if (ratio > config_.max_size_ratio || ratio < 1.0 / config_.max_size_ratio) return Verdict::kSize;
      // The silhouette's semi-minor axis: the outer circle foreshortened by the depression angle d of the ray,
      // plus the tube's top and near underside (f r cos d / range each side). Two Notes one behind the other
      // make a blob of the right width but twice that height.
      const double rise_m = camera_.T_robot_camera.t.z() - config_.note_center_height_m;
      const double sin_d = std::clamp(rise_m / note.ray.range_m, 0.0, 1.0);
      const double cos_d = std::sqrt(1.0 - sin_d * sin_d);
      const double tube_m = 0.5 * config_.note_outer_diameter_m * (2.0 / 14.0);  // 1 in of a 14 in Note
      const double predicted_b = camera_.intrinsics.fx / note.ray.range_m *
                                 (0.5 * config_.note_outer_diameter_m * sin_d + tube_m * cos_d);
      const double outer_b = config_.ring_correction ? el.b + (outer_a - el.a) : el.b;
      if (outer_b > config_.max_size_ratio * predicted_b) return Verdict::kSize;
    }
    const double d = note.method == PlacementMethod::kNone ? 1.0 : std::max(note.position.distance_m, 0.1);
    note.score = note.area_px / d;
    return Verdict::kAccepted;
  }

  /// Share of the mask pixels inside the outer ellipse `e` (mask coordinates) that agree with a ring model: set
  /// between the outer ellipse and the hole, clear in the hole. The hole is the inner edge of the torus (10 in of
  /// 14 in): semi-major a * 10 / 14, and the same pixel count off the minor axis (the seed's rule for the
  /// centre line, applied to the inner edge); when that leaves nothing the ring is seen edge-on and the model is a
  /// solid ellipse.
  [[nodiscard]] double ringMatch(GrayView mask, const Ellipse& e) const {
    const double a_h = e.a * 10.0 / 14.0;
    const double b_h = e.b - (e.a - a_h);
    const bool hole = b_h > 0.5;
    Ellipse h = e;
    h.a = a_h;
    h.b = hole ? b_h : 1.0;
    const int x0 = std::max(0, static_cast<int>(std::floor(e.cx - e.a)));
    const int x1 = std::min(mask.width() - 1, static_cast<int>(std::ceil(e.cx + e.a)));
    const int y0 = std::max(0, static_cast<int>(std::floor(e.cy - e.a)));
    const int y1 = std::min(mask.height() - 1, static_cast<int>(std::ceil(e.cy + e.a)));
    const double c = std::cos(e.angle_rad), s = std::sin(e.angle_rad);
    const double ia = 1.0 / e.a, ib = 1.0 / e.b, iha = 1.0 / h.a, ihb = 1.0 / h.b;
    int inside = 0, agree = 0;
    for (int y = y0; y <= y1; ++y) {
      const std::uint8_t* row = mask.row(y);
      const double dy = y - e.cy;
      for (int x = x0; x <= x1; ++x) {
        const double dx = x - e.cx;
        const double u = c * dx + s * dy, v = -s * dx + c * dy;
        if ((u * ia) * (u * ia) + (v * ib) * (v * ib) > 1.0) continue;
        ++inside;
        const bool in_hole = hole && (u * iha) * (u * iha) + (v * ihb) * (v * ihb) < 1.0;
        const bool set = row[x] != 0;
        if (set != in_hole) ++agree;
      }
    }
    return inside > 0 ? double(agree) / inside : 0;
  }

  void place(Note& note) const {
    note.method = PlacementMethod::kNone;
    if (!(camera_.intrinsics.fx > 0)) return;
    const double px = note.ellipse.cx, py = note.ellipse.cy;
    note.ray = placeByRay(camera_.intrinsics, camera_.T_robot_camera, px, py, config_.note_center_height_m);
    note.seed = placeBySeed(seed_, px, py);
    if (note.ray.valid) {
      note.method = PlacementMethod::kRay;
      note.position = note.ray;
      return;
    }
    // Above the horizon (a Note in a rack or on a stack): range from the apparent outer diameter.
    const auto ray = geo::unprojectRay<double>(camera_.intrinsics, geo::Vec2<double>(px, py));
    if (!ray) return;
    const double outer_a = config_.ring_correction ? note.ellipse.a * 14.0 / 12.0 : note.ellipse.a;
    const double range = camera_.intrinsics.fx * 0.5 * config_.note_outer_diameter_m / std::max(outer_a, 1e-6);
    const geo::Vec3<double> p = camera_.T_robot_camera * (*ray * range);
    note.method = PlacementMethod::kSize;
    note.position = fromRobotXy(p.x(), p.y(), range);
  }

  Config config_;
  CameraGeometry camera_;
  SeedGeometry seed_{};
  HsvClassifier classifier_;
  Workspace ws_;
};

}  // namespace fovea::note
