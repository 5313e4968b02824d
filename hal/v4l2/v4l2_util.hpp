// Private helpers of the V4L2 backend: ioctl with EINTR retry and errno translated once into fovea errors.
#pragma once

#include <sys/ioctl.h>

#include <cerrno>
#include <cstdint>
#include <cstring>

#include "fovea/algo/core/error.hpp"

namespace fovea::hal::v4l2 {

/// ioctl that retries when a signal interrupted it.
inline int xioctl(int fd, unsigned long request, void* arg) {
  int rc = 0;
  do {
    rc = ::ioctl(fd, request, arg);
  } while (rc != 0 && errno == EINTR);
  return rc;
}

/// The fovea error for a failed ioctl. ENODEV and ENXIO mean the device is gone; EIO does not (UVC returns it
/// for a transient transfer error), so it stays kIo.
inline std::unexpected<Error> ioctlError(const char* call, const char* where, int err) {
  switch (err) {
    case ENODEV:
    case ENXIO:
      return std::unexpected(makeError(Errc::kDeviceLost, "camera gone (unplugged or driver reset)", "%s on %s: %s",
                                       call, where, std::strerror(err)));
    case EBUSY:
      return std::unexpected(makeError(Errc::kIo, "camera busy (another process is streaming from it)",
                                       "%s on %s", call, where));
    case EACCES:
    case EPERM:
      return std::unexpected(makeError(Errc::kIo, "permission denied (is the user in the 'video' group?)",
                                       "%s on %s", call, where));
    case ENOTTY:
    case ENOSYS:  // qemu-user answers every VIDIOC_* so: no V4L2 here
    case EINVAL:
      return std::unexpected(makeError(Errc::kUnsupported, "the driver does not support this request", "%s on %s: %s",
                                       call, where, std::strerror(err)));
    default:
      return std::unexpected(makeError(Errc::kIo, "V4L2 request failed", "%s on %s: %s", call, where,
                                       std::strerror(err)));
  }
}

/// Short name of a V4L2 control type ("int", "bool", "menu", "button").
const char* controlTypeName(std::uint32_t type);

}  // namespace fovea::hal::v4l2
