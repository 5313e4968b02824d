// A fixed-size latency histogram (log-spaced buckets) for p50/p99 without storing samples or allocating.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>

namespace fovea::fw {

/// Records durations in microseconds into kBuckets log-spaced buckets from 1 us to ~100 s, 8 buckets per
/// octave, so a percentile is exact to within 9 % (one bucket's width) and recording is O(1) with no
/// allocation. Single writer; readers copy it (it is plain data).
class LatencyHistogram {
 public:
  static constexpr int kBucketsPerOctave = 8;
  static constexpr int kOctaves = 27;  // 2^27 us = 134 s: longer than any frame can take
  static constexpr int kBuckets = kBucketsPerOctave * kOctaves;

  void record(std::int64_t duration_us) {
    ++counts_[static_cast<std::size_t>(bucketOf(duration_us))];
    ++total_;
    if (duration_us > max_us_) max_us_ = duration_us;
  }

  void reset() { *this = LatencyHistogram(); }

  [[nodiscard]] std::uint64_t count() const { return total_; }
  [[nodiscard]] std::int64_t maxUs() const { return max_us_; }

  /// The duration below which a fraction `q` (0..1) of the samples fall: the upper edge of the bucket that
  /// holds the q-quantile, clamped to the largest sample seen. 0 when empty.
  [[nodiscard]] std::int64_t quantileUs(double q) const {
    if (total_ == 0) return 0;
    const auto rank = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(total_)));
    std::uint64_t seen = 0;
    for (int b = 0; b < kBuckets; ++b) {
      seen += counts_[static_cast<std::size_t>(b)];
      if (seen >= rank && seen > 0) {
        if (b == kBuckets - 1) return max_us_;  // the overflow bucket has no upper edge
        const auto edge = static_cast<std::int64_t>(std::ceil(upperEdgeUs(b)));
        return edge < max_us_ ? edge : max_us_;
      }
    }
    return max_us_;
  }

 private:
  static int bucketOf(std::int64_t us) {
    if (us <= 1) return 0;
    const int b = static_cast<int>(std::log2(static_cast<double>(us)) * kBucketsPerOctave);
    return b < kBuckets ? b : kBuckets - 1;
  }
  static double upperEdgeUs(int bucket) { return std::exp2(static_cast<double>(bucket + 1) / kBucketsPerOctave); }

  std::array<std::uint64_t, kBuckets> counts_{};
  std::uint64_t total_ = 0;
  std::int64_t max_us_ = 0;
};

}  // namespace fovea::fw
