// `fovea sfm`: offline incremental SfM over a folder of photos, and the files it writes (COLMAP text model,
// PLY, TUM), plus the scorer of a COLMAP text model against ground truth (`fovea sfm-score`).
#pragma once

#include <cstdio>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/sfm/evaluation.hpp"
#include "fovea/algo/sfm/features.hpp"
#include "fovea/algo/sfm/incremental_mapper.hpp"
#include "fovea/hal/sfm_io.hpp"

namespace fovea::fw::sfm {

enum class PairSelection : std::uint8_t {
  kAuto,        ///< exhaustive up to exhaustive_max_images, else sequential
  kExhaustive,  ///< every pair
  kSequential,  ///< each image with the next `overlap` in name order, wrapping around (rings, orbits)
};

struct OfflineSfmOptions {
  std::filesystem::path images;  ///< folder of photos (png, jpg, jpeg, bmp, tif, tiff, ppm, pgm; not recursive)
  std::filesystem::path out;     ///< output folder (created)
  std::string calibration;       ///< intrinsics file (fovea / PhotonVision JSON, OpenCV YAML/XML)
  std::optional<double> focal_px;  ///< or a focal length at the image size, principal point at the centre
  bool exif = false;             ///< or the first photo's EXIF focal length
  std::optional<double> sensor_width_mm;  ///< for --exif when the photo has only the lens focal length
  int max_image_size = 0;        ///< > 0: downscale so the longer side is at most this (intrinsics scaled)
  PairSelection pairs = PairSelection::kAuto;
  int exhaustive_max_images = 40;
  int overlap = 8;
  double ratio = 0.8;            ///< Lowe's ratio test
  /// > 0: pairs are first matched on this many features per image, and only the promising ones in full; 0: all in
  /// full; -1 (auto): kAutoShortlistFeatures from shortlist_auto_min_images images up, else all in full. Full
  /// matching grows with the square of the images: 190 pairs at 20 (the orbit: 0.33 s, and the shortlist there
  /// cost accuracy, ATE 7.0 -> 8.8 mm), 780 at 40 (the drive-by: 7.1 -> 5.0 s end to end with it, 40/40, ATE
  /// 1.25 -> 1.48 mm; docs/SFM.md "Session 18").
  int shortlist_features = -1;
  int shortlist_auto_min_images = 30;
  static constexpr int kAutoShortlistFeatures = 500;
  int shortlist_min_matches = 60;  ///< shortlist matches that always earn a full match
  int shortlist_neighbours = 8;    ///< and each image's this many best shortlist pairs are matched in full
  ::fovea::sfm::FeatureOptions features{};
  ::fovea::sfm::MapperOptions mapper{};
  int threads = 0;               ///< workers for features and matching (0: OpenCV's default, one per core)
  bool verbose = false;
  /// How far the run is (`fovea sfm`'s progress line): ("features", images done, images), ("shortlist" and
  /// "matching", pairs done, pairs), then the mapper's stages (MapperOptions::progress). Called from the
  /// matching's workers too; empty: nothing.
  std::function<void(const char* stage, std::int64_t done, std::int64_t total)> progress;
};

/// The shortlist a run of `images` images uses: the option when set (>= 0), else (auto) the 500-feature one from
/// shortlist_auto_min_images images up and none below.
[[nodiscard]] inline int effectiveShortlistFeatures(const OfflineSfmOptions& o, int images) {
  if (o.shortlist_features >= 0) return o.shortlist_features;
  return images >= o.shortlist_auto_min_images ? OfflineSfmOptions::kAutoShortlistFeatures : 0;
}

struct OfflineSfmResult {
  ::fovea::sfm::ReconstructionStats stats;
  int verified_pairs = 0, candidate_pairs = 0, matched_pairs = 0;
  int shortlist_features = 0;  ///< the shortlist the run used (0: every candidate pair matched in full)
  double features_s = 0, matching_s = 0, mapping_s = 0, wall_s = 0;
  std::vector<std::string> names;
  std::string intrinsics_source;
};

/// The images of a folder, sorted by name. kNotFound when the folder is missing or unreadable, kBadInput when
/// it holds no image files.
[[nodiscard]] Expected<std::vector<std::filesystem::path>> listImages(const std::filesystem::path& folder);

/// Runs the whole offline reconstruction and writes DIR/cameras.txt, images.txt, points3D.txt, points.ply and
/// trajectory.tum. Errors name what is wrong: no intrinsics given (kInvalidConfig), unreadable folder or image
/// (kNotFound / kBadInput), images of different sizes (kBadInput), fewer than two images, no overlap, no
/// parallax (kDegenerate), unwritable output (kIo).
[[nodiscard]] Expected<OfflineSfmResult> runOfflineSfm(const OfflineSfmOptions& options);

/// One line: "registered 16/16 images, 5120 points, mean track length 3.41, 1090 observations per image,
/// reprojection RMSE 0.52 px, 1.9 s".
void printSummary(const OfflineSfmResult& result, std::FILE* out);

/// Ground truth for scoring: Middlebury `*_par.txt`, a Strecha `gt_dense_cameras/` folder, a COLMAP text model
/// folder (cameras.txt, images.txt), or a TUM trajectory (`fovea sim`'s trajectory.tum: row k is the k-th image
/// of `image_names`, the input folder's images in name order; kInvalidArgument when they are not given or the
/// counts differ).
[[nodiscard]] Expected<std::vector<hal::TruthCamera>> loadTruth(const std::filesystem::path& path,
                                                                const std::vector<std::string>& image_names);

/// One truth image's errors after the trajectory's Sim(3) (zeros where the image is not registered, and for
/// every image when none is correct: the alignment is then not trusted).
struct ImageError {
  std::string name;  ///< the truth camera's
  bool registered = false;
  bool correct = false;  ///< within the registration rule
  double centre_error_m = 0;
  double rotation_error_rad = 0;
  /// The rotation error as a rotation vector in the camera's axes (x right, y down, z forward): the estimate's
  /// rotation is the truth's followed by this one. A part shared by every camera is a bias, not noise: half a
  /// pixel of principal point tilts every camera by 0.5 px / f about y (cx) or x (cy).
  Eigen::Vector3d rotation_error_camera_rad = Eigen::Vector3d::Zero();
};

struct ModelScore {
  ::fovea::sfm::TrajectoryScore trajectory;
  std::vector<ImageError> per_image;  ///< in truth order
  /// Mean of rotation_error_camera_rad over the correct images: the rotation bias every camera shares.
  Eigen::Vector3d rotation_bias_camera_rad = Eigen::Vector3d::Zero();
  int model_images = 0;           ///< images in the model
  int matched_images = 0;         ///< of those, with a truth camera of the same name
  int points = 0;
  int observations = 0;
  double reprojection_rmse_px = 0;  ///< over every observation of the model's points
  double mean_track_length = 0;
};

/// Scores a COLMAP text model against truth cameras (by image name; the file name part is compared when the
/// full relative names differ): registration by the rule of evaluation.hpp, ATE after Sim(3), rotation error,
/// RPE, each image's errors and the rotation bias the cameras share, and the model's own reprojection RMSE.
[[nodiscard]] Expected<ModelScore> scoreModel(const hal::SfmModel& model, const std::vector<hal::TruthCamera>& truth,
                                              const ::fovea::sfm::RegistrationRule& rule);

}  // namespace fovea::fw::sfm
