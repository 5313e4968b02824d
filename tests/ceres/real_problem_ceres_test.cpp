// fovea's bundle adjuster against Ceres on a real problem: a COLMAP text model written by `fovea sfm` or
// `fovea replay --sfm-out` (real feature measurements, not a synthetic ring). Hidden ([.]): it needs a model,
// named by FOVEA_CERES_MODEL=DIR, and skips with a warning without one. Both solvers start from the model's
// poses and points (a global bundle adjustment of what the local ones left), first two images fixed, Huber 1 px.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <map>
#include <string>

#include "ceres_reference.hpp"
#include "fovea/hal/sfm_io.hpp"

namespace {

using fovea::sfm::BundleAdjuster;
using fovea::sfm::LossKind;

// The model (one PINHOLE camera) as a bundle-adjustment problem: its poses and points are also the start.
bool toProblem(const fovea::hal::SfmModel& model, fovea::test::BaProblem& pb) {
  if (model.cameras.size() != 1 || model.cameras[0].model != "PINHOLE" || model.cameras[0].params.size() != 4) {
    return false;
  }
  const auto& k = model.cameras[0].params;
  pb.K = {k[0], k[1], k[2], k[3]};
  std::map<std::uint64_t, int> point_index;
  for (const auto& p : model.points) {
    point_index[p.id] = static_cast<int>(pb.points.size());
    pb.points.push_back(p.p_world);
  }
  for (const auto& image : model.images) {
    const int c = static_cast<int>(pb.T_camera_world.size());
    pb.T_camera_world.push_back(image.T_camera_world);
    for (std::size_t i = 0; i < image.points2d_px.size(); ++i) {
      const std::int64_t id = image.point3d_ids[i];
      if (id < 0 || point_index.count(static_cast<std::uint64_t>(id)) == 0) continue;
      pb.observations.push_back({c, point_index[static_cast<std::uint64_t>(id)], image.points2d_px[i]});
    }
  }
  return pb.T_camera_world.size() >= 3 && !pb.observations.empty();
}

}  // namespace

TEST_CASE("bundle adjuster matches Ceres on a real model", "[.][ceres-real]") {
  const char* dir = std::getenv("FOVEA_CERES_MODEL");
  if (dir == nullptr) {
    WARN("SKIPPED: set FOVEA_CERES_MODEL to a COLMAP text model (fovea sfm --out or fovea replay --sfm-out)");
    return;
  }
  const auto model = fovea::hal::readColmapText(dir);
  REQUIRE(model.has_value());
  fovea::test::BaProblem pb;
  REQUIRE(toProblem(*model, pb));
  const fovea::test::BaStart start{pb.T_camera_world, pb.points};
  const int nc = static_cast<int>(pb.T_camera_world.size());
  auto ba = BundleAdjuster<double>::create({.max_cameras = nc,
                                            .max_points = static_cast<int>(pb.points.size()),
                                            .max_observations = static_cast<int>(pb.observations.size())});
  REQUIRE(ba);
  REQUIRE(fovea::test::load(*ba, pb, start, 2));
  const auto ours = ba->solve(fovea::test::matchingOptions(LossKind::kHuber, 1.0, 200, 1e-12));
  REQUIRE(ours);
  const fovea::test::CeresResult ref = fovea::test::solveWithCeres(pb, start, 2, LossKind::kHuber, 1.0, 200, 1e-12);
  REQUIRE(ref.usable);
  const double rel = std::abs(ours->final_cost - ref.final_cost) / ref.final_cost;
  WARN(dir << ": " << nc << " cameras, " << pb.points.size() << " points, " << pb.observations.size()
           << " observations; initial cost fovea " << ours->initial_cost << " ceres " << ref.initial_cost
           << "; final fovea " << ours->final_cost << " (" << ours->iterations << " iterations, "
           << fovea::sfm::baTerminationName(ours->termination) << ") ceres " << ref.final_cost << " ("
           << ref.iterations << " iterations); relative difference " << rel);
  CHECK(std::abs(ours->initial_cost - ref.initial_cost) <= 1e-9 * ref.initial_cost);
  CHECK(rel < 1e-6);
}
