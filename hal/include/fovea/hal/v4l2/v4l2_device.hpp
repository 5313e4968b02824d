// What a V4L2 capture device is and offers: node resolution (by-path, by-id), identity, formats, sizes, intervals.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::hal::v4l2 {

/// A V4L2 fourcc as its four characters ("MJPG", "YUYV", "GREY", "NV12").
[[nodiscard]] std::string fourccName(std::uint32_t fourcc);
/// The fourcc of a four-character name; kInvalidArgument unless `name` has exactly four characters.
[[nodiscard]] Expected<std::uint32_t> fourccFromName(std::string_view name);

/// A frame interval in seconds per frame, as V4L2 gives it (1/30 is 30 fps).
struct FrameInterval {
  std::uint32_t numerator = 0;
  std::uint32_t denominator = 0;
  [[nodiscard]] double fps() const { return numerator == 0 ? 0.0 : static_cast<double>(denominator) / numerator; }
  friend bool operator==(const FrameInterval&, const FrameInterval&) = default;
};

/// One frame size of a format and the intervals the driver offers at it. Stepwise and continuous sizes are kept
/// as their range (min, max, step); intervals that are a range keep only the fastest and slowest.
struct SizeModes {
  int width_px = 0, height_px = 0;          ///< the size (discrete), or the smallest size (range)
  int max_width_px = 0, max_height_px = 0;  ///< equal to width/height for a discrete size
  int step_width_px = 0, step_height_px = 0;
  bool stepwise = false;
  bool interval_range = false;  ///< the intervals are [fastest, slowest] of a continuous range
  std::vector<FrameInterval> intervals;
};

/// A pixel format the device offers, with its sizes.
struct FormatModes {
  std::uint32_t fourcc = 0;
  std::string description;  ///< the driver's name for it ("Motion-JPEG")
  bool compressed = false;
  std::vector<SizeModes> sizes;
};

/// Who a camera is. `port` tells identical cameras apart (the USB port path from VIDIOC_QUERYCAP's bus_info,
/// what /dev/v4l/by-path encodes); `model` is what is plugged in there (driver and card name). Device nodes
/// (/dev/videoN) change with plug order and are not identity.
struct CameraIdentity {
  std::string node;     ///< /dev/videoN at the time it was read
  std::string by_path;  ///< its /dev/v4l/by-path name when udev made one, else empty
  std::string by_id;    ///< its /dev/v4l/by-id name when udev made one, else empty
  std::string port;     ///< bus_info ("usb-0000:01:00.0-1.2", "platform:vivid-000")
  std::string model;    ///< "driver: card" ("uvcvideo: HD USB Camera")
};

/// One control the device offers (VIDIOC_QUERY_EXT_CTRL), named the way v4l2-ctl names it: lower case, words
/// joined by '_' ("Exposure Time, Absolute" -> "exposure_time_absolute").
struct ControlInfo {
  std::uint32_t id = 0;
  std::string name;
  std::string label;  ///< the driver's own name
  std::uint32_t type = 0;
  std::int64_t minimum = 0, maximum = 0, step = 0, default_value = 0;
  std::int64_t value = 0;  ///< current value (0 for buttons and write-only controls)
  bool read_only = false, write_only = false, inactive = false;
  std::vector<std::pair<std::int64_t, std::string>> menu;  ///< menu entries (index, name)
};

/// Everything `fovea devices` prints for one capture node.
struct DeviceInfo {
  CameraIdentity identity;
  std::string driver, card, bus_info;
  std::uint32_t driver_version = 0;
  std::uint32_t device_caps = 0;
  std::vector<FormatModes> formats;
  std::vector<ControlInfo> controls;
};

/// The device node for an identity: a node path (/dev/video0), a /dev/v4l/by-path or /dev/v4l/by-id path or
/// only their last part ("platform-xhci-hcd.0-usb-0:1.2:1.0-video-index0"). kNotFound when nothing matches.
[[nodiscard]] Expected<std::string> resolveNode(std::string_view identity);

/// Opens a capture node read-write and non-blocking. Errors: kNotFound (no such node), kIo with "permission
/// denied" (the user is not in the `video` group), kIo "device busy" (EBUSY), kDeviceLost (ENODEV).
[[nodiscard]] Expected<int> openNode(const std::string& node);

/// Reads identity, capabilities, formats, sizes, intervals and controls of an open node. Allocates.
[[nodiscard]] Expected<DeviceInfo> queryDevice(int fd, const std::string& node);

/// Identity of an open node (QUERYCAP and the udev links pointing at `node`).
[[nodiscard]] Expected<CameraIdentity> queryIdentity(int fd, const std::string& node);

/// Is `found` the camera `expected` named? The model must be the same; when both ports are known they must be
/// the same too. kInvalidConfig with both identities in the context otherwise ("another model on that port").
[[nodiscard]] Status checkSameCamera(const CameraIdentity& expected, const CameraIdentity& found);

/// Every /dev/video* node that is a video capture device, sorted by node name.
[[nodiscard]] std::vector<std::string> listCaptureNodes();

/// Prints a device's identity, formats (with sizes and rates) and controls, the text of `fovea devices`.
void printDeviceInfo(std::FILE* out, const DeviceInfo& info);

/// "YUYV 640x480, MJPG 1280x720 ..." for error messages: every format with its largest size.
[[nodiscard]] std::string supportedModesSummary(const DeviceInfo& info);

}  // namespace fovea::hal::v4l2
