// Robot paths: preset waypoints, path files, Catmull-Rom sampling.
#include "fovea/hal/sim/robot_path.hpp"
#include "fovea/algo/geometry/units.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <numbers>
#include <sstream>

namespace fovea::hal::sim {
namespace {


// Catmull-Rom interpolation between p1 and p2 at u in [0, 1] (uniform parametrisation).
double catmullRom(double p0, double p1, double p2, double p3, double u) {
  const double u2 = u * u, u3 = u2 * u;
  return 0.5 * ((2 * p1) + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u2 + (-p0 + 3 * p1 - 3 * p2 + p3) * u3);
}

RobotPath fromWaypoints(std::string_view name, double duration_s, std::initializer_list<PathKey> normalised) {
  RobotPath path;
  path.name = std::string(name);
  for (const auto& k : normalised) {
    path.keys.push_back({k.time_s * duration_s, k.x_m, k.y_m, k.heading_rad});
  }
  return path;
}

}  // namespace

geo::Pose3d RobotPath::sample(double time_s) const {
  if (keys.empty()) return {};
  // Unwrap headings on the fly: each key's heading is taken nearest to the previous one.
  const auto unwrap = [&](std::size_t i) {
    double h = keys[0].heading_rad;
    for (std::size_t j = 1; j <= i; ++j) h += std::remainder(keys[j].heading_rad - keys[j - 1].heading_rad, 2 * std::numbers::pi);
    return h;
  };
  double x, y, heading;
  if (keys.size() == 1 || time_s <= keys.front().time_s) {
    x = keys.front().x_m;
    y = keys.front().y_m;
    heading = keys.front().heading_rad;
  } else if (time_s >= keys.back().time_s) {
    x = keys.back().x_m;
    y = keys.back().y_m;
    heading = unwrap(keys.size() - 1);
  } else {
    std::size_t i = 0;
    while (i + 1 < keys.size() && keys[i + 1].time_s <= time_s) ++i;
    const std::size_t i0 = i == 0 ? 0 : i - 1, i2 = i + 1, i3 = std::min(i + 2, keys.size() - 1);
    const double u = (time_s - keys[i].time_s) / (keys[i2].time_s - keys[i].time_s);
    x = catmullRom(keys[i0].x_m, keys[i].x_m, keys[i2].x_m, keys[i3].x_m, u);
    y = catmullRom(keys[i0].y_m, keys[i].y_m, keys[i2].y_m, keys[i3].y_m, u);
    heading = catmullRom(unwrap(i0), unwrap(i), unwrap(i2), unwrap(i3), u);
  }
  return geo::Pose3d(Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitZ()).toRotationMatrix(), Eigen::Vector3d(x, y, 0));
}

std::vector<std::string_view> pathPresetNames() { return {"drive-by", "orbit", "static-grid", "spin", "note-grid"}; }

Expected<RobotPath> presetPath(std::string_view name, double duration_s) {
  if (!(duration_s > 0)) return fail(Errc::kInvalidArgument, "path duration must be positive");
  if (name == "drive-by") {
    return fromWaypoints(name, duration_s,
                         {{0.00, 1.70, 2.20, 40 * geo::kRadPerDeg},
                          {0.35, 2.00, 3.60, 10 * geo::kRadPerDeg},
                          {0.55, 2.25, 4.70, 75 * geo::kRadPerDeg},
                          {0.80, 2.60, 5.60, 170 * geo::kRadPerDeg},
                          {1.00, 2.20, 6.60, 200 * geo::kRadPerDeg}});
  }
  if (name == "orbit") {
    RobotPath path;
    path.name = "orbit";
    path.loop = true;
    constexpr int kKeys = 25;
    for (int i = 0; i < kKeys; ++i) {
      const double a = 2 * std::numbers::pi * i / (kKeys - 1);
      path.keys.push_back({duration_s * i / (kKeys - 1), 3.0 + 1.6 * std::cos(a), 5.0 + 1.6 * std::sin(a),
                           a + std::numbers::pi});
    }
    return path;
  }
  if (name == "static-grid" || name == "note-grid") {
    RobotPath path;
    path.name = std::string(name);
    constexpr int kKeys = 17;
    for (int i = 0; i < kKeys; ++i) {
      const double a = 2 * std::numbers::pi * i / (kKeys - 1);
      path.keys.push_back({duration_s * i / (kKeys - 1), 5.5, 2.4, 8 * geo::kRadPerDeg * std::sin(a)});
    }
    return path;
  }
  if (name == "spin") {
    RobotPath path;
    path.name = "spin";
    path.loop = true;
    constexpr int kKeys = 13;
    for (int i = 0; i < kKeys; ++i) {
      path.keys.push_back({duration_s * i / (kKeys - 1), 3.6, 4.8, 2 * std::numbers::pi * i / (kKeys - 1)});
    }
    return path;
  }
  return std::unexpected(makeError(Errc::kNotFound, "unknown path preset (drive-by, orbit, static-grid, spin, note-grid)", "'%.*s'",
                                   static_cast<int>(name.size()), name.data()));
}

std::vector<SceneNote> presetNotes(std::string_view name) {
  if (name == "static-grid") {
    std::vector<SceneNote> notes;
    const double x0 = 5.5, y0 = 2.4;
    int id = 0;
    for (int row = 0; row < 10; ++row) {
      const double d = 0.5 + 0.5 * row;
      for (int k = -1; k <= 1; ++k) {
        const double lateral = 0.7 * k + ((row % 2) != 0 ? 0.35 : 0.0);
        if (std::abs(std::atan2(lateral, d)) > 28 * geo::kRadPerDeg) continue;
        notes.push_back({id++, x0 + d, y0 + lateral});
      }
    }
    return notes;
  }
  if (name == "note-grid") {
    // Every note apart from every other in the image, from any of the usual note-camera mounts (0.3-0.75 m up,
    // 8-25 deg down) through the +-8 deg sway: 2.1 m between notes of a row, each row shifted 0.7 m more, so a
    // note's nearest neighbours are 0.7 m aside and 0.5 m behind, 1.4 m aside and 1.0 m behind, or 1.5 m behind.
    // (From 0.3 m up, a note 1 m behind another at 3.5 m touches it in the image; the static grid's 0.35 m shift
    // makes neighbours touch beyond 2.5 m from any height.)
    std::vector<SceneNote> notes;
    const double x0 = 5.5, y0 = 2.4;
    int id = 0;
    for (int row = 0; row < 10; ++row) {
      const double d = 0.5 + 0.5 * row;
      for (int k = -3; k <= 3; ++k) {
        const double lateral = 2.1 * k + 0.7 * (row % 3);
        if (std::abs(std::atan2(lateral, d)) > 30 * geo::kRadPerDeg) continue;
        notes.push_back({id++, x0 + d, y0 + lateral});
      }
    }
    return notes;
  }
  std::vector<SceneNote> notes = crescendoStartingNotes();
  int id = static_cast<int>(notes.size());
  notes.push_back({id++, 1.50, 5.90});  // between the drive-by's end and the speaker
  notes.push_back({id++, 3.40, 3.00});  // beside the drive-by's start
  return notes;
}

Expected<RobotPath> parsePathFile(std::string_view text, std::string_view origin) {
  RobotPath path;
  path.name = std::string(origin);
  int line_number = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string line(text.substr(pos, end - pos));
    pos = end + 1;
    ++line_number;
    std::replace(line.begin(), line.end(), ',', ' ');
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    if (std::isalpha(static_cast<unsigned char>(line[first])) != 0) {
      if (path.keys.empty()) continue;  // a header line
    }
    PathKey key;
    double* fields[] = {&key.time_s, &key.x_m, &key.y_m, &key.heading_rad};
    const char* cursor = line.c_str();
    for (int i = 0; i < 4; ++i) {
      char* next = nullptr;
      errno = 0;
      *fields[i] = std::strtod(cursor, &next);
      if (next == cursor || errno != 0 || !std::isfinite(*fields[i])) {
        return std::unexpected(makeError(Errc::kBadInput, "path file: expected time_s,x_m,y_m,heading_rad",
                                         "%.*s:%d", static_cast<int>(origin.size()), origin.data(), line_number));
      }
      cursor = next;
    }
    while (*cursor == ' ' || *cursor == '\t' || *cursor == '\r') ++cursor;
    if (*cursor != '\0') {
      return std::unexpected(makeError(Errc::kBadInput, "path file: extra fields", "%.*s:%d",
                                       static_cast<int>(origin.size()), origin.data(), line_number));
    }
    if (!path.keys.empty() && !(key.time_s > path.keys.back().time_s)) {
      return std::unexpected(makeError(Errc::kBadInput, "path file: times must increase", "%.*s:%d",
                                       static_cast<int>(origin.size()), origin.data(), line_number));
    }
    path.keys.push_back(key);
  }
  if (path.keys.empty()) {
    return std::unexpected(makeError(Errc::kBadInput, "path file has no poses", "%.*s", static_cast<int>(origin.size()),
                                     origin.data()));
  }
  return path;
}

Expected<RobotPath> readPathFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return std::unexpected(makeError(Errc::kNotFound, "cannot open file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  std::ostringstream text;
  text << in.rdbuf();
  return parsePathFile(text.str(), path);
}

}  // namespace fovea::hal::sim
