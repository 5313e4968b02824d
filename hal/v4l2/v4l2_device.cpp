// V4L2 device discovery and description: node resolution, QUERYCAP identity, format/size/interval enumeration.
#include "fovea/hal/v4l2/v4l2_device.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cstdlib>
#include <cstring>

#include "fovea/hal/v4l2/v4l2_controls.hpp"
#include "v4l2_util.hpp"

namespace fovea::hal::v4l2 {

std::string fourccName(std::uint32_t fourcc) {
  std::string name(4, ' ');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((fourcc >> (8 * i)) & 0xFFU);
    name[static_cast<std::size_t>(i)] = (c >= 32 && c < 127) ? c : '?';
  }
  // Big-endian variants carry bit 31; V4L2 prints them with a "-BE" suffix.
  if ((fourcc & (1U << 31)) != 0) name += "-BE";
  return name;
}

Expected<std::uint32_t> fourccFromName(std::string_view name) {
  if (name.size() != 4) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "a pixel format is four characters",
                                     "got '%.*s'", static_cast<int>(name.size()), name.data()));
  }
  return v4l2_fourcc(name[0], name[1], name[2], name[3]);
}

namespace {

// The udev link in `dir` whose target is `node`, or empty (no udev, or no link for it).
std::string linkTo(const char* dir, const std::string& node) {
  std::string found;
  DIR* d = opendir(dir);
  if (d == nullptr) return found;
  while (dirent* entry = readdir(d)) {
    if (entry->d_name[0] == '.') continue;
    const std::string path = std::string(dir) + "/" + entry->d_name;
    char resolved[PATH_MAX];
    if (realpath(path.c_str(), resolved) != nullptr && node == resolved) {
      // Several by-id links can point at one node (index0, index1); the first in name order is kept.
      if (found.empty() || path < found) found = path;
    }
  }
  closedir(d);
  return found;
}

std::string cString(const std::uint8_t* text, std::size_t capacity) {
  const auto* chars = reinterpret_cast<const char*>(text);
  return std::string(chars, strnlen(chars, capacity));
}

void addIntervals(int fd, std::uint32_t fourcc, SizeModes& size) {
  v4l2_frmivalenum ival{};
  ival.pixel_format = fourcc;
  ival.width = static_cast<std::uint32_t>(size.width_px);
  ival.height = static_cast<std::uint32_t>(size.height_px);
  for (ival.index = 0; xioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &ival) == 0; ++ival.index) {
    if (ival.type == V4L2_FRMIVAL_TYPE_DISCRETE) {
      size.intervals.push_back({ival.discrete.numerator, ival.discrete.denominator});
    } else {
      size.interval_range = true;
      size.intervals.push_back({ival.stepwise.min.numerator, ival.stepwise.min.denominator});
      size.intervals.push_back({ival.stepwise.max.numerator, ival.stepwise.max.denominator});
      break;
    }
  }
}

}  // namespace

Expected<std::string> resolveNode(std::string_view identity) {
  if (identity.empty()) return fail(Errc::kInvalidConfig, "camera identity is empty");
  std::vector<std::string> candidates;
  const std::string id(identity);
  if (id.front() == '/') {
    candidates.push_back(id);
  } else {
    candidates.push_back("/dev/v4l/by-path/" + id);
    candidates.push_back("/dev/v4l/by-id/" + id);
    candidates.push_back("/dev/" + id);
  }
  for (const auto& path : candidates) {
    char resolved[PATH_MAX];
    if (realpath(path.c_str(), resolved) == nullptr) continue;
    struct stat st{};
    if (stat(resolved, &st) != 0 || !S_ISCHR(st.st_mode)) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "camera identity is not a device node", "%s -> %s",
                                       path.c_str(), resolved));
    }
    return std::string(resolved);
  }
  return std::unexpected(makeError(Errc::kNotFound, "camera not found (unplugged, or no such by-path/by-id name)",
                                   "%s", id.c_str()));
}

Expected<int> openNode(const std::string& node) {
  const int fd = ::open(node.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd >= 0) return fd;
  const int err = errno;
  switch (err) {
    case ENOENT:
      return std::unexpected(makeError(Errc::kNotFound, "camera not found", "%s", node.c_str()));
    case EACCES:
    case EPERM:
      return std::unexpected(makeError(Errc::kIo, "permission denied opening the camera (is the user in the "
                                       "'video' group?)", "%s", node.c_str()));
    case EBUSY:
      return std::unexpected(
          makeError(Errc::kIo, "camera busy (another process has it open)", "%s", node.c_str()));
    case ENODEV:
    case ENXIO:
      return std::unexpected(makeError(Errc::kDeviceLost, "camera gone while opening it", "%s", node.c_str()));
    default:
      return std::unexpected(makeError(Errc::kIo, "cannot open camera", "%s: %s", node.c_str(), std::strerror(err)));
  }
}

Expected<CameraIdentity> queryIdentity(int fd, const std::string& node) {
  v4l2_capability cap{};
  if (xioctl(fd, VIDIOC_QUERYCAP, &cap) != 0) return ioctlError("VIDIOC_QUERYCAP", node.c_str(), errno);
  CameraIdentity identity;
  identity.node = node;
  identity.by_path = linkTo("/dev/v4l/by-path", node);
  identity.by_id = linkTo("/dev/v4l/by-id", node);
  identity.port = cString(cap.bus_info, sizeof cap.bus_info);
  identity.model = cString(cap.driver, sizeof cap.driver) + ": " + cString(cap.card, sizeof cap.card);
  return identity;
}

Status checkSameCamera(const CameraIdentity& expected, const CameraIdentity& found) {
  if (expected.model != found.model) {
    return std::unexpected(makeError(Errc::kInvalidConfig,
                                     "camera identity changed: another model is on this camera's port; refusing it "
                                     "(its calibration and settings belong to the other camera)",
                                     "expected '%s' at %s, found '%s' at %s (%s)", expected.model.c_str(),
                                     expected.port.c_str(), found.model.c_str(), found.port.c_str(),
                                     found.node.c_str()));
  }
  if (!expected.port.empty() && !found.port.empty() && expected.port != found.port) {
    return std::unexpected(makeError(Errc::kInvalidConfig,
                                     "camera identity changed: the same model on another port (identical cameras "
                                     "swapped?); refusing it",
                                     "expected '%s' at %s, found it at %s (%s)", expected.model.c_str(),
                                     expected.port.c_str(), found.port.c_str(), found.node.c_str()));
  }
  return {};
}

Expected<DeviceInfo> queryDevice(int fd, const std::string& node) {
  v4l2_capability cap{};
  if (xioctl(fd, VIDIOC_QUERYCAP, &cap) != 0) return ioctlError("VIDIOC_QUERYCAP", node.c_str(), errno);
  DeviceInfo info;
  auto identity = queryIdentity(fd, node);
  if (!identity) return std::unexpected(identity.error());
  info.identity = *identity;
  info.driver = cString(cap.driver, sizeof cap.driver);
  info.card = cString(cap.card, sizeof cap.card);
  info.bus_info = cString(cap.bus_info, sizeof cap.bus_info);
  info.driver_version = cap.version;
  info.device_caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  if ((info.device_caps & V4L2_CAP_VIDEO_CAPTURE) == 0) return info;  // metadata nodes of UVC cameras

  v4l2_fmtdesc desc{};
  desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  for (desc.index = 0; xioctl(fd, VIDIOC_ENUM_FMT, &desc) == 0; ++desc.index) {
    FormatModes format;
    format.fourcc = desc.pixelformat;
    format.description = cString(desc.description, sizeof desc.description);
    format.compressed = (desc.flags & V4L2_FMT_FLAG_COMPRESSED) != 0;
    v4l2_frmsizeenum fsize{};
    fsize.pixel_format = desc.pixelformat;
    for (fsize.index = 0; xioctl(fd, VIDIOC_ENUM_FRAMESIZES, &fsize) == 0; ++fsize.index) {
      SizeModes size;
      if (fsize.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
        size.width_px = size.max_width_px = static_cast<int>(fsize.discrete.width);
        size.height_px = size.max_height_px = static_cast<int>(fsize.discrete.height);
      } else {
        size.stepwise = true;
        size.width_px = static_cast<int>(fsize.stepwise.min_width);
        size.height_px = static_cast<int>(fsize.stepwise.min_height);
        size.max_width_px = static_cast<int>(fsize.stepwise.max_width);
        size.max_height_px = static_cast<int>(fsize.stepwise.max_height);
        size.step_width_px = static_cast<int>(fsize.stepwise.step_width);
        size.step_height_px = static_cast<int>(fsize.stepwise.step_height);
      }
      addIntervals(fd, desc.pixelformat, size);
      format.sizes.push_back(std::move(size));
      if (fsize.type != V4L2_FRMSIZE_TYPE_DISCRETE) break;
    }
    info.formats.push_back(std::move(format));
  }
  if (errno == ENODEV) return ioctlError("VIDIOC_ENUM_FMT", node.c_str(), errno);
  auto controls = queryControls(fd);
  if (!controls) return std::unexpected(controls.error());
  info.controls = std::move(*controls);
  return info;
}

std::vector<std::string> listCaptureNodes() {
  std::vector<std::string> nodes;
  DIR* d = opendir("/dev");
  if (d == nullptr) return nodes;
  while (dirent* entry = readdir(d)) {
    if (std::strncmp(entry->d_name, "video", 5) != 0) continue;
    const std::string node = std::string("/dev/") + entry->d_name;
    const int fd = ::open(node.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
      // A node we may not open is still listed: `fovea devices` then says why it cannot be read.
      if (errno == EACCES || errno == EBUSY) nodes.push_back(node);
      continue;
    }
    v4l2_capability cap{};
    if (xioctl(fd, VIDIOC_QUERYCAP, &cap) == 0) {
      const std::uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
      if ((caps & V4L2_CAP_VIDEO_CAPTURE) != 0) nodes.push_back(node);
    }
    ::close(fd);
  }
  closedir(d);
  // Natural order: video2 before video10.
  std::sort(nodes.begin(), nodes.end(), [](const std::string& a, const std::string& b) {
    return a.size() != b.size() ? a.size() < b.size() : a < b;
  });
  return nodes;
}

void printDeviceInfo(std::FILE* out, const DeviceInfo& info) {
  const auto& id = info.identity;
  std::fprintf(out, "%s: %s (driver %s %u.%u.%u)\n", id.node.c_str(), info.card.c_str(), info.driver.c_str(),
               (info.driver_version >> 16) & 0xFFU, (info.driver_version >> 8) & 0xFFU, info.driver_version & 0xFFU);
  std::fprintf(out, "  port     %s\n", id.port.c_str());
  std::fprintf(out, "  by-path  %s\n", id.by_path.empty() ? "(none: no udev link)" : id.by_path.c_str());
  std::fprintf(out, "  by-id    %s\n", id.by_id.empty() ? "(none)" : id.by_id.c_str());
  std::fprintf(out, "  model    %s\n", id.model.c_str());
  for (const auto& format : info.formats) {
    std::fprintf(out, "  format %s '%s'%s\n", fourccName(format.fourcc).c_str(), format.description.c_str(),
                 format.compressed ? " compressed" : "");
    for (const auto& size : format.sizes) {
      std::string rates;
      char buf[48];
      for (std::size_t i = 0; i < size.intervals.size(); ++i) {
        std::snprintf(buf, sizeof buf, "%s%.4g", i == 0 ? "" : (size.interval_range ? "-" : " "),
                      size.intervals[i].fps());
        rates += buf;
      }
      if (size.stepwise) {
        std::fprintf(out, "    %dx%d to %dx%d step %d/%d  fps %s\n", size.width_px, size.height_px,
                     size.max_width_px, size.max_height_px, size.step_width_px, size.step_height_px,
                     rates.empty() ? "?" : rates.c_str());
      } else {
        std::fprintf(out, "    %dx%d  fps %s\n", size.width_px, size.height_px, rates.empty() ? "?" : rates.c_str());
      }
    }
  }
  for (const auto& control : info.controls) {
    std::fprintf(out, "  control %-32s %s min %lld max %lld step %lld default %lld value %lld%s%s\n",
                 control.name.c_str(), controlTypeName(control.type), static_cast<long long>(control.minimum),
                 static_cast<long long>(control.maximum), static_cast<long long>(control.step),
                 static_cast<long long>(control.default_value), static_cast<long long>(control.value),
                 control.read_only ? " read-only" : "", control.inactive ? " inactive" : "");
  }
}

std::string supportedModesSummary(const DeviceInfo& info) {
  std::string text;
  for (const auto& format : info.formats) {
    if (!text.empty()) text += ", ";
    text += fourccName(format.fourcc);
    int w = 0, h = 0;
    for (const auto& size : format.sizes) {
      if (size.max_width_px * size.max_height_px > w * h) {
        w = size.max_width_px;
        h = size.max_height_px;
      }
    }
    if (w > 0) text += " up to " + std::to_string(w) + "x" + std::to_string(h);
  }
  return text.empty() ? "no capture formats" : text;
}

}  // namespace fovea::hal::v4l2
