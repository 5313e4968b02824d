// Tests that `fovea sim` spreads a loop preset's frames over the loop: N orbit frames are N distinct views one
// N-th of a turn apart, and the last is not the first again (before session 20 it was: a zero-baseline pair in
// the SfM benchmark's orbit).
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <string>
#include <vector>

#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/sfm_io.hpp"
#include "fovea/hal/sim/robot_path.hpp"
#include "fovea/hal/sim/simulate.hpp"

using namespace fovea;

namespace {

// An 8-frame orbit at 2 fps on a 32x24 camera, no noise, PNG, one thread: quick, and a loop that crosses +-180 deg.
hal::sim::SimConfig tinyOrbit(const geo::FieldLayout& layout) {
  hal::sim::SimConfig config;
  config.layout = layout;
  config.path_name = "orbit";
  config.frames = 8;
  config.camera.fps = 2;
  config.camera.intrinsics = geo::intrinsicsFromHfov(32, 24, 70 * std::numbers::pi / 180);
  config.render.noise = false;
  config.format = hal::RecordingWriter::ImageFormat::kPng;
  config.threads = 1;
  return config;
}

}  // namespace

TEST_CASE("fovea sim spreads an orbit's frames over the loop without repeating the first", "[hal][sim]") {
  const auto dir = std::filesystem::temp_directory_path() / ("fovea-hal-sim-loop-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  auto layout = hal::loadFieldLayout("builtin:2024-crescendo");
  REQUIRE(layout.has_value());
  const hal::sim::SimConfig config = tinyOrbit(*layout);
  auto summary = hal::sim::simulateRecording(config, dir.string());
  REQUIRE(summary.has_value());
  REQUIRE(summary->frames == 8);
  auto poses = hal::readTum(dir / "trajectory.tum");
  REQUIRE(poses.has_value());
  REQUIRE(poses->size() == 8);
  // Every step, the last one back to the first included, turns the camera by 45 degrees and moves it by the
  // same chord.
  const double step_rad = 2 * std::numbers::pi / 8;
  const auto& first = (*poses)[0].T_world_camera;
  const double chord_m = ((*poses)[1].T_world_camera.t - first.t).norm();
  CHECK(chord_m > 0.5);
  for (std::size_t i = 0; i < 8; ++i) {
    const auto& a = (*poses)[i].T_world_camera;
    const auto& b = (*poses)[(i + 1) % 8].T_world_camera;
    CHECK(std::abs(geo::rotationAngleRad<double>(a.R.transpose() * b.R) - step_rad) < 1e-6);
    CHECK(std::abs((b.t - a.t).norm() - chord_m) < 1e-6);
  }
  // The presets that are loops say so; the drive-by is not one.
  CHECK(hal::sim::presetPath("orbit", 10)->loop);
  CHECK(hal::sim::presetPath("spin", 10)->loop);
  CHECK_FALSE(hal::sim::presetPath("drive-by", 10)->loop);
  std::filesystem::remove_all(dir);
}

// The simulated gyro (SimGyro): a perfect one reports the true heading; each fault changes it as its formula
// says, checked frame by frame against truth.json's robot poses on an orbit that turns 45 deg a frame and so
// crosses +-180 deg.
TEST_CASE("fovea sim's gyro reports the true heading, or the heading with the faults asked for", "[hal][sim]") {
  const auto dir = std::filesystem::temp_directory_path() / ("fovea-hal-sim-gyro-" + std::to_string(::getpid()));
  auto layout = hal::loadFieldLayout("builtin:2024-crescendo");
  REQUIRE(layout.has_value());
  auto render = [&](const hal::sim::SimGyro& gyro) {
    std::filesystem::remove_all(dir);
    hal::sim::SimConfig config = tinyOrbit(*layout);
    config.robot_yaw = true;
    config.gyro = gyro;
    REQUIRE(hal::sim::simulateRecording(config, dir.string()).has_value());
    auto rows = hal::readFramesCsv((dir / "frames.csv").string());
    REQUIRE(rows.has_value());
    std::vector<double> yaw_deg;
    for (const auto& r : *rows) {
      REQUIRE(r.robot_yaw_deg.has_value());
      yaw_deg.push_back(*r.robot_yaw_deg);
    }
    return yaw_deg;
  };
  // The true headings, and the turn since frame 0 unwrapped from them: the orbit turns one way, 45 deg a frame.
  const std::vector<double> truth = render({});
  REQUIRE(truth.size() == 8);
  std::vector<double> turn(8, 0.0);
  for (std::size_t i = 1; i < 8; ++i) {
    turn[i] = turn[i - 1] + std::remainder(truth[i] - truth[i - 1], 360.0);
    CHECK(std::abs(std::abs(turn[i] - turn[i - 1]) - 45.0) < 1e-6);
    CHECK(std::abs(truth[i]) <= 180.0);  // the true heading in (-180, 180], as the robot pose gives it
  }
  auto same_angle = [](double a_deg, double b_deg) { return std::abs(std::remainder(a_deg - b_deg, 360.0)) < 1e-6; };

  hal::sim::SimGyro flipped;
  flipped.scale = -1;
  const auto f = render(flipped);
  hal::sim::SimGyro drift;
  drift.drift_deg_per_s = 3;  // 1.5 deg a frame at 2 fps
  const auto d = render(drift);
  hal::sim::SimGyro jump;
  jump.jump_deg = 90;
  jump.jump_frame = 5;
  const auto j = render(jump);
  hal::sim::SimGyro lag;
  lag.lag_s = 0.5;  // one frame
  const auto l = render(lag);
  for (std::size_t i = 0; i < 8; ++i) {
    CAPTURE(i);
    CHECK(same_angle(f[i], truth[0] - turn[i]));
    CHECK(same_angle(d[i], truth[i] + 1.5 * static_cast<double>(i)));
    CHECK(same_angle(j[i], truth[i] + (i >= 5 ? 90.0 : 0.0)));
    if (i > 0) CHECK(same_angle(l[i], truth[i - 1]));  // (frame 0's is from before the path's start)
  }
  // Noise: the same seed, the same numbers; about the size asked for.
  hal::sim::SimGyro noisy;
  noisy.noise_deg = 2;
  const auto n1 = render(noisy), n2 = render(noisy);
  CHECK(n1 == n2);
  double sum_sq = 0;
  for (std::size_t i = 0; i < 8; ++i) sum_sq += std::pow(std::remainder(n1[i] - truth[i], 360.0), 2);
  const double rms = std::sqrt(sum_sq / 8);
  CHECK(rms > 0.5);
  CHECK(rms < 5);
  std::filesystem::remove_all(dir);
}

TEST_CASE("fovea sim refuses gyro faults out of range, naming them", "[hal][sim]") {
  struct Bad {
    hal::sim::SimGyro gyro;
    const char* says;
  };
  hal::sim::SimGyro g;
  std::vector<Bad> cases;
  g = {};
  g.scale = std::nan("");
  cases.push_back({g, "scale"});
  g = {};
  g.lag_s = 2;
  cases.push_back({g, "lag"});
  g = {};
  g.noise_deg = -1;
  cases.push_back({g, "noise"});
  g = {};
  g.drift_deg_per_s = 1e6;
  cases.push_back({g, "drift"});
  g = {};
  g.jump_deg = INFINITY;
  cases.push_back({g, "jump must"});
  g = {};
  g.jump_frame = 8;
  cases.push_back({g, "jump frame"});
  for (const auto& c : cases) {
    CAPTURE(c.says);
    const Status s = hal::sim::validateSimGyro(c.gyro, 8);
    REQUIRE_FALSE(s);
    CHECK(std::string(s.error().message).find(c.says) != std::string::npos);
  }
  CHECK(hal::sim::validateSimGyro({}, 8));
}
