// Tests of the replay frame loop: a small simulated recording replayed into results.jsonl, the header's
// overrides, the contract fields, missing pipelines, faults as skip lines, and bad input.
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>
#include <vector>

#include "fovea/fw/pipeline.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/recording_truth.hpp"
#include "fovea/hal/sim/simulate.hpp"
// firmware/src is private to fovea_fw; the loop's header is reached by path.
#include "../../../firmware/src/replay/replay_loop.hpp"

using namespace fovea;
using Json = nlohmann::json;

namespace {

// A 4-frame 160x120 drive-by recording (PNG, no noise) in a fresh temporary directory; `robot_yaw`: with the
// robot's heading in frames.csv, at 2 fps (at 30 the preset's whole drive-by is 0.1 s, a turn far faster than a
// robot's, which the sfm pipeline takes for a gyro jump: sfm.gyro_max_rate_deg_s).
std::filesystem::path smallRecording(const char* name, bool robot_yaw = false) {
  const auto dir = std::filesystem::temp_directory_path() /
                   (std::string("fovea-fw-replay-") + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  hal::sim::SimConfig config;
  auto layout = hal::loadFieldLayout("builtin:2024-crescendo");
  REQUIRE(layout.has_value());
  config.layout = *layout;
  config.frames = 4;
  config.camera.intrinsics = geo::intrinsicsFromHfov(160, 120, 70 * std::numbers::pi / 180);
  config.render.noise = false;
  config.render.tag_supersample = 2;
  config.format = hal::RecordingWriter::ImageFormat::kPng;
  config.threads = 1;
  config.robot_yaw = robot_yaw;
  if (robot_yaw) config.camera.fps = 2;
  auto summary = hal::sim::simulateRecording(config, dir.string());
  REQUIRE(summary.has_value());
  CHECK(summary->frames == 4);
  return dir;
}

// A replay of the recording in `dir` into dir/results.jsonl.
fw::ReplayRequest requestFor(const std::filesystem::path& dir) {
  fw::ReplayRequest request;
  request.source = dir.string();
  request.out = (dir / "results.jsonl").string();
  return request;
}

std::vector<Json> readLines(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<Json> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(Json::parse(line));
  return lines;
}

}  // namespace

TEST_CASE("Replay writes a header with the overrides, one line per frame and a summary", "[fw][replay]") {
  const auto dir = smallRecording("basic");
  fw::ReplayRequest request = requestFor(dir);
  request.pipelines = {"sfm-not-a-pipeline"};
  request.mount = std::array<double, 6>{0.3, 0.0, 0.45, 0.0, 5.0, 0.0};
  request.tag_size_m = 0.1651;
  auto summary = fw::runReplay(request, nullptr);
  REQUIRE(summary.has_value());
  CHECK(summary->frames == 4);
  REQUIRE(summary->missing.size() == 1);
  CHECK(summary->missing[0] == "sfm-not-a-pipeline");

  const auto lines = readLines(dir / "results.jsonl");
  REQUIRE(lines.size() == 6);
  const Json& header = lines.front();
  CHECK(header["type"] == "header");
  CHECK_FALSE(header.contains("frame"));
  CHECK(header["schema"] == "fovea-results");
  CHECK(header["version"] == 1);
  CHECK(header["overrides"]["mount"][4] == 5.0);
  CHECK(header["overrides"]["tag_size_m"] == 0.1651);
  CHECK(header["overrides"]["calibration"].is_null());
  CHECK(header["pipelines_missing"][0] == "sfm-not-a-pipeline");
  CHECK(header["camera"]["width"] == 160);
  for (int i = 1; i <= 4; ++i) {
    const Json& line = lines[static_cast<std::size_t>(i)];
    CHECK(line["type"] == "frame");
    CHECK(line["frame"] == i - 1);
    CHECK(line["source"] == "frames/00000" + std::to_string(i - 1) + ".png");
    CHECK(line["camera"] == "front");
    CHECK(line["capture_us"].is_number_integer());
    CHECK(line["latency_us"].is_number_integer());
  }
  CHECK(lines.back()["type"] == "summary");
  CHECK(lines.back()["frames"] == 4);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Replay runs every pipeline of this build and stores results under their keys", "[fw][replay]") {
  const auto dir = smallRecording("pipelines");
  fw::ReplayRequest request = requestFor(dir);
  for (auto name : fw::pipelineNames()) request.pipelines.emplace_back(name);
  auto summary = fw::runReplay(request, nullptr);
  REQUIRE(summary.has_value());
  const auto lines = readLines(dir / "results.jsonl");
  REQUIRE(lines.size() >= 3);
  for (const auto& name : summary->pipelines) {
    CAPTURE(name);
    CHECK(lines[1].contains(fw::resultKey(name)));
    CHECK(lines[1]["timing_us"].contains(fw::resultKey(name)));
  }
  CHECK(fw::resultKey("note") == "notes");
  std::filesystem::remove_all(dir);
}

TEST_CASE("Replay hands a recording's gyro heading to the pipelines unless told not to", "[fw][replay]") {
  const auto dir = smallRecording("yaw", /*robot_yaw=*/true);
  auto frames = hal::readFramesCsv((dir / "frames.csv").string());
  REQUIRE(frames.has_value());
  for (const auto& f : *frames) CHECK(f.robot_yaw_deg.has_value());
  fw::ReplayRequest request = requestFor(dir);
  request.pipelines = {"sfm"};
  for (const bool use : {true, false}) {
    CAPTURE(use);
    request.robot_yaw = use;
    REQUIRE(fw::runReplay(request, nullptr).has_value());
    const auto lines = readLines(dir / "results.jsonl");
    REQUIRE(lines.size() == 6);
    CHECK(lines[0]["pipelines"]["sfm"]["gyro"] == true);  // the pipeline's option: on unless sfm.gyro=false
    // The first frame has no turn (nothing before it); every later one has the gyro's, when replay gives it
    // (unchecked: four frames make no map, and only a map's poses can check it).
    CHECK(lines[1]["sfm"]["gyro_state"] == "none");
    for (int i = 2; i <= 4; ++i)
      CHECK(lines[static_cast<std::size_t>(i)]["sfm"]["gyro_state"] == (use ? "unchecked" : "none"));
  }
  std::filesystem::remove_all(dir);
}

// The tag pipeline's lone-tag prior end to end: a recording's robot_yaw_deg picks the flip of a lone tag
// (choice "gyro_yaw"); the same drive-by with the gyro off by 90 deg from the first frame (fovea sim's
// --robot-yaw-jump-deg 90 --robot-yaw-jump-frame 0: robot code that zeroed its gyro facing the wrong way) has
// the heading rejected on those frames, never used; without the column neither happens. 16 frames of the
// simulator's default 1280x720 camera at 5 fps: the drive-by's first frames see one tag.
TEST_CASE("Replay's gyro heading picks a lone tag's flip, and a heading off by 90 deg is rejected",
          "[fw][replay][tags]") {
  const auto names = fw::pipelineNames();
  if (std::find(names.begin(), names.end(), "tags") == names.end()) {
    WARN("SKIPPED: this build has no tags pipeline");
    return;
  }
  auto layout = hal::loadFieldLayout("builtin:2024-crescendo");
  REQUIRE(layout.has_value());
  struct Run {
    int lone = 0, by_gyro = 0, rejected = 0, constrained = 0;
    std::vector<double> xy_err_m;  // the lone-tag robot poses against the truth
  };
  auto render = [&](double gyro_off_deg) {
    const auto dir =
        std::filesystem::temp_directory_path() /
        ("fovea-fw-replay-lone-" + std::to_string(static_cast<int>(gyro_off_deg)) + "-" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    hal::sim::SimConfig config;
    config.layout = *layout;
    config.frames = 16;
    config.camera.fps = 5;
    config.seed = 1;
    config.robot_yaw = true;
    config.gyro.jump_deg = gyro_off_deg;
    config.gyro.jump_frame = 0;
    REQUIRE(hal::sim::simulateRecording(config, dir.string()).has_value());
    return dir;
  };
  auto run = [&](const std::filesystem::path& dir, bool use_yaw, bool constrained = false) {
    fw::ReplayRequest request = requestFor(dir);
    request.pipelines = {"tags"};
    request.robot_yaw = use_yaw;
    if (constrained) request.sets = {"tags.gyro_constrained=true"};
    REQUIRE(fw::runReplay(request, nullptr).has_value());
    auto truth = hal::readTruth((dir / "truth.json").string());
    REQUIRE(truth.has_value());
    Run r;
    for (const auto& line : readLines(dir / "results.jsonl")) {
      if (line["type"] != "frame" || line["tags"]["field_pose"].is_null()) continue;
      const auto& pose = line["tags"]["field_pose"];
      if (pose["choice"] == "multi_tag") continue;
      ++r.lone;
      r.by_gyro += pose["choice"] == "gyro_yaw" ? 1 : 0;
      r.constrained += pose["choice"] == "gyro_constrained" ? 1 : 0;
      r.rejected += pose["gyro_rejected"].get<bool>() ? 1 : 0;
      const auto& t = pose["T_field_robot"]["t"];
      const auto& truth_t = truth->frames[line["frame"].get<std::size_t>()].T_field_robot.t;
      r.xy_err_m.push_back(std::hypot(t[0].get<double>() - truth_t.x(), t[1].get<double>() - truth_t.y()));
    }
    return r;
  };
  const auto right_dir = render(0), off_dir = render(90);
  const Run right = run(right_dir, true), off = run(off_dir, true), none = run(right_dir, false);
  // tags.gyro_constrained (MegaTag2's solve): the right heading fixes the rotation on every lone-tag frame, and
  // the robot's x, y come out closer to the truth; the heading 90 deg off is rejected on all of them still.
  const Run constrained = run(right_dir, true, true), constrained_off = run(off_dir, true, true);
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
  };
  std::filesystem::remove_all(right_dir);
  std::filesystem::remove_all(off_dir);
  INFO("lone-tag frames / chosen by the gyro / gyro rejected: right "
       << right.lone << " / " << right.by_gyro << " / " << right.rejected << ", 90 deg off " << off.lone << " / "
       << off.by_gyro << " / " << off.rejected << ", no heading " << none.lone << " / " << none.by_gyro << " / "
       << none.rejected);
  REQUIRE(right.lone >= 3);
  CHECK(right.by_gyro == right.lone);
  CHECK(right.rejected == 0);
  CHECK(off.lone == right.lone);  // the same frames still get a pose, from the other priors
  CHECK(off.by_gyro == 0);
  CHECK(off.rejected == off.lone);
  CHECK(none.lone == right.lone);
  CHECK(none.by_gyro == 0);
  CHECK(none.rejected == 0);
  INFO("median xy error of the lone-tag poses: gyro picks the flip "
       << median(right.xy_err_m) << " m, gyro-constrained " << median(constrained.xy_err_m) << " m");
  CHECK(constrained.lone == right.lone);
  CHECK(constrained.constrained == constrained.lone);
  CHECK(median(constrained.xy_err_m) < 0.5 * median(right.xy_err_m));
  CHECK(constrained_off.constrained == 0);
  CHECK(constrained_off.rejected == constrained_off.lone);
}

TEST_CASE("Replay stops before the first frame when a pipeline refuses its setup", "[fw][replay]") {
  const auto dir = smallRecording("refused");
  fw::ReplayRequest request = requestFor(dir);
  request.pipelines = {"tags", "sfm"};
  request.sets = {"sfm.gyro_max_age_ms=-1"};
  auto r = fw::runReplay(request, nullptr);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code == Errc::kInvalidConfig);
  CHECK(std::string(r.error().contextView()).find("sfm.gyro_max_age_ms=-1") != std::string::npos);
  CHECK_FALSE(std::filesystem::exists(dir / "results.jsonl"));
  std::filesystem::remove_all(dir);
}

TEST_CASE("Replay with faults writes skip lines and counts them", "[fw][replay]") {
  const auto dir = smallRecording("faults");
  fw::ReplayRequest request = requestFor(dir);
  request.pipelines = {"none-here"};
  request.faults = {"corrupt:2", "disconnect:1:20"};
  auto summary = fw::runReplay(request, nullptr);
  REQUIRE(summary.has_value());
  CHECK(summary->frames == 2);
  CHECK(summary->skipped == 2);
  CHECK(summary->disconnects == 1);
  CHECK(summary->reconnects == 1);
  const auto lines = readLines(dir / "results.jsonl");
  int skips = 0;
  for (const auto& l : lines) skips += l["type"] == "skip" ? 1 : 0;
  CHECK(skips == 2);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Replay refuses bad input with a message", "[fw][replay]") {
  fw::ReplayRequest request;
  request.source = "/nonexistent/recording";
  auto r = fw::runReplay(request, nullptr);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code == Errc::kNotFound);

  const auto dir = smallRecording("bad");
  request.source = dir.string();
  request.pipelines = {"note"};
  request.sets = {"note.hsv_low"};
  r = fw::runReplay(request, nullptr);
  REQUIRE_FALSE(r.has_value());
  CHECK(std::string(r.error().message).find("pipeline.key=value") != std::string::npos);
  request.sets = {"tags.x=1"};
  r = fw::runReplay(request, nullptr);
  REQUIRE_FALSE(r.has_value());
  CHECK(std::string(r.error().message).find("not requested") != std::string::npos);
  request.sets.clear();
  request.faults = {"explode:3"};
  CHECK_FALSE(fw::runReplay(request, nullptr).has_value());
  request.faults.clear();
  request.layout = "/nonexistent/layout.json";
  CHECK_FALSE(fw::runReplay(request, nullptr).has_value());
  request.layout.clear();
  // A calibration for another image size.
  const auto calibration = dir / "other.json";
  std::ofstream(calibration) << R"({"width": 640, "height": 480, "fx": 500, "fy": 500, "cx": 320, "cy": 240,
                                   "model": "none", "distortion": []})";
  request.calibration_file = calibration.string();
  r = fw::runReplay(request, nullptr);
  REQUIRE_FALSE(r.has_value());
  CHECK(std::string(r.error().message).find("another image size") != std::string::npos);
  std::filesystem::remove_all(dir);
}
