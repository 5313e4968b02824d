// The daemon with the registry's real "sfm" pipeline on a fake camera drawing the synthetic scene, its frames
// stamped as a live camera's (source_index -1 on every one): the streaming map's poses cross the camera
// thread's byte snapshot into results.jsonl, and are scored there against the scene's truth.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "algo/sfm/stream_scene.hpp"
#include "daemon_fixtures.hpp"
#include "fake_camera.hpp"
#include "fovea/algo/sfm/evaluation.hpp"
#include "fovea/fw/daemon/daemon.hpp"
#include "fovea/hal/recording.hpp"

namespace fs = std::filesystem;

TEST_CASE("The daemon runs the sfm pipeline on a live camera and logs its map poses, true to the scene",
          "[fw][daemon][sfm]") {
  const fovea::test::StreamScene scene;
  fovea::fw::Board board = fovea::test::smallBoard("sfm-test", {"front"});
  fovea::fw::BoardCamera& cam = board.cameras.front();
  cam.width_px = scene.width_px;
  cam.height_px = scene.height_px;
  cam.hfov_deg = scene.hfov_deg;  // the daemon's intrinsics from it are the scene's
  cam.pipelines = {"sfm"};
  cam.options = {{"sfm", "max_features", "200"}, {"sfm", "grid_cols", "16"}, {"sfm", "grid_rows", "12"}};

  const fs::path logs = fs::temp_directory_path() / ("fovea-daemon-sfm-" + std::to_string(getpid()));
  fs::remove_all(logs);
  fovea::fw::RunOptions options;
  options.frames = 60;
  options.log_dir = logs.string();
  options.quiet = true;
  options.stuck_periods = 1e6;  // a debug build's frame takes longer than the board's 100 fps period
  auto cameras = [&](const fovea::fw::BoardCamera& c, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<fovea::test::FakeCamera>(c.width_px, c.height_px);
    camera->fill = [&scene](std::uint64_t sequence, std::vector<std::uint8_t>& pixels) {
      scene.render(static_cast<int>(sequence), pixels);
    };
    return camera;
  };
  auto daemon = fovea::fw::Daemon::create(board, options, cameras);  // the build's pipeline registry
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->start().has_value());
  CHECK((*daemon)->run(nullptr, {}) == 0);
  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 1);
  CHECK(health[0].frames == 60);
  CHECK(health[0].pipeline_errors == 0);

  // Every logged frame's sfm result; the tracked ones scored against the truth after one Sim(3).
  std::ifstream in(logs / "results.jsonl");
  std::vector<fovea::geo::Pose3d> est, truth;
  int lines = 0, keyframes = 0, initialising = 0, last_landmarks = 0;
  for (std::string text; std::getline(in, text);) {
    const nlohmann::json line = nlohmann::json::parse(text, nullptr, false);
    REQUIRE_FALSE(line.is_discarded());
    if (line.value("type", "") != "frame") continue;
    ++lines;
    REQUIRE(line.contains("sfm"));
    const nlohmann::json& r = line["sfm"];
    REQUIRE(r.contains("state"));
    INFO("frame " << line["sequence"] << ": " << r.dump());
    CHECK(r["map_id"] == 0);
    CHECK(r["scale"] == "arbitrary");  // no tags here: no field frame
    keyframes += r["keyframe"].get<bool>() ? 1 : 0;
    if (r["state"] == "initialising") ++initialising;
    if (r["state"] != "tracking") continue;
    auto pose = fovea::hal::poseFromJson(fovea::hal::json::Where("results.jsonl", r["T_map_camera"]));
    REQUIRE(pose.has_value());
    est.push_back(*pose);
    truth.push_back(scene.T_world_camera(line["sequence"].get<int>()));
    last_landmarks = r["landmarks"].get<int>();
  }
  CHECK(lines + health[0].queue_drops == 60);
  CHECK(initialising >= 2);
  CHECK(est.size() > 40);
  CHECK(keyframes >= 4);
  CHECK(last_landmarks > 100);
  const std::size_t n = est.size();
  std::vector<Eigen::Vector3d> se(n), st(n);
  std::vector<std::uint8_t> registered(n, 1), correct(n, 0);
  auto score = fovea::sfm::scoreTrajectory(est, truth, registered, fovea::sfm::RegistrationRule{}, se, st, correct);
  REQUIRE(score.has_value());
  INFO("ATE " << score->ate_rmse_m * 1000 << " mm (" << score->ate_fraction * 100 << " % of the radius), rotation mean "
              << score->rotation_mean_rad * 180 / 3.14159265358979323846 << " deg, " << score->correct << " of " << n
              << " correct");
  // The camera travels 4 cm a frame: a pose from a wrong or reordered frame would be decimetres off.
  CHECK(score->correct == static_cast<int>(n));
  CHECK(score->ate_fraction < 0.01);
  fs::remove_all(logs);
}
