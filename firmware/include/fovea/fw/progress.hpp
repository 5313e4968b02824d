// The progress line of a long command (fovea sfm, replay, sim): how far it got, on stderr, apart from the
// results on stdout. On a terminal it is one line rewritten in place and cleared at the end. In a log (not a
// terminal) it prints a line when a stage starts and then at most one every 10 s, so a log shows where a long
// run was without a line per item, and a short run adds a line per stage.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>

namespace fovea::fw {

class ProgressLine {
 public:
  /// `command` prefixes each line ("fovea sfm"). `terminal`: one line rewritten in place (isatty on `out`),
  /// redrawn at most every `every` (default 100 ms); else a line per stage and then at most one every `every`
  /// (default 10 s). A zero interval shows every update.
  ProgressLine(std::string command, std::FILE* out, bool terminal,
               std::optional<std::chrono::steady_clock::duration> every = std::nullopt);
  /// On stderr, a terminal when stderr is one.
  explicit ProgressLine(std::string command);
  ProgressLine(const ProgressLine&) = delete;
  ProgressLine& operator=(const ProgressLine&) = delete;
  ~ProgressLine() { finish(); }

  /// `done` of `total` items of `stage` ("features", "matching"); total <= 0 when unknown. Any thread may call
  /// it. A new stage is shown at once.
  void update(std::string_view stage, std::int64_t done, std::int64_t total);
  /// Clears a terminal's line (the results print after it); a log keeps its lines. Idempotent.
  void finish();

 private:
  void print(std::string_view stage, std::int64_t done, std::int64_t total);

  std::string command_;
  std::FILE* out_;
  bool terminal_;
  std::mutex mutex_;
  std::string stage_;
  std::chrono::steady_clock::duration every_;
  bool drawn_ = false;  // a terminal's line is on screen
  std::chrono::steady_clock::time_point last_print_{};
};

}  // namespace fovea::fw
