// A size-capped log file with rotation: log.jsonl, log.jsonl.1, ... fsync'd on rotation and close.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "fovea/algo/core/error.hpp"

namespace fovea::fw {

/// Appends lines to `path`, rotating to path.1 .. path.<keep> when the file would pass `max_bytes`. Writes
/// that fail (a full disk, an I/O error) are counted and the line is lost, but nothing throws or blocks the
/// caller's thread longer than the failed write, so a full disk degrades logging, never capture. Each
/// rotation and close() fsyncs, so what was written before them survives a power cut.
class RotatingLog {
 public:
  struct Stats {
    std::uint64_t lines = 0;         ///< lines written
    std::uint64_t bytes = 0;         ///< bytes written
    std::uint64_t rotations = 0;
    std::uint64_t write_errors = 0;  ///< lines lost to failed writes
    int last_errno = 0;
  };

  RotatingLog() = default;
  RotatingLog(const RotatingLog&) = delete;
  RotatingLog& operator=(const RotatingLog&) = delete;
  ~RotatingLog() { close(); }

  /// Opens (appending) `path`; `max_bytes` per file (> 0), `keep` rotated files (>= 1).
  [[nodiscard]] Status open(const std::string& path, std::uint64_t max_bytes, int keep);

  /// Appends `line` and a newline. Returns false (and counts an error) when the write failed.
  bool write(std::string_view line);

  /// Flushes to the device (fsync).
  void sync();
  void close();

  [[nodiscard]] const Stats& stats() const { return stats_; }
  [[nodiscard]] bool isOpen() const { return fd_ >= 0; }

 private:
  bool rotate();

  std::string path_;
  std::uint64_t max_bytes_ = 0;
  int keep_ = 1;
  int fd_ = -1;
  std::uint64_t size_ = 0;
  Stats stats_{};
};

}  // namespace fovea::fw
