// Statistics every benchmark reports the same way: the median of its samples, and their spread as half the
// interquartile range (robust to the odd slow sample on a shared machine, unlike a standard deviation).
#pragma once

#include <algorithm>
#include <vector>

namespace fovea::bench {

/// The q-quantile (0..1) of `v`, by the nearest rank; 0 for no samples.
inline double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

inline double median(const std::vector<double>& v) { return quantile(v, 0.5); }

/// Half the interquartile range: the typical distance of a sample from the median.
inline double spread(const std::vector<double>& v) { return 0.5 * (quantile(v, 0.75) - quantile(v, 0.25)); }

}  // namespace fovea::bench
