// The `fovea calibrate` engine: sources (folder, live camera), detection, robust calibration, report files.
#include "calib/calibrate_tool.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <span>

#include "fovea/hal/image_file.hpp"

namespace fovea::fw::calib {
namespace {

namespace fs = std::filesystem;

bool isImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  for (const char* e : {".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm", ".tif", ".tiff"}) {
    if (ext == e) return true;
  }
  return false;
}

// Natural order: runs of digits compare as numbers, so img2 < img10.
bool naturalLess(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) && std::isdigit(static_cast<unsigned char>(b[j]))) {
      std::size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
      while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
      const std::string na = a.substr(i, ie - i), nb = b.substr(j, je - j);
      const std::string ta = na.substr(std::min(na.find_first_not_of('0'), na.size()));
      const std::string tb = nb.substr(std::min(nb.find_first_not_of('0'), nb.size()));
      if (ta.size() != tb.size()) return ta.size() < tb.size();
      if (ta != tb) return ta < tb;
      i = ie;
      j = je;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

std::string utcNow() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text;
}

// Sorts ChArUco corners by id so that frame-to-frame comparisons match corners (chessboard order is fixed).
void sortById(std::vector<cv::Point2f>& corners, std::vector<int>& ids) {
  std::vector<std::size_t> order(ids.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return ids[a] < ids[b]; });
  std::vector<cv::Point2f> c2;
  std::vector<int> i2;
  for (std::size_t k : order) {
    c2.push_back(corners[k]);
    i2.push_back(ids[k]);
  }
  corners = std::move(c2);
  ids = std::move(i2);
}

}  // namespace

// ---- sources ------------------------------------------------------------------------------------------------

Expected<std::unique_ptr<FolderSource>> FolderSource::open(const std::string& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) {
    return std::unexpected(makeError(Errc::kNotFound, "image folder not found", "%s", folder.c_str()));
  }
  auto source = std::unique_ptr<FolderSource>(new FolderSource());
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    if (entry.is_regular_file() && isImageFile(entry.path())) source->files_.push_back(entry.path().string());
  }
  if (ec) return std::unexpected(makeError(Errc::kIo, "cannot list folder", "%s: %s", folder.c_str(), ec.message().c_str()));
  if (source->files_.empty()) {
    return std::unexpected(makeError(Errc::kNotFound, "no images in folder (.png .jpg .bmp .pgm .ppm .tif)", "%s",
                                     folder.c_str()));
  }
  std::sort(source->files_.begin(), source->files_.end(), [](const std::string& a, const std::string& b) {
    return naturalLess(fs::path(a).filename().string(), fs::path(b).filename().string());
  });
  return source;
}

Expected<std::optional<SourceImage>> FolderSource::next() {
  if (next_ >= files_.size()) return std::optional<SourceImage>{};
  const std::string& path = files_[next_++];
  SourceImage image;
  image.name = fs::path(path).filename().string();
  if (auto read = hal::readImageFile(path, {.mode = hal::ImageMode::kGray})) {
    image.gray = std::move(*read);
  } else {
    image.error = "unreadable image: " + std::string(read.error().message);  // the view's name is shown beside it
  }
  return std::optional<SourceImage>(std::move(image));
}

Expected<cv::Mat> frameToGray(const hal::Frame& frame) {
  const PlaneSet& p = frame.planes;
  const GrayView luma = p.luma();
  if (!luma.empty()) {
    const cv::Mat view(luma.height(), luma.width(), CV_8UC1, const_cast<std::uint8_t*>(luma.data()),
                       static_cast<std::size_t>(luma.strideBytes()));
    return view.clone();
  }
  const GrayView plane = p.planes[0];
  if (plane.empty()) return fail(Errc::kBadInput, "frame has no pixels");
  const cv::Mat bytes(plane.height(), plane.width(), CV_8UC1, const_cast<std::uint8_t*>(plane.data()),
                      static_cast<std::size_t>(plane.strideBytes()));
  cv::Mat gray;
  switch (p.format) {
    case PixelFormat::kYuyv:
      cv::cvtColor(bytes.reshape(2), gray, cv::COLOR_YUV2GRAY_YUYV);
      return gray;
    case PixelFormat::kBgr8:
      cv::cvtColor(bytes.reshape(3), gray, cv::COLOR_BGR2GRAY);
      return gray;
    case PixelFormat::kMjpeg: {
      const std::span<const std::uint8_t> encoded(plane.data(), p.bytes);
      if (!hal::decodeImage(encoded, {.mode = hal::ImageMode::kGray}, gray, "MJPEG frame")) {
        return fail(Errc::kBadInput, "MJPEG frame does not decode");
      }
      return gray;
    }
    default: return fail(Errc::kUnsupported, "pixel format without a gray conversion");
  }
}

CameraSource::CameraSource(hal::Camera& camera, const BoardDetector& detector,
                           fovea::calib::CapturePolicyConfig policy, int width_px, int height_px, int target_views,
                           std::function<bool()> trigger, int timeout_ms, int max_timeouts)
    : camera_(camera),
      detector_(detector),
      policy_(width_px, height_px, policy, static_cast<std::size_t>(std::max(1, target_views))),
      target_views_(target_views),
      trigger_(std::move(trigger)),
      timeout_ms_(timeout_ms),
      max_timeouts_(max_timeouts) {}

Expected<std::optional<SourceImage>> CameraSource::next() {
  if (static_cast<int>(policy_.taken()) >= target_views_) return std::optional<SourceImage>{};
  int timeouts = 0;
  for (;;) {
    auto lease = camera_.acquire(timeout_ms_);
    if (!lease) {
      if (lease.error().code == Errc::kTimeout && ++timeouts < max_timeouts_) continue;
      if (lease.error().code == Errc::kBadInput) continue;  // one corrupt frame; the camera counts it
      return std::unexpected(lease.error());
    }
    timeouts = 0;
    ++frames_seen_;
    auto gray = frameToGray(lease->frame());
    lease->release();
    if (!gray) return std::unexpected(gray.error());
    Detection d = detector_.detect(*gray);
    std::vector<cv::Point2f> corners = d.image;
    std::vector<int> ids = d.ids;
    if (!ids.empty()) sortById(corners, ids);
    const auto decision = policy_.update(d.usable ? corners : std::vector<cv::Point2f>{}, ids);
    const bool manual = trigger_ && trigger_() && d.usable;
    if (decision == fovea::calib::CaptureDecision::kCapture || manual) {
      policy_.accept(corners);
      SourceImage image;
      char name[32];
      std::snprintf(name, sizeof(name), "live-%03zu", policy_.taken());
      image.name = name;
      image.gray = std::move(*gray);
      image.detection = std::move(d);
      return std::optional<SourceImage>(std::move(image));
    }
  }
}

// ---- the run ------------------------------------------------------------------------------------------------

Expected<CalibrateOutcome> runCalibration(ViewSource& source, const BoardDetector& detector,
                                          const CalibrateRequest& request) {
  CalibrateOutcome out;
  std::vector<fovea::calib::ViewObservation> observations;
  std::string first_name;
  int found = 0;
  for (;;) {
    auto item = source.next();
    if (!item) return std::unexpected(item.error());
    if (!item->has_value()) break;
    SourceImage& image = **item;
    ViewRecord record;
    record.name = image.name;
    if (!image.error.empty()) {
      record.reason = image.error;
      out.views.push_back(std::move(record));
      continue;
    }
    if (out.width_px == 0) {
      out.width_px = image.gray.cols;
      out.height_px = image.gray.rows;
      first_name = image.name;
    } else if (image.gray.cols != out.width_px || image.gray.rows != out.height_px) {
      return std::unexpected(makeError(Errc::kBadInput, "image size differs from the first image's",
                                       "%s is %dx%d, %s was %dx%d", image.name.c_str(), image.gray.cols,
                                       image.gray.rows, first_name.c_str(), out.width_px, out.height_px));
    }
    record.detection = image.detection ? std::move(*image.detection) : detector.detect(image.gray);
    if (!record.detection.image.empty()) ++found;
    if (record.detection.usable) {
      record.result_index = static_cast<int>(observations.size());
      observations.push_back({record.detection.object, record.detection.image});
      if (out.background.empty()) out.background = image.gray.clone();
    } else {
      record.reason = record.detection.reason;
    }
    out.views.push_back(std::move(record));
  }
  if (out.views.empty()) return fail(Errc::kNotFound, "no images to calibrate from");
  if (out.width_px == 0) {
    return std::unexpected(makeError(Errc::kBadInput, "no readable image", "%zu files, all unreadable",
                                     out.views.size()));
  }
  if (found == 0) {
    return std::unexpected(makeError(Errc::kNotFound, "the board was never found",
                                     "%zu images; check --pattern and --cols/--rows (%s)", out.views.size(),
                                     request.board.pattern == Pattern::kChessboard
                                         ? "inner corners for a chessboard"
                                         : "squares for ChArUco"));
  }
  if (static_cast<int>(observations.size()) < request.calibration.min_views) {
    return std::unexpected(makeError(Errc::kDegenerate, "too few usable views",
                                     "%zu of %zu images usable, need at least %d (see the per-view reasons)",
                                     observations.size(), out.views.size(), request.calibration.min_views));
  }
  auto result = fovea::calib::calibrateViews(observations, out.width_px, out.height_px, request.calibration);
  if (!result) return std::unexpected(result.error());
  out.result = std::move(*result);

  std::vector<std::vector<cv::Point2f>> used_corners;
  hal::Calibration& c = out.calibration;
  c.intrinsics = out.result.intrinsics;
  c.rms_px = out.result.rms_px;
  c.date = utcNow();
  c.camera = request.camera;
  c.board = request.board.describe();
  c.source = hal::CalibrationSource::kFovea;
  for (ViewRecord& v : out.views) {
    hal::CalibrationViewRecord rec;
    rec.name = v.name;
    rec.corners = static_cast<int>(v.detection.image.size());
    rec.used = false;
    if (v.result_index >= 0) {
      const auto& r = out.result.views[static_cast<std::size_t>(v.result_index)];
      rec.rms_px = r.rms_px;
      rec.used = r.used;
      if (!r.used) {
        char text[96];
        std::snprintf(text, sizeof(text), "outlier: %.2f px, dropped after round %d", r.rms_px, r.dropped_in_round);
        v.reason = text;
      } else {
        used_corners.push_back(v.detection.image);
      }
    }
    rec.reason = v.reason;
    c.views.push_back(std::move(rec));
  }
  out.coverage = fovea::calib::measureCoverage(used_corners, out.width_px, out.height_px, request.coverage);
  return out;
}

// ---- report -------------------------------------------------------------------------------------------------

std::string viewTable(const CalibrateOutcome& o) {
  std::string text = "  view                                                 corners  edge_px  used   rms_px  note\n";
  for (const ViewRecord& v : o.views) {
    char line[512];
    double rms = -1;
    bool used = false;
    if (v.result_index >= 0) {
      rms = o.result.views[static_cast<std::size_t>(v.result_index)].rms_px;
      used = o.result.views[static_cast<std::size_t>(v.result_index)].used;
    }
    char rms_text[16] = "     -";
    if (rms >= 0) std::snprintf(rms_text, sizeof(rms_text), "%6.3f", rms);
    std::snprintf(line, sizeof(line), "  %-52s %7zu  %7.2f  %-4s  %s  %s\n", v.name.c_str(),
                  v.detection.image.size(), v.detection.edge_width_px, used ? "yes" : "no", rms_text,
                  v.reason.c_str());
    text += line;
  }
  return text;
}

cv::Mat renderCoverage(const CalibrateOutcome& o) {
  const int w = o.width_px, h = o.height_px;
  cv::Mat canvas;
  if (!o.background.empty()) {
    cv::Mat dim;
    o.background.convertTo(dim, CV_8U, 0.35, 40);
    cv::cvtColor(dim, canvas, cv::COLOR_GRAY2BGR);
  } else {
    canvas = cv::Mat(h, w, CV_8UC3, cv::Scalar(40, 40, 40));
  }
  // Grid cells: red tint where no corner fell, green growing with the count.
  const auto& cov = o.coverage;
  int max_count = 1;
  for (int n : cov.counts) max_count = std::max(max_count, n);
  cv::Mat overlay = canvas.clone();
  for (int r = 0; r < cov.rows; ++r) {
    for (int c = 0; c < cov.cols; ++c) {
      const cv::Rect cell(c * w / cov.cols, r * h / cov.rows, (c + 1) * w / cov.cols - c * w / cov.cols,
                          (r + 1) * h / cov.rows - r * h / cov.rows);
      const int n = cov.count(c, r);
      const cv::Scalar colour = n == 0 ? cv::Scalar(0, 0, 200) : cv::Scalar(0, 80 + 175.0 * n / max_count, 0);
      cv::rectangle(overlay, cell, colour, cv::FILLED);
      cv::rectangle(canvas, cell, cv::Scalar(90, 90, 90), 1);
    }
  }
  cv::addWeighted(overlay, 0.3, canvas, 0.7, 0, canvas);
  // Corners and residuals (50x): green below 0.5 px, yellow below 1 px, red above.
  constexpr double kGain = 50;
  for (const ViewRecord& v : o.views) {
    if (v.result_index < 0) continue;
    const auto& r = o.result.views[static_cast<std::size_t>(v.result_index)];
    for (std::size_t i = 0; i < v.detection.image.size() && i < r.residual_px.size(); ++i) {
      const cv::Point2f p = v.detection.image[i];
      const cv::Point2f e = r.residual_px[i];
      const double mag = std::hypot(e.x, e.y);
      const cv::Scalar colour = !r.used    ? cv::Scalar(160, 160, 160)
                                : mag < 0.5 ? cv::Scalar(0, 220, 0)
                                : mag < 1.0 ? cv::Scalar(0, 220, 220)
                                            : cv::Scalar(0, 0, 255);
      cv::circle(canvas, p, 1, colour, cv::FILLED);
      cv::line(canvas, p, p + cv::Point2f(static_cast<float>(kGain * e.x), static_cast<float>(kGain * e.y)),
               colour, 1, cv::LINE_AA);
    }
  }
  char text[160];
  std::snprintf(text, sizeof(text), "RMS %.3f px  %d/%zu views  residuals x50", o.result.rms_px, o.result.used_views,
                o.views.size());
  cv::putText(canvas, text, cv::Point(8, 18), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  int y = 38;
  for (const char* warning : cov.warnings) {
    cv::putText(canvas, warning, cv::Point(8, y), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(80, 80, 255), 1,
                cv::LINE_AA);
    y += 16;
  }
  return canvas;
}

Status writeReport(const std::string& dir, const CalibrateOutcome& o) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return std::unexpected(makeError(Errc::kIo, "cannot create report folder", "%s: %s", dir.c_str(), ec.message().c_str()));
  const std::string csv_path = (fs::path(dir) / "views.csv").string();
  {
    std::ofstream csv(csv_path);
    csv << "name,corners,used,rms_px,reason\n";
    for (const auto& v : o.calibration.views) {
      std::string reason = v.reason;
      std::replace(reason.begin(), reason.end(), ',', ';');
      char rms[32] = "";
      if (v.rms_px) std::snprintf(rms, sizeof(rms), "%.4f", *v.rms_px);
      csv << v.name << "," << v.corners << "," << (v.used ? 1 : 0) << "," << rms << "," << reason << "\n";
    }
    if (!csv) return std::unexpected(makeError(Errc::kIo, "cannot write file", "%s", csv_path.c_str()));
  }
  const std::string json_path = (fs::path(dir) / "report.json").string();
  {
    hal::json::Json j;
    j["calibration"] = hal::calibrationToJson(o.calibration);
    j["coverage"]["cols"] = o.coverage.cols;
    j["coverage"]["rows"] = o.coverage.rows;
    j["coverage"]["counts"] = o.coverage.counts;
    j["coverage"]["covered_fraction"] = o.coverage.covered_fraction;
    j["coverage"]["edge_corners"] = {{"left", o.coverage.edge_corners[0]}, {"right", o.coverage.edge_corners[1]},
                                     {"top", o.coverage.edge_corners[2]}, {"bottom", o.coverage.edge_corners[3]}};
    j["coverage"]["warnings"] = hal::json::Json::array();
    for (const char* w : o.coverage.warnings) j["coverage"]["warnings"].push_back(w);
    j["rounds"] = o.result.rounds;
    std::ofstream out(json_path);
    out << j.dump(2) << "\n";
    if (!out) return std::unexpected(makeError(Errc::kIo, "cannot write file", "%s", json_path.c_str()));
  }
  const std::string png_path = (fs::path(dir) / "coverage.png").string();
  return hal::writeImageFile(png_path, renderCoverage(o));
}

}  // namespace fovea::fw::calib
