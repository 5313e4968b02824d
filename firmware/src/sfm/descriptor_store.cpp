#include "sfm/descriptor_store.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>

namespace fovea::fw::sfm {
namespace {

std::string tempDirectory() {
  const char* t = std::getenv("TMPDIR");
  return t != nullptr && *t != '\0' ? t : "/tmp";
}

// pwrite/pread move at most what they were asked for; `io` (either of them) is called until all of it has
// moved, or fails.
template <class Io, class Byte>
bool transferAll(Io io, int fd, Byte* p, std::size_t n, std::uint64_t at) {
  while (n > 0) {
    const ssize_t done = io(fd, p, n, static_cast<off_t>(at));
    if (done < 0 && errno == EINTR) continue;
    if (done <= 0) return false;
    p += done;
    n -= static_cast<std::size_t>(done);
    at += static_cast<std::uint64_t>(done);
  }
  return true;
}

}  // namespace

DescriptorStore::DescriptorStore(DescriptorStore&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)), entries_(std::move(other.entries_)), end_(other.end_) {}

DescriptorStore& DescriptorStore::operator=(DescriptorStore&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(other.fd_, -1);
    entries_ = std::move(other.entries_);
    end_ = other.end_;
  }
  return *this;
}

DescriptorStore::~DescriptorStore() {
  if (fd_ >= 0) ::close(fd_);
}

Expected<DescriptorStore> DescriptorStore::create(int images) {
  const std::string dir = tempDirectory();
  std::string path = dir + "/fovea-sfm-descriptors-XXXXXX";
  const int fd = ::mkstemp(path.data());
  if (fd < 0) {
    return std::unexpected(makeError(Errc::kIo, "cannot create the temporary descriptor file", "in %s: %s (set TMPDIR)",
                                     dir.c_str(), std::strerror(errno)));
  }
  ::unlink(path.c_str());
  DescriptorStore s;
  s.fd_ = fd;
  s.entries_.assign(static_cast<std::size_t>(std::max(0, images)), Entry{});
  return s;
}

Status DescriptorStore::put(int image, const cv::Mat& descriptors) {
  if (image < 0 || image >= static_cast<int>(entries_.size())) {
    return fail(Errc::kInvalidArgument, "descriptor store: unknown image");
  }
  const cv::Mat d = descriptors.isContinuous() ? descriptors : descriptors.clone();
  const std::size_t n = d.total() * d.elemSize();
  std::uint64_t at = 0;
  {
    const std::lock_guard lock(mutex_);
    at = end_;
    end_ += n;
  }
  if (n > 0 && !transferAll(::pwrite, fd_, static_cast<const std::uint8_t*>(d.data), n, at)) {
    return std::unexpected(makeError(Errc::kIo, "cannot write descriptors to the temporary file",
                                     "%zu bytes in %s: %s (a full disk? set TMPDIR)", n, tempDirectory().c_str(),
                                     std::strerror(errno)));
  }
  const std::lock_guard lock(mutex_);
  entries_[static_cast<std::size_t>(image)] = Entry{at, d.rows, d.cols, d.type(), true};
  return {};
}

Status DescriptorStore::get(int image, cv::Mat& out) const {
  Entry e;
  {
    const std::lock_guard lock(mutex_);
    if (image < 0 || image >= static_cast<int>(entries_.size()) || !entries_[static_cast<std::size_t>(image)].stored) {
      return fail(Errc::kInvalidArgument, "descriptor store: image not stored");
    }
    e = entries_[static_cast<std::size_t>(image)];
  }
  out.create(e.rows, e.cols, e.type);
  const std::size_t n = out.total() * out.elemSize();
  if (n > 0 && !transferAll(::pread, fd_, out.data, n, e.offset)) {
    return std::unexpected(makeError(Errc::kIo, "cannot read descriptors back from the temporary file", "image %d: %s",
                                     image, std::strerror(errno)));
  }
  return {};
}

}  // namespace fovea::fw::sfm
