// A pose as the NT4 record carries it (nt4/snapshot.hpp depends on nothing, so the conversion lives here, for
// every pipeline's fillPublished).
#pragma once

#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/fw/nt4/snapshot.hpp"

namespace fovea::fw {

inline nt4::Transform3 transform3(const geo::Pose3d& T) {
  const auto q = T.quaternionWxyz();
  return {T.t.x(), T.t.y(), T.t.z(), q[0], q[1], q[2], q[3]};
}

}  // namespace fovea::fw
