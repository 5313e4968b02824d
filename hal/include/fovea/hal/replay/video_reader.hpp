// Video files for replay, read by OpenCV's videoio (FFmpeg) in a module loaded only when a video is replayed.
//
// Why a module: Debian's libopencv_videoio links GStreamer, FFmpeg, gPhoto2 and their ~240 shared libraries;
// linked into fovea they cost every process (the daemon on the board included) ~60 MB of resident memory and a
// fifth of a second at start-up. The module, fovea_video.so, is found at $FOVEA_VIDEO_MODULE, else
// <fovea's directory>/../lib/fovea/fovea_video.so (the build tree's lib/fovea/, and /usr/lib/fovea/ when
// installed from the package).
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "fovea/algo/core/error.hpp"

namespace fovea::hal {

/// An open video. Not thread-safe; one per replay camera.
class VideoReader {
 public:
  virtual ~VideoReader() = default;
  /// Decodes the next frame into `bgr` (8-bit BGR); false at the end or on an unreadable frame.
  virtual bool read(cv::Mat& bgr) = 0;
  /// Skips the next frame without decoding it; false at the end.
  virtual bool grab() = 0;
  /// Moves to frame `index` (the next read returns it); false when the stream cannot seek.
  virtual bool seek(int index) = 0;
  /// The stream's frame rate (0 when the container does not say) and frame size.
  [[nodiscard]] virtual double fps() const = 0;
  [[nodiscard]] virtual int width() const = 0;
  [[nodiscard]] virtual int height() const = 0;
};

/// Opens `path` as a video. kUnsupported when the module is missing (naming where it was looked for),
/// kBadInput when FFmpeg cannot open the file.
[[nodiscard]] Expected<std::unique_ptr<VideoReader>> openVideo(const std::string& path);

/// The module's entry point (C linkage, looked up with dlsym): a new reader, or null when the file does not open.
using VideoOpenFunction = VideoReader* (*)(const char* path);
inline constexpr const char* kVideoOpenSymbol = "fovea_video_open";

}  // namespace fovea::hal
