// Feature points for SfM: corners spread over a grid with a bounded count per cell, their descriptors, and
// descriptor matching (Lowe's ratio test, mutual nearest neighbours).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <limits>
#include <numbers>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/sfm/descriptor_dots.hpp"
#include "fovea/algo/sfm/descriptor_dots_vnni.hpp"
#include "fovea/algo/sfm/incremental_mapper.hpp"
#include "fovea/algo/sfm/sift.hpp"

namespace fovea::sfm {

enum class FeatureKind : std::uint8_t {
  kOrb,   ///< FAST corners + rotated BRIEF (binary, Hamming): fast, the coprocessor's choice
  kSift,  ///< Lowe's SIFT (float, L2): slower, more repeatable across wide baselines (the offline default)
};

struct FeatureOptions {
  FeatureKind kind = FeatureKind::kSift;
  int max_features = 3000;  ///< the bound: at most this many per image
  int grid_cols = 8;        ///< the image is split into grid_cols x grid_rows cells, each keeping at most
  int grid_rows = 6;        ///< its share (max_features / cells, times 2 when neighbours have fewer) strongest
  int detect_factor = 3;    ///< ORB: detect this many times max_features before spreading
  /// SIFT: a tile keeps at most this many times max_features times its share of the image's area (margin
  /// included) of its strongest keypoints for the spread below. Every one kept is described while the tile's
  /// scale space is there, so the factor bounds the descriptor work: fountain-P11's 1024 px photos have 13261
  /// keypoints in the first one's four tiles, the spread keeps 3000 (docs/SFM.md, "Session 17").
  double sift_tile_factor = 2.0;
  double sift_contrast = 0.01;  ///< SIFT's contrast threshold (Lowe's 0.04, OpenCV's default, finds few on plain objects)
  /// The detector runs on tiles_x x tiles_y tiles, each grown by tile_margin_px on every side, keeping the
  /// keypoints of its own part: SIFT holds a float scale space of the 2x upsampled input (~40 MB for a whole
  /// 640x480 image), so tiles bound that peak to one tile's share (~15 MB; with OpenCV's SIFT, 2 x 2 took
  /// `fovea sfm`'s peak RSS 102 -> 53 MB on templeSparseRing, docs/SFM.md). Descriptors are computed per tile too; a keypoint near a tile's edge sees the margin, not the
  /// whole image, so the coarsest scales differ slightly from one pass.
  int tiles_x = 2;
  int tiles_y = 2;
  int tile_margin_px = 64;
  /// SIFT's first octave, as COLMAP names it: -1 (Lowe's, OpenCV's and COLMAP's default) builds the scale space
  /// on the image upsampled 2x; 0 on the image itself, which is a quarter of the pixels (features ~2.5x faster on
  /// the orbit, peak RSS 37.5 -> 23.6 MB) and gives up the finest-scale keypoints.
  int sift_first_octave = -1;
};

/// Keypoints (pixels, as detected: undistort before mapping) and their descriptors (one row each, CV_8U: ORB's
/// 32 bytes; SIFT's 128 values, bytes as Lowe's and OpenCV's are: the normalised vector times 512, saturated).
struct ImageFeatures {
  std::vector<Eigen::Vector2d> px;
  cv::Mat descriptors;
  bool binary = false;  ///< Hamming (ORB) or L2 (SIFT)
};

/// Detects up to max_features features in an 8-bit grey image, spread over the grid: each cell keeps its
/// strongest responses up to an equal share, and the unused share of sparse cells goes to the strongest of the
/// rest. SIFT runs in `sift`'s scale space, which a caller detecting many images keeps between them (allocated
/// once) and lets go after (it is one tile's, ~15 MB at 640x480). ORB allocates per image (OpenCV); neither is
/// for the streaming path.
[[nodiscard]] inline Expected<ImageFeatures> detectFeatures(const cv::Mat& gray, const FeatureOptions& options,
                                                            SiftExtractor& sift) {
  if (gray.empty() || gray.type() != CV_8UC1) return fail(Errc::kInvalidArgument, "features need an 8-bit grey image");
  if (options.max_features <= 0 || options.grid_cols <= 0 || options.grid_rows <= 0 || !(options.sift_tile_factor >= 1.0)) {
    return fail(Errc::kInvalidConfig, "feature count and grid must be positive, the SIFT tile factor at least 1");
  }
  cv::Ptr<cv::Feature2D> detector;  // ORB's, here; SIFT's per tile below (its keypoint cap is the tile's)
  if (options.kind == FeatureKind::kOrb) {
    const int detect_n = options.max_features * std::max(1, options.detect_factor);
    detector = cv::ORB::create(detect_n, 1.2f, 8, 19, 0, 2, cv::ORB::HARRIS_SCORE, 31, 10);
  }
  if (options.tiles_x <= 0 || options.tiles_y <= 0 || options.tile_margin_px < 0) {
    return fail(Errc::kInvalidConfig, "feature tiles must be positive and the margin not negative");
  }
  if (options.sift_first_octave != -1 && options.sift_first_octave != 0) {
    return fail(Errc::kInvalidConfig, "SIFT's first octave must be -1 or 0");
  }
  // Tile t: its own part `cores[t]`, detected over `rois[t]` (the part grown by the margin, clipped).
  // (ORB's pyramid is 8-bit and small: one pass.)
  const bool tiled = options.kind == FeatureKind::kSift;
  const int tiles_x = tiled ? options.tiles_x : 1, tiles_y = tiled ? options.tiles_y : 1;
  std::vector<cv::Rect> cores, rois;
  for (int ty = 0; ty < tiles_y; ++ty) {
    for (int tx = 0; tx < tiles_x; ++tx) {
      const int x0 = gray.cols * tx / tiles_x, x1 = gray.cols * (tx + 1) / tiles_x;
      const int y0 = gray.rows * ty / tiles_y, y1 = gray.rows * (ty + 1) / tiles_y;
      cores.emplace_back(x0, y0, x1 - x0, y1 - y0);
      const int m = options.tile_margin_px;
      const int rx0 = std::max(0, x0 - m), ry0 = std::max(0, y0 - m);
      rois.emplace_back(rx0, ry0, std::min(gray.cols, x1 + m) - rx0, std::min(gray.rows, y1 + m) - ry0);
    }
  }
  // SIFT per tile detects and describes in one pass over one scale space, keeping the keypoints of the tile's
  // core only (the margin is context). ORB describes only the kept ones, after the spread.
  struct Candidate {
    cv::KeyPoint kp;  // in the image's pixels
    int tile, row;    // its descriptor: row `row` of tile_descriptors[tile] (SIFT)
  };
  std::vector<Candidate> all;
  std::vector<cv::KeyPoint> tile_kps;
  std::vector<cv::Mat> tile_descriptors(rois.size());
  std::vector<SiftKeypoint> sift_kps;
  for (std::size_t t = 0; t < rois.size(); ++t) {
    if (rois[t].width < 8 || rois[t].height < 8) continue;
    tile_kps.clear();
    if (tiled) {
      const double share = static_cast<double>(rois[t].area()) / (static_cast<double>(gray.cols) * gray.rows);
      SiftOptions so;
      so.contrast = options.sift_contrast;
      so.upsample = options.sift_first_octave == -1;
      so.max_keypoints = static_cast<int>(std::ceil(options.sift_tile_factor * options.max_features * share));
      FOVEA_TRY(sift.extract(gray(rois[t]), cores[t] - rois[t].tl(), so, sift_kps, tile_descriptors[t]));
      for (const SiftKeypoint& k : sift_kps) {
        tile_kps.emplace_back(k.x_px, k.y_px, 2.0f * k.sigma_px, k.angle_rad * (180.0f / std::numbers::pi_v<float>), k.response, k.octave);
      }
    } else {
      detector->detect(gray(rois[t]), tile_kps);
    }
    for (std::size_t i = 0; i < tile_kps.size(); ++i) {
      cv::KeyPoint k = tile_kps[i];
      k.pt.x += static_cast<float>(rois[t].x);
      k.pt.y += static_cast<float>(rois[t].y);
      // Every one is in the tile's core: SIFT keeps only those (its keep rectangle), ORB's one tile is the image.
      all.push_back({k, static_cast<int>(t), static_cast<int>(i)});
    }
  }
  // Spread: sort by response, give each cell an equal quota first, then fill with the strongest left over.
  std::sort(all.begin(), all.end(), [](const Candidate& a, const Candidate& b) { return a.kp.response > b.kp.response; });
  const int cells = options.grid_cols * options.grid_rows;
  const int quota = std::max(1, options.max_features / cells);
  std::vector<int> used(static_cast<std::size_t>(cells), 0);
  std::vector<Candidate> kept, rest;
  kept.reserve(static_cast<std::size_t>(options.max_features));
  for (const Candidate& c : all) {
    const int cx = std::clamp(static_cast<int>(c.kp.pt.x * options.grid_cols / gray.cols), 0, options.grid_cols - 1);
    const int cy = std::clamp(static_cast<int>(c.kp.pt.y * options.grid_rows / gray.rows), 0, options.grid_rows - 1);
    int& u = used[static_cast<std::size_t>(cy * options.grid_cols + cx)];
    if (u < quota) {
      ++u;
      kept.push_back(c);
    } else {
      rest.push_back(c);
    }
  }
  for (const Candidate& c : rest) {
    if (static_cast<int>(kept.size()) >= options.max_features) break;
    kept.push_back(c);
  }
  ImageFeatures out;
  out.binary = options.kind == FeatureKind::kOrb;
  if (!tiled) {
    std::vector<cv::KeyPoint> kps;
    kps.reserve(kept.size());
    for (const Candidate& c : kept) kps.push_back(c.kp);
    detector->compute(gray, kps, out.descriptors);
    if (out.descriptors.rows != static_cast<int>(kept.size())) return fail(Errc::kState, "the detector dropped keypoints");
  } else if (!kept.empty()) {
    out.descriptors.create(static_cast<int>(kept.size()), tile_descriptors[static_cast<std::size_t>(kept[0].tile)].cols, CV_8U);
    for (std::size_t k = 0; k < kept.size(); ++k) {
      const cv::Mat& d = tile_descriptors[static_cast<std::size_t>(kept[k].tile)];
      if (d.type() != CV_8U || kept[k].row >= d.rows) return fail(Errc::kState, "the detector lost a tile's descriptors");
      d.row(kept[k].row).copyTo(out.descriptors.row(static_cast<int>(k)));
    }
  }
  out.px.reserve(kept.size());
  for (const Candidate& c : kept) out.px.emplace_back(c.kp.pt.x, c.kp.pt.y);
  return out;
}

/// The same, with a scale space of its own for this one image.
[[nodiscard]] inline Expected<ImageFeatures> detectFeatures(const cv::Mat& gray, const FeatureOptions& options) {
  SiftExtractor sift;
  return detectFeatures(gray, options, sift);
}

/// Squared norm of each descriptor row, in float. uint8 rows (SIFT as held) sum exactly in integers: 128 x
/// 255^2 is below 2^24, so the float is the exact value any summation order would give.
inline void descriptorSquaredNorms(const cv::Mat& D, std::vector<float>& out) {
  out.resize(static_cast<std::size_t>(D.rows));
  for (int r = 0; r < D.rows; ++r) {
    if (D.type() == CV_8U) {
      const std::uint8_t* p = D.ptr<std::uint8_t>(r);
      std::int32_t sum = 0;
      for (int k = 0; k < D.cols; ++k) sum += static_cast<std::int32_t>(p[k]) * p[k];
      out[static_cast<std::size_t>(r)] = static_cast<float>(sum);
    } else {
      const float* p = D.ptr<float>(r);
      float sum = 0;
      for (int k = 0; k < D.cols; ++k) sum += p[k] * p[k];
      out[static_cast<std::size_t>(r)] = sum;
    }
  }
}

/// What computes the L2 matching's products. All give the same bits (exact integers), so the same matches:
/// kAuto takes the fastest this CPU and these descriptors allow; the others are for tests and benchmarks, and
/// fall back to the next one down (VNNI -> AVX2 -> gemm) where they cannot run.
enum class DotsKernel : std::uint8_t {
  kAuto,
  kVnni,  ///< descriptor_dots_vnni.hpp: AVX-512 VNNI on uint8 rows
  kAvx2,  ///< descriptor_dots.hpp: AVX2 + FMA on float panels
  kGemm,  ///< cv::gemm (OpenCV's BLAS; ARM's NEON)
};

/// The kernel `wanted` resolves to on this CPU for these descriptor types.
[[nodiscard]] inline DotsKernel resolveDotsKernel(DotsKernel wanted, const cv::Mat& a, const cv::Mat& b) {
  const bool u8 = a.type() == CV_8U && b.type() == CV_8U;
  if ((wanted == DotsKernel::kAuto || wanted == DotsKernel::kVnni) && u8 && descriptorDotsVnniAvailable()) {
    return DotsKernel::kVnni;
  }
  if (wanted != DotsKernel::kGemm && descriptorDotsAvx2Available()) return DotsKernel::kAvx2;
  return DotsKernel::kGemm;
}

/// What matchFeatures works in (B's panels, a block of products, the per-row and per-column nearest): a caller
/// matching many pairs keeps one per worker, so that only its first pair allocates (a 3000-feature pair's is
/// ~1 MB by its sizes, most of it the 48-row block of products; freed and taken again per pair, it was
/// page-faulted back each time once it sat at the heap's top).
struct MatchScratch {
  std::vector<float> norms_a, norms_b, col_best, block;
  std::vector<int> col_arg, row_arg;
  std::vector<std::uint8_t> row_ok;
  DescriptorPanels panels;       // B in float panels: the AVX2 kernel
  DescriptorPanelsU8 panels_u8;  // B in uint8 panels: the VNNI kernel
  ShiftedRows shifted;           // a block of A, shifted to int8: the VNNI kernel
  cv::Mat B, A_block, dots;      // cv::gemm's
};

/// Matches descriptors of two images: nearest neighbour by Hamming or L2 distance with Lowe's ratio test
/// (`ratio`), kept only when mutual (b's nearest neighbour in a is the same feature), in `scratch`.
[[nodiscard]] inline std::vector<FeatureMatch> matchFeatures(const ImageFeatures& a, const ImageFeatures& b,
                                                             double ratio, DotsKernel kernel, MatchScratch& scratch) {
  std::vector<FeatureMatch> out;
  if (a.descriptors.empty() || b.descriptors.empty() || a.descriptors.rows < 2 || b.descriptors.rows < 2) return out;
  if (a.binary) {
    std::vector<std::vector<cv::DMatch>> ab, ba;
    cv::BFMatcher matcher(cv::NORM_HAMMING);
    matcher.knnMatch(a.descriptors, b.descriptors, ab, 2);
    matcher.knnMatch(b.descriptors, a.descriptors, ba, 1);
    for (const auto& m : ab) {
      if (m.size() < 2 || m[0].distance > ratio * m[1].distance) continue;
      const int qa = m[0].queryIdx, tb = m[0].trainIdx;
      if (ba[static_cast<std::size_t>(tb)].empty() || ba[static_cast<std::size_t>(tb)][0].trainIdx != qa) continue;
      out.push_back({qa, tb});
    }
    return out;
  }
  // Float descriptors: squared distances |a|^2 + |b|^2 - 2 a.b with the products by GEMM, then the two nearest
  // per row and the nearest per column in one pass: both directions of the mutual test from one distance
  // computation (OpenCV's brute-force matcher run twice was several times slower).
  // Descriptors are held as uint8. A pair holds, per worker: B packed in panels (AVX2: float, 1.5 MB at 3000
  // features; VNNI: uint8, 384 KB), one block of A's rows and the block's products (48 rows: 0.6 MB), so two
  // workers add at most ~5 MB to the peak, not the ~20 MB of whole float copies and their squared temporaries.
  const int rows = a.descriptors.rows, cols = b.descriptors.rows;
  std::vector<float>& nav = scratch.norms_a;
  std::vector<float>& nbv = scratch.norms_b;
  descriptorSquaredNorms(a.descriptors, nav);
  descriptorSquaredNorms(b.descriptors, nbv);
  std::vector<float>& col_best = scratch.col_best;
  std::vector<int>& col_arg = scratch.col_arg;
  std::vector<int>& row_arg = scratch.row_arg;
  std::vector<std::uint8_t>& row_ok = scratch.row_ok;
  col_best.assign(static_cast<std::size_t>(cols), std::numeric_limits<float>::max());
  col_arg.assign(static_cast<std::size_t>(cols), -1);
  row_arg.assign(static_cast<std::size_t>(rows), -1);
  row_ok.assign(static_cast<std::size_t>(rows), 0);
  const double ratio2 = ratio * ratio;
  // Blocks of rows bound the products held at once (a multiple of the kernels' six and eight rows). 48 rows'
  // products (0.6 MB at 3000 features) and B's uint8 panels fit a 1 MB L2 together; 96 rows did not (orbit
  // matching 0.27-0.28 -> 0.26 s, session 23).
  constexpr int kBlockRows = 48;
  const DotsKernel used = resolveDotsKernel(kernel, a.descriptors, b.descriptors);
  DescriptorPanels& panels = scratch.panels;
  DescriptorPanelsU8& panels_u8 = scratch.panels_u8;
  ShiftedRows& shifted = scratch.shifted;
  cv::Mat& B = scratch.B;
  std::vector<float>& block = scratch.block;
  std::size_t block_stride = 0;
  if (used == DotsKernel::kVnni) {
    packDescriptorPanelsU8(b.descriptors, panels_u8);
    block_stride = static_cast<std::size_t>(panels_u8.paddedRows());
    block.resize(static_cast<std::size_t>(vnniPaddedRowsOf(std::min(rows, kBlockRows))) * block_stride);
  } else if (used == DotsKernel::kAvx2) {
    packDescriptorPanels(b.descriptors, panels);
    block_stride = static_cast<std::size_t>(panels.paddedRows());
    block.resize(static_cast<std::size_t>(std::min(rows, kBlockRows)) * block_stride);
  } else {
    b.descriptors.convertTo(B, CV_32F);
  }
  cv::Mat& A_block = scratch.A_block;
  cv::Mat& dots = scratch.dots;
  for (int r0 = 0; r0 < rows; r0 += kBlockRows) {
    const int r1 = std::min(rows, r0 + kBlockRows);
    if (used == DotsKernel::kVnni) {
      shiftDescriptorRows(a.descriptors, r0, r1, panels_u8.groups, shifted);
      descriptorDotsVnni(shifted, panels_u8, -2.0f, block.data(), block_stride);
    } else {
      a.descriptors.rowRange(r0, r1).convertTo(A_block, CV_32F);
      if (used == DotsKernel::kAvx2) {
        descriptorDotsAvx2(A_block, panels, -2.0f, block.data(), block_stride);
      } else {
        cv::gemm(A_block, B, -2.0, cv::noArray(), 0.0, dots, cv::GEMM_2_T);
      }
    }
    const bool in_block = used != DotsKernel::kGemm;
    for (int r = r0; r < r1; ++r) {
      float* d = in_block ? block.data() + static_cast<std::size_t>(r - r0) * block_stride : dots.ptr<float>(r - r0);
      const float nr = nav[static_cast<std::size_t>(r)];
      RowNearest near = rowNearestStart();
#if FOVEA_DESCRIPTOR_DOTS_AVX2  // (the AVX2 and AVX-512 scans exist only in x86-64 builds)
      if (used == DotsKernel::kVnni) near = scanRowAvx512(d, cols, nr, nbv.data(), col_best.data(), col_arg.data(), r);
      if (used == DotsKernel::kAvx2) near = scanRowAvx2(d, cols, nr, nbv.data(), col_best.data(), col_arg.data(), r);
#endif
      if (!in_block) scanRowScalar(d, 0, cols, nr, nbv.data(), col_best.data(), col_arg.data(), r, near);
      row_arg[static_cast<std::size_t>(r)] = near.arg;
      row_ok[static_cast<std::size_t>(r)] =
          (near.arg >= 0 && std::max(near.best, 0.0f) <= ratio2 * std::max(near.second, 0.0f)) ? 1 : 0;
    }
  }
  for (int r = 0; r < rows; ++r) {
    const int c = row_arg[static_cast<std::size_t>(r)];
    if (row_ok[static_cast<std::size_t>(r)] && col_arg[static_cast<std::size_t>(c)] == r) out.push_back({r, c});
  }
  return out;
}

/// matchFeatures in scratch of its own (allocated and freed in the call).
[[nodiscard]] inline std::vector<FeatureMatch> matchFeatures(const ImageFeatures& a, const ImageFeatures& b,
                                                             double ratio = 0.8,
                                                             DotsKernel kernel = DotsKernel::kAuto) {
  MatchScratch scratch;
  return matchFeatures(a, b, ratio, kernel, scratch);
}

}  // namespace fovea::sfm
