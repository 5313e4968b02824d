// Files of structure from motion: the COLMAP text model (cameras.txt, images.txt, points3D.txt), TUM
// trajectories, PLY point clouds with colours, and the ground truth of the Middlebury and Strecha sets.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::hal {

/// A COLMAP camera: model name and parameters as COLMAP orders them (PINHOLE: fx fy cx cy; SIMPLE_PINHOLE:
/// f cx cy; SIMPLE_RADIAL: f cx cy k; OPENCV: fx fy cx cy k1 k2 p1 p2; ...).
struct SfmCamera {
  std::uint32_t id = 1;
  std::string model = "PINHOLE";
  int width_px = 0, height_px = 0;
  std::vector<double> params;
};

/// A registered image: its pose T_camera_world (world -> camera, COLMAP's convention), and its keypoints with
/// the 3D point each one observes (-1: none).
struct SfmImage {
  std::uint32_t id = 1;
  std::uint32_t camera_id = 1;
  std::string name;  ///< as in the input folder (relative path)
  geo::Pose3d T_camera_world;
  std::vector<Eigen::Vector2d> points2d_px;
  std::vector<std::int64_t> point3d_ids;
};

struct SfmTrackElement {
  std::uint32_t image_id = 0;
  std::uint32_t point2d_index = 0;
};

struct SfmPoint {
  std::uint64_t id = 1;
  Eigen::Vector3d p_world = Eigen::Vector3d::Zero();
  std::array<std::uint8_t, 3> rgb{128, 128, 128};
  double error_px = 0;  ///< mean reprojection error over the track (COLMAP's ERROR column)
  std::vector<SfmTrackElement> track;
};

/// A sparse reconstruction as COLMAP's text model holds it, in fovea's pixel coordinates: the top-left pixel's
/// centre is (0, 0), as in OpenCV, for the keypoints and the principal point. COLMAP's files put it at
/// (0.5, 0.5); writeColmapText and readColmapText move both by half a pixel. Host-side data (the offline tools
/// and scoring); the coprocessor's map lives in fixed pools and is converted to this only when written.
struct SfmModel {
  std::vector<SfmCamera> cameras;
  std::vector<SfmImage> images;
  std::vector<SfmPoint> points;
};

/// Writes DIR/cameras.txt, DIR/images.txt and DIR/points3D.txt (creating DIR), in COLMAP's pixel coordinates
/// (+0.5 on the principal point and the keypoints). kIo naming the file on failure; kInvalidArgument, before
/// any file is written, for a camera that is not a COLMAP 3.8 model with that model's parameter count.
[[nodiscard]] Status writeColmapText(const SfmModel& model, const std::filesystem::path& dir);
/// Reads the three files from DIR into fovea's pixel coordinates (-0.5 on the principal point of the COLMAP
/// models and on the keypoints; a model COLMAP 3.8 does not have keeps its parameters). kNotFound for a missing
/// file; kBadInput naming the file and line for a malformed one (wrong field count, a COLMAP model with another
/// parameter count, non-number, unknown camera of an image, NaN).
[[nodiscard]] Expected<SfmModel> readColmapText(const std::filesystem::path& dir);

/// One pose of a TUM trajectory: "timestamp tx ty tz qx qy qz qw", the camera's pose in the world
/// (T_world_camera: camera -> world, the TUM RGB-D benchmark's convention).
struct TumPose {
  double timestamp_s = 0;
  geo::Pose3d T_world_camera;
};
[[nodiscard]] Status writeTum(const std::filesystem::path& path, const std::vector<TumPose>& poses);
/// Reads a TUM file ('#' comments and blank lines skipped); kBadInput naming the line for malformed rows.
[[nodiscard]] Expected<std::vector<TumPose>> readTum(const std::filesystem::path& path);

/// 2D feature tracks over a sequence of frames, as OpenCV's SfM module writes them (its samples'
/// `desktop_tracks.txt`): one line per track, `x y` per frame in pixels, `-1 -1` where the track is not seen.
struct FeatureTracks {
  int frames = 0;        ///< the longest line's
  int short_tracks = 0;  ///< lines with fewer frames: unseen after their end
  /// [track][frame]: the observation, or NaN where the track is not seen
  std::vector<std::vector<Eigen::Vector2d>> px;
  [[nodiscard]] bool seen(std::size_t track, std::size_t frame) const { return !std::isnan(px[track][frame].x()); }
};
/// Reads a tracks file. kBadInput naming the line for an odd count of numbers, an empty line of numbers, a
/// non-number, a half-missing observation (one of x, y is -1), or no track at all. A line shorter than the
/// longest is unseen in the frames after its end (OpenCV's reader of the format does the same), counted in
/// short_tracks.
[[nodiscard]] Expected<FeatureTracks> readFeatureTracks(const std::filesystem::path& path);

/// Writes the model's points as an ASCII PLY (x y z as double, red green blue as uchar).
[[nodiscard]] Status writePly(const std::filesystem::path& path, const SfmModel& model);

/// A ground-truth camera: image name, pinhole intrinsics (pixels) and pose T_camera_world.
struct TruthCamera {
  std::string name;
  double fx_px = 0, fy_px = 0, cx_px = 0, cy_px = 0;
  int width_px = 0, height_px = 0;  ///< 0 when the source does not state them
  geo::Pose3d T_camera_world;
};

/// Middlebury multi-view `*_par.txt` (Seitz et al. 2006): a count, then per image
/// "name k11..k33 r11..r33 t1 t2 t3" with P = K [R | t] (world -> camera). kBadInput naming the line for a
/// malformed row, a count that disagrees with the rows, or a rotation that is not orthonormal (1e-4).
[[nodiscard]] Expected<std::vector<TruthCamera>> loadMiddleburyTruth(const std::filesystem::path& par_file);

/// Strecha et al. (2008) `*.camera` files in a folder (the name is the file name without ".camera", e.g.
/// "0000.jpg"): 3 rows K, a distortion row, 3 rows R (camera -> world), the centre C, "width height"; the
/// projection is K R^T (X - C). Sorted by name. kNotFound for an empty folder; kBadInput naming the file.
[[nodiscard]] Expected<std::vector<TruthCamera>> loadStrechaTruth(const std::filesystem::path& camera_dir);

}  // namespace fovea::hal
