// V4L2 controls by name: find, range-check, set and read back (exposure, gain, white balance, power line, ...).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/hal/v4l2/v4l2_device.hpp"

namespace fovea::hal::v4l2 {

/// A requested control value from a board file: `name` as listed by queryControls ("brightness",
/// "auto_exposure", "exposure_time_absolute", "white_balance_automatic", "power_line_frequency").
struct ControlSetting {
  std::string name;
  std::int64_t value = 0;
  friend bool operator==(const ControlSetting&, const ControlSetting&) = default;
};

/// v4l2-ctl's name of a control label: lower case, runs of other characters become one '_'.
[[nodiscard]] std::string controlName(std::string_view label);

/// Every control of an open node (user, camera and other classes), with current values. Allocates.
[[nodiscard]] Expected<std::vector<ControlInfo>> queryControls(int fd);

/// Sets `setting` after checking it against the control's range, step and menu, then reads it back.
/// Returns the value the driver holds afterwards (drivers may round). Errors: kNotFound (no control of that
/// name; the context lists a few that exist), kInvalidConfig (outside [min, max], off-step, not a menu entry,
/// read-only), kDeviceLost (ENODEV), kIo (the driver refused: EBUSY while streaming, EACCES when inactive).
[[nodiscard]] Expected<std::int64_t> setControl(int fd, const std::vector<ControlInfo>& controls,
                                                const ControlSetting& setting);

/// Reads a control's current value by name.
[[nodiscard]] Expected<std::int64_t> getControl(int fd, const std::vector<ControlInfo>& controls,
                                                std::string_view name);

/// The control called `name`, or nullptr.
[[nodiscard]] const ControlInfo* findControl(const std::vector<ControlInfo>& controls, std::string_view name);

}  // namespace fovea::hal::v4l2
