// COLMAP text model, PLY and TUM files from a reconstruction (model_output.hpp).
#include "sfm/model_output.hpp"

#include <cmath>

#include "fovea/algo/sfm/reprojection.hpp"

namespace fovea::fw::sfm {

hal::SfmModel toModel(const ::fovea::sfm::Reconstruction& r, const ::fovea::sfm::MapperInput& in,
                      const FeatureColour& colour, const std::vector<std::string>& names) {
  hal::SfmModel model;
  hal::SfmCamera cam;
  cam.id = 1;
  cam.model = "PINHOLE";
  cam.width_px = in.width_px;
  cam.height_px = in.height_px;
  cam.params = {in.K.fx_px, in.K.fy_px, in.K.cx_px, in.K.cy_px};
  model.cameras.push_back(cam);
  // Point ids 1.. in track order; image ids 1.. in name order.
  std::vector<std::int64_t> point_id(static_cast<std::size_t>(r.trackCount()), -1);
  std::int64_t next_id = 1;
  for (int t = 0; t < r.trackCount(); ++t) {
    if (r.has_point[static_cast<std::size_t>(t)]) point_id[static_cast<std::size_t>(t)] = next_id++;
  }
  std::vector<int> image_id(static_cast<std::size_t>(r.imageCount()), 0);
  for (int i = 0; i < r.imageCount(); ++i) {
    if (!r.registered[static_cast<std::size_t>(i)]) continue;
    hal::SfmImage im;
    im.id = static_cast<std::uint32_t>(i + 1);
    image_id[static_cast<std::size_t>(i)] = i + 1;
    im.name = names[static_cast<std::size_t>(i)];
    im.T_camera_world = r.T_camera_world[static_cast<std::size_t>(i)];
    const auto& kps = in.keypoints_px[static_cast<std::size_t>(i)];
    im.points2d_px = kps;
    im.point3d_ids.assign(kps.size(), -1);
    for (std::size_t f = 0; f < kps.size(); ++f) {
      const int t = r.feature_track[static_cast<std::size_t>(r.node_offset[static_cast<std::size_t>(i)]) + f];
      if (t < 0 || !r.has_point[static_cast<std::size_t>(t)]) continue;
      // Only inlier observations point at the point (COLMAP's images.txt and points3D.txt agree).
      for (int e = r.track_begin[static_cast<std::size_t>(t)]; e < r.track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
        const auto& el = r.elements[static_cast<std::size_t>(e)];
        if (el.image == i && el.feature == static_cast<int>(f) && el.inlier) im.point3d_ids[f] = point_id[static_cast<std::size_t>(t)];
      }
    }
    model.images.push_back(std::move(im));
  }
  for (int t = 0; t < r.trackCount(); ++t) {
    if (!r.has_point[static_cast<std::size_t>(t)]) continue;
    hal::SfmPoint p;
    p.id = static_cast<std::uint64_t>(point_id[static_cast<std::size_t>(t)]);
    p.p_world = r.points[static_cast<std::size_t>(t)];
    double err = 0;
    std::array<double, 3> rgb{};
    for (int e = r.track_begin[static_cast<std::size_t>(t)]; e < r.track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
      const auto& el = r.elements[static_cast<std::size_t>(e)];
      if (!el.inlier) continue;
      p.track.push_back({static_cast<std::uint32_t>(image_id[static_cast<std::size_t>(el.image)]),
                         static_cast<std::uint32_t>(el.feature)});
      err += ::fovea::sfm::reprojectionResidual<double>(
                 in.K, r.T_camera_world[static_cast<std::size_t>(el.image)], p.p_world,
                 in.keypoints_px[static_cast<std::size_t>(el.image)][static_cast<std::size_t>(el.feature)])
                 .norm();
      const std::array<std::uint8_t, 3> c = colour(el.image, el.feature);
      for (int k = 0; k < 3; ++k) rgb[static_cast<std::size_t>(k)] += c[static_cast<std::size_t>(k)];
    }
    const double n = static_cast<double>(p.track.size());
    p.error_px = n > 0 ? err / n : 0;
    for (int k = 0; k < 3; ++k) p.rgb[static_cast<std::size_t>(k)] = static_cast<std::uint8_t>(std::lround(rgb[static_cast<std::size_t>(k)] / std::max(1.0, n)));
    model.points.push_back(std::move(p));
  }
  return model;
}

Status writeModel(const ::fovea::sfm::Reconstruction& r, const ::fovea::sfm::MapperInput& in,
                  const FeatureColour& colour, const std::vector<std::string>& names, const std::filesystem::path& dir) {
  const hal::SfmModel model = toModel(r, in, colour, names);
  if (auto w = hal::writeColmapText(model, dir); !w) return w;
  if (auto w = hal::writePly(dir / "points.ply", model); !w) return w;
  std::vector<hal::TumPose> tum;
  for (int i = 0; i < r.imageCount(); ++i) {
    if (!r.registered[static_cast<std::size_t>(i)]) continue;
    // The timestamp is the image's index in the input (photos and tracks have no capture clock here).
    tum.push_back({static_cast<double>(i), r.T_camera_world[static_cast<std::size_t>(i)].inverse()});
  }
  return hal::writeTum(dir / "trajectory.tum", tum);
}

}  // namespace fovea::fw::sfm
