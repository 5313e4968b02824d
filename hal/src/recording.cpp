// Reading and writing the recording directory (docs/RECORDING.md): camera.json, frames.csv, frame images.
#include "fovea/hal/recording.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <opencv2/core.hpp>
#include <sstream>
#include <type_traits>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/geometry/units.hpp"
#include "fovea/hal/image_file.hpp"

namespace fovea::hal {
namespace {


// Reads an array of `n` finite numbers at member `key` of `where` into `out`.
Status readNumbers(const json::Where& where, std::string_view key, double* out, std::size_t n) {
  auto array = where.array(key);
  if (!array) return std::unexpected(array.error());
  if (array->node().size() != n) {
    return std::unexpected(where.errorAt(key, n == 3 ? "expected 3 numbers" : "expected 4 numbers"));
  }
  for (std::size_t i = 0; i < n; ++i) {
    const auto& v = array->node()[i];
    if (!v.is_number() || !std::isfinite(v.get<double>())) {
      return std::unexpected(array->element(i).error("expected a finite number"));
    }
    out[i] = v.get<double>();
  }
  return {};
}

// Parses one numeric field of a CSV line (an integer, or a finite floating-point number: from_chars, no locale,
// no leading '+'); `what` names the column for the message.
template <class T>
Status parseField(std::string_view text, T& out, std::string_view origin, int line, const char* what) {
  const char* begin = text.data();
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(begin, end, out);
  bool finite = true;
  if constexpr (std::is_floating_point_v<T>) finite = std::isfinite(out);
  if (ec != std::errc() || ptr != end || text.empty() || !finite) {
    return std::unexpected(makeError(Errc::kBadInput, "frames.csv: malformed field", "%.*s:%d: %s '%.*s'",
                                     static_cast<int>(origin.size()), origin.data(), line, what,
                                     static_cast<int>(text.size()), text.data()));
  }
  return {};
}

Status parseFloat(std::string_view text, float& out, std::string_view origin, int line, const char* what) {
  const std::string copy(text);
  char* end = nullptr;
  errno = 0;
  const float v = std::strtof(copy.c_str(), &end);
  if (copy.empty() || end != copy.c_str() + copy.size() || errno != 0 || !std::isfinite(v) || v < 0) {
    return std::unexpected(makeError(Errc::kBadInput, "frames.csv: malformed field", "%.*s:%d: %s '%s'",
                                     static_cast<int>(origin.size()), origin.data(), line, what, copy.c_str()));
  }
  out = v;
  return {};
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.back() == '\r' || s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  return s;
}

}  // namespace

json::Json poseToJson(const geo::Pose3d& T) {
  const auto q = T.quaternionWxyz();
  return json::Json{{"t", {T.t.x(), T.t.y(), T.t.z()}}, {"q", {q[0], q[1], q[2], q[3]}}};
}

Expected<geo::Pose3d> poseFromJson(const json::Where& where) {
  if (!where.node().is_object()) return std::unexpected(where.error("expected a transform {\"t\": [...], \"q\": [...]}"));
  double t[3], q[4];
  FOVEA_TRY(readNumbers(where, "t", t, 3));
  FOVEA_TRY(readNumbers(where, "q", q, 4));
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(norm > 1e-9)) return std::unexpected(where.errorAt("q", "quaternion is zero"));
  return geo::Pose3d::fromQuaternion(q[0], q[1], q[2], q[3], geo::Vec3<double>(t[0], t[1], t[2]));
}

std::string_view distortionModelName(geo::DistortionModel model) {
  switch (model) {
    case geo::DistortionModel::kNone: return "none";
    case geo::DistortionModel::kRadTan5: return "radtan5";
    case geo::DistortionModel::kRational8: return "rational8";
    case geo::DistortionModel::kThinPrism12: return "thinprism12";
    case geo::DistortionModel::kTilted14: return "tilted14";
  }
  return "none";
}

Expected<RecordingCamera> parseCameraJson(const json::Json& document, std::string_view origin) {
  const json::Where root(origin, document);
  if (!document.is_object()) return std::unexpected(root.error("camera.json must be a JSON object"));
  auto format = root.stringOr("format", "fovea-camera");
  if (!format) return std::unexpected(format.error());
  if (*format != "fovea-camera") return std::unexpected(root.errorAt("format", "not a fovea camera file"));
  auto version = root.integerOr("version", 1);
  if (!version) return std::unexpected(version.error());
  if (*version != 1) return std::unexpected(root.errorAt("version", "unsupported camera.json version (this build reads 1)"));

  RecordingCamera camera;
  auto name = root.stringOr("name", "camera");
  if (!name) return std::unexpected(name.error());
  if (name->empty()) return std::unexpected(root.errorAt("name", "camera name is empty"));
  camera.name = *name;
  auto& k = camera.intrinsics;
  auto width = root.integer("width");
  if (!width) return std::unexpected(width.error());
  auto height = root.integer("height");
  if (!height) return std::unexpected(height.error());
  if (*width <= 0 || *width > 16384) return std::unexpected(root.errorAt("width", "width must be 1..16384 px"));
  if (*height <= 0 || *height > 16384) return std::unexpected(root.errorAt("height", "height must be 1..16384 px"));
  k.width_px = static_cast<int>(*width);
  k.height_px = static_cast<int>(*height);
  const char* keys[] = {"fx", "fy", "cx", "cy"};
  double* values[] = {&k.fx, &k.fy, &k.cx, &k.cy};
  for (int i = 0; i < 4; ++i) {
    auto v = root.number(keys[i]);
    if (!v) return std::unexpected(v.error());
    *values[i] = *v;
  }
  if (!(k.fx > 0)) return std::unexpected(root.errorAt("fx", "focal length must be positive"));
  if (!(k.fy > 0)) return std::unexpected(root.errorAt("fy", "focal length must be positive"));

  std::size_t count = 0;
  if (root.has("distortion")) {
    auto dist = root.array("distortion");
    if (!dist) return std::unexpected(dist.error());
    count = dist->node().size();
    if (count != 0 && count != 4 && count != 5 && count != 8 && count != 12 && count != 14) {
      return std::unexpected(root.errorAt("distortion", "distortion must have 0, 4, 5, 8, 12 or 14 coefficients"));
    }
    for (std::size_t i = 0; i < count; ++i) {
      const auto& v = dist->node()[i];
      if (!v.is_number() || !std::isfinite(v.get<double>())) {
        return std::unexpected(dist->element(i).error("expected a finite number"));
      }
      k.dist[i] = v.get<double>();
    }
    if (count == 4) count = 5;
  }
  k.model = static_cast<geo::DistortionModel>(count);
  if (root.has("model")) {
    auto model_name = root.string("model");
    if (!model_name) return std::unexpected(model_name.error());
    auto model = geo::modelFromName(*model_name);
    if (!model) {
      return std::unexpected(
          root.errorAt("model", "unknown distortion model (none, radtan5, rational8, thinprism12, tilted14)"));
    }
    if (root.has("distortion") && *model != k.model && !(count == 0 && *model == geo::DistortionModel::kNone)) {
      return std::unexpected(root.errorAt("model", "model disagrees with the number of distortion coefficients"));
    }
    if (!root.has("distortion") && *model != geo::DistortionModel::kNone) {
      return std::unexpected(root.errorAt("model", "a distortion model needs its distortion coefficients"));
    }
  }

  if (root.has("mount")) {
    auto mount = root.object("mount");
    if (!mount) return std::unexpected(mount.error());
    const char* mkeys[] = {"x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "yaw_deg"};
    for (int i = 0; i < 6; ++i) {
      auto v = mount->numberOr(mkeys[i], 0.0);
      if (!v) return std::unexpected(v.error());
      camera.mount[i] = *v;
    }
    camera.has_mount_rpy = true;
    camera.has_mounting = true;
    camera.T_robot_camera = geo::T_robot_cameraFromMount(camera.mount[0], camera.mount[1], camera.mount[2],
                                                         camera.mount[3] * geo::kRadPerDeg, camera.mount[4] * geo::kRadPerDeg,
                                                         camera.mount[5] * geo::kRadPerDeg);
  }
  if (root.has("T_robot_camera")) {
    auto where = root.member("T_robot_camera");
    if (!where) return std::unexpected(where.error());
    auto pose = poseFromJson(*where);
    if (!pose) return std::unexpected(pose.error());
    camera.T_robot_camera = *pose;
    camera.has_mounting = true;
  }
  auto fps = root.numberOr("fps", 30.0);
  if (!fps) return std::unexpected(fps.error());
  if (!(*fps > 0 && *fps <= 10000)) return std::unexpected(root.errorAt("fps", "fps must be in (0, 10000]"));
  camera.fps = *fps;
  auto pixel_format = root.stringOr("pixel_format", "bgr8");
  if (!pixel_format) return std::unexpected(pixel_format.error());
  if (*pixel_format == "bgr8") {
    camera.pixel_format = PixelFormat::kBgr8;
  } else if (*pixel_format == "gray8") {
    camera.pixel_format = PixelFormat::kGray8;
  } else {
    return std::unexpected(root.errorAt("pixel_format", "pixel_format must be \"bgr8\" or \"gray8\""));
  }
  return camera;
}

Expected<RecordingCamera> readCameraJson(const std::string& path) {
  auto document = json::readFile(path);
  if (!document) return std::unexpected(document.error());
  return parseCameraJson(*document, path);
}

json::Json cameraToJson(const RecordingCamera& camera) {
  const auto& k = camera.intrinsics;
  json::Json distortion = json::Json::array();
  for (int i = 0; i < geo::coefficientCount(k.model); ++i) distortion.push_back(k.dist[static_cast<std::size_t>(i)]);
  json::Json doc = {{"format", "fovea-camera"},
                    {"version", 1},
                    {"name", camera.name},
                    {"width", k.width_px},
                    {"height", k.height_px},
                    {"fx", k.fx},
                    {"fy", k.fy},
                    {"cx", k.cx},
                    {"cy", k.cy},
                    {"model", std::string(distortionModelName(k.model))},
                    {"distortion", distortion},
                    {"fps", camera.fps},
                    {"pixel_format", camera.pixel_format == PixelFormat::kGray8 ? "gray8" : "bgr8"}};
  if (camera.has_mounting) doc["T_robot_camera"] = poseToJson(camera.T_robot_camera);
  if (camera.has_mount_rpy) {
    doc["mount"] = {{"x_m", camera.mount[0]},      {"y_m", camera.mount[1]},       {"z_m", camera.mount[2]},
                    {"roll_deg", camera.mount[3]}, {"pitch_deg", camera.mount[4]}, {"yaw_deg", camera.mount[5]}};
  }
  return doc;
}

Expected<std::vector<RecordingFrame>> parseFramesCsv(std::string_view text, std::string_view origin) {
  std::vector<RecordingFrame> frames;
  int line_number = 0;
  bool header_seen = false;
  bool with_exposure = false, with_yaw = false;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = trim(text.substr(pos, end - pos));
    pos = end + 1;
    ++line_number;
    if (line.empty() || line.front() == '#') continue;
    if (!header_seen) {
      constexpr std::string_view kYaw = ",robot_yaw_deg";
      std::string_view columns = line;
      with_yaw = columns.ends_with(kYaw);
      if (with_yaw) columns.remove_suffix(kYaw.size());
      if (columns == "index,capture_us,file") {
        with_exposure = false;
      } else if (columns == "index,capture_us,file,exposure_us,gain") {
        with_exposure = true;
      } else {
        return std::unexpected(makeError(
            Errc::kBadInput, "frames.csv: the header must be index,capture_us,file[,exposure_us,gain][,robot_yaw_deg]",
            "%.*s:%d", static_cast<int>(origin.size()), origin.data(), line_number));
      }
      header_seen = true;
      continue;
    }
    std::string_view fields[6];
    int count = 0;
    std::size_t start = 0;
    while (count < 6) {
      const std::size_t comma = line.find(',', start);
      fields[count++] = trim(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
      if (comma == std::string_view::npos) {
        start = std::string_view::npos;
        break;
      }
      start = comma + 1;
    }
    const int expected = (with_exposure ? 5 : 3) + (with_yaw ? 1 : 0);
    if (count != expected || start != std::string_view::npos) {
      return std::unexpected(makeError(Errc::kBadInput, "frames.csv: wrong number of fields", "%.*s:%d: expected %d",
                                       static_cast<int>(origin.size()), origin.data(), line_number, expected));
    }
    RecordingFrame frame;
    FOVEA_TRY(parseField(fields[0], frame.index, origin, line_number, "index"));
    FOVEA_TRY(parseField(fields[1], frame.capture_us, origin, line_number, "capture_us"));
    if (fields[2].empty()) {
      return std::unexpected(makeError(Errc::kBadInput, "frames.csv: empty file name", "%.*s:%d",
                                       static_cast<int>(origin.size()), origin.data(), line_number));
    }
    frame.file = std::string(fields[2]);
    if (with_exposure) {
      FOVEA_TRY(parseField(fields[3], frame.exposure_us, origin, line_number, "exposure_us"));
      FOVEA_TRY(parseFloat(fields[4], frame.gain, origin, line_number, "gain"));
      if (frame.exposure_us < 0) {
        return std::unexpected(makeError(Errc::kBadInput, "frames.csv: negative exposure", "%.*s:%d",
                                         static_cast<int>(origin.size()), origin.data(), line_number));
      }
    }
    // An empty yaw: the recorder had no gyro sample for this frame.
    if (with_yaw && !fields[expected - 1].empty()) {
      double yaw_deg = 0;
      FOVEA_TRY(parseField(fields[expected - 1], yaw_deg, origin, line_number, "robot_yaw_deg"));
      frame.robot_yaw_deg = yaw_deg;
    }
    if (frame.index < 0) {
      return std::unexpected(makeError(Errc::kBadInput, "frames.csv: negative index", "%.*s:%d",
                                       static_cast<int>(origin.size()), origin.data(), line_number));
    }
    if (!frames.empty() && frame.index <= frames.back().index) {
      return std::unexpected(makeError(Errc::kBadInput, "frames.csv: index must increase", "%.*s:%d: %lld after %lld",
                                       static_cast<int>(origin.size()), origin.data(), line_number,
                                       static_cast<long long>(frame.index), static_cast<long long>(frames.back().index)));
    }
    if (!frames.empty() && frame.capture_us < frames.back().capture_us) {
      return std::unexpected(makeError(Errc::kBadInput, "frames.csv: capture_us goes backwards", "%.*s:%d",
                                       static_cast<int>(origin.size()), origin.data(), line_number));
    }
    frames.push_back(std::move(frame));
  }
  if (!header_seen) {
    return std::unexpected(makeError(Errc::kBadInput, "frames.csv: empty (no header line)", "%.*s",
                                     static_cast<int>(origin.size()), origin.data()));
  }
  return frames;
}

Expected<std::vector<RecordingFrame>> readFramesCsv(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return std::unexpected(makeError(Errc::kNotFound, "cannot open file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  std::ostringstream text;
  text << in.rdbuf();
  return parseFramesCsv(text.str(), path);
}

Status writeTextFile(const std::string& path, std::string_view text) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) {
    return std::unexpected(makeError(Errc::kIo, "cannot write file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  const bool closed = std::fclose(f) == 0;
  if (!ok || !closed) return std::unexpected(makeError(Errc::kIo, "cannot write file", "%s", path.c_str()));
  return {};
}

Status RecordingWriter::open(const std::string& dir, const RecordingCamera& camera, ImageFormat format,
                             int jpeg_quality) {
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(dir) / "frames", ec);
  if (ec) {
    return std::unexpected(
        makeError(Errc::kIo, "cannot create the recording directory", "%s: %s", dir.c_str(), ec.message().c_str()));
  }
  dir_ = dir;
  format_ = format;
  jpeg_quality_ = std::clamp(jpeg_quality, 1, 100);
  frames_.clear();
  return writeTextFile(dir + "/camera.json", cameraToJson(camera).dump(2) + "\n");
}

std::string RecordingWriter::frameFile(std::int64_t index) const {
  char name[64];
  std::snprintf(name, sizeof(name), "frames/%06lld.%s", static_cast<long long>(index),
                format_ == ImageFormat::kJpeg ? "jpg" : "png");
  return name;
}

Status RecordingWriter::writeImage(std::int64_t index, BgrView image) const {
  const cv::Mat mat(image.height(), image.width(), CV_8UC3, const_cast<Bgr8*>(image.data()),
                    static_cast<std::size_t>(image.strideBytes()));
  return writeImageFile(dir_ + "/" + frameFile(index), mat, jpeg_quality_);  // format from the extension
}

Status RecordingWriter::writeImage(std::int64_t index, GrayView image) const {
  const cv::Mat mat(image.height(), image.width(), CV_8UC1, const_cast<std::uint8_t*>(image.data()),
                    static_cast<std::size_t>(image.strideBytes()));
  return writeImageFile(dir_ + "/" + frameFile(index), mat, jpeg_quality_);  // format from the extension
}

void RecordingWriter::addFrame(const RecordingFrame& frame) { frames_.push_back(frame); }

Status RecordingWriter::close() {
  std::sort(frames_.begin(), frames_.end(), [](const auto& a, const auto& b) { return a.index < b.index; });
  // The yaw column only when some frame has a gyro sample (a frame without one leaves its field empty).
  const bool with_yaw =
      std::any_of(frames_.begin(), frames_.end(), [](const auto& f) { return f.robot_yaw_deg.has_value(); });
  std::string text =
      with_yaw ? "index,capture_us,file,exposure_us,gain,robot_yaw_deg\n" : "index,capture_us,file,exposure_us,gain\n";
  char line[512];
  for (const auto& f : frames_) {
    std::snprintf(line, sizeof(line), "%lld,%lld,%s,%d,%.4g", static_cast<long long>(f.index),
                  static_cast<long long>(f.capture_us), f.file.c_str(), static_cast<int>(f.exposure_us),
                  static_cast<double>(f.gain));
    text += line;
    if (with_yaw) {
      text += ',';
      // The shortest text that reads back as the same double.
      if (f.robot_yaw_deg) {
        const auto r = std::to_chars(line, line + sizeof(line), *f.robot_yaw_deg);
        text.append(line, r.ptr);
      }
    }
    text += '\n';
  }
  return writeTextFile(dir_ + "/frames.csv", text);
}

}  // namespace fovea::hal
