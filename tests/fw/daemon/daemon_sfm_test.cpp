// The daemon with the registry's real "sfm" pipeline on a live-style camera (source_index -1 on every frame):
// the streaming map's poses cross the camera thread's byte snapshot into results.jsonl, and are scored there
// against the scene's truth.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "algo/sfm/stream_scene.hpp"
#include "daemon_fixtures.hpp"
#include "fovea/algo/sfm/evaluation.hpp"
#include "fovea/fw/daemon/daemon.hpp"
#include "fovea/hal/camera.hpp"
#include "fovea/hal/clock.hpp"

namespace fs = std::filesystem;

namespace {

// Renders the synthetic wall-and-floor sequence, one frame per acquire(), stamped as a live camera stamps them.
class SceneCamera final : public fovea::hal::Camera {
 public:
  explicit SceneCamera(const fovea::test::StreamScene& scene) : scene_(scene) {}
  [[nodiscard]] std::string_view name() const override { return "scene"; }
  [[nodiscard]] fovea::Status open() override { return {}; }
  [[nodiscard]] fovea::Status start() override { return {}; }
  [[nodiscard]] fovea::Expected<fovea::hal::FrameLease> acquire(int /*timeout_ms*/) override {
    scene_.render(static_cast<int>(sequence_), pixels_);
    fovea::hal::Frame frame;
    frame.planes = fovea::grayPlanes(fovea::GrayView(pixels_.data(), scene_.width_px, scene_.height_px));
    frame.info.sequence = sequence_++;
    frame.info.capture_us = fovea::hal::monotonicUs();
    ++stats_.frames;
    return fovea::hal::FrameLease(this, 0, frame);
  }
  void stop() override {}
  void close() override {}
  [[nodiscard]] fovea::hal::CameraStats stats() const override { return stats_; }

 protected:
  void releaseSlot(int /*slot*/) override {}

 private:
  fovea::test::StreamScene scene_;
  std::vector<std::uint8_t> pixels_;
  std::uint64_t sequence_ = 0;
  fovea::hal::CameraStats stats_{};
};

}  // namespace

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
  auto cameras = [&](const fovea::fw::BoardCamera&, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> { return std::make_unique<SceneCamera>(scene); };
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
    const auto& t = r["T_map_camera"]["t"];
    const auto& q = r["T_map_camera"]["q"];
    est.push_back(fovea::geo::Pose3d::fromQuaternion(q[0], q[1], q[2], q[3],
                                                     Eigen::Vector3d(t[0].get<double>(), t[1].get<double>(), t[2].get<double>())));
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
