// Process health from procfs and getrusage; SoC temperature from the thermal zones.
#include "fovea/fw/daemon/process_health.hpp"

#include <sys/resource.h>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace fovea::fw {
namespace {

// The value in kB of a "Key:   1234 kB" line of /proc/self/status, or 0.
double statusKb(const std::string& text, const std::string& key) {
  const auto at = text.find(key + ":");
  if (at == std::string::npos) return 0;
  std::istringstream in(text.substr(at + key.size() + 1));
  double kb = 0;
  in >> kb;
  return kb;
}

}  // namespace

ProcessHealth readProcessHealth(const std::string& thermal_root) {
  ProcessHealth health;
  std::ifstream status("/proc/self/status");
  if (status) {
    std::ostringstream text;
    text << status.rdbuf();
    health.rss_mb = statusKb(text.str(), "VmRSS") / 1024.0;
    health.peak_rss_mb = statusKb(text.str(), "VmHWM") / 1024.0;
  }
  rusage usage{};
  if (getrusage(RUSAGE_SELF, &usage) == 0) {
    health.cpu_seconds = static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
                         static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec) * 1e-6;
  }
  std::error_code ec;
  for (const auto& zone : std::filesystem::directory_iterator(thermal_root, ec)) {
    if (zone.path().filename().string().rfind("thermal_zone", 0) != 0) continue;
    std::ifstream temp(zone.path() / "temp");
    long millidegrees = 0;
    if (temp >> millidegrees) {
      const double c = static_cast<double>(millidegrees) / 1000.0;
      if (!health.soc_temperature_c || c > *health.soc_temperature_c) health.soc_temperature_c = c;
    }
  }
  return health;
}

}  // namespace fovea::fw
