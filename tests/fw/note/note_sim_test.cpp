// The note pipeline against the simulator's ground truth: the note-grid set (notes 0.5-5 m ahead at several
// bearings, no two touching in the image) seen by 1280x720 calibrated cameras at three note-camera mounts.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
#include <vector>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/fw/pipeline.hpp"
#include "fovea/hal/field_layout_io.hpp"
#include "fovea/hal/sim/renderer.hpp"
#include "fovea/hal/sim/robot_path.hpp"
#include "fovea/hal/sim/scene.hpp"
#include "fovea/hal/sim/simulate.hpp"

using namespace fovea;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Tally {
  int expected = 0, matched = 0, false_positives = 0;
  int frames = 0, frames_with_false_positive = 0;
  int frames_with_rejected = 0;   // frames where some orange-ish blob was turned down (distractors in view)
  std::vector<double> error_pct;  // method (b), of the truth distance
};

// Renders `frames` frames of the preset `preset` (its path and notes) through `T_robot_camera`, runs the note
// pipeline on each and matches its notes to the truth as `fovea score` does (nearest within max(0.25 m, 15 % of
// the distance)); a note is expected when it is wholly in view, unoccluded and within 4 m.
void runMount(const char* preset, bool distractors, const geo::Pose3d& T_robot_camera, int frames, Tally& tally) {
  auto layout = hal::loadFieldLayout("builtin:2024-crescendo");
  REQUIRE(layout.has_value());
  hal::sim::SceneOptions options;
  options.notes = hal::sim::presetNotes(preset);
  options.distractors = distractors;
  auto scene = hal::sim::buildCrescendoScene(*layout, options);
  REQUIRE(scene.has_value());
  const geo::CameraIntrinsics k = hal::sim::defaultSimCamera().intrinsics;
  REQUIRE(k.width_px == 1280);
  REQUIRE(k.height_px == 720);
  hal::sim::RenderOptions render;
  render.motion_blur = false;  // keeps the debug-build test short (the rendered sets of docs/NOTES.md have it)
  auto renderer = hal::sim::Renderer::create(k, std::make_shared<const hal::sim::Scene>(std::move(*scene)), render);
  REQUIRE(renderer.has_value());
  auto path = hal::sim::presetPath(preset, 1.0);
  REQUIRE(path.has_value());

  fw::PipelineSetup setup;
  setup.intrinsics = k;
  setup.T_robot_camera = T_robot_camera;
  setup.options = {{"max_notes", "32"}};  // up to 9 notes in view: report them all, not PhotonVision's 5
  auto pipeline = fw::makePipeline("note", setup);
  REQUIRE(pipeline.has_value());

  hal::sim::RenderBuffers buffers;
  std::vector<Bgr8> pixels(static_cast<std::size_t>(k.width_px) * k.height_px);
  for (int i = 0; i < frames; ++i) {
    const double t = (i + 0.5) / frames;
    const geo::Pose3d T_field_robot = path->sample(t);
    hal::sim::FrameRequest request;
    request.T_field_camera = request.T_field_camera_open = request.T_field_camera_close =
        T_field_robot * T_robot_camera;
    request.noise_seed = static_cast<std::uint64_t>(i) + 1;
    REQUIRE((*renderer)->render(request, buffers, MutableBgrView(pixels.data(), k.width_px, k.height_px)).has_value());
    const hal::FrameTruth truth = (*renderer)->truth(T_field_robot, T_robot_camera, *layout);

    hal::Frame frame;
    frame.planes.format = PixelFormat::kBgr8;
    frame.planes.width_px = k.width_px;
    frame.planes.height_px = k.height_px;
    frame.planes.plane_count = 1;
    frame.planes.planes[0] =
        GrayView(reinterpret_cast<const std::uint8_t*>(pixels.data()), 3 * k.width_px, k.height_px);
    REQUIRE((*pipeline)->process(frame).has_value());
    nlohmann::json result;
    (*pipeline)->resultJson(result);

    std::vector<bool> used(truth.notes.size(), false);
    ++tally.frames;
    int rejected = 0;
    for (const auto& [key, value] : result["rejected"].items()) rejected += key == "split" ? 0 : value.get<int>();
    if (rejected > 0) ++tally.frames_with_rejected;
    const int false_before = tally.false_positives;
    for (const auto& n : result["notes"]) {
      REQUIRE(n["x_m"].is_number());
      const double x = n["x_m"].get<double>(), y = n["y_m"].get<double>();
      std::size_t best = truth.notes.size();
      double best_d = 1e30;
      for (std::size_t j = 0; j < truth.notes.size(); ++j) {
        const double d = std::hypot(x - truth.notes[j].x_m, y - truth.notes[j].y_m);
        if (!used[j] && d <= std::max(0.25, 0.15 * truth.notes[j].distance_m) && d < best_d) {
          best = j;
          best_d = d;
        }
      }
      if (best == truth.notes.size()) {
        ++tally.false_positives;
        continue;
      }
      used[best] = true;
      const auto& tn = truth.notes[best];
      if (tn.in_image && tn.occluded_fraction == 0 && tn.distance_m <= 4.0) {
        ++tally.matched;
        REQUIRE(n["ray"].is_object());
        const double e = std::hypot(n["ray"]["x_m"].get<double>() - tn.x_m, n["ray"]["y_m"].get<double>() - tn.y_m);
        tally.error_pct.push_back(100 * e / tn.distance_m);
      }
    }
    if (tally.false_positives > false_before) ++tally.frames_with_false_positive;
    for (const auto& tn : truth.notes) {
      if (tn.in_image && tn.occluded_fraction == 0 && tn.distance_m <= 4.0) ++tally.expected;
    }
  }
}

}  // namespace

TEST_CASE("Simulated note grid: recall at least 99 percent within 4 m, median floor error at most 3 percent",
          "[fw][note][sim]") {
  // Three note-camera mounts (x, y, z, roll, pitch down, yaw): 0.5 m up 15 deg down, a low intake camera 0.3 m up
  // 8 deg down, a high one 0.75 m up 25 deg down. A few frames each of the +-8 deg sway (docs/NOTES.md has the
  // figures of the longer rendered sets).
  Tally tally;
  runMount("note-grid", false, geo::T_robot_cameraFromMount<double>(0.3, 0, 0.5, 0, 15 * kDeg, 0), 3, tally);
  runMount("note-grid", false, geo::T_robot_cameraFromMount<double>(0.3, 0, 0.3, 0, 8 * kDeg, 0), 3, tally);
  runMount("note-grid", false, geo::T_robot_cameraFromMount<double>(0.0, 0, 0.75, 0, 25 * kDeg, 0), 3, tally);
  REQUIRE(tally.expected >= 40);
  std::sort(tally.error_pct.begin(), tally.error_pct.end());
  const double median = tally.error_pct.empty() ? 100.0 : tally.error_pct[tally.error_pct.size() / 2];
  WARN("note grid, 3 mounts x 3 frames: expected " << tally.expected << ", matched " << tally.matched
                                                   << ", false positives " << tally.false_positives
                                                   << ", median error (b) " << median << " % of distance");
  INFO("expected " << tally.expected << ", matched " << tally.matched << ", false positives " << tally.false_positives
                   << ", median error " << median << " % of distance");
  CHECK(static_cast<double>(tally.matched) >= 0.99 * tally.expected);
  CHECK(median <= 3.0);
  CHECK(tally.false_positives == 0);
}

TEST_CASE("Simulated drive-by with distractors: no false positive", "[fw][note][sim]") {
  // Red and orange-red bumpers, red tape and skin-coloured blobs come into view along the drive-by; the seed's
  // colour range passes the orange-red bumper and the skin. 10 frames over the path from a camera 0.5 m up,
  // 15 deg down (docs/NOTES.md: 240 rendered frames, none with a false positive).
  Tally tally;
  runMount("drive-by", true, geo::T_robot_cameraFromMount<double>(0.3, 0, 0.5, 0, 15 * kDeg, 0), 10, tally);
  WARN("drive-by, 10 frames: " << tally.frames_with_false_positive << " with a false positive, "
                               << tally.frames_with_rejected << " with a blob turned down, notes found "
                               << tally.matched << " of " << tally.expected);
  CHECK(tally.frames_with_false_positive == 0);
  CHECK(tally.frames_with_rejected >= 5);  // the distractors were in view and looked at
  CHECK(tally.matched >= tally.expected - 1);
}
