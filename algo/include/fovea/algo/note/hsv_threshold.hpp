// HSV colour thresholding in OpenCV's 8-bit convention (H 0-179, S and V 0-255), with wrapped hue ranges for reds.
#pragma once

#include <array>
#include <cstdint>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"

namespace fovea::note {

/// An inclusive HSV box in OpenCV's 8-bit convention (cv::cvtColor COLOR_BGR2HSV, then cv::inRange):
/// hue in half-degrees 0-179, saturation and value 0-255. A hue range with h_low > h_high is the wrapped
/// range h >= h_low or h <= h_high (reds straddle 0). Ints, not bytes, so out-of-range input can be reported.
struct HsvRange {
  int h_low = 3, s_low = 90, v_low = 111;      // the seed team's range (FRC 639, 2024)
  int h_high = 17, s_high = 255, v_high = 255;

  friend bool operator==(const HsvRange&, const HsvRange&) = default;
};

/// kInvalidConfig when a bound is outside its channel's domain or a saturation/value range is empty.
[[nodiscard]] inline Status validate(const HsvRange& r) {
  const auto inside = [](int v, int hi) { return v >= 0 && v <= hi; };
  if (!inside(r.h_low, 179) || !inside(r.h_high, 179)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "hue bounds must be in 0-179 (OpenCV's convention)",
                                     "h_low %d, h_high %d", r.h_low, r.h_high));
  }
  if (!inside(r.s_low, 255) || !inside(r.s_high, 255) || !inside(r.v_low, 255) || !inside(r.v_high, 255)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "saturation and value bounds must be in 0-255",
                                     "s %d-%d, v %d-%d", r.s_low, r.s_high, r.v_low, r.v_high));
  }
  if (r.s_low > r.s_high || r.v_low > r.v_high) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "saturation or value range is empty (low > high)",
                                     "s %d-%d, v %d-%d", r.s_low, r.s_high, r.v_low, r.v_high));
  }
  return {};
}

/// Classifies 8-bit BGR colours against an HsvRange with the same integer arithmetic as OpenCV's 8-bit
/// BGR->HSV conversion (fixed point with 12 fractional bits: S = round(255 * (V - min) / V),
/// H = round(30 * delta / (V - min)) + 0, 60 or 120 by the channel holding the maximum, +180 when negative), so a
/// pixel passes here exactly when cv::inRange on cv::cvtColor's output passes it. The tables are built in the
/// constructor (2 KiB, no allocation).
class HsvClassifier {
 public:
  HsvClassifier() : HsvClassifier(HsvRange{}) {}
  /// The range must have passed validate(); outside it the tables clamp.
  explicit HsvClassifier(const HsvRange& range) : range_(range) {
    constexpr int kShift = 12;
    sdiv_[0] = 0;
    hdiv_[0] = 0;
    for (int i = 1; i < 256; ++i) {
      // round-to-nearest of (255 << 12) / i and (180 << 12) / (6 i), as the fixed-point tables of OpenCV's 8-bit path
      sdiv_[i] = static_cast<std::int32_t>((255.0 * (1 << kShift)) / i + 0.5);
      hdiv_[i] = static_cast<std::int32_t>((180.0 * (1 << kShift)) / (6.0 * i) + 0.5);
    }
    wrapped_ = range.h_low > range.h_high;
  }

  [[nodiscard]] const HsvRange& range() const { return range_; }

  /// The OpenCV 8-bit HSV triple of a BGR colour.
  struct Hsv {
    int h, s, v;
  };
  [[nodiscard]] Hsv toHsv(int b, int g, int r) const {
    const int v = max3(b, g, r);
    const int diff = v - min3(b, g, r);
    const int s = (diff * sdiv_[v] + (1 << 11)) >> 12;
    return {hue(b, g, r, v, diff), s, v};
  }

  /// True when the colour lies in the range. Cheapest tests first: V, then S, then the hue arithmetic.
  [[nodiscard]] bool contains(int b, int g, int r) const {
    const int v = max3(b, g, r);
    if (v < range_.v_low || v > range_.v_high) return false;
    const int diff = v - min3(b, g, r);
    const int s = (diff * sdiv_[v] + (1 << 11)) >> 12;
    if (s < range_.s_low || s > range_.s_high) return false;
    const int h = hue(b, g, r, v, diff);
    return wrapped_ ? (h >= range_.h_low || h <= range_.h_high) : (h >= range_.h_low && h <= range_.h_high);
  }

 private:
  static int max3(int a, int b, int c) { return a > b ? (a > c ? a : c) : (b > c ? b : c); }
  static int min3(int a, int b, int c) { return a < b ? (a < c ? a : c) : (b < c ? b : c); }

  [[nodiscard]] int hue(int b, int g, int r, int v, int diff) const {
    int num;
    if (v == r) {
      num = g - b;  // 0 deg sector
    } else if (v == g) {
      num = b - r + 2 * diff;  // 120 deg sector (60 in half-degrees), folded into one fixed-point division
    } else {
      num = r - g + 4 * diff;  // 240 deg sector
    }
    int h = (num * hdiv_[diff] + (1 << 11)) >> 12;
    if (h < 0) h += 180;
    return h;
  }

  HsvRange range_;
  bool wrapped_ = false;
  std::array<std::int32_t, 256> sdiv_{};
  std::array<std::int32_t, 256> hdiv_{};
};

}  // namespace fovea::note
