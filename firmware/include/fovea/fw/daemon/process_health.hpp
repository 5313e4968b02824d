// Process and board health for the daemon's health line: RSS, CPU time, SoC temperature.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

namespace fovea::fw {

struct ProcessHealth {
  double rss_mb = 0;          ///< resident set size
  double peak_rss_mb = 0;     ///< VmHWM: the largest RSS so far
  double cpu_seconds = 0;     ///< user + system CPU time of the whole process
  std::optional<double> soc_temperature_c;  ///< the hottest /sys/class/thermal zone, if the board has one
};

/// Reads /proc/self/status and getrusage; the temperature from `thermal_root` (default /sys/class/thermal,
/// overridable for tests). Fields that cannot be read are left at 0 / nullopt.
[[nodiscard]] ProcessHealth readProcessHealth(const std::string& thermal_root = "/sys/class/thermal");

}  // namespace fovea::fw
