// V4l2Camera: one capture node configured format-first, streamed through mmap buffers leased to pipelines.
#include "fovea/hal/v4l2/v4l2_camera.hpp"

#include <linux/videodev2.h>
#include <poll.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>

#include "fovea/algo/core/assert.hpp"
#include "fovea/hal/clock.hpp"
#include "fovea/hal/decode/pixel_convert.hpp"
#include "v4l2_util.hpp"

namespace fovea::hal::v4l2 {

namespace {

constexpr std::uint32_t kGenerations = 65536;  // slot = generation * kMaxBuffers + index stays far below INT_MAX

// Formats fovea can hand out natively, and which of them it can turn into grey or BGR.
bool knownFormat(std::uint32_t fourcc) {
  return fourcc == V4L2_PIX_FMT_MJPEG || fourcc == V4L2_PIX_FMT_JPEG || fourcc == V4L2_PIX_FMT_YUYV ||
         fourcc == V4L2_PIX_FMT_GREY || fourcc == V4L2_PIX_FMT_NV12 || fourcc == V4L2_PIX_FMT_YUV420 ||
         fourcc == V4L2_PIX_FMT_BGR24;
}

bool isJpeg(std::uint32_t fourcc) { return fourcc == V4L2_PIX_FMT_MJPEG || fourcc == V4L2_PIX_FMT_JPEG; }

bool sizeOffered(const FormatModes& format, int width, int height) {
  for (const auto& size : format.sizes) {
    if (!size.stepwise) {
      if (size.width_px == width && size.height_px == height) return true;
    } else if (width >= size.width_px && width <= size.max_width_px && height >= size.height_px &&
               height <= size.max_height_px) {
      return true;
    }
  }
  return format.sizes.empty();  // a driver that does not enumerate sizes: let S_FMT decide
}

std::string sizesOf(const FormatModes& format) {
  std::string text;
  for (const auto& size : format.sizes) {
    if (text.size() > 170) {
      text += " ...";
      break;
    }
    text += (text.empty() ? "" : " ") + std::to_string(size.width_px) + "x" + std::to_string(size.height_px);
    if (size.stepwise) text += "-" + std::to_string(size.max_width_px) + "x" + std::to_string(size.max_height_px);
  }
  return text;
}

}  // namespace

Expected<FrameOutput> frameOutputFromName(std::string_view name) {
  if (name == "native") return FrameOutput::kNative;
  if (name == "gray" || name == "grey") return FrameOutput::kGray;
  if (name == "bgr") return FrameOutput::kBgr;
  return std::unexpected(makeError(Errc::kInvalidConfig, "unknown frame output (native, gray or bgr)", "'%.*s'",
                                   static_cast<int>(name.size()), name.data()));
}

V4l2Camera::V4l2Camera(V4l2Config config) : config_(std::move(config)) {}

V4l2Camera::~V4l2Camera() { close(); }

void V4l2Camera::note(std::string line) { log_.push_back(std::move(line)); }

Status V4l2Camera::lost(const char* where, int err) {
  if (!was_lost_) ++stats_.disconnects;
  was_lost_ = true;
  return std::unexpected(makeError(Errc::kDeviceLost, "camera gone (unplugged or driver reset)", "%s: %s on %s: %s",
                                   config_.name.c_str(), where, identity_.node.c_str(), std::strerror(err)));
}

Status V4l2Camera::open() {
  if (fd_ >= 0) return fail(Errc::kState, "camera already open");
  if (config_.buffer_count < 2 || config_.buffer_count > kMaxBuffers) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "buffer count must be 2..16", "%s: %d",
                                     config_.name.c_str(), config_.buffer_count));
  }
  auto fourcc = fourccFromName(config_.pixel_format);
  if (!fourcc) return std::unexpected(fourcc.error());
  fourcc_wanted_ = *fourcc;
  if (!knownFormat(fourcc_wanted_)) {
    return std::unexpected(makeError(Errc::kUnsupported, "pixel format not handled by fovea",
                                     "%s: %s (fovea reads MJPG, JPEG, YUYV, GREY, NV12, YU12, BGR3)",
                                     config_.name.c_str(), config_.pixel_format.c_str()));
  }
  if (config_.output == FrameOutput::kGray && fourcc_wanted_ == V4L2_PIX_FMT_BGR24) {
    return std::unexpected(makeError(Errc::kUnsupported, "grey output from BGR3 is not implemented", "%s",
                                     config_.name.c_str()));
  }
  if (config_.output == FrameOutput::kBgr && fourcc_wanted_ == V4L2_PIX_FMT_GREY) {
    return std::unexpected(makeError(Errc::kUnsupported, "BGR output from a GREY camera", "%s", config_.name.c_str()));
  }

  auto node = resolveNode(config_.identity);
  if (!node) return std::unexpected(node.error());
  auto fd = openNode(*node);
  if (!fd) return std::unexpected(fd.error());
  fd_ = *fd;
  auto failed = [this](Error error) -> Status {
    ::close(fd_);
    fd_ = -1;
    return std::unexpected(error);
  };

  auto info = queryDevice(fd_, *node);
  if (!info) return failed(info.error());
  if ((info->device_caps & V4L2_CAP_VIDEO_CAPTURE) == 0) {
    return failed(makeError(Errc::kUnsupported, "not a single-planar video capture node (a UVC metadata node, or "
                            "a multi-planar device)", "%s", node->c_str()));
  }
  if ((info->device_caps & V4L2_CAP_STREAMING) == 0) {
    return failed(makeError(Errc::kUnsupported, "device cannot stream through mmap buffers", "%s", node->c_str()));
  }
  // Identity: the first open learns it (or checks the board's pinned model); every later open must match it.
  if (have_identity_) {
    if (auto same = checkSameCamera(identity_, info->identity); !same) return failed(same.error());
  } else if (!config_.expected_model.empty()) {
    CameraIdentity pinned;
    pinned.model = config_.expected_model;
    pinned.port = info->identity.port;
    if (auto same = checkSameCamera(pinned, info->identity); !same) return failed(same.error());
  }
  identity_ = info->identity;
  have_identity_ = true;
  log_.clear();
  note("identity " + identity_.model + " at " + identity_.port + " (" + identity_.node +
       (identity_.by_path.empty() ? "" : ", " + identity_.by_path) + ")");

  if (auto configured = configure(*info); !configured) return failed(configured.error());
  auto controls = queryControls(fd_);  // after the format: exposure ranges depend on the frame rate
  if (!controls) return failed(controls.error());
  controls_ = std::move(*controls);
  if (auto applied = applyControls(); !applied) return failed(applied.error());

  if (config_.output != FrameOutput::kNative && isJpeg(mode_.fourcc) && !decoder_) {
    auto decoder = decode::MjpegDecoder::create();
    if (!decoder) return failed(decoder.error());
    decoder_ = std::make_unique<decode::MjpegDecoder>(std::move(*decoder));
  }
  if (was_lost_) {
    ++stats_.reconnects;
    was_lost_ = false;
  }
  return {};
}

Status V4l2Camera::configure(const DeviceInfo& info) {
  const FormatModes* format = nullptr;
  for (const auto& f : info.formats) {
    if (f.fourcc == fourcc_wanted_) format = &f;
  }
  if (format == nullptr) {
    return std::unexpected(makeError(Errc::kUnsupported, "pixel format not offered by this camera",
                                     "%s asked %s; offered: %s", config_.name.c_str(), config_.pixel_format.c_str(),
                                     supportedModesSummary(info).c_str()));
  }
  if (!sizeOffered(*format, config_.width_px, config_.height_px)) {
    return std::unexpected(makeError(Errc::kUnsupported, "frame size not offered in this pixel format",
                                     "%s asked %s %dx%d; offered: %s", config_.name.c_str(),
                                     config_.pixel_format.c_str(), config_.width_px, config_.height_px,
                                     sizesOf(*format).c_str()));
  }
  // Pixel format first: the driver matches the size against the chosen format's own list (on UVC cameras the
  // MJPG list is much longer than the YUYV one at high resolutions), so format and size go in one S_FMT with the
  // format decided, and the interval only afterwards (its list depends on format and size).
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_G_FMT, &fmt) != 0) return ioctlError("VIDIOC_G_FMT", identity_.node.c_str(), errno);
  fmt.fmt.pix.pixelformat = fourcc_wanted_;
  fmt.fmt.pix.width = static_cast<std::uint32_t>(config_.width_px);
  fmt.fmt.pix.height = static_cast<std::uint32_t>(config_.height_px);
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  fmt.fmt.pix.bytesperline = 0;  // let the driver choose its padding
  if (xioctl(fd_, VIDIOC_S_FMT, &fmt) != 0) return ioctlError("VIDIOC_S_FMT", identity_.node.c_str(), errno);
  if (fmt.fmt.pix.pixelformat != fourcc_wanted_) {
    return std::unexpected(makeError(Errc::kUnsupported, "driver refused the pixel format", "%s asked %s, got %s",
                                     config_.name.c_str(), config_.pixel_format.c_str(),
                                     fourccName(fmt.fmt.pix.pixelformat).c_str()));
  }
  mode_.fourcc = fmt.fmt.pix.pixelformat;
  mode_.width_px = static_cast<int>(fmt.fmt.pix.width);
  mode_.height_px = static_cast<int>(fmt.fmt.pix.height);
  mode_.bytes_per_line = fmt.fmt.pix.bytesperline;
  mode_.size_image = fmt.fmt.pix.sizeimage;
  char line[200];
  std::snprintf(line, sizeof line, "format %s %dx%d asked, driver chose %s %dx%d (%u bytes/line, %u bytes/frame)",
                config_.pixel_format.c_str(), config_.width_px, config_.height_px, fourccName(mode_.fourcc).c_str(),
                mode_.width_px, mode_.height_px, mode_.bytes_per_line, mode_.size_image);
  note(line);
  if (mode_.width_px != config_.width_px || mode_.height_px != config_.height_px) {
    note("note: size differs from the request; calibration for the asked size does not apply");
  }
  if (!isJpeg(mode_.fourcc) && mode_.bytes_per_line == 0) {
    return fail(Errc::kUnsupported, "driver reported no bytes per line for an uncompressed format");
  }

  frame_interval_us_ = 0;
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_G_PARM, &parm) == 0 && (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME) != 0 &&
      config_.fps > 0) {
    // 30 fps is 1/30 s; fractional rates (29.97) keep three decimals as 1000/29970.
    const double rounded = std::round(config_.fps);
    if (std::abs(config_.fps - rounded) < 1e-6) {
      parm.parm.capture.timeperframe = {1, static_cast<std::uint32_t>(rounded)};
    } else {
      parm.parm.capture.timeperframe = {1000, static_cast<std::uint32_t>(std::lround(config_.fps * 1000))};
    }
    if (xioctl(fd_, VIDIOC_S_PARM, &parm) != 0) return ioctlError("VIDIOC_S_PARM", identity_.node.c_str(), errno);
    mode_.interval = {parm.parm.capture.timeperframe.numerator, parm.parm.capture.timeperframe.denominator};
    std::snprintf(line, sizeof line, "rate %.3g fps asked, driver chose %u/%u s (%.3g fps)%s", config_.fps,
                  mode_.interval.numerator, mode_.interval.denominator, mode_.interval.fps(),
                  std::abs(mode_.interval.fps() - config_.fps) > 0.01 ? " (differs)" : "");
    note(line);
    if (mode_.interval.denominator > 0) {
      frame_interval_us_ = static_cast<std::int64_t>(mode_.interval.numerator) * 1'000'000 / mode_.interval.denominator;
    }
  } else {
    note("rate: the driver has no frame-interval setting; it runs at its own rate");
  }
  return {};
}

Status V4l2Camera::applyControls() {
  for (const auto& setting : config_.controls) {
    auto value = v4l2::setControl(fd_, controls_, setting);
    if (!value) {
      Error error = value.error();
      if (error.code == Errc::kDeviceLost) return std::unexpected(error);
      // Name the camera: the board may set the same control on several cameras.
      const Error inner = error;
      std::snprintf(error.context.data(), error.context.size(), "%.40s: %.190s", config_.name.c_str(),
                    inner.context.data());
      return std::unexpected(error);
    }
    note("control " + setting.name + " = " + std::to_string(setting.value) + ", read back " + std::to_string(*value));
  }
  return {};
}

Expected<std::int64_t> V4l2Camera::setControl(const ControlSetting& setting) {
  if (fd_ < 0) return fail(Errc::kState, "camera not open");
  return v4l2::setControl(fd_, controls_, setting);
}

Expected<std::int64_t> V4l2Camera::getControl(std::string_view name) {
  if (fd_ < 0) return fail(Errc::kState, "camera not open");
  return v4l2::getControl(fd_, controls_, name);
}

Status V4l2Camera::start() {
  if (fd_ < 0) return fail(Errc::kState, "camera not open");
  if (streaming_) return fail(Errc::kState, "camera already streaming");
  v4l2_requestbuffers req{};
  req.count = static_cast<std::uint32_t>(config_.buffer_count);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (xioctl(fd_, VIDIOC_REQBUFS, &req) != 0) {
    if (errno == ENODEV) return lost("VIDIOC_REQBUFS", errno);
    return ioctlError("VIDIOC_REQBUFS", identity_.node.c_str(), errno);
  }
  if (req.count < 2 || req.count > static_cast<std::uint32_t>(kMaxBuffers)) {
    return std::unexpected(makeError(Errc::kUnsupported, "driver gave an unusable number of buffers", "%s: %u",
                                     config_.name.c_str(), req.count));
  }
  buffer_count_ = static_cast<int>(req.count);
  const std::size_t pixels = static_cast<std::size_t>(mode_.width_px) * static_cast<std::size_t>(mode_.height_px);
  const std::size_t decoded_bytes =
      config_.output == FrameOutput::kGray ? pixels : (config_.output == FrameOutput::kBgr ? 3 * pixels : 0);
  for (int i = 0; i < buffer_count_; ++i) {
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    buf.index = static_cast<std::uint32_t>(i);
    if (xioctl(fd_, VIDIOC_QUERYBUF, &buf) != 0) {
      const int err = errno;
      stop();
      return ioctlError("VIDIOC_QUERYBUF", identity_.node.c_str(), err);
    }
    void* data = mmap(nullptr, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buf.m.offset);
    if (data == MAP_FAILED) {
      const int err = errno;
      stop();
      return std::unexpected(makeError(Errc::kIo, "cannot map a camera buffer", "%s: %s", config_.name.c_str(),
                                       std::strerror(err)));
    }
    buffers_[i].data = data;
    buffers_[i].length = buf.length;
    buffers_[i].leased = false;
    buffers_[i].decoded.resize(decoded_bytes);
    streaming_ = true;  // so that stop() unmaps what is mapped if a later step fails
    if (xioctl(fd_, VIDIOC_QBUF, &buf) != 0) {
      const int err = errno;
      stop();
      return ioctlError("VIDIOC_QBUF", identity_.node.c_str(), err);
    }
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_STREAMON, &type) != 0) {
    const int err = errno;
    stop();
    if (err == ENODEV) return lost("VIDIOC_STREAMON", err);
    return ioctlError("VIDIOC_STREAMON", identity_.node.c_str(), err);
  }
  streaming_ = true;
  have_sequence_ = false;
  generation_ = (generation_ + 1) % kGenerations;
  return {};
}

Status V4l2Camera::requeue(int index) {
  v4l2_buffer buf{};
  buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  buf.memory = V4L2_MEMORY_MMAP;
  buf.index = static_cast<std::uint32_t>(index);
  if (xioctl(fd_, VIDIOC_QBUF, &buf) != 0) {
    if (errno == ENODEV) return lost("VIDIOC_QBUF", errno);
    return ioctlError("VIDIOC_QBUF", identity_.node.c_str(), errno);
  }
  return {};
}

Expected<PlaneSet> V4l2Camera::planesOf(int index, std::size_t bytes_used) {
  const auto* data = static_cast<const std::uint8_t*>(buffers_[index].data);
  const int w = mode_.width_px;
  const int h = mode_.height_px;
  const auto stride = static_cast<std::ptrdiff_t>(mode_.bytes_per_line);
  PlaneSet native;
  if (isJpeg(mode_.fourcc)) {
    native.format = PixelFormat::kMjpeg;
    native.width_px = w;
    native.height_px = h;
    native.plane_count = 1;
    native.planes[0] = GrayView(data, static_cast<int>(bytes_used), 1);
    native.bytes = bytes_used;
  } else {
    // Uncompressed frames shorter than their layout are truncated transfers (a USB hiccup): unusable.
    const std::size_t luma_bytes = static_cast<std::size_t>(stride) * static_cast<std::size_t>(h);
    std::size_t needed = luma_bytes;
    if (mode_.fourcc == V4L2_PIX_FMT_NV12 || mode_.fourcc == V4L2_PIX_FMT_YUV420) needed = luma_bytes * 3 / 2;
    if (bytes_used < needed) {
      return std::unexpected(makeError(Errc::kBadInput, "frame shorter than its format (truncated transfer)",
                                       "%s: %zu of %zu bytes", config_.name.c_str(), bytes_used, needed));
    }
    switch (mode_.fourcc) {
      case V4L2_PIX_FMT_GREY: native = grayPlanes(GrayView(data, w, h, stride)); break;
      case V4L2_PIX_FMT_YUYV: native = decode::yuyvPlanes(data, w, h, stride); break;
      case V4L2_PIX_FMT_NV12:
        native = nv12Planes(GrayView(data, w, h, stride),
                            GrayView(data + luma_bytes, 2 * ((w + 1) / 2), (h + 1) / 2, stride));
        break;
      case V4L2_PIX_FMT_YUV420: {
        const std::ptrdiff_t chroma_stride = stride / 2;
        const std::size_t chroma_bytes = static_cast<std::size_t>(chroma_stride) * static_cast<std::size_t>(h / 2);
        native = i420Planes(GrayView(data, w, h, stride), GrayView(data + luma_bytes, w / 2, h / 2, chroma_stride),
                            GrayView(data + luma_bytes + chroma_bytes, w / 2, h / 2, chroma_stride));
        break;
      }
      case V4L2_PIX_FMT_BGR24:
        native.format = PixelFormat::kBgr8;
        native.width_px = w;
        native.height_px = h;
        native.plane_count = 1;
        native.planes[0] = GrayView(data, 3 * w, h, stride);
        break;
      default: return fail(Errc::kUnsupported, "pixel format not handled");
    }
  }
  if (config_.output == FrameOutput::kNative) return native;

  auto* out = buffers_[index].decoded.data();
  if (config_.output == FrameOutput::kGray) {
    MutableGrayView gray(out, w, h);
    Status done = native.format == PixelFormat::kMjpeg
                      ? decoder_->decodeGray({data, bytes_used}, gray)
                      : decode::toGray(native, gray);
    if (!done) return std::unexpected(done.error());
    return grayPlanes(gray);
  }
  MutableBgrView bgr(reinterpret_cast<Bgr8*>(out), w, h);
  Status done = native.format == PixelFormat::kMjpeg ? decoder_->decodeBgr({data, bytes_used}, bgr)
                                                     : decode::toBgr(native, bgr);
  if (!done) return std::unexpected(done.error());
  PlaneSet set;
  set.format = PixelFormat::kBgr8;
  set.width_px = w;
  set.height_px = h;
  set.plane_count = 1;
  set.planes[0] = GrayView(out, 3 * w, h);
  return set;
}

Expected<FrameLease> V4l2Camera::acquire(int timeout_ms) {
  if (!streaming_) return fail(Errc::kState, "camera not streaming");
  int leased = 0;
  for (int i = 0; i < buffer_count_; ++i) leased += buffers_[i].leased ? 1 : 0;
  if (leased == buffer_count_) {
    return fail(Errc::kCapacity, "every camera buffer is leased; release frames before acquiring more");
  }
  const std::int64_t deadline_us = monotonicUs() + static_cast<std::int64_t>(timeout_ms) * 1000;
  v4l2_buffer buf{};
  for (;;) {
    const std::int64_t left_us = deadline_us - monotonicUs();
    pollfd pfd{fd_, POLLIN, 0};
    const int ready = left_us <= 0 ? 0 : ::poll(&pfd, 1, static_cast<int>((left_us + 999) / 1000));
    if (ready < 0) {
      if (errno == EINTR) continue;
      return ioctlError("poll", identity_.node.c_str(), errno);
    }
    if (ready == 0) {
      ++stats_.timeouts;
      return std::unexpected(makeError(Errc::kTimeout, "no frame from the camera in time", "%s: %d ms",
                                       config_.name.c_str(), timeout_ms));
    }
    buf = {};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    if (xioctl(fd_, VIDIOC_DQBUF, &buf) == 0) break;
    const int err = errno;
    if (err == EAGAIN && (pfd.revents & (POLLERR | POLLHUP | POLLNVAL)) == 0) continue;
    if (err == ENODEV || err == ENXIO) return std::unexpected(lost("VIDIOC_DQBUF", err).error());
    // vb2 reports a stream error (EIO, POLLERR) before the device node goes away on unplug; ask the device.
    v4l2_capability cap{};
    if (xioctl(fd_, VIDIOC_QUERYCAP, &cap) != 0 && (errno == ENODEV || errno == ENXIO)) {
      return std::unexpected(lost("VIDIOC_QUERYCAP after a stream error", errno).error());
    }
    return std::unexpected(makeError(Errc::kIo, "camera stream error", "%s: VIDIOC_DQBUF: %s (poll events 0x%x)",
                                     config_.name.c_str(), std::strerror(err), static_cast<unsigned>(pfd.revents)));
  }

  const int index = static_cast<int>(buf.index);
  FOVEA_ASSERT(index >= 0 && index < buffer_count_, "driver returned a buffer index it never had");
  if (have_sequence_) {
    // Sequence numbers count every frame the driver captured; a gap is frames dropped for want of a buffer.
    const std::uint32_t gap = buf.sequence - last_sequence_ - 1U;
    if (gap < (1U << 31)) stats_.driver_drops += gap;
  }
  have_sequence_ = true;
  last_sequence_ = buf.sequence;

  if ((buf.flags & V4L2_BUF_FLAG_ERROR) != 0 || buf.bytesused == 0) {
    ++counters_.error_buffers;
    ++stats_.corrupt_frames;
    if (auto queued = requeue(index); !queued) return std::unexpected(queued.error());
    return std::unexpected(makeError(Errc::kBadInput, "driver flagged the frame as corrupt", "%s: sequence %u",
                                     config_.name.c_str(), buf.sequence));
  }
  Frame frame;
  frame.info.sequence = buf.sequence;
  if ((buf.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC) {
    frame.info.capture_us =
        static_cast<std::int64_t>(buf.timestamp.tv_sec) * 1'000'000 + static_cast<std::int64_t>(buf.timestamp.tv_usec);
    // capture_us is the start of exposure. UVC stamps that (TSTAMP_SRC_SOE); drivers stamping the end of the frame
    // (TSTAMP_SRC_EOF, also the value of "not said") are moved back one frame interval, the readout time of a
    // sensor running at that rate: an estimate, good to the exposure time.
    if ((buf.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_EOF && frame_interval_us_ > 0) {
      frame.info.capture_us -= frame_interval_us_;
      ++counters_.end_of_frame_timestamps;
    }
  } else {
    frame.info.capture_us = monotonicUs();
    ++counters_.dequeue_timestamps;
  }
  auto planes = planesOf(index, buf.bytesused);
  if (!planes) {
    ++stats_.corrupt_frames;
    if (auto queued = requeue(index); !queued) return std::unexpected(queued.error());
    return std::unexpected(planes.error());
  }
  frame.planes = *planes;
  buffers_[index].leased = true;
  ++stats_.frames;
  return FrameLease(this, static_cast<int>(generation_) * kMaxBuffers + index, frame);
}

void V4l2Camera::releaseSlot(int slot) {
  const int index = slot % kMaxBuffers;
  const auto generation = static_cast<std::uint32_t>(slot / kMaxBuffers);
  if (!streaming_ || generation != generation_ || index >= buffer_count_ || !buffers_[index].leased) return;
  buffers_[index].leased = false;
  // A failure here (the device went away) shows at the next acquire(), which has an error to return.
  (void)requeue(index);
}

void V4l2Camera::stop() {
  if (!streaming_) return;
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  (void)xioctl(fd_, VIDIOC_STREAMOFF, &type);  // fails harmlessly when the device is gone
  for (int i = 0; i < kMaxBuffers; ++i) {
    if (buffers_[i].data != nullptr) munmap(buffers_[i].data, buffers_[i].length);
    buffers_[i].data = nullptr;
    buffers_[i].length = 0;
    buffers_[i].leased = false;
  }
  v4l2_requestbuffers req{};
  req.count = 0;
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  (void)xioctl(fd_, VIDIOC_REQBUFS, &req);
  buffer_count_ = 0;
  streaming_ = false;
}

void V4l2Camera::close() {
  stop();
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

}  // namespace fovea::hal::v4l2
