// The progress line: a log gets a line per stage and then one per interval, a terminal one line redrawn in place
// and cleared at the end, and lines from several threads never interleave.
#include "fovea/fw/progress.hpp"

#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

// Everything written to `f` so far.
std::string contents(std::FILE* f) {
  std::fflush(f);
  std::rewind(f);
  std::string text;
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, f)) > 0;) text.append(buf, n);
  std::fseek(f, 0, SEEK_END);
  return text;
}

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

}  // namespace

TEST_CASE("A log's progress has a line per stage, then one per interval", "[fw][progress]") {
  std::FILE* f = std::tmpfile();
  REQUIRE(f != nullptr);
  {
    fovea::fw::ProgressLine progress("fovea sfm", f, false, std::chrono::hours(1));
    for (int i = 0; i <= 20; ++i) progress.update("features", i, 20);
    for (int i = 0; i <= 5; ++i) progress.update("matching", i, 5);
    progress.update("registering", 3, 0);  // a stage of unknown length: no percentage
    progress.finish();                     // a log keeps its lines
  }
  CHECK(contents(f) == "fovea sfm: features 0/20 (0 %)\nfovea sfm: matching 0/5 (0 %)\nfovea sfm: registering 3\n");
  std::fclose(f);

  f = std::tmpfile();
  REQUIRE(f != nullptr);
  {
    fovea::fw::ProgressLine progress("fovea replay", f, false, std::chrono::steady_clock::duration::zero());
    for (int i = 1; i <= 4; ++i) progress.update("frames", i, 4);
  }
  CHECK(lines(contents(f)) ==
        std::vector<std::string>{"fovea replay: frames 1/4 (25 %)", "fovea replay: frames 2/4 (50 %)",
                                 "fovea replay: frames 3/4 (75 %)", "fovea replay: frames 4/4 (100 %)"});
  std::fclose(f);
}

TEST_CASE("A terminal's progress is one line in place, cleared at the end", "[fw][progress]") {
  std::FILE* f = std::tmpfile();
  REQUIRE(f != nullptr);
  {
    fovea::fw::ProgressLine progress("fovea sim", f, true, std::chrono::hours(1));
    progress.update("rendering", 1, 300);
    progress.update("rendering", 2, 300);  // within the interval of the last draw: not drawn
    progress.update("writing", 7, 9);      // a new stage: drawn at once
    progress.finish();
    progress.finish();  // once only
  }                     // and not again by the destructor
  CHECK(contents(f) == "\rfovea sim: rendering 1/300 (0 %)\033[K\rfovea sim: writing 7/9 (77 %)\033[K\r\033[K");
  std::fclose(f);

  f = std::tmpfile();
  REQUIRE(f != nullptr);
  { fovea::fw::ProgressLine progress("fovea sim", f, true); }  // nothing drawn: nothing to clear
  CHECK(contents(f).empty());
  std::fclose(f);
}

TEST_CASE("Progress lines from several threads never interleave", "[fw][progress]") {
  std::FILE* f = std::tmpfile();
  REQUIRE(f != nullptr);
  constexpr int kThreads = 4, kEach = 500;
  {
    fovea::fw::ProgressLine progress("fovea sfm", f, false, std::chrono::steady_clock::duration::zero());
    std::vector<std::thread> workers;
    for (int t = 0; t < kThreads; ++t) {
      workers.emplace_back([&progress] {
        for (int i = 0; i < kEach; ++i) progress.update("matching", i, kEach);
      });
    }
    for (auto& w : workers) w.join();
  }
  const auto got = lines(contents(f));
  CHECK(got.size() == static_cast<std::size_t>(kThreads * kEach));
  int malformed = 0;
  for (const auto& line : got) {
    int done = -1, total = -1, percent = -1;
    if (std::sscanf(line.c_str(), "fovea sfm: matching %d/%d (%d %%)", &done, &total, &percent) != 3 ||
        total != kEach || percent != 100 * done / kEach) {
      ++malformed;
    }
  }
  CHECK(malformed == 0);
  std::fclose(f);
}
