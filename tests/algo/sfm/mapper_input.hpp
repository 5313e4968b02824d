// A mapper input from a synthetic bundle-adjustment problem, for the mapper's tests and its benchmark.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "ba_problem.hpp"
#include "fovea/algo/sfm/incremental_mapper.hpp"

namespace fovea::test {

// Features of image c are its observations in order; a match joins the features of one point in two images.
// `wrong_fraction` of the matches of each pair are replaced by random feature pairs.
inline fovea::sfm::MapperInput inputFrom(const BaProblem& pb, double wrong_fraction = 0, std::uint32_t seed = 1) {
  fovea::sfm::MapperInput in;
  in.K = pb.K;
  in.width_px = pb.width_px;
  in.height_px = pb.height_px;
  const int n = static_cast<int>(pb.T_camera_world.size());
  in.keypoints_px.resize(static_cast<std::size_t>(n));
  std::vector<std::vector<int>> feature_of(static_cast<std::size_t>(n), std::vector<int>(pb.points.size(), -1));
  for (const auto& o : pb.observations) {
    feature_of[static_cast<std::size_t>(o.camera)][static_cast<std::size_t>(o.point)] =
        static_cast<int>(in.keypoints_px[static_cast<std::size_t>(o.camera)].size());
    in.keypoints_px[static_cast<std::size_t>(o.camera)].push_back(o.px);
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      fovea::sfm::ImagePair pair{i, j, {}};
      for (std::size_t p = 0; p < pb.points.size(); ++p) {
        const int a = feature_of[static_cast<std::size_t>(i)][p], b = feature_of[static_cast<std::size_t>(j)][p];
        if (a < 0 || b < 0) continue;
        if (unit(rng) < wrong_fraction) {
          const auto na = static_cast<int>(in.keypoints_px[static_cast<std::size_t>(i)].size());
          const auto nb = static_cast<int>(in.keypoints_px[static_cast<std::size_t>(j)].size());
          const int ra = static_cast<int>(unit(rng) * na) % na;
          const int rb = static_cast<int>(unit(rng) * nb) % nb;
          pair.matches.push_back({ra, rb});
        } else {
          pair.matches.push_back({a, b});
        }
      }
      in.pairs.push_back(std::move(pair));
    }
  }
  return in;
}

}  // namespace fovea::test
