// Calibration files: fovea JSON read/write, PhotonVision JSON import (current and 2023 layouts), OpenCV YAML/XML.
#include "fovea/hal/calibration_io.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <opencv2/core.hpp>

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

Expected<geo::DistortionModel> modelFromName(std::string_view name) {
  for (auto m : {geo::DistortionModel::kNone, geo::DistortionModel::kRadTan5, geo::DistortionModel::kRational8,
                 geo::DistortionModel::kThinPrism12, geo::DistortionModel::kTilted14}) {
    if (name == geo::modelName(m)) return m;
  }
  return fail(Errc::kBadInput, "unknown distortion model");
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
  auto model = modelFromName(*model_name);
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

// Whether a FileStorage matrix node declares a size of at most `max_elements`, checked before `>>` hands the
// node to OpenCV, which allocates rows x cols first and validates afterwards: a malformed `rows`/`cols` (found
// by fuzz/opencv_calibration_fuzz: "cols:$1" read as a huge count) asked for 80 GB. Nodes that are not an
// opencv-matrix map pass: `>>` makes an empty Mat of them and the size checks below refuse it.
bool matrixSizeSane(const cv::FileNode& node, int max_elements) {
  if (!node.isMap()) return true;
  const cv::FileNode rows = node["rows"], cols = node["cols"];
  if (!rows.isInt() || !cols.isInt()) return false;
  const long long r = static_cast<int>(rows), c = static_cast<int>(cols);
  return r >= 0 && c >= 0 && r * c <= max_elements;
}

Expected<Calibration> loadOpenCvCalibration(const std::string& path) {
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) {
      return std::unexpected(makeError(Errc::kNotFound, "cannot open file", "%s: %s", path.c_str(), std::strerror(errno)));
    }
    // A calibration is a few KiB of text. OpenCV 4.6's XML reader dereferences null on NUL bytes in the
    // declaration (found by fuzz/opencv_calibration); no YAML or XML text holds NUL, so such a file is refused
    // before cv::FileStorage sees it, as is anything too large to be a calibration.
    constexpr std::size_t kMaxBytes = 1 << 20;
    probe.seekg(0, std::ios::end);
    const auto size = static_cast<std::size_t>(std::max<std::streamoff>(0, probe.tellg()));
    probe.seekg(0, std::ios::beg);
    if (size > kMaxBytes) {
      return std::unexpected(makeError(Errc::kBadInput, "file too large for a calibration", "%s: over %zu bytes",
                                       path.c_str(), kMaxBytes));
    }
    std::string head(size, '\0');
    probe.read(head.data(), static_cast<std::streamsize>(size));
    if (head.find('\0') != std::string::npos) {
      return std::unexpected(makeError(Errc::kBadInput, "not an OpenCV YAML/XML file (NUL bytes)", "%s", path.c_str()));
    }
    // OpenCV 4.6's YAML reader never returns on some malformed version directives ("%YAML:1.: 3", found by
    // fuzz/opencv_calibration): a directive must read %YAML:1.<digits> (or with a space) and end its line.
    if (head.starts_with("%YAML")) {
      std::size_t i = 5;
      const bool sep = i < head.size() && (head[i] == ':' || head[i] == ' ');
      i += sep ? 1 : 0;
      bool ok = sep && head.compare(i, 2, "1.") == 0;
      i += 2;
      const std::size_t digits_at = i;
      while (ok && i < head.size() && head[i] >= '0' && head[i] <= '9') ++i;
      ok = ok && i > digits_at;
      while (ok && i < head.size() && (head[i] == ' ' || head[i] == '\t' || head[i] == '\r')) ++i;
      ok = ok && i < head.size() && head[i] == '\n';
      if (!ok) {
        return std::unexpected(makeError(Errc::kBadInput, "not an OpenCV YAML file (malformed %YAML directive)",
                                         "%s", path.c_str()));
      }
    }
  }
  // cv::FileStorage throws cv::Exception on a parse error: this is the edge where that becomes an Error.
  try {
    cv::FileStorage fs(path, cv::FileStorage::READ);
    if (!fs.isOpened()) {
      return std::unexpected(makeError(Errc::kBadInput, "not an OpenCV YAML/XML file", "%s", path.c_str()));
    }
    Calibration c;
    const bool xml = path.ends_with(".xml");
    c.source = xml ? CalibrationSource::kOpenCvXml : CalibrationSource::kOpenCvYaml;
    geo::CameraIntrinsics& k = c.intrinsics;
    auto missing = [&](const char* key) {
      return std::unexpected(makeError(Errc::kBadInput, "missing or malformed key", "%s: %s", path.c_str(), key));
    };
    const cv::FileNode w = fs["image_width"], h = fs["image_height"];
    if (!w.isInt() || !h.isInt()) return missing(!w.isInt() ? "image_width" : "image_height");
    k.width_px = static_cast<int>(w);
    k.height_px = static_cast<int>(h);
    cv::Mat K, D;
    if (!matrixSizeSane(fs["camera_matrix"], 9)) return missing("camera_matrix (expected a 3x3 matrix)");
    if (!matrixSizeSane(fs["distortion_coefficients"], 14)) {
      return missing("distortion_coefficients (expected 0 to 14 coefficients)");
    }
    fs["camera_matrix"] >> K;
    if (K.rows != 3 || K.cols != 3) return missing("camera_matrix (expected a 3x3 matrix)");
    K.convertTo(K, CV_64F);
    if (K.at<double>(0, 1) != 0) {
      return std::unexpected(
          makeError(Errc::kBadInput, "camera matrix has skew: unsupported", "%s: camera_matrix", path.c_str()));
    }
    k.fx = K.at<double>(0, 0);
    k.cx = K.at<double>(0, 2);
    k.fy = K.at<double>(1, 1);
    k.cy = K.at<double>(1, 2);
    fs["distortion_coefficients"] >> D;
    if (D.empty() && fs["distortion_coefficients"].empty()) return missing("distortion_coefficients");
    if (!D.empty() && D.rows != 1 && D.cols != 1) return missing("distortion_coefficients (expected a vector)");
    D.convertTo(D, CV_64F);
    std::vector<double> coefficients(D.begin<double>(), D.end<double>());
    auto model = geo::modelForCoefficientCount(static_cast<int>(coefficients.size()));
    if (!model) {
      return std::unexpected(makeError(Errc::kBadInput, "distortion must have 0 to 14 coefficients",
                                       "%s: distortion_coefficients has %zu", path.c_str(), coefficients.size()));
    }
    k.model = *model;
    for (std::size_t i = 0; i < coefficients.size(); ++i) k.dist[i] = coefficients[i];
    const cv::FileNode rms = fs["avg_reprojection_error"];
    if (rms.isReal() || rms.isInt()) c.rms_px = static_cast<double>(rms);
    const cv::FileNode date = fs["calibration_time"];
    if (date.isString()) c.date = static_cast<std::string>(date);
    FOVEA_TRY(validated(k, path));
    return c;
  } catch (const cv::Exception& e) {
    return std::unexpected(makeError(Errc::kBadInput, "malformed OpenCV YAML/XML", "%s: %s", path.c_str(),
                                     e.err.c_str()));
  } catch (const std::exception& e) {
    // FileStorage's parsers also let standard exceptions out on some malformed files (found by
    // fuzz/opencv_calibration: a matrix whose "data:" key is missing ended the process through std::terminate).
    return std::unexpected(makeError(Errc::kBadInput, "malformed OpenCV YAML/XML", "%s: %s", path.c_str(), e.what()));
  }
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
