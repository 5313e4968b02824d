#include "fovea/fw/progress.hpp"

#include <unistd.h>

#include <algorithm>
#include <utility>

namespace fovea::fw {

ProgressLine::ProgressLine(std::string command, std::FILE* out, bool terminal,
                           std::optional<std::chrono::steady_clock::duration> every)
    : command_(std::move(command)),
      out_(out),
      terminal_(terminal),
      every_(every      ? *every
             : terminal ? std::chrono::steady_clock::duration(std::chrono::milliseconds(100))
                        : std::chrono::steady_clock::duration(std::chrono::seconds(10))) {}

ProgressLine::ProgressLine(std::string command)
    : ProgressLine(std::move(command), stderr, ::isatty(STDERR_FILENO) == 1) {}

void ProgressLine::update(std::string_view stage, std::int64_t done, std::int64_t total) {
  const std::lock_guard lock(mutex_);
  const bool new_stage = stage != stage_;
  if (new_stage) stage_ = stage;
  const auto now = std::chrono::steady_clock::now();
  if (!new_stage && now - last_print_ < every_) return;
  last_print_ = now;
  print(stage, done, total);
}

void ProgressLine::print(std::string_view stage, std::int64_t done, std::int64_t total) {
  const int name_len = static_cast<int>(stage.size());
  if (terminal_) std::fputc('\r', out_);
  if (total > 0) {
    std::fprintf(out_, "%s: %.*s %lld/%lld (%lld %%)", command_.c_str(), name_len, stage.data(),
                 static_cast<long long>(done), static_cast<long long>(total),
                 static_cast<long long>(100 * std::min(done, total) / total));
  } else {
    std::fprintf(out_, "%s: %.*s %lld", command_.c_str(), name_len, stage.data(), static_cast<long long>(done));
  }
  // A terminal's line: erase what a longer line before left to the right ("\033[K"), no newline.
  std::fputs(terminal_ ? "\033[K" : "\n", out_);
  std::fflush(out_);
  drawn_ = terminal_;
}

void ProgressLine::finish() {
  const std::lock_guard lock(mutex_);
  if (!drawn_) return;
  std::fputs("\r\033[K", out_);
  std::fflush(out_);
  drawn_ = false;
}

}  // namespace fovea::fw
