// `fovea sfm`: offline incremental SfM over a folder of photos; `fovea sfm-score`: a COLMAP text model (fovea's
// or COLMAP's) against ground truth (docs/SFM.md).
#include <malloc.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <optional>
#include <string>

#include "cli/commands.hpp"
#include "fovea/fw/progress.hpp"
#include "fovea/hal/json.hpp"
#include "fovea/hal/recording.hpp"
#include "sfm/offline_sfm.hpp"

namespace fovea::fw::cli {
namespace cmd_sfm {  // named after the file, not anonymous (commands.hpp)

struct SfmCliOptions {
  sfm::OfflineSfmOptions run;
  std::string images, out, features = "sift", pairs = "auto", verify_estimator = "five-point";
  double focal_px = 0;
  bool no_progress = false;
};

int runSfm(SfmCliOptions& o) {
  o.run.images = o.images;
  o.run.out = o.out;
  if (o.focal_px != 0) o.run.focal_px = o.focal_px;
  o.run.features.tiles_y = o.run.features.tiles_x;  // --feature-tiles N: N x N
  if (o.features == "orb") {
    o.run.features.kind = ::fovea::sfm::FeatureKind::kOrb;
  } else if (o.features == "sift") {
    o.run.features.kind = ::fovea::sfm::FeatureKind::kSift;
  } else {
    printError("sfm", makeError(Errc::kInvalidConfig, "unknown --features (orb, sift)", "%s", o.features.c_str()));
    return 2;
  }
  if (o.pairs == "auto") {
    o.run.pairs = sfm::PairSelection::kAuto;
  } else if (o.pairs == "exhaustive") {
    o.run.pairs = sfm::PairSelection::kExhaustive;
  } else if (o.pairs == "sequential") {
    o.run.pairs = sfm::PairSelection::kSequential;
  } else {
    printError("sfm", makeError(Errc::kInvalidConfig, "unknown --pairs (auto, exhaustive, sequential)", "%s", o.pairs.c_str()));
    return 2;
  }
  if (o.verify_estimator == "magsac") {
    o.run.mapper.verify_method = ::fovea::sfm::EssentialMethod::kMagsac;
  } else if (o.verify_estimator == "five-point") {
    o.run.mapper.verify_method = ::fovea::sfm::EssentialMethod::kFivePoint;
  } else {
    printError("sfm", makeError(Errc::kInvalidConfig, "unknown --verify-estimator (magsac, five-point)", "%s",
                                o.verify_estimator.c_str()));
    return 2;
  }
  // One malloc arena: OpenCV's worker threads each got their own, and each arena kept its own high-water mark, so
  // the peak RSS held one per thread. Measured on the orbit set with OpenCV's SIFT, whose layers were such blocks
  // (docs/SFM.md "Peak memory"): 1.6-3.2 MB less, no slower. A fixed 1 MB mmap threshold took 5 MB off but
  // doubled the run time (every layer mapped and zeroed afresh).
  mallopt(M_ARENA_MAX, 1);
  // A fixed 8 MB mmap threshold: blocks that big (the bundle adjuster's Jacobian blocks, re-sized as the model
  // grows, and SIFT's scale space, one 27-70 MB buffer for the features stage) are mapped and go back to the
  // kernel when freed. glibc's default raises its threshold after the first large free, and a freed 10-20 MB
  // block in the middle of the heap then stays resident under the next one. Drive-by, 40 images: peak 52.0 ->
  // 48.1 MB, no slower.
  mallopt(M_MMAP_THRESHOLD, 8 << 20);
  // Free memory at the heap's top goes back to the kernel past 8 MB (and at the phase ends, where offline_sfm
  // calls malloc_trim): at glibc's 128 KB, blocks freed at the top of the heap were returned and page-faulted
  // back each time they were taken again. First measured on the matcher's per-pair block (orbit: matching 0.34
  // -> 0.46 s), which now lives in a scratch per worker; without the threshold the drive-by's features still
  // take 2.07 -> 2.16 s and its mapping 1.41 -> 1.47-1.52 s (session 19). 32 MB kept 5 MB more resident in the
  // drive-by's mapping (peak 46.6 -> 51.6 MB); 4 and 8 MB measure alike.
  mallopt(M_TRIM_THRESHOLD, 8 << 20);
  // The progress line (stderr); --verbose's lines say more and would break a terminal's line in place.
  std::optional<ProgressLine> progress;
  if (!o.no_progress && !o.run.verbose) {
    progress.emplace("fovea sfm");
    o.run.progress = [&progress](const char* stage, std::int64_t done, std::int64_t total) {
      progress->update(stage, done, total);
    };
  }
  auto result = sfm::runOfflineSfm(o.run);
  if (progress) progress->finish();
  if (!result) {
    printError("sfm", result.error());
    return 1;
  }
  std::fprintf(stdout, "fovea sfm: intrinsics from %s; wrote %s (cameras.txt, images.txt, points3D.txt, points.ply, trajectory.tum)\n",
               result->intrinsics_source.c_str(), o.out.c_str());
  sfm::printSummary(*result, stdout);
  return 0;
}

Command addSfmCommand(CLI::App& app) {
  auto o = std::make_shared<SfmCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "sfm", "Offline incremental structure from motion over a folder of photos: COLMAP text model, PLY, TUM (docs/SFM.md)");
  sub->add_option("images", o->images, "folder of photos (one camera, one size; name order is the sequence order)")
      ->required();
  sub->footer("While matching, the descriptors are kept in an unlinked temporary file in $TMPDIR (else /tmp): about "
              "0.4 MB per image at 3000 SIFT features, gone when fovea exits.");
  sub->add_option("--out", o->out, "output folder: cameras.txt, images.txt, points3D.txt, points.ply, trajectory.tum")
      ->required();
  auto* cal = sub->add_option("--calibration", o->run.calibration, "intrinsics file (fovea/PhotonVision JSON, OpenCV YAML)");
  auto* focal = sub->add_option("--focal-px", o->focal_px, "focal length in pixels at the photos' size (principal point at the centre, no distortion)");
  auto* exif = sub->add_flag("--exif", o->run.exif, "focal length from the first photo's EXIF");
  cal->excludes(focal)->excludes(exif);
  focal->excludes(exif);
  sub->add_option("--sensor-width-mm", o->run.sensor_width_mm, "sensor width for --exif when only the lens focal length is recorded");
  sub->add_option("--max-image-size", o->run.max_image_size, "downscale photos so the longer side is at most this (0: full size)")
      ->capture_default_str();
  sub->add_option("--features", o->features, "sift (default) or orb")->capture_default_str();
  sub->add_option("--max-features", o->run.features.max_features, "features per image (spread over an 8x6 grid)")
      ->capture_default_str();
  sub->add_option("--feature-tiles", o->run.features.tiles_x,
                  "SIFT runs on N x N overlapping tiles (bounds its scale-space memory; 1: the whole image at once)")
      ->capture_default_str()
      ->check(CLI::Range(1, 8));
  sub->add_option("--sift-first-octave", o->run.features.sift_first_octave,
                  "-1: SIFT on the image upsampled 2x (COLMAP's default); 0: on the image itself, features ~2.5x faster, fewer fine-scale features")
      ->capture_default_str()
      ->check(CLI::Range(-1, 0));
  sub->add_option("--sift-contrast", o->run.features.sift_contrast,
                  "SIFT's contrast threshold (Lowe's 0.04 finds few features on plain objects)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  sub->add_option("--pairs", o->pairs, "auto (exhaustive up to 40 images, else sequential), exhaustive, sequential")
      ->capture_default_str();
  sub->add_option("--overlap", o->run.overlap, "sequential matching: each image with the next N (wrapping around)")
      ->capture_default_str();
  sub->add_option("--shortlist", o->run.shortlist_features,
                  "match every pair on this many features first; in full only each image's 8 best pairs and pairs with 60+ matches (0: all pairs in full; -1: 500 from 30 images up, else 0)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 1 << 20));
  sub->add_option("--verify-estimator", o->verify_estimator,
                  "pair verification: five-point (fovea's five-point LO-MSAC, which also gives each pair's pose) or "
                  "magsac (OpenCV's MAGSAC++)")
      ->capture_default_str();
  sub->add_option("--threads", o->run.threads, "workers for features and matching (0: one per core)")->capture_default_str();
  sub->add_flag("--verbose", o->run.verbose, "per-image feature counts, pair inliers, registrations, bundle adjustments");
  sub->add_flag("--no-progress", o->no_progress, kNoProgressHelp);
  return {sub, [o] { return runSfm(*o); }};
}

struct ScoreCliOptions {
  std::string model, truth, images, json;
  double max_position_fraction = 0.05, max_rotation_deg = 2.0;
  bool per_image = false;
};

int runScore(const ScoreCliOptions& o) {
  auto model = hal::readColmapText(o.model);
  if (!model) {
    printError("sfm-score", model.error());
    return 2;
  }
  std::vector<std::string> names;
  if (!o.images.empty()) {
    auto files = sfm::listImages(o.images);
    if (!files) {
      printError("sfm-score", files.error());
      return 2;
    }
    for (const auto& f : *files) names.push_back(f.filename().string());
  }
  auto truth = sfm::loadTruth(o.truth, names);
  if (!truth) {
    printError("sfm-score", truth.error());
    return 2;
  }
  ::fovea::sfm::RegistrationRule rule;
  rule.max_position_fraction = o.max_position_fraction;
  rule.max_rotation_rad = o.max_rotation_deg * std::numbers::pi / 180;
  auto s = sfm::scoreModel(*model, *truth, rule);
  if (!s) {
    printError("sfm-score", s.error());
    return 1;
  }
  const auto& t = s->trajectory;
  constexpr double kDeg = 180 / std::numbers::pi;
  std::printf("fovea sfm-score: registered %d/%d ", t.registered, t.images);
  if (t.correct == 0) {
    // Without a correct image the alignment is not trusted, and its errors would print as zeros.
    std::printf("(correct 0: none within %.1f %% of the radius %.4g and %.1f deg after the alignment): ATE, rotation "
                "error and RPE not computed",
                100 * rule.max_position_fraction, t.radius_m, o.max_rotation_deg);
  } else {
    std::printf("(correct %d: within %.1f %% of the radius and %.1f deg), ATE %.4g (%.3f %% of radius %.4g), rotation "
                "error mean %.4f deg max %.4f deg (%.4f deg with the rotations aligned alone), RPE %.4g / %.4f deg "
                "over %d pairs",
                t.correct, 100 * rule.max_position_fraction, o.max_rotation_deg, t.ate_rmse_m, 100 * t.ate_fraction,
                t.radius_m, t.rotation_mean_rad * kDeg, t.rotation_max_rad * kDeg,
                t.rotation_mean_rotations_aligned_rad * kDeg, t.rpe_translation_rmse_m, t.rpe_rotation_mean_rad * kDeg,
                t.rpe_pairs);
  }
  std::printf(", reprojection RMSE %.3f px over %d observations, %d points, mean track length %.2f\n",
              s->reprojection_rmse_px, s->observations, s->points, s->mean_track_length);
  const Eigen::Vector3d bias_deg = s->rotation_bias_camera_rad * kDeg;
  if (o.per_image) {
    for (const auto& e : s->per_image) {
      if (!e.registered) {
        std::printf("  %s: not registered\n", e.name.c_str());
      } else if (t.correct == 0) {
        std::printf("  %s: registered\n", e.name.c_str());
      } else {
        const Eigen::Vector3d r = e.rotation_error_camera_rad * kDeg;
        std::printf("  %s: %s, centre error %.4g, rotation error %.4f deg (camera x %+.4f y %+.4f z %+.4f)\n",
                    e.name.c_str(), e.correct ? "correct" : "outside the rule", e.centre_error_m,
                    e.rotation_error_rad * kDeg, r.x(), r.y(), r.z());
      }
    }
    if (t.correct > 0) {
      std::printf("  rotation bias shared by the correct cameras (camera axes): x %+.4f y %+.4f z %+.4f deg\n",
                  bias_deg.x(), bias_deg.y(), bias_deg.z());
    }
  }
  if (!o.json.empty()) {
    hal::json::Json doc = {{"images", t.images},
                      {"registered", t.registered},
                      {"correct", t.correct},
                      {"trajectory_scored", t.correct > 0},  // false: the error fields below are 0, not measured
                      {"radius", t.radius_m},
                      {"ate_rmse", t.ate_rmse_m},
                      {"ate_fraction", t.ate_fraction},
                      {"rotation_mean_deg", t.rotation_mean_rad * kDeg},
                      {"rotation_max_deg", t.rotation_max_rad * kDeg},
                      {"rotation_mean_rotations_aligned_deg", t.rotation_mean_rotations_aligned_rad * kDeg},
                      {"rpe_translation_rmse", t.rpe_translation_rmse_m},
                      {"rpe_rotation_mean_deg", t.rpe_rotation_mean_rad * kDeg},
                      {"reprojection_rmse_px", s->reprojection_rmse_px},
                      {"points", s->points},
                      {"observations", s->observations},
                      {"mean_track_length", s->mean_track_length},
                      {"rotation_bias_camera_deg", {bias_deg.x(), bias_deg.y(), bias_deg.z()}}};
    hal::json::Json per_image = hal::json::Json::array();
    for (const auto& e : s->per_image) {
      const Eigen::Vector3d r = e.rotation_error_camera_rad * kDeg;
      per_image.push_back({{"name", e.name},
                           {"registered", e.registered},
                           {"correct", e.correct},
                           {"centre_error", e.centre_error_m},
                           {"rotation_error_deg", e.rotation_error_rad * kDeg},
                           {"rotation_error_camera_deg", {r.x(), r.y(), r.z()}}});
    }
    doc["per_image"] = std::move(per_image);
    if (auto w = hal::writeTextFile(o.json, doc.dump(2) + "\n"); !w) {
      printError("sfm-score", w.error());
      return 1;
    }
  }
  return 0;
}

Command addSfmScoreCommand(CLI::App& app) {
  auto o = std::make_shared<ScoreCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "sfm-score", "Score a COLMAP text model (fovea's or COLMAP's) against ground truth: registration, ATE, rotation, RPE, reprojection RMSE");
  sub->add_option("model", o->model, "folder with cameras.txt, images.txt, points3D.txt")->required();
  sub->add_option("--truth", o->truth,
                  "Middlebury *_par.txt, Strecha gt_dense_cameras/, a COLMAP text model folder, or a TUM file (with --images)")
      ->required();
  sub->add_option("--images", o->images, "image folder: names the rows of a TUM truth (name order)");
  sub->add_option("--json", o->json, "also write the score as JSON here (with each image's errors)");
  sub->add_flag("--per-image", o->per_image,
                "also print each image's centre and rotation error, and the rotation bias the cameras share (camera axes)");
  sub->add_option("--max-position-fraction", o->max_position_fraction, "registration rule: centre within this fraction of the truth radius")
      ->capture_default_str();
  sub->add_option("--max-rotation-deg", o->max_rotation_deg, "registration rule: rotation within this")->capture_default_str();
  return {sub, [o] { return runScore(*o); }};
}

const Registration kSfmRegistration{"sfm", &addSfmCommand};
const Registration kSfmScoreRegistration{"sfm-score", &addSfmScoreCommand};

}  // namespace cmd_sfm

}  // namespace fovea::fw::cli
