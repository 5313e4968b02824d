// Tests for RotatingLog: rotation keeps the newest lines within the cap, and a failing device is counted.
#include "fovea/fw/daemon/rotating_log.hpp"

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

namespace fs = std::filesystem;

namespace {
fs::path freshDir(const char* name) {
  fs::path dir = fs::temp_directory_path() / (std::string("fovea-") + name + "-" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}
std::size_t lineCount(const fs::path& p) {
  std::ifstream in(p);
  std::size_t n = 0;
  for (std::string line; std::getline(in, line);) ++n;
  return n;
}
}  // namespace

TEST_CASE("RotatingLog rotates at the size cap and keeps the newest files", "[fw][daemon]") {
  const fs::path dir = freshDir("log");
  const fs::path log = dir / "results.jsonl";
  fovea::fw::RotatingLog out;
  REQUIRE(out.open(log.string(), 1000, 2).has_value());
  const std::string line(99, 'x');  // 100 bytes with the newline
  for (int i = 0; i < 35; ++i) REQUIRE(out.write(line));
  out.close();
  CHECK(out.stats().lines == 35);
  CHECK(out.stats().rotations == 3);
  CHECK(fs::file_size(log) <= 1000);
  CHECK(lineCount(log) == 5);
  CHECK(lineCount(dir / "results.jsonl.1") == 10);
  CHECK(lineCount(dir / "results.jsonl.2") == 10);
  CHECK_FALSE(fs::exists(dir / "results.jsonl.3"));
  fs::remove_all(dir);
}

TEST_CASE("RotatingLog counts failed writes on a full device and goes on", "[fw][daemon]") {
  if (!fs::exists("/dev/full")) {
    WARN("SKIPPED: /dev/full is not available");
    return;
  }
  fovea::fw::RotatingLog out;
  REQUIRE(out.open("/dev/full", 1 << 20, 1).has_value());
  CHECK_FALSE(out.write("lost"));
  CHECK_FALSE(out.write("lost too"));
  CHECK(out.stats().write_errors == 2);
  CHECK(out.stats().last_errno == ENOSPC);
}

TEST_CASE("RotatingLog refuses bad settings and unopenable paths", "[fw][daemon]") {
  fovea::fw::RotatingLog out;
  CHECK_FALSE(out.open("/tmp/x.log", 0, 1).has_value());
  CHECK_FALSE(out.open("/tmp/x.log", 100, 0).has_value());
  auto bad = out.open("/nonexistent-dir/x.log", 100, 1);
  REQUIRE_FALSE(bad.has_value());
  CHECK(std::string(bad.error().contextView()).find("/nonexistent-dir/x.log") != std::string::npos);
  CHECK_FALSE(out.write("nowhere"));
}
