// fovea_video.so: video files through OpenCV's videoio (FFmpeg), behind hal::VideoReader (video_reader.hpp).
// Loaded by fovea only when a video is replayed, so the daemon never maps videoio's ~240 libraries.
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "fovea/hal/replay/video_reader.hpp"

namespace {

// OpenCV throws cv::Exception from its backends; nothing leaves the module as an exception.
class OpenCvVideoReader final : public fovea::hal::VideoReader {
 public:
  bool open(const char* path) {
    try {
      // FFmpeg only: letting OpenCV try every backend (GStreamer, gPhoto2, image sequences) on an arbitrary
      // file prints their errors and leaks inside them (libusb device lists), and FFmpeg is what reads videos.
      return capture_.open(path, cv::CAP_FFMPEG);
    } catch (const cv::Exception&) {
      return false;
    }
  }
  bool read(cv::Mat& bgr) override {
    try {
      return capture_.read(bgr) && !bgr.empty();
    } catch (const cv::Exception&) {
      return false;
    }
  }
  bool grab() override {
    try {
      return capture_.grab();
    } catch (const cv::Exception&) {
      return false;
    }
  }
  bool seek(int index) override {
    try {
      return capture_.set(cv::CAP_PROP_POS_FRAMES, index);
    } catch (const cv::Exception&) {
      return false;
    }
  }
  [[nodiscard]] double fps() const override { return get(cv::CAP_PROP_FPS); }
  [[nodiscard]] int width() const override { return static_cast<int>(get(cv::CAP_PROP_FRAME_WIDTH)); }
  [[nodiscard]] int height() const override { return static_cast<int>(get(cv::CAP_PROP_FRAME_HEIGHT)); }

 private:
  [[nodiscard]] double get(int property) const {
    try {
      return capture_.get(property);
    } catch (const cv::Exception&) {
      return 0;
    }
  }
  cv::VideoCapture capture_;
};

}  // namespace

extern "C" __attribute__((visibility("default"))) fovea::hal::VideoReader* fovea_video_open(const char* path) {
  try {
    auto reader = std::make_unique<OpenCvVideoReader>();
    if (!reader->open(path)) return nullptr;
    return reader.release();
  } catch (...) {
    return nullptr;
  }
}
