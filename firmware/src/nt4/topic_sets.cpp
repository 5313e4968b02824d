// Topic-set payloads: photon-serde packing of PhotonPipelineResult, Limelight's pose arrays, board switches.
#include "fovea/fw/nt4/topic_sets.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <numbers>

#include "nt4/le_bytes.hpp"
#include "fovea/algo/geometry/units.hpp"

namespace fovea::fw::nt4 {
namespace {


/// WPILib's Transform3d: Translation3d (x, y, z) then Rotation3d's Quaternion (w, x, y, z), doubles.
void putTransform(LeWriter& w, const Transform3& t) {
  for (const double v : {t.x_m, t.y_m, t.z_m, t.qw, t.qx, t.qy, t.qz}) w.f64(v);
}

using Mat3 = std::array<std::array<double, 3>, 3>;

Mat3 toMatrix(const Transform3& t) {
  const double w = t.qw, x = t.qx, y = t.qy, z = t.qz;
  return {{{1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)},
           {2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)},
           {2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)}}};
}

/// Quaternion of a rotation matrix (Shepperd's method: the largest diagonal term keeps it well conditioned).
void fromMatrix(const Mat3& m, Transform3& t) {
  const double trace = m[0][0] + m[1][1] + m[2][2];
  double w, x, y, z;
  if (trace > 0) {
    const double s = 2 * std::sqrt(1 + trace);
    w = s / 4;
    x = (m[2][1] - m[1][2]) / s;
    y = (m[0][2] - m[2][0]) / s;
    z = (m[1][0] - m[0][1]) / s;
  } else if (m[0][0] > m[1][1] && m[0][0] > m[2][2]) {
    const double s = 2 * std::sqrt(1 + m[0][0] - m[1][1] - m[2][2]);
    w = (m[2][1] - m[1][2]) / s;
    x = s / 4;
    y = (m[0][1] + m[1][0]) / s;
    z = (m[0][2] + m[2][0]) / s;
  } else if (m[1][1] > m[2][2]) {
    const double s = 2 * std::sqrt(1 + m[1][1] - m[0][0] - m[2][2]);
    w = (m[0][2] - m[2][0]) / s;
    x = (m[0][1] + m[1][0]) / s;
    y = s / 4;
    z = (m[1][2] + m[2][1]) / s;
  } else {
    const double s = 2 * std::sqrt(1 + m[2][2] - m[0][0] - m[1][1]);
    w = (m[1][0] - m[0][1]) / s;
    x = (m[0][2] + m[2][0]) / s;
    y = (m[1][2] + m[2][1]) / s;
    z = s / 4;
  }
  if (w < 0) {
    w = -w;
    x = -x;
    y = -y;
    z = -z;
  }
  t.qw = w;
  t.qx = x;
  t.qy = y;
  t.qz = z;
}

Mat3 multiply(const Mat3& a, const Mat3& b) {
  Mat3 c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) c[i][j] += a[i][k] * b[k][j];
  return c;
}

Mat3 transpose(const Mat3& a) {
  Mat3 t{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) t[i][j] = a[j][i];
  return t;
}

/// WPILib camera axes (X forward, Y left, Z up) to OpenCV axes (X right, Y down, Z forward).
constexpr Mat3 kCvFromWpi = {{{0, -1, 0}, {0, 0, -1}, {1, 0, 0}}};

void putTag7(const TagObservation& t, double* out) {
  out[0] = t.id;
  out[1] = t.tx_deg;
  out[2] = t.ty_deg;
  out[3] = t.area_percent;
  out[4] = t.distance_camera_m;
  out[5] = t.distance_robot_m;
  out[6] = t.ambiguity;
}

}  // namespace

void rollPitchYaw(const Transform3& T, double& roll, double& pitch, double& yaw) {
  const double w = T.qw, x = T.qx, y = T.qy, z = T.qz;
  roll = std::atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y));
  pitch = std::asin(std::clamp(2 * (w * y - z * x), -1.0, 1.0));
  yaw = std::atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

Transform3 inverse(const Transform3& T) {
  Transform3 inv;
  inv.qw = T.qw;
  inv.qx = -T.qx;
  inv.qy = -T.qy;
  inv.qz = -T.qz;
  const Mat3 rt = transpose(toMatrix(T));
  inv.x_m = -(rt[0][0] * T.x_m + rt[0][1] * T.y_m + rt[0][2] * T.z_m);
  inv.y_m = -(rt[1][0] * T.x_m + rt[1][1] * T.y_m + rt[1][2] * T.z_m);
  inv.z_m = -(rt[2][0] * T.x_m + rt[2][1] * T.y_m + rt[2][2] * T.z_m);
  return inv;
}

void toLimelightSpace(const Transform3& T, std::span<double, 6> out) {
  const Mat3& c = kCvFromWpi;
  out[0] = c[0][0] * T.x_m + c[0][1] * T.y_m + c[0][2] * T.z_m;
  out[1] = c[1][0] * T.x_m + c[1][1] * T.y_m + c[1][2] * T.z_m;
  out[2] = c[2][0] * T.x_m + c[2][1] * T.y_m + c[2][2] * T.z_m;
  Transform3 r;
  fromMatrix(multiply(multiply(c, toMatrix(T)), transpose(c)), r);
  double roll = 0, pitch = 0, yaw = 0;
  rollPitchYaw(r, roll, pitch, yaw);
  out[3] = roll * geo::kDegPerRad;
  out[4] = pitch * geo::kDegPerRad;
  out[5] = yaw * geo::kDegPerRad;
}

// ---- PhotonVision ----

std::span<const SchemaEntry> photonSchemas() {
  // photon-serde schema strings: "<type> <name>;" per field, nested photon types named "<Type>:<md5>", "[?]"
  // after variable-length arrays, "optional " before optional fields; the UUID of each is its text's MD5.
  static constexpr std::array<SchemaEntry, 10> kSchemas = {{
      {"struct:Translation3d", "structschema", "double x;double y;double z"},
      {"struct:Quaternion", "structschema", "double w;double x;double y;double z"},
      {"struct:Rotation3d", "structschema", "Quaternion q"},
      {"struct:Transform3d", "structschema", "Translation3d translation;Rotation3d rotation"},
      {"photonstruct:PhotonPipelineMetadata:ac0a45f686457856fb30af77699ea356", "photonstructschema",
       "int64 sequenceID;int64 captureTimestampMicros;int64 publishTimestampMicros;int64 timeSinceLastPong;"},
      {"photonstruct:TargetCorner:16f6ac0dedc8eaccb951f4895d9e18b6", "photonstructschema", "float64 x;float64 y;"},
      {"photonstruct:PhotonTrackedTarget:cc6dbb5c5c1e0fa808108019b20863f1", "photonstructschema",
       "float64 yaw;float64 pitch;float64 area;float64 skew;int32 fiducialId;int32 objDetectId;"
       "float32 objDetectConf;Transform3d bestCameraToTarget;Transform3d altCameraToTarget;float64 poseAmbiguity;"
       "TargetCorner:16f6ac0dedc8eaccb951f4895d9e18b6 minAreaRectCorners[?];"
       "TargetCorner:16f6ac0dedc8eaccb951f4895d9e18b6 detectedCorners[?];"},
      {"photonstruct:PnpResult:ae4d655c0a3104d88df4f5db144c1e86", "photonstructschema",
       "Transform3d best;Transform3d alt;float64 bestReprojErr;float64 altReprojErr;float64 ambiguity;"},
      {"photonstruct:MultiTargetPNPResult:541096947e9f3ca2d3f425ff7b04aa7b", "photonstructschema",
       "PnpResult:ae4d655c0a3104d88df4f5db144c1e86 estimatedPose;int16 fiducialIDsUsed[?];"},
      {"photonstruct:PhotonPipelineResult:4b2ff16a964b5e2bf04be0c1454d91c4", "photonstructschema",
       "PhotonPipelineMetadata:ac0a45f686457856fb30af77699ea356 metadata;"
       "PhotonTrackedTarget:cc6dbb5c5c1e0fa808108019b20863f1 targets[?];"
       "optional MultiTargetPNPResult:541096947e9f3ca2d3f425ff7b04aa7b multitagResult;"},
  }};
  return kSchemas;
}

std::size_t packPhotonResult(const CameraSnapshot& s, const PhotonMetadata& meta, std::span<std::uint8_t> out) {
  LeWriter w(out);
  w.i64(meta.sequence);
  w.i64(meta.capture_us);
  w.i64(meta.publish_us);
  w.i64(meta.since_last_pong_us);
  const std::size_t n = std::min<std::size_t>(s.tag_count, CameraSnapshot::kMaxTags);  // <= 127 as int8 needs
  w.i8(static_cast<std::int8_t>(n));
  for (std::size_t i = 0; i < n; ++i) {
    const TagObservation& t = s.tags[i];
    w.f64(t.tx_deg);
    w.f64(t.ty_deg);
    w.f64(t.area_percent);
    w.f64(t.skew_deg);
    w.i32(t.id);
    w.i32(-1);      // objDetectId: not an object detection
    w.f32(-1.0F);   // objDetectConf
    putTransform(w, t.T_camera_tag_best);
    putTransform(w, t.T_camera_tag_alt);
    w.f64(t.ambiguity);
    for (int list = 0; list < 2; ++list) {  // minAreaRectCorners, detectedCorners
      w.i8(4);
      for (const auto& c : t.corners_px) {
        w.f64(c[0]);
        w.f64(c[1]);
      }
    }
  }
  w.i8(s.has_multitag ? 1 : 0);  // optional flag (bool, one byte)
  if (s.has_multitag) {
    putTransform(w, s.T_field_camera);  // best: field to camera
    putTransform(w, s.T_field_camera);  // alt: a multi-tag solve has one solution
    w.f64(s.multitag_reprojection_px);
    w.f64(s.multitag_reprojection_px);
    w.f64(0.0);  // ambiguity of a multi-tag solve
    std::int8_t used = 0;
    for (std::size_t i = 0; i < n; ++i) used = static_cast<std::int8_t>(used + (s.tags[i].used_in_pose ? 1 : 0));
    w.i8(used);
    for (std::size_t i = 0; i < n; ++i) {
      if (s.tags[i].used_in_pose) w.i16(static_cast<std::int16_t>(s.tags[i].id));
    }
  }
  return w.size();
}

// ---- Limelight ----

int primaryTag(const CameraSnapshot& s) {
  int best = -1;
  for (std::size_t i = 0; i < s.tag_count && i < CameraSnapshot::kMaxTags; ++i) {
    if (best < 0 || s.tags[i].area_percent > s.tags[static_cast<std::size_t>(best)].area_percent) {
      best = static_cast<int>(i);
    }
  }
  return best;
}

std::size_t limelightBotpose(const CameraSnapshot& s, LimelightOrigin origin, const FieldSize& field,
                             std::span<double> out) {
  const std::size_t n = std::min<std::size_t>(s.tag_count, CameraSnapshot::kMaxTags);
  if (!s.has_pose || out.size() < 11 + 7 * n) return 0;
  double roll = 0, pitch = 0, yaw = 0;
  rollPitchYaw(s.T_field_robot, roll, pitch, yaw);
  double x = s.T_field_robot.x_m, y = s.T_field_robot.y_m;
  switch (origin) {
    case LimelightOrigin::kBlue: break;
    case LimelightOrigin::kFieldCenter:
      x -= field.length_m / 2;
      y -= field.width_m / 2;
      break;
    case LimelightOrigin::kRed:  // origin at the red corner, X towards blue: a half turn about the centre
      x = field.length_m - x;
      y = field.width_m - y;
      yaw += std::numbers::pi;
      if (yaw > std::numbers::pi) yaw -= 2 * std::numbers::pi;
      break;
  }
  out[0] = x;
  out[1] = y;
  out[2] = s.T_field_robot.z_m;
  out[3] = roll * geo::kDegPerRad;
  out[4] = pitch * geo::kDegPerRad;
  out[5] = yaw * geo::kDegPerRad;
  out[6] = static_cast<double>(s.capture_latency_us + s.processing_latency_us) / 1000.0;
  out[7] = static_cast<double>(n);
  // Tag span: the largest distance between two tags, from their camera-frame positions (rigid, so the same
  // as on the field).
  double span = 0, dist = 0, area = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Transform3& a = s.tags[i].T_camera_tag_best;
    for (std::size_t j = i + 1; j < n; ++j) {
      const Transform3& b = s.tags[j].T_camera_tag_best;
      span = std::max(span, std::hypot(a.x_m - b.x_m, a.y_m - b.y_m, a.z_m - b.z_m));
    }
    dist += s.tags[i].distance_camera_m;
    area += s.tags[i].area_percent;
  }
  out[8] = span;
  out[9] = n > 0 ? dist / static_cast<double>(n) : 0;
  out[10] = n > 0 ? area / static_cast<double>(n) : 0;
  for (std::size_t i = 0; i < n; ++i) putTag7(s.tags[i], &out[11 + 7 * i]);
  return 11 + 7 * n;
}

std::size_t limelightRawFiducials(const CameraSnapshot& s, std::span<double> out) {
  const std::size_t n = std::min<std::size_t>(s.tag_count, CameraSnapshot::kMaxTags);
  if (out.size() < 7 * n) return 0;
  for (std::size_t i = 0; i < n; ++i) putTag7(s.tags[i], &out[7 * i]);
  return 7 * n;
}

// ---- Board switches ----

Expected<TopicSets> parseTopicSets(const hal::json::Where& camera) {
  TopicSets sets;
  if (!camera.has("nt4")) return sets;
  auto nt4 = camera.object("nt4");
  if (!nt4) return std::unexpected(nt4.error());
  if (nt4->has("sets")) {
    auto list = nt4->array("sets");
    if (!list) return std::unexpected(list.error());
    sets.fovea = false;
    for (std::size_t i = 0; i < list->node().size(); ++i) {
      const hal::json::Where item = list->element(i);
      if (!item.node().is_string()) return std::unexpected(item.error("a topic set name must be a string"));
      const std::string name = item.node().get<std::string>();
      if (name == "fovea") sets.fovea = true;
      else if (name == "seed") sets.seed = true;
      else if (name == "limelight") sets.limelight = true;
      else if (name == "photonvision") sets.photonvision = true;
      else return std::unexpected(item.error("unknown topic set (fovea, seed, limelight, photonvision)"));
    }
  }
  auto ll = nt4->stringOr("limelight_name", "");
  if (!ll) return std::unexpected(ll.error());
  auto pv = nt4->stringOr("photon_name", "");
  if (!pv) return std::unexpected(pv.error());
  sets.limelight_name = *ll;
  sets.photon_name = *pv;
  return sets;
}

}  // namespace fovea::fw::nt4
