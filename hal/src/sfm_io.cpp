// Files of structure from motion: COLMAP text model, TUM trajectories, PLY, and Middlebury/Strecha truth.
#include "fovea/hal/sfm_io.hpp"

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <system_error>

namespace fovea::hal {
namespace {

// Every double in the model files: "%.17g" (enough digits to read back the same double), which std::to_chars
// with chars_format::general and precision 17 is defined as, the text a stream with precision(17) wrote
// before, without num_put's locale machinery (a 20-image model holds ~110 000 numbers, written after the work).
struct Exact {
  double value;
};

std::ostream& operator<<(std::ostream& out, Exact x) {
  char buf[40];
  const auto r = std::to_chars(buf, buf + sizeof buf, x.value, std::chars_format::general, 17);
  return out.write(buf, r.ptr - buf);
}

std::unexpected<Error> ioError(const char* message, const std::filesystem::path& path) {
  return std::unexpected(makeError(Errc::kIo, message, "%s: %s", path.c_str(), std::strerror(errno)));
}

std::unexpected<Error> badLine(const char* message, const std::filesystem::path& path, int line) {
  return std::unexpected(makeError(Errc::kBadInput, message, "%s:%d", path.c_str(), line));
}

Expected<std::ifstream> openRead(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) {
    return std::unexpected(makeError(Errc::kNotFound, "cannot open file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  return in;
}

// Splits a line into its whitespace-separated fields.
std::vector<std::string> fields(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream s(line);
  std::string f;
  while (s >> f) out.push_back(f);
  return out;
}

// Parses a finite double; false for anything else (including trailing garbage, NaN and infinity).
bool parseDouble(const std::string& text, double& out) {
  char* end = nullptr;
  errno = 0;
  out = std::strtod(text.c_str(), &end);
  return end != text.c_str() && *end == '\0' && errno == 0 && std::isfinite(out);
}

bool parseInt(const std::string& text, long long& out) {
  char* end = nullptr;
  errno = 0;
  out = std::strtoll(text.c_str(), &end, 10);
  return end != text.c_str() && *end == '\0' && errno == 0;
}

bool isComment(const std::string& line) {
  const auto first = line.find_first_not_of(" \t\r");
  return first == std::string::npos || line[first] == '#';
}

// Reads the data lines of a file (comments and blank lines skipped), each with its 1-based line number.
Expected<std::vector<std::pair<int, std::string>>> dataLines(const std::filesystem::path& path, bool keep_blank) {
  auto in = openRead(path);
  if (!in) return std::unexpected(in.error());
  std::vector<std::pair<int, std::string>> out;
  std::string line;
  int number = 0;
  while (std::getline(*in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const bool blank = line.find_first_not_of(" \t") == std::string::npos;
    if (blank ? !keep_blank : isComment(line)) continue;
    out.emplace_back(number, line);
  }
  return out;
}

// A rotation matrix from rows read from a file: orthonormal with determinant +1 to 1e-4, then re-orthonormalised
// (files print 6-20 digits).
bool toRotation(const Eigen::Matrix3d& M, Eigen::Matrix3d& R) {
  if ((M.transpose() * M - Eigen::Matrix3d::Identity()).norm() > 1e-4 || std::abs(M.determinant() - 1) > 1e-4) {
    return false;
  }
  Eigen::Quaterniond q(M);
  R = q.normalized().toRotationMatrix();
  return true;
}

// COLMAP puts the image's top-left corner at (0, 0), so the top-left pixel's centre is (0.5, 0.5) in its files
// (its SIFT adds 0.5 to VLFeat's keypoints); fovea, like OpenCV, puts that centre at (0, 0). An SfmModel holds
// fovea's coordinates, the files COLMAP's: the principal point and the keypoints move by half a pixel on the way
// out and back on the way in, so that COLMAP and OpenMVS undistort and densify fovea's model with its camera.
constexpr double kColmapPixelOffset = 0.5;

// COLMAP 3.8's camera models: where cx sits in the parameters (cy follows it) and how many there are.
struct ColmapModelShape {
  const char* name;
  int cx_index, params;
};
constexpr std::array<ColmapModelShape, 11> kColmapModels = {{{"SIMPLE_PINHOLE", 1, 3},
                                                             {"PINHOLE", 2, 4},
                                                             {"SIMPLE_RADIAL", 1, 4},
                                                             {"RADIAL", 1, 5},
                                                             {"OPENCV", 2, 8},
                                                             {"OPENCV_FISHEYE", 2, 8},
                                                             {"FULL_OPENCV", 2, 12},
                                                             {"FOV", 2, 5},
                                                             {"SIMPLE_RADIAL_FISHEYE", 1, 4},
                                                             {"RADIAL_FISHEYE", 1, 5},
                                                             {"THIN_PRISM_FISHEYE", 2, 12}}};

const ColmapModelShape* colmapModel(const std::string& name) {
  for (const ColmapModelShape& m : kColmapModels) {
    if (name == m.name) return &m;
  }
  return nullptr;
}

// Moves a COLMAP model's principal point by `offset` (COLMAP's from fovea's: +0.5).
void shiftPrincipalPoint(SfmCamera& c, const ColmapModelShape& shape, double offset) {
  c.params[static_cast<std::size_t>(shape.cx_index)] += offset;
  c.params[static_cast<std::size_t>(shape.cx_index) + 1] += offset;
}

}  // namespace

Status writeColmapText(const SfmModel& model, const std::filesystem::path& dir) {
  // Every camera is checked before any file is written (no half-written model).
  for (const SfmCamera& c : model.cameras) {
    const ColmapModelShape* shape = colmapModel(c.model);
    if (shape == nullptr || static_cast<int>(c.params.size()) != shape->params) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "cannot write camera: not a COLMAP 3.8 model with its parameter count",
                                       "camera %u, model %s, %zu parameters", c.id, c.model.c_str(), c.params.size()));
    }
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return std::unexpected(makeError(Errc::kIo, "cannot create directory", "%s: %s", dir.c_str(), ec.message().c_str()));
  {
    const auto path = dir / "cameras.txt";
    std::ofstream out(path);
    if (!out) return ioError("cannot write file", path);
    out << "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        << "# Number of cameras: " << model.cameras.size() << "\n";
    for (SfmCamera c : model.cameras) {
      shiftPrincipalPoint(c, *colmapModel(c.model), kColmapPixelOffset);  // checked above
      out << c.id << ' ' << c.model << ' ' << c.width_px << ' ' << c.height_px;
      for (double p : c.params) out << ' ' << Exact{p};
      out << '\n';
    }
    if (!out) return ioError("write failed", path);
  }
  {
    const auto path = dir / "images.txt";
    std::ofstream out(path);
    if (!out) return ioError("cannot write file", path);
    std::size_t observations = 0;
    for (const SfmImage& im : model.images) {
      for (std::int64_t id : im.point3d_ids) observations += id >= 0 ? 1 : 0;
    }
    const double mean = model.images.empty() ? 0.0 : static_cast<double>(observations) / model.images.size();
    out << "# Image list with two lines of data per image:\n"
        << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
        << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
        << "# Number of images: " << model.images.size() << ", mean observations per image: " << mean << "\n";
    for (const SfmImage& im : model.images) {
      const auto q = im.T_camera_world.quaternionWxyz();
      const Eigen::Vector3d& t = im.T_camera_world.t;
      out << im.id << ' ' << Exact{q[0]} << ' ' << Exact{q[1]} << ' ' << Exact{q[2]} << ' ' << Exact{q[3]} << ' '
          << Exact{t.x()} << ' ' << Exact{t.y()} << ' ' << Exact{t.z()} << ' ' << im.camera_id << ' ' << im.name
          << '\n';
      for (std::size_t k = 0; k < im.points2d_px.size(); ++k) {
        if (k > 0) out << ' ';
        const std::int64_t id = k < im.point3d_ids.size() ? im.point3d_ids[k] : -1;
        out << Exact{im.points2d_px[k].x() + kColmapPixelOffset} << ' '
            << Exact{im.points2d_px[k].y() + kColmapPixelOffset} << ' ' << id;
      }
      out << '\n';
    }
    if (!out) return ioError("write failed", path);
  }
  {
    const auto path = dir / "points3D.txt";
    std::ofstream out(path);
    if (!out) return ioError("cannot write file", path);
    std::size_t track_sum = 0;
    for (const SfmPoint& p : model.points) track_sum += p.track.size();
    const double mean = model.points.empty() ? 0.0 : static_cast<double>(track_sum) / model.points.size();
    out << "# 3D point list with one line of data per point:\n"
        << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
        << "# Number of points: " << model.points.size() << ", mean track length: " << mean << "\n";
    for (const SfmPoint& p : model.points) {
      out << p.id << ' ' << Exact{p.p_world.x()} << ' ' << Exact{p.p_world.y()} << ' ' << Exact{p.p_world.z()} << ' '
          << static_cast<int>(p.rgb[0]) << ' ' << static_cast<int>(p.rgb[1]) << ' ' << static_cast<int>(p.rgb[2]) << ' '
          << Exact{p.error_px};
      for (const SfmTrackElement& e : p.track) out << ' ' << e.image_id << ' ' << e.point2d_index;
      out << '\n';
    }
    if (!out) return ioError("write failed", path);
  }
  return {};
}

Expected<SfmModel> readColmapText(const std::filesystem::path& dir) {
  SfmModel model;
  {
    const auto path = dir / "cameras.txt";
    auto lines = dataLines(path, false);
    if (!lines) return std::unexpected(lines.error());
    for (const auto& [number, line] : *lines) {
      const auto f = fields(line);
      long long id = 0, w = 0, h = 0;
      if (f.size() < 5 || !parseInt(f[0], id) || !parseInt(f[2], w) || !parseInt(f[3], h) || id < 0 || w <= 0 ||
          h <= 0) {
        return badLine("cameras.txt: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...", path, number);
      }
      SfmCamera c;
      c.id = static_cast<std::uint32_t>(id);
      c.model = f[1];
      c.width_px = static_cast<int>(w);
      c.height_px = static_cast<int>(h);
      for (std::size_t k = 4; k < f.size(); ++k) {
        double v = 0;
        if (!parseDouble(f[k], v)) return badLine("cameras.txt: camera parameter is not a finite number", path, number);
        c.params.push_back(v);
      }
      // A model COLMAP 3.8 does not have keeps its parameters as written (fovea projects only the pinhole
      // and radial ones; the poses are scored all the same); one it has must have its parameter count.
      if (const ColmapModelShape* shape = colmapModel(c.model)) {
        if (static_cast<int>(c.params.size()) != shape->params) {
          return badLine("cameras.txt: wrong parameter count for the camera model", path, number);
        }
        shiftPrincipalPoint(c, *shape, -kColmapPixelOffset);
      }
      model.cameras.push_back(std::move(c));
    }
  }
  {
    const auto path = dir / "images.txt";
    // Two lines per image, and the second may be empty (an image with no keypoints): keep blank lines.
    auto lines = dataLines(path, true);
    if (!lines) return std::unexpected(lines.error());
    // Blank lines before the first image line are not keypoint lines.
    std::size_t k = 0;
    while (k < lines->size() && fields((*lines)[k].second).empty()) ++k;
    while (k < lines->size()) {
      const auto& [number, line] = (*lines)[k];
      const auto f = fields(line);
      if (f.empty()) {
        ++k;
        continue;
      }
      long long id = 0, cam = 0;
      double v[7];
      bool ok = f.size() >= 10 && parseInt(f[0], id) && parseInt(f[8], cam) && id >= 0 && cam >= 0;
      for (int i = 0; ok && i < 7; ++i) ok = parseDouble(f[static_cast<std::size_t>(i + 1)], v[i]);
      if (!ok) return badLine("images.txt: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME", path, number);
      const double qn = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]);
      if (std::abs(qn - 1.0) > 1e-3) return badLine("images.txt: quaternion is not of unit length", path, number);
      const bool known = std::any_of(model.cameras.begin(), model.cameras.end(),
                                     [&](const SfmCamera& c) { return c.id == static_cast<std::uint32_t>(cam); });
      if (!known) return badLine("images.txt: image refers to a camera not in cameras.txt", path, number);
      SfmImage im;
      im.id = static_cast<std::uint32_t>(id);
      im.camera_id = static_cast<std::uint32_t>(cam);
      // The name may contain spaces: everything after the camera id.
      const std::string::size_type name_at = [&] {
        std::istringstream s(line);
        std::string skip;
        for (int i = 0; i < 9; ++i) s >> skip;
        s >> std::ws;
        return s.eof() ? line.size() : static_cast<std::string::size_type>(s.tellg());
      }();
      im.name = line.substr(name_at);
      while (!im.name.empty() && (im.name.back() == ' ' || im.name.back() == '\t')) im.name.pop_back();
      im.T_camera_world = geo::Pose3d::fromQuaternion(v[0], v[1], v[2], v[3], Eigen::Vector3d(v[4], v[5], v[6]));
      ++k;
      if (k < lines->size()) {
        const auto& [pnumber, pline] = (*lines)[k];
        const auto pf = fields(pline);
        if (pf.size() % 3 != 0) return badLine("images.txt: POINTS2D must be triples X Y POINT3D_ID", path, pnumber);
        for (std::size_t i = 0; i < pf.size(); i += 3) {
          double x = 0, y = 0;
          long long pid = 0;
          if (!parseDouble(pf[i], x) || !parseDouble(pf[i + 1], y) || !parseInt(pf[i + 2], pid)) {
            return badLine("images.txt: malformed POINTS2D triple", path, pnumber);
          }
          im.points2d_px.emplace_back(x - kColmapPixelOffset, y - kColmapPixelOffset);
          im.point3d_ids.push_back(pid);
        }
        ++k;
      }
      model.images.push_back(std::move(im));
    }
  }
  {
    const auto path = dir / "points3D.txt";
    auto lines = dataLines(path, false);
    if (!lines) return std::unexpected(lines.error());
    for (const auto& [number, line] : *lines) {
      const auto f = fields(line);
      long long id = 0, rgb[3] = {};
      double xyz[3], err = 0;
      bool ok = f.size() >= 8 && (f.size() - 8) % 2 == 0 && parseInt(f[0], id) && id >= 0;
      for (int i = 0; ok && i < 3; ++i) ok = parseDouble(f[static_cast<std::size_t>(1 + i)], xyz[i]);
      for (int i = 0; ok && i < 3; ++i) {
        ok = parseInt(f[static_cast<std::size_t>(4 + i)], rgb[i]) && rgb[i] >= 0 && rgb[i] <= 255;
      }
      ok = ok && parseDouble(f[7], err);
      if (!ok) return badLine("points3D.txt: expected POINT3D_ID X Y Z R G B ERROR TRACK...", path, number);
      SfmPoint p;
      p.id = static_cast<std::uint64_t>(id);
      p.p_world = Eigen::Vector3d(xyz[0], xyz[1], xyz[2]);
      p.rgb = {static_cast<std::uint8_t>(rgb[0]), static_cast<std::uint8_t>(rgb[1]), static_cast<std::uint8_t>(rgb[2])};
      p.error_px = err;
      for (std::size_t i = 8; i < f.size(); i += 2) {
        long long im = 0, idx = 0;
        if (!parseInt(f[i], im) || !parseInt(f[i + 1], idx) || im < 0 || idx < 0) {
          return badLine("points3D.txt: malformed track element", path, number);
        }
        p.track.push_back({static_cast<std::uint32_t>(im), static_cast<std::uint32_t>(idx)});
      }
      model.points.push_back(std::move(p));
    }
  }
  return model;
}

Status writeTum(const std::filesystem::path& path, const std::vector<TumPose>& poses) {
  std::ofstream out(path);
  if (!out) return ioError("cannot write file", path);
  out << "# timestamp tx ty tz qx qy qz qw (T_world_camera)\n";
  for (const TumPose& p : poses) {
    const auto q = p.T_world_camera.quaternionWxyz();
    const Eigen::Vector3d& t = p.T_world_camera.t;
    out << Exact{p.timestamp_s} << ' ' << Exact{t.x()} << ' ' << Exact{t.y()} << ' ' << Exact{t.z()} << ' '
        << Exact{q[1]} << ' ' << Exact{q[2]} << ' ' << Exact{q[3]} << ' ' << Exact{q[0]} << '\n';
  }
  if (!out) return ioError("write failed", path);
  return {};
}

Expected<std::vector<TumPose>> readTum(const std::filesystem::path& path) {
  auto lines = dataLines(path, false);
  if (!lines) return std::unexpected(lines.error());
  std::vector<TumPose> poses;
  for (const auto& [number, line] : *lines) {
    const auto f = fields(line);
    double v[8];
    bool ok = f.size() == 8;
    for (int i = 0; ok && i < 8; ++i) ok = parseDouble(f[static_cast<std::size_t>(i)], v[i]);
    if (!ok) return badLine("TUM trajectory: expected 8 numbers: timestamp tx ty tz qx qy qz qw", path, number);
    const double qn = std::sqrt(v[4] * v[4] + v[5] * v[5] + v[6] * v[6] + v[7] * v[7]);
    if (std::abs(qn - 1.0) > 1e-3) return badLine("TUM trajectory: quaternion is not of unit length", path, number);
    poses.push_back({v[0], geo::Pose3d::fromQuaternion(v[7], v[4], v[5], v[6], Eigen::Vector3d(v[1], v[2], v[3]))});
  }
  return poses;
}

Expected<FeatureTracks> readFeatureTracks(const std::filesystem::path& path) {
  auto lines = dataLines(path, false);
  if (!lines) return std::unexpected(lines.error());
  FeatureTracks tracks;
  const double missing = std::nan("");
  for (const auto& [number, line] : *lines) {
    const auto f = fields(line);
    if (f.size() % 2 != 0) return badLine("tracks: expected x y pairs (an even count of numbers)", path, number);
    const int frames = static_cast<int>(f.size() / 2);
    if (frames == 0) return badLine("tracks: a line without observations", path, number);
    std::vector<Eigen::Vector2d> track(static_cast<std::size_t>(frames));
    for (int k = 0; k < frames; ++k) {
      double x = 0, y = 0;
      if (!parseDouble(f[2 * static_cast<std::size_t>(k)], x) || !parseDouble(f[2 * static_cast<std::size_t>(k) + 1], y)) {
        return badLine("tracks: not a number", path, number);
      }
      // -1 -1 is "not seen" (OpenCV's convention); a single -1 beside a real coordinate is a broken file.
      if ((x == -1.0) != (y == -1.0)) return badLine("tracks: half-missing observation (one of x, y is -1)", path, number);
      track[static_cast<std::size_t>(k)] = x == -1.0 ? Eigen::Vector2d(missing, missing) : Eigen::Vector2d(x, y);
    }
    tracks.frames = std::max(tracks.frames, frames);
    tracks.px.push_back(std::move(track));
  }
  if (tracks.px.empty()) return badLine("tracks: no track in the file", path, 0);
  // A line that ends early is unseen in the frames after its end, as OpenCV's own reader of this format has it
  // (its desktop_tracks.txt sample ends in such a line); the count is reported.
  for (auto& track : tracks.px) {
    if (static_cast<int>(track.size()) == tracks.frames) continue;
    ++tracks.short_tracks;
    track.resize(static_cast<std::size_t>(tracks.frames), Eigen::Vector2d(missing, missing));
  }
  return tracks;
}

Status writePly(const std::filesystem::path& path, const SfmModel& model) {
  std::ofstream out(path);
  if (!out) return ioError("cannot write file", path);
  out << "ply\nformat ascii 1.0\ncomment fovea sparse reconstruction\nelement vertex " << model.points.size()
      << "\nproperty double x\nproperty double y\nproperty double z\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  for (const SfmPoint& p : model.points) {
    out << Exact{p.p_world.x()} << ' ' << Exact{p.p_world.y()} << ' ' << Exact{p.p_world.z()} << ' '
        << static_cast<int>(p.rgb[0]) << ' ' << static_cast<int>(p.rgb[1]) << ' ' << static_cast<int>(p.rgb[2]) << '\n';
  }
  if (!out) return ioError("write failed", path);
  return {};
}

Expected<std::vector<TruthCamera>> loadMiddleburyTruth(const std::filesystem::path& par_file) {
  auto lines = dataLines(par_file, false);
  if (!lines) return std::unexpected(lines.error());
  if (lines->empty()) return badLine("Middlebury par file: empty", par_file, 0);
  long long count = 0;
  {
    const auto f = fields(lines->front().second);
    if (f.size() != 1 || !parseInt(f[0], count) || count < 0) {
      return badLine("Middlebury par file: first line must be the image count", par_file, lines->front().first);
    }
  }
  std::vector<TruthCamera> out;
  for (std::size_t k = 1; k < lines->size(); ++k) {
    const auto& [number, line] = (*lines)[k];
    const auto f = fields(line);
    double v[21];
    bool ok = f.size() == 22;
    for (int i = 0; ok && i < 21; ++i) ok = parseDouble(f[static_cast<std::size_t>(i + 1)], v[i]);
    if (!ok) return badLine("Middlebury par file: expected name k11..k33 r11..r33 t1 t2 t3 (22 fields)", par_file, number);
    if (std::abs(v[1]) > 1e-9 || std::abs(v[3]) > 1e-9 || std::abs(v[6]) > 1e-9 || std::abs(v[7]) > 1e-9 ||
        std::abs(v[8] - 1) > 1e-9) {
      return badLine("Middlebury par file: K must be [fx 0 cx; 0 fy cy; 0 0 1]", par_file, number);
    }
    Eigen::Matrix3d M;
    M << v[9], v[10], v[11], v[12], v[13], v[14], v[15], v[16], v[17];
    Eigen::Matrix3d R;
    if (!toRotation(M, R)) return badLine("Middlebury par file: R is not a rotation", par_file, number);
    TruthCamera c;
    c.name = f[0];
    c.fx_px = v[0];
    c.cx_px = v[2];
    c.fy_px = v[4];
    c.cy_px = v[5];
    c.T_camera_world = geo::Pose3d(R, Eigen::Vector3d(v[18], v[19], v[20]));
    out.push_back(std::move(c));
  }
  if (static_cast<long long>(out.size()) != count) {
    return std::unexpected(makeError(Errc::kBadInput, "Middlebury par file: image count disagrees with the rows",
                                     "%s: count %lld, rows %zu", par_file.c_str(), count, out.size()));
  }
  return out;
}

Expected<std::vector<TruthCamera>> loadStrechaTruth(const std::filesystem::path& camera_dir) {
  std::error_code ec;
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(camera_dir, ec)) {
    if (entry.path().extension() == ".camera") files.push_back(entry.path());
  }
  if (ec) return std::unexpected(makeError(Errc::kNotFound, "cannot list folder", "%s: %s", camera_dir.c_str(), ec.message().c_str()));
  if (files.empty()) return std::unexpected(makeError(Errc::kNotFound, "no .camera files", "%s", camera_dir.c_str()));
  std::sort(files.begin(), files.end());
  std::vector<TruthCamera> out;
  for (const auto& path : files) {
    auto in = openRead(path);
    if (!in) return std::unexpected(in.error());
    std::vector<double> v;
    std::string token;
    while (*in >> token) {
      double d = 0;
      if (!parseDouble(token, d)) {
        return std::unexpected(makeError(Errc::kBadInput, "Strecha camera file: not a number", "%s: '%s'", path.c_str(), token.c_str()));
      }
      v.push_back(d);
    }
    if (v.size() != 26) {
      return std::unexpected(makeError(Errc::kBadInput, "Strecha camera file: expected 26 numbers (K, dist, R, C, size)",
                                       "%s: %zu numbers", path.c_str(), v.size()));
    }
    Eigen::Matrix3d M;
    M << v[12], v[13], v[14], v[15], v[16], v[17], v[18], v[19], v[20];
    Eigen::Matrix3d R_world_camera;
    if (!toRotation(M, R_world_camera)) {
      return std::unexpected(makeError(Errc::kBadInput, "Strecha camera file: R is not a rotation", "%s", path.c_str()));
    }
    const Eigen::Vector3d C(v[21], v[22], v[23]);
    TruthCamera c;
    c.name = path.stem().string();  // "0000.jpg.camera" -> "0000.jpg"
    c.fx_px = v[0];
    c.cx_px = v[2];
    c.fy_px = v[4];
    c.cy_px = v[5];
    c.width_px = static_cast<int>(v[24]);
    c.height_px = static_cast<int>(v[25]);
    const Eigen::Matrix3d R = R_world_camera.transpose();
    c.T_camera_world = geo::Pose3d(R, -(R * C));
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace fovea::hal
