// Tests that `fovea sim` spreads a loop preset's frames over the loop: N orbit frames are N distinct views one
// N-th of a turn apart, and the last is not the first again (before session 20 it was: a zero-baseline pair in
// the SfM benchmark's orbit).
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <string>

#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/sfm_io.hpp"
#include "fovea/hal/sim/robot_path.hpp"
#include "fovea/hal/sim/simulate.hpp"

using namespace fovea;

TEST_CASE("fovea sim spreads an orbit's frames over the loop without repeating the first", "[hal][sim]") {
  const auto dir = std::filesystem::temp_directory_path() / ("fovea-hal-sim-loop-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  hal::sim::SimConfig config;
  auto layout = hal::loadFieldLayout("builtin:2024-crescendo");
  REQUIRE(layout.has_value());
  config.layout = *layout;
  config.path_name = "orbit";
  config.frames = 8;
  config.camera.fps = 2;
  config.camera.intrinsics = geo::intrinsicsFromHfov(32, 24, 70 * std::numbers::pi / 180);
  config.render.noise = false;
  config.format = hal::RecordingWriter::ImageFormat::kPng;
  config.threads = 1;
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
