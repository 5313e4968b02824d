// Calibration files: fovea JSON read/write, PhotonVision JSON import (current and 2023 layouts), OpenCV YAML/XML
// (read by fovea's own FileStorage reader, opencv_storage.hpp: no outside file reaches OpenCV's parser).
#include "fovea/hal/calibration_io.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>

#include "fovea/hal/opencv_storage.hpp"

namespace fovea::hal {
namespace {

using json::Json;
using json::Where;

// `error` with "<origin>: " in front of its context, for errors from code that does not know the file.
Error inFile(const Error& error, std::string_view origin) {
  return makeError(error.code, error.message, "%.*s: %s", static_cast<int>(origin.size()), origin.data(),
                   error.context.data());
}

// Validation of the final intrinsics, naming the file on failure.
Status validated(const geo::CameraIntrinsics& k, std::string_view origin) {
  auto ok = geo::validateIntrinsics(k);
  if (!ok) return std::unexpected(inFile(ok.error(), origin));
  return {};
}

// Reads a JSON array of finite numbers (at most `max_count`) at `where`.
Expected<std::vector<double>> numberList(const Where& where, std::size_t max_count) {
  const Json& node = where.node();
  if (!node.is_array()) return std::unexpected(where.error("expected an array of numbers"));
  if (node.size() > max_count) return std::unexpected(where.error("too many values"));
  std::vector<double> out;
  for (std::size_t i = 0; i < node.size(); ++i) {
    if (!node[i].is_number()) return std::unexpected(where.element(i).error("expected a number"));
    const double v = node[i].get<double>();
    if (!std::isfinite(v)) return std::unexpected(where.element(i).error("expected a finite number"));
    out.push_back(v);
  }
  return out;
}

// A pixel count stored as a number (PhotonVision writes 1280.0): positive and integral.
Expected<int> pixelCount(const Where& where, std::string_view key) {
  auto v = where.number(key);
  if (!v) return std::unexpected(v.error());
  if (!(*v > 0) || *v != std::floor(*v) || *v > 1e6) {
    return std::unexpected(where.errorAt(key, "expected a positive whole number of pixels"));
  }
  return static_cast<int>(*v);
}

// Fills the model and coefficients of `k` from `coefficients`; `where` names the list for errors.
Status setDistortion(geo::CameraIntrinsics& k, const std::vector<double>& coefficients, const Where& where) {
  auto model = geo::modelForCoefficientCount(static_cast<int>(coefficients.size()));
  if (!model) return std::unexpected(where.error("distortion must have 0 to 14 coefficients"));
  k.model = *model;
  k.dist.fill(0.0);
  for (std::size_t i = 0; i < coefficients.size(); ++i) k.dist[i] = coefficients[i];
  return {};
}

}  // namespace

const char* calibrationSourceName(CalibrationSource source) {
  switch (source) {
    case CalibrationSource::kFovea: return "fovea";
    case CalibrationSource::kPhotonVision: return "photonvision";
    case CalibrationSource::kPhotonVision2023: return "photonvision-2023";
    case CalibrationSource::kOpenCvYaml: return "opencv-yaml";
    case CalibrationSource::kOpenCvXml: return "opencv-xml";
  }
  return "unknown";
}

Expected<Calibration> parseFoveaCalibration(const Json& document, std::string_view origin) {
  const Where root(origin, document);
  if (!document.is_object()) return std::unexpected(root.error("a calibration must be a JSON object"));
  Calibration c;
  c.source = CalibrationSource::kFovea;
  geo::CameraIntrinsics& k = c.intrinsics;
  auto width = pixelCount(root, "width");
  if (!width) return std::unexpected(width.error());
  auto height = pixelCount(root, "height");
  if (!height) return std::unexpected(height.error());
  k.width_px = *width;
  k.height_px = *height;
  double* fields[4] = {&k.fx, &k.fy, &k.cx, &k.cy};
  const char* names[4] = {"fx", "fy", "cx", "cy"};
  for (int i = 0; i < 4; ++i) {
    auto v = root.number(names[i]);
    if (!v) return std::unexpected(v.error());
    *fields[i] = *v;
  }
  auto model_name = root.string("model");
  if (!model_name) return std::unexpected(model_name.error());
  auto model = geo::modelFromName(*model_name);
  if (!model) {
    return std::unexpected(root.errorAt("model", "unknown distortion model (none, radtan5, rational8, "
                                                 "thinprism12, tilted14)"));
  }
  auto dist_where = root.array("distortion");
  if (!dist_where) return std::unexpected(dist_where.error());
  auto dist = numberList(*dist_where, 14);
  if (!dist) return std::unexpected(dist.error());
  if (static_cast<int>(dist->size()) != geo::coefficientCount(*model)) {
    return std::unexpected(dist_where->error("distortion list length does not match the model's count"));
  }
  k.model = *model;
  for (std::size_t i = 0; i < dist->size(); ++i) k.dist[i] = (*dist)[i];

  if (root.has("rms_px") && !document["rms_px"].is_null()) {
    auto rms = root.number("rms_px");
    if (!rms) return std::unexpected(rms.error());
    c.rms_px = *rms;
  }
  auto date = root.stringOr("date", "");
  if (!date) return std::unexpected(date.error());
  c.date = *date;
  auto camera = root.stringOr("camera", "");
  if (!camera) return std::unexpected(camera.error());
  c.camera = *camera;
  auto board = root.stringOr("board", "");
  if (!board) return std::unexpected(board.error());
  c.board = *board;
  if (root.has("views")) {
    auto views = root.array("views");
    if (!views) return std::unexpected(views.error());
    for (std::size_t i = 0; i < views->node().size(); ++i) {
      const Where v = views->element(i);
      CalibrationViewRecord rec;
      auto name = v.string("name");
      if (!name) return std::unexpected(name.error());
      rec.name = *name;
      if (v.has("rms_px") && !v.node()["rms_px"].is_null()) {
        auto rms = v.number("rms_px");
        if (!rms) return std::unexpected(rms.error());
        rec.rms_px = *rms;
      }
      auto corners = v.integerOr("corners", 0);
      if (!corners) return std::unexpected(corners.error());
      rec.corners = static_cast<int>(*corners);
      auto used = v.booleanOr("used", true);
      if (!used) return std::unexpected(used.error());
      rec.used = *used;
      auto reason = v.stringOr("reason", "");
      if (!reason) return std::unexpected(reason.error());
      rec.reason = *reason;
      c.views.push_back(std::move(rec));
    }
  }
  FOVEA_TRY(validated(k, origin));
  return c;
}

Expected<Calibration> parsePhotonVisionCalibration(const Json& document, std::string_view origin) {
  const Where root(origin, document);
  if (!document.is_object()) return std::unexpected(root.error("a calibration must be a JSON object"));
  Calibration c;
  c.source = CalibrationSource::kPhotonVision;
  geo::CameraIntrinsics& k = c.intrinsics;
  auto resolution = root.object("resolution");
  if (!resolution) return std::unexpected(resolution.error());
  auto width = pixelCount(*resolution, "width");
  if (!width) return std::unexpected(width.error());
  auto height = pixelCount(*resolution, "height");
  if (!height) return std::unexpected(height.error());
  k.width_px = *width;
  k.height_px = *height;

  auto intrinsics = root.object("cameraIntrinsics");
  if (!intrinsics) return std::unexpected(intrinsics.error());
  auto kdata_where = intrinsics->array("data");
  if (!kdata_where) return std::unexpected(kdata_where.error());
  auto kdata = numberList(*kdata_where, 9);
  if (!kdata) return std::unexpected(kdata.error());
  if (kdata->size() != 9) return std::unexpected(kdata_where->error("expected 9 values (3x3 row-major)"));
  const auto& K = *kdata;
  if (K[1] != 0) return std::unexpected(kdata_where->error("camera matrix has skew (K[0][1] != 0): unsupported"));
  if (K[3] != 0 || K[6] != 0 || K[7] != 0 || K[8] != 1) {
    return std::unexpected(kdata_where->error("not a camera matrix (expected [fx 0 cx; 0 fy cy; 0 0 1])"));
  }
  k.fx = K[0];
  k.cx = K[2];
  k.fy = K[4];
  k.cy = K[5];

  // Current layout: distCoeffs. The 2023 layout wrote the distortion under the name cameraExtrinsics.
  const char* dist_key = "distCoeffs";
  if (!root.has("distCoeffs") && root.has("cameraExtrinsics")) {
    dist_key = "cameraExtrinsics";
    c.source = CalibrationSource::kPhotonVision2023;
  }
  auto dist_obj = root.object(dist_key);
  if (!dist_obj) return std::unexpected(dist_obj.error());
  auto dist_where = dist_obj->array("data");
  if (!dist_where) return std::unexpected(dist_where.error());
  auto dist = numberList(*dist_where, 14);
  if (!dist) return std::unexpected(dist.error());
  FOVEA_TRY(setDistortion(k, *dist, *dist_where));

  if (root.has("observations")) {
    auto obs = root.array("observations");
    if (!obs) return std::unexpected(obs.error());
    double sum_sq = 0;
    std::size_t count = 0;
    for (std::size_t i = 0; i < obs->node().size(); ++i) {
      const Where o = obs->element(i);
      CalibrationViewRecord rec;
      auto name = o.stringOr("snapshotName", "view " + std::to_string(i));
      if (!name) return std::unexpected(name.error());
      rec.name = *name;
      auto used = o.booleanOr("includeObservationInCalibration", true);
      if (!used) return std::unexpected(used.error());
      rec.used = *used;
      if (o.has("reprojectionErrors")) {
        auto errs = o.array("reprojectionErrors");
        if (!errs) return std::unexpected(errs.error());
        double view_sq = 0;
        for (std::size_t j = 0; j < errs->node().size(); ++j) {
          const Where e = errs->element(j);
          auto ex = e.number("x");
          if (!ex) return std::unexpected(ex.error());
          auto ey = e.number("y");
          if (!ey) return std::unexpected(ey.error());
          view_sq += *ex * *ex + *ey * *ey;
        }
        rec.corners = static_cast<int>(errs->node().size());
        if (rec.corners > 0) rec.rms_px = std::sqrt(view_sq / rec.corners);
        if (rec.used) {
          sum_sq += view_sq;
          count += errs->node().size();
        }
      }
      c.views.push_back(std::move(rec));
    }
    if (count > 0) c.rms_px = std::sqrt(sum_sq / static_cast<double>(count));
  } else if (root.has("perViewErrors")) {
    auto per_view_where = root.array("perViewErrors");
    if (!per_view_where) return std::unexpected(per_view_where.error());
    auto per_view = numberList(*per_view_where, 100000);
    if (!per_view) return std::unexpected(per_view.error());
    for (std::size_t i = 0; i < per_view->size(); ++i) {
      CalibrationViewRecord rec;
      rec.name = "view " + std::to_string(i);
      rec.rms_px = (*per_view)[i];
      c.views.push_back(std::move(rec));
    }
  }
  FOVEA_TRY(validated(k, origin));
  return c;
}

namespace {

using ocv::StorageNode;

// Turns the tree of an OpenCV calibration file into a Calibration; every error names the file, and the line when
// the key is present.
class OpenCvCalibrationReader {
 public:
  OpenCvCalibrationReader(std::string_view text, std::string_view origin) : text_(text), origin_(origin) {}

  Expected<Calibration> read(const StorageNode& root, CalibrationSource source) const {
    Calibration c;
    c.source = source;
    geo::CameraIntrinsics& k = c.intrinsics;
    auto width = imageSize(root, "image_width");
    if (!width) return std::unexpected(width.error());
    auto height = imageSize(root, "image_height");
    if (!height) return std::unexpected(height.error());
    k.width_px = *width;
    k.height_px = *height;

    const StorageNode* km = root.find("camera_matrix");
    if (km == nullptr) return missing("camera_matrix");
    auto K = matrix(*km, "camera_matrix", 9, false);
    if (!K) return std::unexpected(K.error());
    if (K->rows != 3 || K->cols != 3) return malformed(*km, "camera_matrix", "expected a 3x3 matrix");
    const std::vector<double>& m = K->values;
    if (m[1] != 0) {
      return std::unexpected(makeError(Errc::kBadInput, "camera matrix has skew: unsupported", "%.*s:%d: camera_matrix",
                                       static_cast<int>(origin_.size()), origin_.data(), line(*km)));
    }
    if (m[3] != 0 || m[6] != 0 || m[7] != 0 || m[8] != 1) {
      return malformed(*km, "camera_matrix", "not a camera matrix (expected [fx 0 cx; 0 fy cy; 0 0 1])");
    }
    k.fx = m[0];
    k.cx = m[2];
    k.fy = m[4];
    k.cy = m[5];

    const StorageNode* dm = root.find("distortion_coefficients");
    if (dm == nullptr || dm->kind == StorageNode::Kind::kNone) return missing("distortion_coefficients");
    auto D = matrix(*dm, "distortion_coefficients", 14, true);
    if (!D) return std::unexpected(D.error());
    if (!D->values.empty() && D->rows != 1 && D->cols != 1) {
      return malformed(*dm, "distortion_coefficients", "expected a vector (one row or one column)");
    }
    auto model = geo::modelForCoefficientCount(static_cast<int>(D->values.size()));
    if (!model) {
      return std::unexpected(makeError(Errc::kBadInput, "distortion must have 0 to 14 coefficients",
                                       "%.*s:%d: distortion_coefficients has %zu", static_cast<int>(origin_.size()),
                                       origin_.data(), line(*dm), D->values.size()));
    }
    k.model = *model;
    for (std::size_t i = 0; i < D->values.size(); ++i) k.dist[i] = D->values[i];

    if (const StorageNode* rms = root.find("avg_reprojection_error"); rms != nullptr) {
      auto v = number(*rms);
      if (!v || !std::isfinite(*v)) return malformed(*rms, "avg_reprojection_error", "expected a finite number");
      c.rms_px = *v;
    }
    if (const StorageNode* date = root.find("calibration_time"); date != nullptr) {
      if (date->kind != StorageNode::Kind::kScalar) return malformed(*date, "calibration_time", "expected a string");
      c.date = date->text;
    }
    FOVEA_TRY(validated(k, origin_));
    return c;
  }

 private:
  struct Matrix {
    long long rows = 0, cols = 0;
    std::vector<double> values;  // row-major, converted as OpenCV converts the declared `dt`
  };

  [[nodiscard]] int line(const StorageNode& node) const { return ocv::lineAt(text_, node.offset); }

  std::unexpected<Error> missing(const char* key) const {
    return std::unexpected(makeError(Errc::kBadInput, "missing or malformed key", "%.*s: %s (missing)",
                                     static_cast<int>(origin_.size()), origin_.data(), key));
  }
  std::unexpected<Error> malformed(const StorageNode& node, const char* key, const char* what) const {
    return std::unexpected(makeError(Errc::kBadInput, "missing or malformed key", "%.*s:%d: %s: %s",
                                     static_cast<int>(origin_.size()), origin_.data(), line(node), key, what));
  }

  // A whole number written without quotes (OpenCV's isInt), within [lo, hi].
  static std::optional<long long> integer(const StorageNode& node, long long lo, long long hi) {
    if (node.kind != StorageNode::Kind::kScalar || node.quoted) return std::nullopt;
    std::string_view t = node.text;
    if (t.starts_with('+')) t.remove_prefix(1);
    long long v = 0;
    const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
    if (ec != std::errc() || end != t.data() + t.size() || t.empty() || v < lo || v > hi) return std::nullopt;
    return v;
  }

  // A number written without quotes: decimal with optional fraction and exponent, or OpenCV's .nan/.inf.
  static std::optional<double> number(const StorageNode& node) {
    if (node.kind != StorageNode::Kind::kScalar || node.quoted) return std::nullopt;
    std::string_view t = node.text;
    bool negative = false;
    if (t.starts_with('+') || t.starts_with('-')) {
      negative = t[0] == '-';
      t.remove_prefix(1);
    }
    auto lower = [](std::string_view a, std::string_view b) {
      return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
               return (x >= 'A' && x <= 'Z' ? static_cast<char>(x - 'A' + 'a') : x) == y;
             });
    };
    if (lower(t, ".nan")) return std::numeric_limits<double>::quiet_NaN();
    if (lower(t, ".inf")) return negative ? -HUGE_VAL : HUGE_VAL;
    // digits [. digits] [e [sign] digits], at least one digit before the exponent
    std::size_t j = 0, digits = 0;
    while (j < t.size() && t[j] >= '0' && t[j] <= '9') ++j, ++digits;
    if (j < t.size() && t[j] == '.') {
      ++j;
      while (j < t.size() && t[j] >= '0' && t[j] <= '9') ++j, ++digits;
    }
    if (digits == 0) return std::nullopt;
    if (j < t.size() && (t[j] == 'e' || t[j] == 'E')) {
      ++j;
      if (j < t.size() && (t[j] == '+' || t[j] == '-')) ++j;
      const std::size_t exp_at = j;
      while (j < t.size() && t[j] >= '0' && t[j] <= '9') ++j;
      if (j == exp_at) return std::nullopt;
    }
    if (j != t.size()) return std::nullopt;
    double v = 0;
    const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
    if (end != t.data() + t.size()) return std::nullopt;
    if (ec == std::errc::result_out_of_range) {
      // from_chars leaves v unset on overflow and underflow: an exponent past double's range is no calibration.
      return std::nullopt;
    }
    if (ec != std::errc()) return std::nullopt;
    return negative ? -v : v;
  }

  Expected<int> imageSize(const StorageNode& root, const char* key) const {
    const StorageNode* node = root.find(key);
    if (node == nullptr) return missing(key);
    auto v = integer(*node, std::numeric_limits<int>::min(), std::numeric_limits<int>::max());
    if (!v) return malformed(*node, key, "expected a whole number of pixels");
    return static_cast<int>(*v);
  }

  // An !!opencv-matrix (rows, cols, dt, data) of at most `max_elements`, or, when `plain_list` is set, a list of
  // numbers (one row). Sizes are checked before anything is stored.
  Expected<Matrix> matrix(const StorageNode& node, const char* key, long long max_elements, bool plain_list) const {
    Matrix out;
    if (plain_list && node.kind == StorageNode::Kind::kSeq && node.tag.empty()) {
      if (static_cast<long long>(node.items.size()) > max_elements) {
        return malformed(node, key, "too many values for a calibration");
      }
      out.rows = 1;
      out.cols = static_cast<long long>(node.items.size());
      for (const StorageNode& item : node.items) {
        auto v = number(item);
        if (!v) return malformed(item, key, "expected a number in the list");
        out.values.push_back(*v);
      }
      return out;
    }
    if (node.kind != StorageNode::Kind::kMap || node.tag != "opencv-matrix") {
      return malformed(node, key, "expected an !!opencv-matrix (rows, cols, dt, data)");
    }
    const StorageNode* rows = node.find("rows");
    const StorageNode* cols = node.find("cols");
    const StorageNode* dt = node.find("dt");
    const StorageNode* data = node.find("data");
    if (rows == nullptr || cols == nullptr || dt == nullptr || data == nullptr) {
      return malformed(node, key, "an opencv-matrix needs rows, cols, dt and data");
    }
    auto r = integer(*rows, 0, max_elements);
    auto c = integer(*cols, 0, max_elements);
    if (!r || !c || *r * *c > max_elements) {
      return malformed(node, key, max_elements == 9 ? "expected a 3x3 matrix"
                                                    : "rows and cols: expected 0 to 14 coefficients");
    }
    out.rows = *r;
    out.cols = *c;
    // dt: one channel of u (uint8), c (int8), w (uint16), s (int16), i (int32), f (float) or d (double).
    std::string_view type = dt->kind == StorageNode::Kind::kScalar ? std::string_view(dt->text) : std::string_view();
    if (type.size() == 2 && type[0] == '1') type.remove_prefix(1);
    if (type.size() != 1 || std::string_view("ucwsifd").find(type[0]) == std::string_view::npos) {
      return malformed(*dt, key, "dt: expected one of u c w s i f d (one channel)");
    }
    std::vector<const StorageNode*> items;
    if (data->kind == StorageNode::Kind::kSeq) {
      for (const StorageNode& item : data->items) items.push_back(&item);
    } else if (data->kind == StorageNode::Kind::kScalar) {
      items.push_back(data);  // XML writes a one-element matrix's data as a single value
    } else if (data->kind != StorageNode::Kind::kNone) {
      return malformed(*data, key, "data: expected a list of numbers");
    }
    if (static_cast<long long>(items.size()) != out.rows * out.cols) {
      char what[96];
      std::snprintf(what, sizeof what, "data has %zu values, rows x cols is %lld", items.size(), out.rows * out.cols);
      return std::unexpected(makeError(Errc::kBadInput, "missing or malformed key", "%.*s:%d: %s: %s",
                                       static_cast<int>(origin_.size()), origin_.data(), line(*data), key, what));
    }
    for (const StorageNode* item : items) {
      double v = 0;
      if (type[0] == 'f' || type[0] == 'd') {
        auto parsed = number(*item);
        if (!parsed) return malformed(*item, key, "data: expected a number");
        // A float matrix holds what a float can: the value OpenCV's reader would give.
        v = type[0] == 'f' ? static_cast<double>(static_cast<float>(*parsed)) : *parsed;
      } else {
        const long long lo = type[0] == 'u' || type[0] == 'w' ? 0 : type[0] == 'c' ? -128 : type[0] == 's' ? -32768
                                                                                     : std::numeric_limits<int>::min();
        const long long hi = type[0] == 'u' ? 255 : type[0] == 'c' ? 127 : type[0] == 'w' ? 65535
                             : type[0] == 's' ? 32767 : std::numeric_limits<int>::max();
        auto parsed = integer(*item, lo, hi);
        if (!parsed) return malformed(*item, key, "data: expected whole numbers in the range of dt");
        v = static_cast<double>(*parsed);
      }
      out.values.push_back(v);
    }
    return out;
  }

  std::string_view text_;
  std::string_view origin_;
};

// Whether `text` is valid UTF-8 without control characters other than tab, CR and LF; `bad` gets the offset of
// the first offending byte.
bool plainText(std::string_view text, std::size_t& bad) {
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x80) {
      if ((c < 0x20 && c != '\t' && c != '\n' && c != '\r') || c == 0x7f) {
        bad = i;
        return false;
      }
      ++i;
      continue;
    }
    // Lead byte: 2, 3 or 4 byte sequence (no overlong forms, no surrogates, at most U+10FFFF).
    std::size_t n = 0;
    unsigned cp = 0;
    if (c >= 0xc2 && c <= 0xdf) {
      n = 1, cp = c & 0x1f;
    } else if (c >= 0xe0 && c <= 0xef) {
      n = 2, cp = c & 0x0f;
    } else if (c >= 0xf0 && c <= 0xf4) {
      n = 3, cp = c & 0x07;
    } else {
      bad = i;
      return false;
    }
    if (i + n >= text.size()) {
      bad = i;
      return false;
    }
    for (std::size_t k = 1; k <= n; ++k) {
      const auto d = static_cast<unsigned char>(text[i + k]);
      if ((d & 0xc0) != 0x80) {
        bad = i;
        return false;
      }
      cp = (cp << 6) | (d & 0x3f);
    }
    if ((n == 2 && (cp < 0x800 || (cp >= 0xd800 && cp <= 0xdfff))) || (n == 3 && (cp < 0x10000 || cp > 0x10ffff))) {
      bad = i;
      return false;
    }
    i += n + 1;
  }
  return true;
}

}  // namespace

Expected<Calibration> parseOpenCvCalibration(std::string_view text, std::string_view origin) {
  const int origin_len = static_cast<int>(origin.size());
  if (text.size() > ocv::kMaxBytes) {
    return std::unexpected(makeError(Errc::kBadInput, "file too large for a calibration", "%.*s: over %zu bytes",
                                     origin_len, origin.data(), ocv::kMaxBytes));
  }
  if (text.starts_with("\xef\xbb\xbf")) text.remove_prefix(3);  // a UTF-8 byte order mark, as editors on Windows write
  std::size_t bad = 0;
  if (!plainText(text, bad)) {
    return std::unexpected(makeError(Errc::kBadInput, "not an OpenCV YAML/XML file (NUL, control byte or invalid UTF-8)",
                                     "%.*s:%d: byte %zu", origin_len, origin.data(), ocv::lineAt(text, bad), bad));
  }
  const std::size_t first = text.find_first_not_of(" \t\r\n");
  const bool xml = first != std::string_view::npos && text[first] == '<';
  auto root = xml ? ocv::parseXml(text, origin) : ocv::parseYaml(text, origin);
  if (!root) return std::unexpected(root.error());
  return OpenCvCalibrationReader(text, origin)
      .read(*root, xml ? CalibrationSource::kOpenCvXml : CalibrationSource::kOpenCvYaml);
}

Expected<Calibration> loadOpenCvCalibration(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return std::unexpected(makeError(Errc::kNotFound, "cannot open file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  // A calibration is a few KiB of text: the size is checked before anything is read.
  in.seekg(0, std::ios::end);
  const auto size = static_cast<std::size_t>(std::max<std::streamoff>(0, in.tellg()));
  in.seekg(0, std::ios::beg);
  if (size > ocv::kMaxBytes) {
    return std::unexpected(makeError(Errc::kBadInput, "file too large for a calibration", "%s: over %zu bytes",
                                     path.c_str(), ocv::kMaxBytes));
  }
  std::string text(size, '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  if (!in) return std::unexpected(makeError(Errc::kIo, "cannot read file", "%s", path.c_str()));
  return parseOpenCvCalibration(text, path);
}

Expected<Calibration> loadCalibration(const std::string& path) {
  if (path.ends_with(".yaml") || path.ends_with(".yml") || path.ends_with(".xml")) return loadOpenCvCalibration(path);
  auto doc = json::readFile(path);
  if (!doc) return std::unexpected(doc.error());
  if (doc->is_object() && doc->contains("cameraIntrinsics")) return parsePhotonVisionCalibration(*doc, path);
  if (doc->is_object() && (doc->contains("fx") || doc->contains("format") || doc->contains("width"))) {
    return parseFoveaCalibration(*doc, path);
  }
  return std::unexpected(makeError(Errc::kBadInput,
                                   "not a calibration file (expected fovea's `width`/`fx` or PhotonVision's "
                                   "`cameraIntrinsics` at the top level)",
                                   "%s", path.c_str()));
}

Json calibrationToJson(const Calibration& c) {
  const geo::CameraIntrinsics& k = c.intrinsics;
  Json j;
  j["format"] = "fovea-calibration";
  j["version"] = 1;
  j["width"] = k.width_px;
  j["height"] = k.height_px;
  j["fx"] = k.fx;
  j["fy"] = k.fy;
  j["cx"] = k.cx;
  j["cy"] = k.cy;
  j["model"] = geo::modelName(k.model);
  Json dist = Json::array();
  for (int i = 0; i < geo::coefficientCount(k.model); ++i) dist.push_back(k.dist[i]);
  j["distortion"] = dist;
  j["rms_px"] = c.rms_px ? Json(*c.rms_px) : Json(nullptr);
  j["date"] = c.date;
  j["camera"] = c.camera;
  j["board"] = c.board;
  j["source"] = calibrationSourceName(c.source);
  Json views = Json::array();
  for (const auto& v : c.views) {
    Json jv;
    jv["name"] = v.name;
    jv["rms_px"] = v.rms_px ? Json(*v.rms_px) : Json(nullptr);
    jv["corners"] = v.corners;
    jv["used"] = v.used;
    jv["reason"] = v.reason;
    views.push_back(std::move(jv));
  }
  j["views"] = views;
  return j;
}

Status writeCalibration(const std::string& path, const Calibration& calibration) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    return std::unexpected(makeError(Errc::kIo, "cannot write file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  out << calibrationToJson(calibration).dump(2) << "\n";
  out.flush();
  if (!out) return std::unexpected(makeError(Errc::kIo, "cannot write file", "%s", path.c_str()));
  return {};
}

}  // namespace fovea::hal
