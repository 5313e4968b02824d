// A fresh temporary folder for one test, removed with everything in it when the test ends.
#pragma once

#include <filesystem>
#include <random>
#include <string>
#include <system_error>

namespace fovea::test {

struct TempDir {
  std::filesystem::path path;
  /// `<tmp>/fovea_<name>_<random>`: tests running in parallel (ctest -j) never share one.
  explicit TempDir(const std::string& name) {
    path = std::filesystem::temp_directory_path() / ("fovea_" + name + "_" + std::to_string(std::random_device{}()));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
};

}  // namespace fovea::test
