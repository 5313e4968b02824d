// Finding the real test data (../shared/data, or $FOVEA_DATA) and skipping visibly when it is absent.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>

namespace fovea::test {

/// The data root: $FOVEA_DATA, else FOVEA_DEFAULT_DATA_DIR (the project's ../shared/data at build time).
inline std::filesystem::path dataRoot() {
  if (const char* env = std::getenv("FOVEA_DATA"); env != nullptr && *env != '\0') return env;
  return FOVEA_DEFAULT_DATA_DIR;
}

/// The path of `relative` under the data root, or empty when it does not exist.
inline std::filesystem::path dataPath(const std::string& relative) {
  std::filesystem::path p = dataRoot() / relative;
  std::error_code ec;
  return std::filesystem::exists(p, ec) ? p : std::filesystem::path{};
}

}  // namespace fovea::test

/// Declares `var` as the path of `relative` in the data folder; when missing, WARNs "SKIPPED" and returns.
#define FOVEA_REQUIRE_DATA(var, relative)                                                          \
  const std::filesystem::path var = ::fovea::test::dataPath(relative);                             \
  if (var.empty()) {                                                                               \
    WARN("SKIPPED: test data " << (relative) << " not found under " << ::fovea::test::dataRoot()   \
                               << " (set FOVEA_DATA)");                                            \
    return;                                                                                        \
  }
