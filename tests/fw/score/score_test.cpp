// Tests of fovea score: exact results score perfectly, perturbed ones by the perturbation, missing pipelines
// are reported as not scored with a reason, malformed results name the line.
#include <catch2/catch.hpp>
#include <cmath>
#include <Eigen/Geometry>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <nlohmann/json.hpp>
#include <string>

#include "fovea/hal/recording.hpp"
#include "fovea/hal/recording_truth.hpp"
// firmware/src is private to fovea_fw; the scorer's header is reached by path.
#include "../../../firmware/src/score/score.hpp"

using namespace fovea;
using Json = nlohmann::json;
namespace score = fovea::fw::score;

namespace {

// Two frames, each with one fully visible tag and one note 2 m ahead.
hal::Truth makeTruth() {
  hal::Truth truth;
  for (int i = 0; i < 2; ++i) {
    hal::FrameTruth f;
    f.frame = i;
    f.T_field_robot = geo::Pose3d(Eigen::Matrix3d::Identity(), Eigen::Vector3d(1.0 + i, 2.0, 0));
    f.T_field_camera = f.T_field_robot;
    hal::TruthTag tag;
    tag.id = 7;
    tag.corners_px = {geo::Vec2<double>(100, 120), geo::Vec2<double>(120, 120), geo::Vec2<double>(120, 100),
                      geo::Vec2<double>(100, 100)};
    tag.T_camera_tag = geo::Pose3d(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.1, 0.0, 2.0));
    tag.distance_m = tag.T_camera_tag.t.norm();
    tag.in_image = true;
    f.tags.push_back(tag);
    hal::TruthNote note;
    note.id = 0;
    note.x_m = 2.0;
    note.y_m = 0.1 * i;
    note.distance_m = std::hypot(note.x_m, note.y_m);
    note.in_image = true;
    f.notes.push_back(note);
    truth.frames.push_back(f);
  }
  return truth;
}

// A results frame line with the tag `dx` px off, the note `dn` m off, and a field pose `dt` m off.
Json resultLine(const hal::FrameTruth& f, double dx, double dn, double dt) {
  Json corners = Json::array();
  for (const auto& c : f.tags[0].corners_px) corners.push_back({c.x() + dx, c.y()});
  geo::Pose3d tag = f.tags[0].T_camera_tag;
  tag.t.x() += dt;
  geo::Pose3d robot = f.T_field_robot;
  robot.t.x() += dt;
  return {{"type", "frame"},
          {"frame", f.frame},
          {"tags",
           {{"detections", {{{"id", 7}, {"hamming", 0}, {"corners_px", corners}, {"T_camera_tag", hal::poseToJson(tag)},
                             {"ambiguity", 0.1}}}},
            {"field_pose", {{"T_field_robot", hal::poseToJson(robot)}, {"T_field_camera", hal::poseToJson(robot)},
                            {"tags_used", {7}}}}}},
          {"notes", {{"notes", {{{"x_m", f.notes[0].x_m + dn}, {"y_m", f.notes[0].y_m}, {"distance_m", 2.0},
                                 {"bearing_rad", 0.0}}}},
                     {"best", 0}}}};
}

}  // namespace

TEST_CASE("Score of exact results is perfect and perturbations show up as errors", "[fw][score]") {
  const hal::Truth truth = makeTruth();
  score::Results exact;
  score::Results off;
  for (const auto& f : truth.frames) {
    exact.frames.push_back(resultLine(f, 0, 0, 0));
    off.frames.push_back(resultLine(f, 0.5, 0.05, 0.02));
  }
  const Json a = score::scoreAll(exact, truth, {}, "r", "t");
  CHECK(a["frames"]["matched"] == 2);
  const Json& tags = a["pipelines"]["tags"];
  REQUIRE(tags["scored"] == true);
  CHECK(tags["metrics"]["recall"] == 1.0);
  CHECK(tags["metrics"]["false_positives"] == 0);
  CHECK(tags["metrics"]["corner_error_px"]["max"] == 0.0);
  CHECK(tags["metrics"]["field_pose"]["median_translation_m"] == 0.0);
  const Json& notes = a["pipelines"]["notes"];
  REQUIRE(notes["scored"] == true);
  CHECK(notes["metrics"]["recall"] == 1.0);
  CHECK(notes["metrics"]["precision"] == 1.0);
  CHECK(notes["metrics"]["position_error"]["median_m"] == 0.0);
  CHECK(a["pipelines"]["sfm"]["scored"] == false);
  CHECK(a["pipelines"]["sfm"]["reason"].get<std::string>().find("no frame line has an sfm object") != std::string::npos);
  CHECK_FALSE(a["not_scored"].empty());

  const Json b = score::scoreAll(off, truth, {}, "r", "t");
  CHECK(b["pipelines"]["tags"]["metrics"]["corner_error_px"]["median"].get<double>() == Approx(0.5));
  CHECK(b["pipelines"]["tags"]["metrics"]["single_tag_translation_error"]["median_m"].get<double>() == Approx(0.02));
  CHECK(b["pipelines"]["tags"]["metrics"]["field_pose"]["median_translation_m"].get<double>() == Approx(0.02));
  CHECK(b["pipelines"]["notes"]["metrics"]["position_error"]["median_m"].get<double>() == Approx(0.05));
}

TEST_CASE("Score counts false positives and unmatched frames", "[fw][score]") {
  const hal::Truth truth = makeTruth();
  score::Results results;
  Json line = resultLine(truth.frames[0], 0, 0, 0);
  line["tags"]["detections"].push_back({{"id", 99}, {"hamming", 1}});
  line["notes"]["notes"].push_back({{"x_m", 0.5}, {"y_m", 1.5}});
  results.frames.push_back(line);
  Json stray = line;
  stray["frame"] = 42;  // not in truth
  results.frames.push_back(stray);
  const Json s = score::scoreAll(results, truth, {}, "r", "t");
  CHECK(s["frames"]["results_only"] == 1);
  CHECK(s["frames"]["truth_only"] == 1);
  CHECK(s["pipelines"]["tags"]["metrics"]["false_positives"] == 1);
  CHECK(s["pipelines"]["notes"]["metrics"]["false_positives"] == 1);
  CHECK(s["pipelines"]["notes"]["metrics"]["frames_with_false_positive"] == 1);
  CHECK(s["pipelines"]["notes"]["metrics"]["precision"].get<double>() == Approx(0.5));
}

TEST_CASE("Score says why nothing was scored when no pipeline ran", "[fw][score]") {
  const hal::Truth truth = makeTruth();
  score::Results results;
  results.frames.push_back({{"type", "frame"}, {"frame", 0}});
  const Json s = score::scoreAll(results, truth, {}, "r", "t");
  for (const char* p : {"tags", "notes", "sfm"}) {
    CAPTURE(p);
    CHECK(s["pipelines"][p]["scored"] == false);
    CHECK_FALSE(s["pipelines"][p]["reason"].get<std::string>().empty());
  }
  CHECK(s["not_scored"].size() >= 3);
  score::Results none;
  const Json t = score::scoreAll(none, truth, {}, "r", "t");
  CHECK(t["pipelines"]["tags"]["reason"] == "no results frame matches a truth frame");
}

TEST_CASE("Score aligns each sfm map on its own: a map reset starts a new frame and scale", "[fw][score]") {
  // 14 frames on a rising arc; frames 0-5 in map 0 and 6-11 in map 1, each the truth under its own similarity
  // (what a re-initialised monocular map is); frames 12-13 a third map too short to align.
  hal::Truth truth;
  for (int i = 0; i < 14; ++i) {
    hal::FrameTruth f;
    f.frame = i;
    const double a = 0.3 * i;
    f.T_field_camera = geo::Pose3d(Eigen::Matrix3d::Identity(), Eigen::Vector3d(2 * std::cos(a), 2 * std::sin(a), 0.05 * i));
    f.T_field_robot = f.T_field_camera;
    truth.frames.push_back(f);
  }
  const Eigen::Matrix3d R0 = Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Matrix3d R1 = Eigen::AngleAxisd(-1.2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  auto results = [&](bool one_map_id) {
    score::Results r;
    for (const auto& f : truth.frames) {
      const int map = f.frame < 6 ? 0 : f.frame < 12 ? 1 : 2;
      const Eigen::Vector3d t = map == 0   ? Eigen::Vector3d(0.5 * (R0 * f.T_field_camera.t) + Eigen::Vector3d(1, 0, 0))
                                : map == 1 ? Eigen::Vector3d(3.0 * (R1 * f.T_field_camera.t) - Eigen::Vector3d(0, 2, 0))
                                           : f.T_field_camera.t;
      r.frames.push_back({{"type", "frame"},
                          {"frame", f.frame},
                          {"sfm", {{"state", "tracking"}, {"keyframe", f.frame % 3 == 0},
                                   {"map_id", one_map_id ? 0 : map},
                                   {"T_map_camera", hal::poseToJson(geo::Pose3d(Eigen::Matrix3d::Identity(), t))}}}});
    }
    return r;
  };
  const Json s = score::scoreAll(results(false), truth, {}, "r", "t");
  const Json& sfm = s["pipelines"]["sfm"];
  REQUIRE(sfm["scored"] == true);
  const Json& m = sfm["metrics"];
  CHECK(m["frames_with_pose"] == 14);
  CHECK(m["maps"] == 3);
  CHECK(m["frames_scored"] == 12);
  CHECK(m["ate_rmse_m"].get<double>() < 1e-9);
  REQUIRE(m["per_map"].size() == 2);
  CHECK(m["per_map"][0]["scale"].get<double>() == Approx(2.0));      // truth = 2 x map 0
  CHECK(m["per_map"][1]["scale"].get<double>() == Approx(1.0 / 3));  // truth = map 1 / 3
  bool said = false;
  for (const auto& n : s["not_scored"]) said = said || n.get<std::string>().find("map 2 has 2 frame(s)") != std::string::npos;
  CHECK(said);
  // The same poses as if one map: no similarity fits both halves (what the scorer reported before map_id).
  const Json one = score::scoreAll(results(true), truth, {}, "r", "t");
  CHECK(one["pipelines"]["sfm"]["metrics"]["maps"] == 1);
  CHECK(one["pipelines"]["sfm"]["metrics"]["ate_rmse_m"].get<double>() > 0.3);
}

TEST_CASE("Score checks metric sfm frames' T_field_camera against truth with no alignment", "[fw][score]") {
  // Ten frames along a line; frames 4-9 metric, their T_field_camera 0.05 m (frames 4-6) or 0.2 m (7-9) off in
  // x and turned 2 deg about z; frames 0-3 arbitrary (no field pose). The map's own poses are the truth itself.
  hal::Truth truth;
  for (int i = 0; i < 10; ++i) {
    hal::FrameTruth f;
    f.frame = i;
    f.T_field_camera = geo::Pose3d(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.3 * i, 1.0 + 0.02 * i * i, 0.5));
    f.T_field_robot = f.T_field_camera;
    truth.frames.push_back(f);
  }
  const Eigen::Matrix3d turn = Eigen::AngleAxisd(2.0 * 3.14159265358979323846 / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  auto results = [&](bool any_metric) {
    score::Results r;
    for (const auto& f : truth.frames) {
      Json sfm = {{"state", "tracking"}, {"map_id", 0}, {"T_map_camera", hal::poseToJson(f.T_field_camera)}};
      const bool metric = any_metric && f.frame >= 4;
      sfm["scale"] = metric ? "metric" : "arbitrary";
      if (metric) {
        geo::Pose3d off(turn, f.T_field_camera.t + Eigen::Vector3d(f.frame < 7 ? 0.05 : 0.2, 0, 0));
        sfm["T_field_camera"] = hal::poseToJson(off);
      } else {
        sfm["T_field_camera"] = nullptr;
      }
      r.frames.push_back({{"type", "frame"}, {"frame", f.frame}, {"sfm", sfm}});
    }
    return r;
  };
  const Json s = score::scoreAll(results(true), truth, {}, "r", "t");
  const Json& m = s["pipelines"]["sfm"]["metrics"];
  CHECK(m["frames_metric"] == 6);
  REQUIRE(m.contains("field_pose"));
  const Json& fp = m["field_pose"];
  CHECK(fp["frames"] == 6);
  CHECK(fp["rmse_m"].get<double>() == Approx(std::sqrt((3 * 0.05 * 0.05 + 3 * 0.2 * 0.2) / 6)).epsilon(1e-6));
  CHECK(fp["median_m"].get<double>() == Approx(0.125).epsilon(1e-6));
  CHECK(fp["max_m"].get<double>() == Approx(0.2).epsilon(1e-6));
  CHECK(fp["median_rotation_deg"].get<double>() == Approx(2.0).epsilon(1e-4));
  CHECK(m["ate_rmse_m"].get<double>() < 1e-9);  // the map's own poses, aligned, are exact
  // No metric frame: said, not a zero error.
  const Json none = score::scoreAll(results(false), truth, {}, "r", "t");
  CHECK_FALSE(none["pipelines"]["sfm"]["metrics"].contains("field_pose"));
  bool said = false;
  for (const auto& n : none["not_scored"]) said = said || n.get<std::string>().find("field pose: no frame had sfm.scale") != std::string::npos;
  CHECK(said);
}

TEST_CASE("Malformed results lines are errors naming the line", "[fw][score]") {
  auto r = score::parseResults("{\"type\": \"header\"}\n{\"type\": \"frame\", \"frame\": 0}\nnot json\n", "res.jsonl");
  REQUIRE_FALSE(r.has_value());
  CHECK(std::string(r.error().contextView()) == "res.jsonl:3");
  r = score::parseResults("{\"type\": \"frame\", \"frame\": \"x\"}\n", "res.jsonl");
  REQUIRE_FALSE(r.has_value());
  auto ok = score::parseResults("{\"type\": \"header\"}\n\n{\"type\": \"skip\"}\n{\"type\": \"frame\", \"frame\": 3}\n",
                                "res.jsonl");
  REQUIRE(ok.has_value());
  CHECK(ok->frames.size() == 1);
  CHECK(ok->skips == 1);
  CHECK(ok->header["type"] == "header");
}

TEST_CASE("The top-down picture draws the true path, the estimate and the notes where they are", "[fw][score]") {
  const hal::Truth truth = makeTruth();
  score::Results results;
  for (const auto& f : truth.frames) results.frames.push_back(resultLine(f, 0, 0, 0));
  const auto input = score::matchFrames(results, truth, {});
  REQUIRE(input.frames.size() == 2);
  const std::string path = (std::filesystem::temp_directory_path() / "fovea-topdown-test.png").string();
  REQUIRE(score::writeTopDownPng(input, {}, nullptr, path).has_value());
  const cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  std::filesystem::remove(path);
  REQUIRE(!image.empty());
  // 60 px per metre, 40 px margin, y up: the robot at (1.5, 2.0) between the two frames, the estimate on it
  // (blue over green), a detected note 2 m ahead of the first pose at (3.0, 2.0) (magenta), the field 8.211 m wide.
  auto at = [&](double x_m, double y_m) {
    return image.at<cv::Vec3b>(40 + static_cast<int>(std::lround((8.211 - y_m) * 60)), 40 + static_cast<int>(std::lround(x_m * 60)));
  };
  const cv::Vec3b path_px = at(1.5, 2.0);
  CHECK(path_px[0] > 150);  // the estimate's blue (B 220, G 90, R 20) drawn over the truth
  CHECK(path_px[2] < 100);
  const cv::Vec3b note_px = at(3.0, 2.0);
  CHECK(note_px[0] > 120);  // magenta: B and R high, G low
  CHECK(note_px[2] > 120);
  CHECK(note_px[1] < 100);
  const cv::Vec3b empty_px = at(8.0, 6.0);
  CHECK(empty_px[1] > 200);  // the carpet's pale green, nothing drawn
  // An unwritable path is an error, not a crash.
  CHECK_FALSE(score::writeTopDownPng(input, {}, nullptr, "/nonexistent-dir/x.png").has_value());
}
