// One AprilTag detection in OpenCV's pixel convention, and the counters of what the detector filtered out.
#pragma once

#include <array>
#include <cstdint>

#include "fovea/algo/geometry/camera_model.hpp"

namespace fovea::tags {

/// libapriltag places a pixel's centre at (x + 0.5, y + 0.5) (its decimation rescaling and its quad fitting
/// both use that convention); OpenCV, fovea's camera model and every fovea output put pixel centres at integer
/// coordinates. Subtracting this once, in the detector wrapper, moves libapriltag's corners into OpenCV's
/// convention. Measured on rendered tags with exactly known corners (tests/algo/tags/tag_detector_test.cpp):
/// libapriltag's raw corners sit +0.4..0.5 px off in x and y at decimate 1.
inline constexpr double kApriltagPixelOffsetPx = 0.5;

/// A tag the detector kept. Corners are in libapriltag's order (for an upright tag: bottom-left, bottom-right,
/// top-right, top-left, i.e. counter-clockwise in the image), in OpenCV's pixel convention.
struct TagDetection {
  int id = -1;
  int hamming = 0;               ///< bits corrected
  float decision_margin = 0.0F;  ///< libapriltag's mean bit-decision margin (higher is a cleaner decode)
  std::array<geo::Vec2<double>, 4> corners_px{};
  geo::Vec2<double> center_px = geo::Vec2<double>::Zero();
};

/// Why detections were not kept, for one frame. All counts are per frame.
struct DetectionCounts {
  int raw = 0;                  ///< what libapriltag returned
  int kept = 0;                 ///< in the table after every filter
  int rejected_hamming = 0;     ///< more bits corrected than allowed
  int rejected_margin = 0;      ///< decision margin below the minimum
  int rejected_edge = 0;        ///< a corner closer than edge_margin_px to the frame edge (clipped tags)
  int rejected_unknown_id = 0;  ///< ID not in the field layout
  int dropped_capacity = 0;     ///< passed every filter but the table was full
};

}  // namespace fovea::tags
