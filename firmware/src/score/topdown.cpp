// `fovea score --topdown-png`: the field seen from above, so a run can be judged at a glance before its table is
// read: tags, the true and the estimated robot path, truth notes and detected notes.
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <span>

#include "fovea/hal/image_file.hpp"
#include "score/score.hpp"

namespace fovea::fw::score {
namespace {

constexpr double kPxPerM = 60.0;
constexpr int kMarginPx = 40;
constexpr int kLegendPx = 94;

const cv::Scalar kTruthPath(40, 170, 40);     // green
const cv::Scalar kEstimatePath(220, 90, 20);  // blue
const cv::Scalar kOtherEstimate(200, 160, 0);  // teal
const cv::Scalar kTag(30, 30, 30);
const cv::Scalar kTruthNote(0, 140, 255);     // orange
const cv::Scalar kDetectedNote(200, 0, 200);  // magenta

struct Canvas {
  cv::Mat image;
  double length_m = 0, width_m = 0;

  // WPILib field frame (x along the length, y to the left seen from the blue wall): x right, y up in the picture.
  [[nodiscard]] cv::Point px(double x_m, double y_m) const {
    return {kMarginPx + static_cast<int>(std::lround(x_m * kPxPerM)),
            kMarginPx + static_cast<int>(std::lround((width_m - y_m) * kPxPerM))};
  }
};

void legend(Canvas& c, int row, int column, const cv::Scalar& colour, const char* text, bool dot) {
  const cv::Point at(kMarginPx + column * 300, c.image.rows - kLegendPx + 22 + row * 24);
  if (dot) {
    cv::circle(c.image, at + cv::Point(10, -5), 6, colour, 2, cv::LINE_AA);
  } else {
    cv::line(c.image, at + cv::Point(0, -5), at + cv::Point(22, -5), colour, 3, cv::LINE_AA);
  }
  cv::putText(c.image, text, at + cv::Point(30, 0), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
}

// The tag pipeline's robot pose of a results frame line, when it has one.
bool estimatedPose(const Json& r, geo::Pose3d& T) {
  return r.contains("tags") && r["tags"].is_object() && r["tags"].contains("field_pose") &&
         r["tags"]["field_pose"].is_object() && r["tags"]["field_pose"].contains("T_field_robot") &&
         readPose(r["tags"]["field_pose"]["T_field_robot"], T);
}

}  // namespace

Status writeTopDownPng(const ScoreInput& input, std::span<const ScoreInput> others, const geo::FieldLayout* layout,
                       const std::string& path) {
  Canvas c;
  // The 2024 field when the layout does not say.
  c.length_m = layout != nullptr && layout->length_m > 0 ? layout->length_m : 16.541;
  c.width_m = layout != nullptr && layout->width_m > 0 ? layout->width_m : 8.211;
  const int w = 2 * kMarginPx + static_cast<int>(std::lround(c.length_m * kPxPerM));
  const int h = 2 * kMarginPx + static_cast<int>(std::lround(c.width_m * kPxPerM)) + kLegendPx;
  c.image = cv::Mat(h, w, CV_8UC3, cv::Scalar(245, 245, 245));
  cv::rectangle(c.image, c.px(0, c.width_m), c.px(c.length_m, 0), cv::Scalar(225, 235, 225), cv::FILLED);
  cv::rectangle(c.image, c.px(0, c.width_m), c.px(c.length_m, 0), cv::Scalar(60, 60, 60), 2);
  cv::line(c.image, c.px(c.length_m / 2, 0), c.px(c.length_m / 2, c.width_m), cv::Scalar(180, 180, 180), 1);

  if (layout != nullptr) {  // each tag as a short bar along its face, a tick toward where it looks, and its ID
    for (const auto& tag : layout->tags) {
      const geo::Vec3<double> t = tag.T_field_tag.t;
      const geo::Vec3<double> side = tag.T_field_tag.R.col(1) * (0.5 * layout->tag_size_m + 0.1);
      const geo::Vec3<double> face = tag.T_field_tag.R.col(0) * 0.25;
      cv::line(c.image, c.px(t.x() - side.x(), t.y() - side.y()), c.px(t.x() + side.x(), t.y() + side.y()), kTag, 3);
      cv::line(c.image, c.px(t.x(), t.y()), c.px(t.x() + face.x(), t.y() + face.y()), kTag, 1);
      cv::putText(c.image, std::to_string(tag.id), c.px(t.x() + 1.6 * face.x(), t.y() + 1.6 * face.y()) + cv::Point(-6, 4),
                  cv::FONT_HERSHEY_SIMPLEX, 0.35, kTag, 1, cv::LINE_AA);
    }
  }
  const double note_r_px = 0.5 * (input.truth != nullptr ? input.truth->note_outer_diameter_m : 0.3556) * kPxPerM;
  if (input.truth != nullptr) {
    for (const auto& n : input.truth->notes_field) {
      cv::circle(c.image, c.px(n.x_m, n.y_m), static_cast<int>(note_r_px), kTruthNote, 2, cv::LINE_AA);
    }
  }

  // Paths: the truth of every matched frame, the estimate where the tag pipeline had a field pose (a gap where
  // it had none, so a missing stretch shows as missing).
  std::vector<cv::Point> truth_path;
  std::vector<std::vector<cv::Point>> estimate_runs(1);
  std::size_t estimated = 0;
  for (const MatchedFrame& f : input.frames) {
    const geo::Pose3d& T = f.truth->T_field_robot;
    truth_path.push_back(c.px(T.t.x(), T.t.y()));
    const Json& r = *f.result;
    geo::Pose3d T_est;
    if (estimatedPose(r, T_est)) {
      estimate_runs.back().push_back(c.px(T_est.t.x(), T_est.t.y()));
      ++estimated;
    } else if (!estimate_runs.back().empty()) {
      estimate_runs.emplace_back();
    }
    // Detected notes, robot-relative in the results, placed with the true robot pose.
    if (r.contains("notes") && r["notes"].is_object() && r["notes"].contains("notes") && r["notes"]["notes"].is_array()) {
      for (const Json& n : r["notes"]["notes"]) {
        if (!n.contains("x_m") || !n.contains("y_m") || !n["x_m"].is_number() || !n["y_m"].is_number()) continue;
        const geo::Vec3<double> p = T * geo::Vec3<double>(n["x_m"].get<double>(), n["y_m"].get<double>(), 0);
        cv::drawMarker(c.image, c.px(p.x(), p.y()), kDetectedNote, cv::MARKER_CROSS, 7, 1, cv::LINE_AA);
      }
    }
  }
  if (truth_path.size() >= 2) cv::polylines(c.image, truth_path, false, kTruthPath, 3, cv::LINE_AA);
  for (const auto& run : estimate_runs) {
    if (run.size() >= 2) cv::polylines(c.image, run, false, kEstimatePath, 2, cv::LINE_AA);
    for (const auto& p : run) cv::circle(c.image, p, 2, kEstimatePath, cv::FILLED, cv::LINE_AA);
  }
  if (!truth_path.empty()) cv::circle(c.image, truth_path.front(), 6, kTruthPath, cv::FILLED, cv::LINE_AA);
  // Other cameras of the same run: their tag estimates only, as dots.
  std::size_t other_estimated = 0;
  for (const ScoreInput& other : others) {
    for (const MatchedFrame& f : other.frames) {
      geo::Pose3d T_est;
      if (estimatedPose(*f.result, T_est)) {
        cv::circle(c.image, c.px(T_est.t.x(), T_est.t.y()), 3, kOtherEstimate, cv::FILLED, cv::LINE_AA);
        ++other_estimated;
      }
    }
  }

  char text[160];
  std::snprintf(text, sizeof text, "estimated pose (tags) in %zu of %zu frames", estimated, input.frames.size());
  legend(c, 0, 0, kTruthPath, "true robot path (dot: start)", false);
  legend(c, 1, 0, kEstimatePath, text, false);
  if (!others.empty()) {
    std::snprintf(text, sizeof text, "other cameras' estimates (%zu)", other_estimated);
    legend(c, 2, 0, kOtherEstimate, text, true);
  }
  legend(c, 0, 2, kTruthNote, "notes (truth)", true);
  cv::drawMarker(c.image, cv::Point(kMarginPx + 2 * 300 + 10, c.image.rows - kLegendPx + 22 + 24 - 5), kDetectedNote,
                 cv::MARKER_CROSS, 9, 2);
  cv::putText(c.image, "notes detected (placed with the true pose)", cv::Point(kMarginPx + 2 * 300 + 30, c.image.rows - kLegendPx + 46),
              cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
  return hal::writeImageFile(path, c.image);
}

}  // namespace fovea::fw::score
