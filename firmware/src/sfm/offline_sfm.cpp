// `fovea sfm`: photos -> features -> matches -> IncrementalMapper -> COLMAP text model, PLY and TUM files.
#include "sfm/offline_sfm.hpp"

#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <future>
#include <memory>
#include <mutex>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "calib/exif_focal.hpp"
#include "fovea/hal/calibration_io.hpp"
#include "fovea/hal/image_file.hpp"
#include "sfm/descriptor_store.hpp"
#include "sfm/model_output.hpp"

namespace fovea::fw::sfm {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// The matcher's scratch, one per worker at a time: OpenCV's pool hands out a pair or two per chunk, so scratch
// made per chunk was made per pair (132 chunks for the orbit's 190 pairs). Taken at a chunk's start, given back
// at its end; the shortlist's and the full matching's chunks share it, and clear() lets it go after them.
class MatchScratchPool {
 public:
  std::unique_ptr<::fovea::sfm::MatchScratch> take() {
    const std::lock_guard lock(mutex_);
    if (free_.empty()) return std::make_unique<::fovea::sfm::MatchScratch>();
    auto s = std::move(free_.back());
    free_.pop_back();
    return s;
  }
  void give(std::unique_ptr<::fovea::sfm::MatchScratch> s) {
    const std::lock_guard lock(mutex_);
    free_.push_back(std::move(s));
  }
  void clear() {
    const std::lock_guard lock(mutex_);
    free_.clear();
  }

 private:
  std::mutex mutex_;
  std::vector<std::unique_ptr<::fovea::sfm::MatchScratch>> free_;
};

bool isImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" || ext == ".tiff" ||
         ext == ".ppm" || ext == ".pgm";
}

// Hands the heap's free pages back to the kernel. glibc keeps freed chunks resident (the SIFT scale spaces,
// the descriptors once matched), and the next phase's allocations fall elsewhere, so without this each phase's
// peak stacks on the last one's leftovers. Called between phases, never per pair.
void returnFreedMemory() {
#ifdef __GLIBC__
  malloc_trim(0);
#endif
}

struct LoadedImage {
  ::fovea::sfm::ImageFeatures features;
  std::vector<std::array<std::uint8_t, 3>> rgb;  ///< colour under each keypoint
  int width_px = 0, height_px = 0;               ///< after downscaling
};

Expected<geo::CameraIntrinsics> resolveIntrinsics(const OfflineSfmOptions& o, const fs::path& first, int width,
                                                  int height, std::string& source) {
  const int given = (o.calibration.empty() ? 0 : 1) + (o.focal_px ? 1 : 0) + (o.exif ? 1 : 0);
  if (given == 0) {
    return fail(Errc::kInvalidConfig,
                "no intrinsics: give --calibration FILE, --focal-px F or --exif (monocular SfM needs the focal length)");
  }
  if (given > 1) return fail(Errc::kInvalidConfig, "give only one of --calibration, --focal-px and --exif");
  if (!o.calibration.empty()) {
    auto cal = hal::loadCalibration(o.calibration);
    if (!cal) return std::unexpected(cal.error());
    source = "calibration " + o.calibration;
    geo::CameraIntrinsics k = cal->intrinsics;
    if (k.width_px != width || k.height_px != height) {
      auto scaled = geo::scaleIntrinsics(k, width, height);
      if (!scaled) return std::unexpected(scaled.error());
      if (scaled->aspect_changed) {
        return std::unexpected(makeError(Errc::kBadInput, "calibration and photos differ in aspect ratio",
                                         "calibration %dx%d, photos %dx%d", k.width_px, k.height_px, width, height));
      }
      k = scaled->intrinsics;
      source += " (scaled)";
    }
    return k;
  }
  if (o.focal_px) {
    if (!(*o.focal_px > 0) || !std::isfinite(*o.focal_px)) {
      return fail(Errc::kInvalidConfig, "--focal-px must be a positive number");
    }
    geo::CameraIntrinsics k;
    k.width_px = width;
    k.height_px = height;
    k.fx = k.fy = *o.focal_px;
    k.cx = 0.5 * (width - 1);
    k.cy = 0.5 * (height - 1);
    source = "--focal-px";
    return k;
  }
  auto exif = calib::readExifFocal(first.string());
  if (!exif) return std::unexpected(exif.error());
  std::string rule;
  auto k = calib::intrinsicsFromExif(*exif, o.sensor_width_mm, &rule);
  if (!k) return std::unexpected(makeError(k.error().code, k.error().message, "%s", first.string().c_str()));
  source = "EXIF (" + rule + ")";
  if (k->width_px != width || k->height_px != height) {
    auto scaled = geo::scaleIntrinsics(*k, width, height);
    if (!scaled) return std::unexpected(scaled.error());
    return scaled->intrinsics;
  }
  return *k;
}

}  // namespace

Expected<std::vector<fs::path>> listImages(const fs::path& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) {
    return std::unexpected(makeError(Errc::kNotFound, "image folder not found or not a folder", "%s", folder.string().c_str()));
  }
  std::vector<fs::path> out;
  fs::directory_iterator it(folder, ec);
  if (ec) {
    return std::unexpected(makeError(Errc::kNotFound, "cannot read the image folder", "%s: %s", folder.string().c_str(),
                                     ec.message().c_str()));
  }
  for (const auto& entry : it) {
    if (entry.is_regular_file(ec) && isImageFile(entry.path())) out.push_back(entry.path());
  }
  std::sort(out.begin(), out.end());
  if (out.empty()) {
    return std::unexpected(makeError(Errc::kBadInput, "no image files (png, jpg, bmp, tif, ppm, pgm) in the folder", "%s",
                                     folder.string().c_str()));
  }
  return out;
}

Expected<OfflineSfmResult> runOfflineSfm(const OfflineSfmOptions& o) {
  const auto t_start = Clock::now();
  if (o.threads > 0) cv::setNumThreads(o.threads);
  OfflineSfmResult result;
  auto files = listImages(o.images);
  if (!files) return std::unexpected(files.error());
  if (files->size() < 2) {
    return std::unexpected(makeError(Errc::kDegenerate, "one image: structure from motion needs two or more views",
                                     "%s", o.images.string().c_str()));
  }
  if (o.out.empty()) return fail(Errc::kInvalidConfig, "no output folder (--out DIR)");
  // Features, image by image (decoding is the only per-image memory; the colour image is dropped after).
  std::vector<LoadedImage> images(files->size());
  auto store = DescriptorStore::create(static_cast<int>(files->size()));
  if (!store) return std::unexpected(store.error());
  // Shortlist heads: the first shortlist_features descriptors of each image, kept in memory (64 KB per image).
  std::vector<::fovea::sfm::ImageFeatures> heads(files->size());
  const int shortlist_features = effectiveShortlistFeatures(o, static_cast<int>(files->size()));
  const bool shortlist = shortlist_features > 0;
  result.shortlist_features = shortlist_features;
  geo::CameraIntrinsics K;
  ::fovea::sfm::MapperInput input;
  input.keypoints_px.resize(files->size());
  for (const fs::path& f : *files) result.names.push_back(f.filename().string());
  // The first image fixes the size and the intrinsics; then every image is decoded and its features detected.
  // ORB: images in parallel (one per task, cv::parallel_for_ over `threads` workers). SIFT: one image at a time,
  // each detection parallel inside (sift.cpp), in one scale space kept for the whole stage (`sift` below): a
  // tile's (upsampled 2x, 6 Gaussian and 5 DoG float layers per octave) is ~27 MB at 640x480 and ~70 MB at
  // 1024 px, which two images at once would double in the peak RSS (docs/SFM.md).
  // With --max-image-size a JPEG decodes at the coarsest DCT scale that still reaches it (ImageReadOptions):
  // most of a large photo's decode time and memory, for the same resize to the working size after.
  hal::ImageReadOptions read_options;
  read_options.min_long_side_px = std::max(0, o.max_image_size);
  int source_w = 0, source_h = 0;  // the first photo's full size: every photo must have it
  // The first photo, decoded once: its size fixes the intrinsics, then its features are detected like the rest.
  std::optional<Expected<cv::Mat>> first_photo;
  hal::ImageFileInfo first_info;
  {
    hal::ImageFileInfo& info = first_info;
    auto& read = first_photo.emplace(hal::readImageFile((*files)[0].string(), read_options, &info));
    if (!read) {
      return std::unexpected(makeError(Errc::kBadInput, "cannot decode image", "%s (%s)",
                                       (*files)[0].string().c_str(), read.error().message));
    }
    source_w = info.source_width_px;
    source_h = info.source_height_px;
    int w = source_w, h = source_h;
    if (o.max_image_size > 0 && std::max(w, h) > o.max_image_size) {
      const double sc = static_cast<double>(o.max_image_size) / std::max(w, h);
      w = static_cast<int>(std::lround(w * sc));
      h = static_cast<int>(std::lround(h * sc));
    }
    auto k = resolveIntrinsics(o, (*files)[0], w, h, result.intrinsics_source);
    if (!k) return std::unexpected(k.error());
    if (auto valid = geo::validateIntrinsics(*k); !valid) return std::unexpected(valid.error());
    K = *k;
    input.width_px = w;
    input.height_px = h;
    input.K = {K.fx, K.fy, K.cx, K.cy};
  }
  std::vector<Error> errors(files->size(), Error{});
  std::vector<std::uint8_t> failed(files->size(), 0);
  std::optional<::fovea::sfm::SiftExtractor> sift;  // SIFT's scale space, for the features stage only
  // An image's decoding, apart from its features, so that SIFT's can decode the next image while this one is
  // detected (SIFT keeps two cores only ~80 % busy).
  struct Decoded {
    Expected<cv::Mat> read;
    hal::ImageFileInfo info;
  };
  auto decode = [&](std::size_t i) {
    Decoded d{cv::Mat(), first_info};
    d.read = i == 0 ? std::move(*first_photo) : hal::readImageFile((*files)[i].string(), read_options, &d.info);
    return d;
  };
  auto detectOne = [&](std::size_t i, Decoded decoded) {
    const fs::path& f = (*files)[i];
    const hal::ImageFileInfo& info = decoded.info;
    auto& read = decoded.read;
    if (!read) {
      errors[i] = makeError(Errc::kBadInput, "cannot decode image", "%s (%s)", f.string().c_str(), read.error().message);
      failed[i] = 1;
      return;
    }
    cv::Mat bgr = std::move(*read);
    LoadedImage& im = images[i];
    if (info.source_width_px != source_w || info.source_height_px != source_h) {
      errors[i] = makeError(Errc::kBadInput, "photos differ in size (one camera, one size)", "%s is %dx%d, %s is %dx%d",
                            f.filename().string().c_str(), info.source_width_px, info.source_height_px,
                            result.names[0].c_str(), source_w, source_h);
      failed[i] = 1;
      return;
    }
    if (bgr.cols != input.width_px || bgr.rows != input.height_px) {  // --max-image-size
      cv::Mat small;
      cv::resize(bgr, small, cv::Size(input.width_px, input.height_px), 0, 0, cv::INTER_AREA);
      bgr = small;
    }
    im.width_px = bgr.cols;
    im.height_px = bgr.rows;
    cv::Mat gray;
    cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
    auto feats = sift ? ::fovea::sfm::detectFeatures(gray, o.features, *sift) : ::fovea::sfm::detectFeatures(gray, o.features);
    if (!feats) {
      errors[i] = feats.error();
      failed[i] = 1;
      return;
    }
    im.features = std::move(*feats);
    im.rgb.reserve(im.features.px.size());
    auto& kps = input.keypoints_px[i];
    kps.reserve(im.features.px.size());
    for (const Eigen::Vector2d& p : im.features.px) {
      const int x = std::clamp(static_cast<int>(std::lround(p.x())), 0, bgr.cols - 1);
      const int y = std::clamp(static_cast<int>(std::lround(p.y())), 0, bgr.rows - 1);
      const cv::Vec3b c = bgr.at<cv::Vec3b>(y, x);
      im.rgb.push_back({c[2], c[1], c[0]});
      auto u = geo::undistortPixel<double>(K, p);
      kps.push_back(u ? *u : p);
    }
    std::vector<Eigen::Vector2d>().swap(im.features.px);  // the undistorted copy above is what the mapper reads
    if (auto put = store->put(static_cast<int>(i), im.features.descriptors); !put) {
      errors[i] = put.error();
      failed[i] = 1;
      return;
    }
    if (shortlist) {
      heads[i].binary = im.features.binary;
      heads[i].descriptors =
          im.features.descriptors.rowRange(0, std::min(im.features.descriptors.rows, shortlist_features)).clone();
    }
    im.features.descriptors.release();
  };
  const cv::Range all_images(0, static_cast<int>(files->size()));
  const auto n_files = static_cast<std::int64_t>(files->size());
  // The progress line's stages (OfflineSfmOptions::progress: any thread calls it).
  const auto progress = [&o](const char* stage, std::int64_t done, std::int64_t total) {
    if (o.progress) o.progress(stage, done, total);
  };
  progress("features", 0, n_files);
  if (o.features.kind == ::fovea::sfm::FeatureKind::kSift) {
    sift.emplace();
    std::future<Decoded> next = std::async(std::launch::async, decode, std::size_t{0});
    for (std::size_t i = 0; i < files->size(); ++i) {
      Decoded decoded = next.get();
      if (i + 1 < files->size()) next = std::async(std::launch::async, decode, i + 1);
      detectOne(i, std::move(decoded));
      progress("features", static_cast<std::int64_t>(i + 1), n_files);
    }
    sift.reset();  // its scale space goes before matching
  } else {
    std::atomic<std::int64_t> detected{0};
    cv::parallel_for_(all_images, [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i) {
        detectOne(static_cast<std::size_t>(i), decode(static_cast<std::size_t>(i)));
        progress("features", ++detected, n_files);
      }
    });
  }
  for (std::size_t i = 0; i < files->size(); ++i) {
    if (failed[i]) return std::unexpected(errors[i]);
    if (o.verbose) std::fprintf(stderr, "fovea sfm: %s: %zu features\n", result.names[i].c_str(), input.keypoints_px[i].size());
  }
  result.features_s = secondsSince(t_start);
  returnFreedMemory();
  // Candidate pairs and matching.
  const auto t_match = Clock::now();
  const int n = static_cast<int>(files->size());
  const bool exhaustive = o.pairs == PairSelection::kExhaustive ||
                          (o.pairs == PairSelection::kAuto && n <= o.exhaustive_max_images);
  std::vector<::fovea::sfm::ImagePair> candidates;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      const int gap = std::min(j - i, n - (j - i));  // around the ring
      if (!exhaustive && gap > o.overlap) continue;
      candidates.push_back({i, j, {}});
    }
  }
  result.candidate_pairs = static_cast<int>(candidates.size());
  // Shortlist (vocabulary-free): match the first shortlist_features of each image (the strongest, spread by the
  // grid quota) for every candidate pair, then match in full only the pairs that score well there. A pair left
  // out costs (shortlist / max_features)^2 of a full match.
  std::vector<std::uint8_t> full(candidates.size(), shortlist ? 0 : 1);
  std::vector<int> quick_count(candidates.size(), 0);
  MatchScratchPool pool;
  const auto n_candidates = static_cast<std::int64_t>(candidates.size());
  if (shortlist) {
    progress("shortlist", 0, n_candidates);
    std::atomic<std::int64_t> listed{0};
    cv::parallel_for_(cv::Range(0, static_cast<int>(candidates.size())), [&](const cv::Range& range) {
      auto scratch = pool.take();
      for (int k = range.start; k < range.end; ++k) {
        const auto& pair = candidates[static_cast<std::size_t>(k)];
        quick_count[static_cast<std::size_t>(k)] =
            static_cast<int>(::fovea::sfm::matchFeatures(heads[static_cast<std::size_t>(pair.i)],
                                                         heads[static_cast<std::size_t>(pair.j)], o.ratio,
                                                         ::fovea::sfm::DotsKernel::kAuto, *scratch)
                                 .size());
        progress("shortlist", ++listed, n_candidates);
      }
      pool.give(std::move(scratch));
    });
    if (o.verbose) {
      for (std::size_t k = 0; k < candidates.size(); ++k) {
        std::fprintf(stderr, "fovea sfm: shortlist %s - %s: %d matches\n", result.names[static_cast<std::size_t>(candidates[k].i)].c_str(),
                     result.names[static_cast<std::size_t>(candidates[k].j)].c_str(), quick_count[k]);
      }
    }
    // A pair is matched in full when its shortlist count is among the shortlist_neighbours best of either
    // image, or at least shortlist_min_matches.
    for (int i = 0; i < n; ++i) {
      std::vector<std::pair<int, std::size_t>> mine;
      for (std::size_t k = 0; k < candidates.size(); ++k) {
        if (candidates[k].i == i || candidates[k].j == i) mine.emplace_back(quick_count[k], k);
      }
      std::sort(mine.begin(), mine.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
      for (std::size_t r = 0; r < mine.size(); ++r) {
        if (static_cast<int>(r) < o.shortlist_neighbours || mine[r].first >= o.shortlist_min_matches) full[mine[r].second] = 1;
      }
    }
  }
  // Each worker reads a pair's two descriptor sets from the store; candidates run image-major, so the first
  // image's set is read once per run of pairs.
  std::mutex read_error_mutex;
  std::optional<Error> read_error;
  const bool binary = o.features.kind == ::fovea::sfm::FeatureKind::kOrb;
  const auto n_full = static_cast<std::int64_t>(std::count(full.begin(), full.end(), std::uint8_t{1}));
  std::atomic<std::int64_t> matched{0};
  progress("matching", 0, n_full);
  cv::parallel_for_(cv::Range(0, static_cast<int>(candidates.size())), [&](const cv::Range& range) {
    ::fovea::sfm::ImageFeatures fa, fb;
    auto scratch = pool.take();
    fa.binary = fb.binary = binary;
    int have_a = -1;
    for (int k = range.start; k < range.end; ++k) {
      if (!full[static_cast<std::size_t>(k)]) continue;
      auto& pair = candidates[static_cast<std::size_t>(k)];
      Status read = pair.i == have_a ? Status{} : store->get(pair.i, fa.descriptors);
      if (read) {
        have_a = pair.i;
        read = store->get(pair.j, fb.descriptors);
      }
      if (!read) {
        have_a = -1;
        const std::lock_guard lock(read_error_mutex);
        if (!read_error) read_error = read.error();
        continue;
      }
      pair.matches = ::fovea::sfm::matchFeatures(fa, fb, o.ratio, ::fovea::sfm::DotsKernel::kAuto, *scratch);
      progress("matching", ++matched, n_full);
    }
    pool.give(std::move(scratch));
  });
  pool.clear();  // before the mapping, whose peak it would add to
  if (read_error) return std::unexpected(*read_error);
  result.matched_pairs = static_cast<int>(n_full);
  for (auto& pair : candidates) {
    if (!pair.matches.empty()) input.pairs.push_back(std::move(pair));
  }
  *store = DescriptorStore();  // the mapper reads keypoints and matches only
  heads.clear();
  returnFreedMemory();
  result.matching_s = secondsSince(t_match);
  const auto t_map = Clock::now();
  ::fovea::sfm::MapperOptions mapper_options = o.mapper;
  if (o.verbose) mapper_options.log = [](const char* line) { std::fprintf(stderr, "fovea sfm: %s\n", line); };
  if (o.progress) {
    mapper_options.progress = [&o](const char* stage, int done, int total) { o.progress(stage, done, total); };
  }
  // The mapper (and its bundle adjuster's storage) is gone before the model is written.
  auto rec = ::fovea::sfm::IncrementalMapper(input, mapper_options).reconstruct();
  if (!rec) return std::unexpected(rec.error());
  std::vector<::fovea::sfm::ImagePair>().swap(input.pairs);
  returnFreedMemory();
  if (o.verbose) {
    for (const auto& ps : rec->pair_stats) {
      std::fprintf(stderr, "fovea sfm: pair %s - %s: %d matches, %d essential inliers\n", result.names[static_cast<std::size_t>(ps.i)].c_str(),
                   result.names[static_cast<std::size_t>(ps.j)].c_str(), ps.matches, ps.inliers);
    }
    std::fprintf(stderr, "fovea sfm: initial pair %s - %s\n", result.names[static_cast<std::size_t>(rec->init_a)].c_str(),
                 result.names[static_cast<std::size_t>(rec->init_b)].c_str());
  }
  result.mapping_s = secondsSince(t_map);
  result.verified_pairs = rec->verified_pairs;
  result.stats = ::fovea::sfm::reconstructionStats(*rec, input);
  if (result.stats.registered < 2) return fail(Errc::kDegenerate, "no model: fewer than two images registered");
  // Outputs.
  const auto colour = [&images](int image, int feature) {
    return images[static_cast<std::size_t>(image)].rgb[static_cast<std::size_t>(feature)];
  };
  if (auto w = writeModel(*rec, input, colour, result.names, o.out); !w) return std::unexpected(w.error());
  result.wall_s = secondsSince(t_start);
  return result;
}

void printSummary(const OfflineSfmResult& r, std::FILE* out) {
  char shortlist[48] = "";
  if (r.shortlist_features > 0) std::snprintf(shortlist, sizeof shortlist, " after a %d-feature shortlist", r.shortlist_features);
  std::fprintf(out,
               "fovea sfm: registered %d/%d images, %d points, mean track length %.2f, %.0f observations per image, "
               "reprojection RMSE %.3f px, %.2f s (features %.2f s, matching %.2f s: %d candidate pairs, %d matched in "
               "full%s, %d verified; mapping %.2f s)\n",
               r.stats.registered, r.stats.images, r.stats.points, r.stats.mean_track_length, r.stats.observations_per_image,
               r.stats.rmse_px, r.wall_s, r.features_s, r.matching_s, r.candidate_pairs, r.matched_pairs, shortlist,
               r.verified_pairs, r.mapping_s);
}

Expected<std::vector<hal::TruthCamera>> loadTruth(const fs::path& path, const std::vector<std::string>& image_names) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    if (fs::exists(path / "images.txt", ec)) {
      auto m = hal::readColmapText(path);
      if (!m) return std::unexpected(m.error());
      std::vector<hal::TruthCamera> out;
      for (const auto& im : m->images) {
        hal::TruthCamera c;
        c.name = im.name;
        c.T_camera_world = im.T_camera_world;
        out.push_back(c);
      }
      std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.name < b.name; });
      return out;
    }
    return hal::loadStrechaTruth(path);
  }
  const std::string name = path.filename().string();
  if (name.size() >= 8 && name.ends_with("_par.txt")) return hal::loadMiddleburyTruth(path);
  auto tum = hal::readTum(path);
  if (!tum) return std::unexpected(tum.error());
  if (image_names.empty()) {
    return fail(Errc::kInvalidArgument, "a TUM truth needs the image folder (--images DIR) to name its rows");
  }
  if (tum->size() != image_names.size()) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "TUM truth rows and images differ in number",
                                     "%zu rows, %zu images", tum->size(), image_names.size()));
  }
  std::vector<hal::TruthCamera> out;
  for (std::size_t i = 0; i < tum->size(); ++i) {
    hal::TruthCamera c;
    c.name = image_names[i];
    c.T_camera_world = (*tum)[i].T_world_camera.inverse();
    out.push_back(c);
  }
  return out;
}

namespace {

// Projection of a camera-frame point by a COLMAP camera model (the models fovea and COLMAP write with known
// intrinsics). False for an unsupported model.
bool projectColmap(const hal::SfmCamera& cam, const Eigen::Vector3d& p_c, Eigen::Vector2d& px) {
  const double x = p_c.x() / p_c.z(), y = p_c.y() / p_c.z();
  const auto& q = cam.params;
  if (cam.model == "PINHOLE" && q.size() == 4) {
    px = {q[0] * x + q[2], q[1] * y + q[3]};
  } else if (cam.model == "SIMPLE_PINHOLE" && q.size() == 3) {
    px = {q[0] * x + q[1], q[0] * y + q[2]};
  } else if (cam.model == "SIMPLE_RADIAL" && q.size() == 4) {
    const double d = 1 + q[3] * (x * x + y * y);
    px = {q[0] * x * d + q[1], q[0] * y * d + q[2]};
  } else if (cam.model == "RADIAL" && q.size() == 5) {
    const double r2 = x * x + y * y;
    const double d = 1 + q[3] * r2 + q[4] * r2 * r2;
    px = {q[0] * x * d + q[1], q[0] * y * d + q[2]};
  } else {
    return false;
  }
  return true;
}

std::string baseName(const std::string& s) { return fs::path(s).filename().string(); }

}  // namespace

Expected<ModelScore> scoreModel(const hal::SfmModel& model, const std::vector<hal::TruthCamera>& truth,
                                const ::fovea::sfm::RegistrationRule& rule) {
  ModelScore s;
  s.model_images = static_cast<int>(model.images.size());
  const std::size_t n = truth.size();
  std::vector<geo::Pose3d> est(n), gt(n);
  std::vector<std::uint8_t> reg(n, 0), correct(n, 0);
  std::vector<Eigen::Vector3d> se(n), st(n);
  for (std::size_t i = 0; i < n; ++i) {
    gt[i] = truth[i].T_camera_world.inverse();
    for (const auto& im : model.images) {
      if (im.name == truth[i].name || baseName(im.name) == baseName(truth[i].name)) {
        est[i] = im.T_camera_world.inverse();
        reg[i] = 1;
        ++s.matched_images;
        break;
      }
    }
  }
  auto score = ::fovea::sfm::scoreTrajectory(est, gt, reg, rule, se, st, correct);
  if (!score) return std::unexpected(score.error());
  s.trajectory = *score;
  const ::fovea::sfm::Sim3& a = score->alignment;
  s.per_image.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    ImageError& e = s.per_image[i];
    e.name = truth[i].name;
    e.registered = reg[i] != 0;
    e.correct = correct[i] != 0;
    if (!e.registered || score->correct == 0) continue;  // no trusted alignment without a correct image
    e.centre_error_m = (a * est[i].t - gt[i].t).norm();
    const geo::Pose3d error(gt[i].R.transpose() * (a.R * est[i].R), Eigen::Vector3d::Zero());
    e.rotation_error_camera_rad = error.rotationVector();
    e.rotation_error_rad = e.rotation_error_camera_rad.norm();
    if (e.correct) s.rotation_bias_camera_rad += e.rotation_error_camera_rad / score->correct;
  }
  // Reprojection RMSE over the model's tracks.
  double sq = 0;
  for (const auto& p : model.points) {
    ++s.points;
    for (const auto& el : p.track) {
      const hal::SfmImage* im = nullptr;
      for (const auto& cand : model.images) {
        if (cand.id == el.image_id) im = &cand;
      }
      if (im == nullptr || el.point2d_index >= im->points2d_px.size()) continue;
      const hal::SfmCamera* cam = nullptr;
      for (const auto& c : model.cameras) {
        if (c.id == im->camera_id) cam = &c;
      }
      if (cam == nullptr) continue;
      const Eigen::Vector3d p_c = im->T_camera_world * p.p_world;
      Eigen::Vector2d px;
      if (!(p_c.z() > 0) || !projectColmap(*cam, p_c, px)) continue;
      sq += (px - im->points2d_px[el.point2d_index]).squaredNorm();
      ++s.observations;
    }
  }
  if (s.observations > 0) s.reprojection_rmse_px = std::sqrt(sq / s.observations);
  if (s.points > 0) s.mean_track_length = static_cast<double>(s.observations) / s.points;
  return s;
}

}  // namespace fovea::fw::sfm
