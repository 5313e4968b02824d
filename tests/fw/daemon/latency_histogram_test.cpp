// Tests for the daemon's latency histogram against exact percentiles of random samples.
#include "fovea/fw/daemon/latency_histogram.hpp"

#include <algorithm>
#include <catch2/catch.hpp>
#include <random>
#include <vector>

#include "support/alloc_counter.hpp"

TEST_CASE("Latency percentiles are within one bucket of the exact ones", "[fw][daemon]") {
  std::mt19937 rng(42);
  std::lognormal_distribution<double> dist(std::log(8000.0), 0.6);  // ~8 ms frames with a long tail
  fovea::fw::LatencyHistogram h;
  std::vector<std::int64_t> samples;
  for (int i = 0; i < 20000; ++i) {
    const auto us = static_cast<std::int64_t>(dist(rng));
    samples.push_back(us);
    h.record(us);
  }
  std::sort(samples.begin(), samples.end());
  for (double q : {0.5, 0.9, 0.99}) {
    INFO("q = " << q);
    const auto exact = static_cast<double>(samples[static_cast<std::size_t>(q * samples.size()) - 1]);
    const auto approx = static_cast<double>(h.quantileUs(q));
    CHECK(approx >= exact * 0.999);
    CHECK(approx <= exact * 1.10);  // one bucket is 2^(1/8) = 9 % wide
  }
  CHECK(h.count() == 20000);
  CHECK(h.maxUs() == samples.back());
}

TEST_CASE("An empty histogram reports zero and extremes are clamped", "[fw][daemon]") {
  fovea::fw::LatencyHistogram h;
  CHECK(h.quantileUs(0.99) == 0);
  h.record(0);
  h.record(-5);
  h.record(std::int64_t{1} << 40);
  CHECK(h.count() == 3);
  CHECK(h.quantileUs(1.0) == std::int64_t{1} << 40);
}

TEST_CASE("Recording latencies does not allocate", "[fw][daemon][nomalloc]") {
  fovea::fw::LatencyHistogram h;
  fovea::test::AllocGuard guard;
  for (int i = 0; i < 10000; ++i) h.record(i * 37 % 50000);
  CHECK(h.quantileUs(0.5) > 0);
  CHECK(guard.counts().allocations == 0);
}
