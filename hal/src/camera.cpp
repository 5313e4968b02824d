// FrameLease's out-of-line part: the hand-back to the owning camera.
#include "fovea/hal/camera.hpp"

namespace fovea::hal {

void FrameLease::release() {
  if (owner_ != nullptr) {
    Camera* owner = std::exchange(owner_, nullptr);
    owner->releaseSlot(slot_);
  }
}

}  // namespace fovea::hal
