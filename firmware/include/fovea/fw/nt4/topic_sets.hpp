// The payload encoders of the topic sets: Limelight-compatible arrays and the PhotonVision-compatible packed
// PhotonPipelineResult, plus the topic-set switches read from a board file's camera entry.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "fovea/algo/core/error.hpp"
#include "fovea/fw/nt4/snapshot.hpp"
#include "fovea/hal/json.hpp"

namespace fovea::fw::nt4 {

/// Which topic sets one camera publishes (board file: `"nt4": {"sets": [...], "limelight_name", "photon_name"}`).
struct TopicSets {
  bool fovea = true;          ///< /fovea/<camera>/...
  bool seed = false;          ///< /fovea/<camera>/{rx, ry, theta, ntags, fps, time}
  bool limelight = false;     ///< /limelight-<limelight_name>/...
  bool photonvision = false;  ///< /photonvision/<photon_name>/...
  std::string limelight_name;  ///< empty: the camera's name
  std::string photon_name;     ///< empty: the camera's name
  bool operator==(const TopicSets&) const = default;
};

/// Reads the optional `nt4` object of a board camera entry (absent: fovea's own set only). Unknown set names
/// and wrong types are kBadInput errors naming the JSON path.
[[nodiscard]] Expected<TopicSets> parseTopicSets(const hal::json::Where& camera);

/// Field size for the Limelight origins (field centre, red corner). 2024 Crescendo: 16.541 m x 8.211 m (the
/// `field` entry of WPILib's 2024-crescendo.json).
struct FieldSize {
  double length_m = 16.541;
  double width_m = 8.211;
};

// ---- PhotonVision ----

/// PhotonLib's message UUID of PhotonPipelineResult since v2025.3.1: the MD5 of the schema text below.
inline constexpr std::string_view kPhotonResultUuid = "4b2ff16a964b5e2bf04be0c1454d91c4";
/// The schema topics PhotonLib's dynamic decoders read (`/.schema/<name>`, raw, type "photonstructschema"
/// or "structschema"), in dependency order. The texts are the photon-serde schema strings whose MD5 sums are
/// the UUIDs in the names (tests/fw/nt4 recomputes them).
struct SchemaEntry {
  std::string_view name;    ///< e.g. "photonstruct:PhotonPipelineResult:4b2ff16a..."
  std::string_view type;    ///< "photonstructschema" or "structschema"
  std::string_view schema;  ///< the schema text
};
[[nodiscard]] std::span<const SchemaEntry> photonSchemas();

/// The metadata block of a PhotonPipelineResult, all times in the server's (robot's) time base, microseconds.
struct PhotonMetadata {
  std::int64_t sequence = 0;
  std::int64_t capture_us = 0;
  std::int64_t publish_us = 0;
  std::int64_t since_last_pong_us = 0;
};

/// Bytes one result can take: metadata 32 + count 1 + 16 targets x 294 (4 float64 + 2 int32 + float32 +
/// 2 x Transform3d 56 + float64 + 2 x (count 1 + 4 corners x 16)) + flag 1 + multi-tag 169 (2 x 56 + 3 x 8 +
/// count 1 + 16 x int16) = 4907, rounded up.
inline constexpr std::size_t kPhotonResultMaxBytes = 5120;

/// Packs `snapshot` as photon-serde's little-endian PhotonPipelineResult into `out`; returns the byte count,
/// or 0 when `out` is too small. Targets: yaw = tx, pitch = ty, area, skew, fiducial id, objDetect id -1 and
/// confidence -1, best/alt camera-to-target, ambiguity, min-area-rect corners and detected corners (both the
/// detected corners). The multi-tag result is present when snapshot.has_multitag.
[[nodiscard]] std::size_t packPhotonResult(const CameraSnapshot& snapshot, const PhotonMetadata& metadata,
                                           std::span<std::uint8_t> out);

// ---- Limelight ----

enum class LimelightOrigin : std::uint8_t { kFieldCenter, kBlue, kRed };

/// Limelight's header (11) plus 7 per tag.
inline constexpr std::size_t kLimelightBotposeMax = 11 + 7 * CameraSnapshot::kMaxTags;

/// `botpose*` array: [x, y, z (m), roll, pitch, yaw (deg), latency_ms, tagCount, tagSpan_m, avgDist_m,
/// avgArea_pct] then per tag [id, txnc, tync, ta, distToCamera, distToRobot, ambiguity]. Empty (returns 0)
/// without a pose. `latency_ms` = capture latency + processing latency.
[[nodiscard]] std::size_t limelightBotpose(const CameraSnapshot& snapshot, LimelightOrigin origin,
                                           const FieldSize& field, std::span<double> out);
/// `rawfiducials`: 7 per tag as in botpose.
[[nodiscard]] std::size_t limelightRawFiducials(const CameraSnapshot& snapshot, std::span<double> out);
/// Index of the primary tag (largest area), or -1 without tags.
[[nodiscard]] int primaryTag(const CameraSnapshot& snapshot);
/// A transform as Limelight's 6-array [x, y, z (m), roll, pitch, yaw (deg)] with the translation and rotation
/// expressed in OpenCV axes (X right, Y down, Z forward), as Limelight's camera and target spaces are.
void toLimelightSpace(const Transform3& T_wpi, std::span<double, 6> out);
/// The inverse of a transform.
[[nodiscard]] Transform3 inverse(const Transform3& T);
/// Roll, pitch, yaw (rad) of a quaternion, WPILib's Rotation3d convention (extrinsic X, Y, Z).
void rollPitchYaw(const Transform3& T, double& roll_rad, double& pitch_rad, double& yaw_rad);

}  // namespace fovea::fw::nt4
