// RotatingLog: POSIX file writes with rotation, fsync on rotation and close, counted failures.
#include "fovea/fw/daemon/rotating_log.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace fovea::fw {

Status RotatingLog::open(const std::string& path, std::uint64_t max_bytes, int keep) {
  if (max_bytes == 0) return fail(Errc::kInvalidConfig, "log size cap must be positive");
  if (keep < 1) return fail(Errc::kInvalidConfig, "log must keep at least one rotated file");
  close();
  path_ = path;
  max_bytes_ = max_bytes;
  keep_ = keep;
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    return std::unexpected(makeError(Errc::kIo, "cannot open log file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  struct stat st{};
  size_ = ::fstat(fd_, &st) == 0 ? static_cast<std::uint64_t>(st.st_size) : 0;
  return {};
}

bool RotatingLog::write(std::string_view line) {
  if (fd_ < 0) {
    ++stats_.write_errors;
    return false;
  }
  const std::uint64_t need = line.size() + 1;
  if (size_ > 0 && size_ + need > max_bytes_ && !rotate()) {
    ++stats_.write_errors;
    return false;
  }
  char newline = '\n';
  iovec parts[2] = {{const_cast<char*>(line.data()), line.size()}, {&newline, 1}};
  const ssize_t written = ::writev(fd_, parts, 2);
  if (written != static_cast<ssize_t>(need)) {
    stats_.last_errno = written < 0 ? errno : ENOSPC;  // a short write means the device is full
    ++stats_.write_errors;
    if (written > 0) size_ += static_cast<std::uint64_t>(written);
    return false;
  }
  size_ += need;
  ++stats_.lines;
  stats_.bytes += need;
  return true;
}

bool RotatingLog::rotate() {
  ::fsync(fd_);
  ::close(fd_);
  fd_ = -1;
  // path.<keep-1> -> path.<keep>, ..., path -> path.1; the oldest falls off the end.
  for (int i = keep_ - 1; i >= 1; --i) {
    const std::string from = path_ + "." + std::to_string(i);
    const std::string to = path_ + "." + std::to_string(i + 1);
    std::rename(from.c_str(), to.c_str());
  }
  std::rename(path_.c_str(), (path_ + ".1").c_str());
  fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    stats_.last_errno = errno;
    return false;
  }
  size_ = 0;
  ++stats_.rotations;
  return true;
}

void RotatingLog::sync() {
  if (fd_ >= 0) ::fsync(fd_);
}

void RotatingLog::close() {
  if (fd_ >= 0) {
    ::fsync(fd_);
    ::close(fd_);
    fd_ = -1;
  }
}

}  // namespace fovea::fw
