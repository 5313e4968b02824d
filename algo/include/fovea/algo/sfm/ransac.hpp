// What fovea's own RANSAC loops share: a small seeded generator (the same answer on every run and thread
// count), distinct minimal samples, and the adaptive iteration count.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

namespace fovea::sfm {

/// SplitMix64: 64 bits of state, one multiply-xorshift chain per draw; ample for drawing sample indices.
class SampleRng {
 public:
  explicit SampleRng(std::uint64_t seed) : state_(seed) {}

  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }

  /// Uniform in [0, n) for n > 0 (Lemire's multiply-shift; the bias is below 2^-32 for any n < 2^32).
  std::uint32_t below(std::uint32_t n) {
    return static_cast<std::uint32_t>(((next() >> 32) * static_cast<std::uint64_t>(n)) >> 32);
  }

 private:
  std::uint64_t state_;
};

/// K distinct indices in [0, n), n >= K, by rejection (K is 3 or 5: a repeat is rare and cheap to redraw).
template <int K>
std::array<std::uint32_t, K> drawSample(SampleRng& rng, std::uint32_t n) {
  std::array<std::uint32_t, K> s{};
  for (std::size_t i = 0; i < K; ++i) {
    for (bool repeated = true; repeated;) {
      s[i] = rng.below(n);
      repeated = std::find(s.data(), s.data() + i, s[i]) != s.data() + i;
    }
  }
  return s;
}

/// Iterations after which a sample of `sample_size` all-inliers has been drawn with `confidence`, given the
/// best inlier fraction so far: log(1 - confidence) / log(1 - w^s), capped at `max_iterations`.
inline int ransacIterationsFor(double inlier_fraction, int sample_size, double confidence, int max_iterations) {
  const double w = std::clamp(inlier_fraction, 0.0, 1.0);
  const double all_in = std::pow(w, sample_size);
  if (all_in >= 1.0 - 1e-12) return 1;
  if (all_in <= 1e-12) return max_iterations;
  const double n = std::log(1.0 - confidence) / std::log(1.0 - all_in);
  return static_cast<int>(std::min(static_cast<double>(max_iterations), std::ceil(n)));
}

/// The winner of an MSAC search.
template <class Model>
struct MsacBest {
  Model model{};
  double score = std::numeric_limits<double>::infinity();  ///< sum over the data of min(e^2, threshold^2)
  int inliers = 0;                                          ///< data with e^2 <= threshold^2
};

/// MSAC (Torr and Zisserman 2000): minimal samples of K of the n data (fewer than K: no search), each solved by
/// `solve(sample, models)` into up to MaxModels models (it returns how many); a model scores the sum of
/// min(squared_error(model, i), thr2) over the data, a partial sum already above the best stopping early; the
/// lowest score wins, and the iteration count adapts to its inlier fraction. With `improve(best, improved)`
/// it is LO-MSAC (Chum, Matas and Kittler 2003): each new best model is handed to it, and what it writes (a model
/// fitted to the best's inliers, say) is scored the same way and replaces the best when lower (up to three rounds), so
/// the iteration count adapts to the improved model's inliers. Deterministic for a seed; fixed size, no allocation.
///
/// The search can be continued: run(m) draws until the adaptive count or m samples in all, and a later run(m2)
/// with m2 > m goes on from there and stops where a single run(m2) would have, with the same samples and the
/// same best. So a short look that decides whether a longer search is worth it costs nothing on top of it.
template <int K, class Model, int MaxModels>
class MsacSearch {
 public:
  MsacSearch(std::uint32_t n, double thr2, double confidence, std::uint64_t seed)
      : rng_(seed), n_(n), thr2_(thr2), confidence_(confidence) {}

  template <class Solve, class SquaredError, class Improve>
  const MsacBest<Model>& run(int max_iterations, Solve&& solve, SquaredError&& squared_error, Improve&& improve) {
    if (n_ < static_cast<std::uint32_t>(K)) return best_;  // no sample of K distinct data to draw
    const int cap = std::max(1, max_iterations);
    // Scores `model` into best_ if it beats it; true when it did.
    auto consider = [&](const Model& model) {
      double score = 0;
      int count = 0;
      for (std::uint32_t i = 0; i < n_ && score < best_.score; ++i) {
        const double e2 = squared_error(model, i);
        count += e2 <= thr2_ ? 1 : 0;
        score += std::min(e2, thr2_);
      }
      if (!(score < best_.score)) return false;
      best_ = {model, score, count};
      return true;
    };
    // The count a single run with this cap would have now (the cap itself until a model has inliers).
    int needed = ransacIterationsFor(static_cast<double>(best_.inliers) / n_, K, confidence_, cap);
    for (; drawn_ < needed; ++drawn_) {
      const int m = solve(drawSample<K>(rng_, n_), models_);
      for (int j = 0; j < m; ++j) {
        if (!consider(models_[static_cast<std::size_t>(j)])) continue;
        for (int round = 0; round < 3 && improve(best_.model, improved_) && consider(improved_); ++round) {
        }
        needed = ransacIterationsFor(static_cast<double>(best_.inliers) / n_, K, confidence_, cap);
      }
    }
    return best_;
  }

  int drawn() const { return drawn_; }  ///< samples drawn so far

 private:
  SampleRng rng_;
  std::uint32_t n_;
  double thr2_, confidence_;
  MsacBest<Model> best_;
  int drawn_ = 0;
  std::array<Model, MaxModels> models_{};
  Model improved_{};
};

/// One MsacSearch run from scratch.
template <int K, class Model, int MaxModels, class Solve, class SquaredError, class Improve>
MsacBest<Model> msacSearch(std::uint32_t n, double thr2, double confidence, int max_iterations, std::uint64_t seed,
                           Solve&& solve, SquaredError&& squared_error, Improve&& improve) {
  MsacSearch<K, Model, MaxModels> search(n, thr2, confidence, seed);
  return search.run(max_iterations, solve, squared_error, improve);
}

/// Plain MSAC: msacSearch without local optimisation.
template <int K, class Model, int MaxModels, class Solve, class SquaredError>
MsacBest<Model> msacSearch(std::uint32_t n, double thr2, double confidence, int max_iterations, std::uint64_t seed,
                           Solve&& solve, SquaredError&& squared_error) {
  return msacSearch<K, Model, MaxModels>(n, thr2, confidence, max_iterations, seed, solve, squared_error,
                                         [](const Model&, Model&) { return false; });
}

}  // namespace fovea::sfm
