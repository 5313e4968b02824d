// LibcameraCamera: CameraManager, one stream, FrameBufferAllocator, reused requests, SensorTimestamp, controls.
#include "fovea/hal/libcamera/libcamera_camera.hpp"

#include <sys/mman.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <libcamera/libcamera.h>
#include <mutex>

#include "fovea/hal/clock.hpp"

namespace fovea::hal::libcam {

namespace lc = libcamera;

namespace {

constexpr int kMaxBuffers = 16;  // as V4L2: four usual, sixteen for slow consumers

struct FormatMap {
  const char* name;
  lc::PixelFormat format;
  PixelFormat fovea;
};

// libcamera's RGB888 is DRM's: B, G, R in memory, fovea's kBgr8.
const FormatMap kFormats[] = {
    {"R8", lc::formats::R8, PixelFormat::kGray8},       {"YUYV", lc::formats::YUYV, PixelFormat::kYuyv},
    {"NV12", lc::formats::NV12, PixelFormat::kNv12},    {"YUV420", lc::formats::YUV420, PixelFormat::kI420},
    {"RGB888", lc::formats::RGB888, PixelFormat::kBgr8},
};

// libcamera allows one CameraManager per process (constructing a second is fatal: it aborts). Every camera and
// the lister share this one, started by the first user and stopped when the last lets go. A new one waits until
// the old one, released on another thread, is gone.
std::mutex g_manager_mutex;
std::condition_variable g_manager_gone;
std::weak_ptr<lc::CameraManager> g_manager;
bool g_manager_alive = false;

Expected<std::shared_ptr<lc::CameraManager>> sharedManager() {
  std::shared_ptr<lc::CameraManager> failed;  // declared first: released after the lock
  std::unique_lock lock(g_manager_mutex);
  if (auto running = g_manager.lock()) return running;
  g_manager_gone.wait(lock, [] { return !g_manager_alive; });
  g_manager_alive = true;
  std::shared_ptr<lc::CameraManager> manager(new lc::CameraManager, [](lc::CameraManager* m) {
    m->stop();
    delete m;
    {
      std::lock_guard inner(g_manager_mutex);
      g_manager_alive = false;
    }
    g_manager_gone.notify_all();
  });
  if (const int rc = manager->start(); rc != 0) {
    failed = std::move(manager);
    lock.unlock();
    return std::unexpected(makeError(Errc::kIo, "libcamera camera manager did not start", "error %d", rc));
  }
  g_manager = manager;
  return manager;
}

}  // namespace

struct LibcameraCamera::Impl {
  std::shared_ptr<lc::CameraManager> manager;
  std::shared_ptr<lc::Camera> camera;
  std::unique_ptr<lc::CameraConfiguration> configuration;
  std::unique_ptr<lc::FrameBufferAllocator> allocator;
  lc::Stream* stream = nullptr;
  std::vector<std::unique_ptr<lc::Request>> requests;
  struct Mapping {
    std::uint8_t* base[3] = {nullptr, nullptr, nullptr};
    std::size_t length[3] = {0, 0, 0};
    unsigned int offset[3] = {0, 0, 0};
    int planes = 0;
  };
  Mapping mappings[kMaxBuffers];
  bool acquired = false;
  bool started = false;
  PixelFormat fovea_format = PixelFormat::kGray8;

  // Completed requests from libcamera's thread to acquire(): a fixed ring under a mutex (no allocation).
  std::mutex mutex;
  std::condition_variable ready;
  lc::Request* done[kMaxBuffers] = {};
  int head = 0, count = 0;
  bool leased[kMaxBuffers] = {};
  std::atomic<bool> disconnected{false};
  bool lost_counted = false;
  bool have_sequence = false;
  unsigned int last_sequence = 0;
  CameraStats stats;

  void onRequestCompleted(lc::Request* request) {
    {
      std::lock_guard lock(mutex);
      if (count < kMaxBuffers) {
        done[(head + count) % kMaxBuffers] = request;
        ++count;
      }
    }
    ready.notify_one();
  }
  void onDisconnected() {
    disconnected = true;
    ready.notify_one();
  }
};

LibcameraCamera::LibcameraCamera(LibcameraConfig config) : config_(std::move(config)) {}

LibcameraCamera::~LibcameraCamera() { close(); }

const std::string& LibcameraCamera::cameraId() const {
  static const std::string kNone;
  return impl_ && impl_->camera ? impl_->camera->id() : kNone;
}

CameraStats LibcameraCamera::stats() const { return impl_ ? impl_->stats : saved_stats_; }

Expected<std::vector<std::string>> listLibcameraCameras() {
  auto manager = sharedManager();
  if (!manager) return std::unexpected(manager.error());
  std::vector<std::string> ids;
  for (const auto& camera : (*manager)->cameras()) ids.push_back(camera->id());
  return ids;
}

Status LibcameraCamera::open() {
  if (impl_) return fail(Errc::kState, "camera already open");
  const FormatMap* format = nullptr;
  for (const auto& f : kFormats) {
    if (config_.pixel_format == f.name) format = &f;
  }
  if (format == nullptr) {
    return std::unexpected(makeError(Errc::kUnsupported, "pixel format not handled by fovea's libcamera backend",
                                     "%s: %s (R8, YUYV, NV12, YUV420, RGB888)", config_.name.c_str(),
                                     config_.pixel_format.c_str()));
  }
  if (config_.buffer_count < 2 || config_.buffer_count > kMaxBuffers) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "buffer count must be 2..16", "%s: %d",
                                     config_.name.c_str(), config_.buffer_count));
  }
  auto impl = std::make_unique<Impl>();
  impl->stats = saved_stats_;  // counters span reopens
  impl->fovea_format = format->fovea;
  auto manager = sharedManager();
  if (!manager) return std::unexpected(manager.error());
  impl->manager = std::move(*manager);
  auto cameras = impl->manager->cameras();
  if (config_.camera_id.empty()) {
    if (!cameras.empty()) impl->camera = cameras.front();
  } else {
    impl->camera = impl->manager->get(config_.camera_id);
  }
  if (!impl->camera) {
    std::string found;
    for (const auto& c : cameras) found += (found.empty() ? "" : ", ") + c->id();
    return std::unexpected(makeError(Errc::kNotFound, "libcamera has no such camera", "%s: '%s'; found: %s",
                                     config_.name.c_str(), config_.camera_id.c_str(),
                                     found.empty() ? "none" : found.c_str()));
  }
  if (impl->camera->acquire() != 0) {
    return std::unexpected(makeError(Errc::kIo, "camera busy (another process has acquired it)", "%s: %s",
                                     config_.name.c_str(), impl->camera->id().c_str()));
  }
  impl->acquired = true;
  Impl* raw = impl.get();
  impl->camera->disconnected.connect(raw, &Impl::onDisconnected);

  impl->configuration = impl->camera->generateConfiguration({lc::StreamRole::VideoRecording});
  if (!impl->configuration || impl->configuration->empty()) {
    impl->camera->release();
    return fail(Errc::kUnsupported, "libcamera offers no video stream for this camera");
  }
  lc::StreamConfiguration& stream_config = impl->configuration->at(0);
  stream_config.pixelFormat = format->format;
  stream_config.size = lc::Size(static_cast<unsigned>(config_.width_px), static_cast<unsigned>(config_.height_px));
  stream_config.bufferCount = static_cast<unsigned>(config_.buffer_count);
  const auto status = impl->configuration->validate();
  if (status == lc::CameraConfiguration::Invalid) {
    impl->camera->release();
    return std::unexpected(makeError(Errc::kUnsupported, "libcamera rejected the stream configuration", "%s: %s",
                                     config_.name.c_str(), stream_config.toString().c_str()));
  }
  if (stream_config.pixelFormat != format->format || stream_config.bufferCount > kMaxBuffers) {
    impl->camera->release();
    return std::unexpected(makeError(Errc::kUnsupported, "libcamera adjusted the stream to a format fovea cannot use",
                                     "%s: asked %s, got %s", config_.name.c_str(), config_.pixel_format.c_str(),
                                     stream_config.toString().c_str()));
  }
  mode_.pixel_format = stream_config.pixelFormat.toString();
  mode_.width_px = static_cast<int>(stream_config.size.width);
  mode_.height_px = static_cast<int>(stream_config.size.height);
  mode_.stride_bytes = stream_config.stride;
  mode_.buffer_count = stream_config.bufferCount;
  mode_.adjusted = status == lc::CameraConfiguration::Adjusted;
  if (impl->camera->configure(impl->configuration.get()) != 0) {
    impl->camera->release();
    return fail(Errc::kIo, "libcamera could not configure the camera");
  }
  impl->stream = stream_config.stream();
  impl->allocator = std::make_unique<lc::FrameBufferAllocator>(impl->camera);
  if (impl->allocator->allocate(impl->stream) < 0) {
    impl->camera->release();
    return fail(Errc::kIo, "libcamera could not allocate frame buffers");
  }
  const auto& buffers = impl->allocator->buffers(impl->stream);
  for (std::size_t i = 0; i < buffers.size() && i < kMaxBuffers; ++i) {
    auto request = impl->camera->createRequest(i);
    if (!request || request->addBuffer(impl->stream, buffers[i].get()) != 0) {
      impl->camera->release();
      return fail(Errc::kIo, "libcamera could not create a request");
    }
    auto& map = impl->mappings[i];
    const auto& planes = buffers[i]->planes();
    map.planes = static_cast<int>(std::min<std::size_t>(planes.size(), 3));
    for (int p = 0; p < map.planes; ++p) {
      // Map from the start of the dmabuf: plane offsets need not be page-aligned.
      map.length[p] = planes[p].offset + planes[p].length;
      map.offset[p] = planes[p].offset;
      void* base = mmap(nullptr, map.length[p], PROT_READ, MAP_SHARED, planes[p].fd.get(), 0);
      if (base == MAP_FAILED) {
        impl->camera->release();
        return fail(Errc::kIo, "cannot map a libcamera frame buffer");
      }
      map.base[p] = static_cast<std::uint8_t*>(base);
    }
    impl->requests.push_back(std::move(request));
  }
  impl->camera->requestCompleted.connect(raw, &Impl::onRequestCompleted);
  if (impl->stats.disconnects > impl->stats.reconnects) ++impl->stats.reconnects;
  impl_ = std::move(impl);
  return {};
}

Status LibcameraCamera::start() {
  if (!impl_) return fail(Errc::kState, "camera not open");
  if (impl_->started) return fail(Errc::kState, "camera already streaming");
  lc::ControlList controls(lc::controls::controls);
  controls.set(lc::controls::AeEnable, config_.exposure_us <= 0);
  if (config_.exposure_us > 0) controls.set(lc::controls::ExposureTime, static_cast<std::int32_t>(config_.exposure_us));
  if (config_.analogue_gain > 0) controls.set(lc::controls::AnalogueGain, config_.analogue_gain);
  if (config_.fps > 0 && impl_->camera->controls().count(&lc::controls::FrameDurationLimits) != 0) {
    // Both limits at one frame period: the AGC then trades exposure, not frame rate.
    const auto period_us = static_cast<std::int64_t>(1e6 / config_.fps);
    controls.set(lc::controls::FrameDurationLimits, lc::Span<const std::int64_t, 2>({period_us, period_us}));
  }
  if (impl_->camera->start(&controls) != 0) return fail(Errc::kIo, "libcamera could not start the camera");
  impl_->started = true;
  impl_->have_sequence = false;
  for (auto& request : impl_->requests) {
    if (impl_->camera->queueRequest(request.get()) != 0) {
      stop();
      return fail(Errc::kIo, "libcamera refused a request");
    }
  }
  return {};
}

Expected<FrameLease> LibcameraCamera::acquire(int timeout_ms) {
  if (!impl_ || !impl_->started) return fail(Errc::kState, "camera not streaming");
  lc::Request* request = nullptr;
  {
    std::unique_lock lock(impl_->mutex);
    const bool got = impl_->ready.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                                           [&] { return impl_->count > 0 || impl_->disconnected.load(); });
    if (impl_->disconnected) {
      if (!impl_->lost_counted) ++impl_->stats.disconnects;
      impl_->lost_counted = true;
      return std::unexpected(makeError(Errc::kDeviceLost, "camera gone (libcamera disconnected signal)", "%s: %s",
                                       config_.name.c_str(), impl_->camera->id().c_str()));
    }
    if (!got) {
      ++impl_->stats.timeouts;
      return std::unexpected(makeError(Errc::kTimeout, "no frame from the camera in time", "%s: %d ms",
                                       config_.name.c_str(), timeout_ms));
    }
    request = impl_->done[impl_->head];
    impl_->head = (impl_->head + 1) % kMaxBuffers;
    --impl_->count;
  }
  const auto index = static_cast<int>(request->cookie());
  lc::FrameBuffer* buffer = request->findBuffer(impl_->stream);
  if (request->status() != lc::Request::RequestComplete || buffer == nullptr ||
      buffer->metadata().status != lc::FrameMetadata::FrameSuccess) {
    ++impl_->stats.corrupt_frames;
    releaseSlot(index);
    return std::unexpected(makeError(Errc::kBadInput, "libcamera request failed or was cancelled", "%s",
                                     config_.name.c_str()));
  }
  const auto& metadata = buffer->metadata();
  if (impl_->have_sequence) {
    const unsigned int gap = metadata.sequence - impl_->last_sequence - 1U;
    if (gap < (1U << 31)) impl_->stats.driver_drops += gap;
  }
  impl_->have_sequence = true;
  impl_->last_sequence = metadata.sequence;

  Frame frame;
  frame.info.sequence = metadata.sequence;
  const auto sensor_ns = request->metadata().get(lc::controls::SensorTimestamp);
  frame.info.capture_us = static_cast<std::int64_t>((sensor_ns ? static_cast<std::uint64_t>(*sensor_ns)
                                                               : metadata.timestamp) / 1000);
  if (const auto exposure = request->metadata().get(lc::controls::ExposureTime)) frame.info.exposure_us = *exposure;
  if (const auto gain = request->metadata().get(lc::controls::AnalogueGain)) frame.info.gain = *gain;

  const auto& map = impl_->mappings[index];
  const int w = mode_.width_px, h = mode_.height_px;
  const auto stride = static_cast<std::ptrdiff_t>(mode_.stride_bytes);
  const std::uint8_t* p0 = map.base[0] + map.offset[0];
  // Single-dmabuf layouts put later planes at offsets of the same fd; multi-planar ones give each its own plane.
  auto planeAt = [&](int plane, std::size_t fallback_offset) -> const std::uint8_t* {
    return plane < map.planes ? map.base[plane] + map.offset[plane] : p0 + fallback_offset;
  };
  const std::size_t luma = static_cast<std::size_t>(stride) * static_cast<std::size_t>(h);
  switch (impl_->fovea_format) {
    case PixelFormat::kGray8: frame.planes = grayPlanes(GrayView(p0, w, h, stride)); break;
    case PixelFormat::kNv12:
      frame.planes = nv12Planes(GrayView(p0, w, h, stride), GrayView(planeAt(1, luma), w, h / 2, stride));
      break;
    case PixelFormat::kI420:
      frame.planes = i420Planes(GrayView(p0, w, h, stride), GrayView(planeAt(1, luma), w / 2, h / 2, stride / 2),
                                GrayView(planeAt(2, luma + luma / 4), w / 2, h / 2, stride / 2));
      break;
    default:  // YUYV and RGB888: one packed plane
      frame.planes.format = impl_->fovea_format;
      frame.planes.width_px = w;
      frame.planes.height_px = h;
      frame.planes.plane_count = 1;
      frame.planes.planes[0] = GrayView(p0, impl_->fovea_format == PixelFormat::kYuyv ? 2 * w : 3 * w, h, stride);
      break;
  }
  impl_->leased[index] = true;
  ++impl_->stats.frames;
  return FrameLease(this, index, frame);
}

void LibcameraCamera::releaseSlot(int slot) {
  if (!impl_ || !impl_->started || slot < 0 || slot >= static_cast<int>(impl_->requests.size())) return;
  impl_->leased[slot] = false;
  lc::Request* request = impl_->requests[static_cast<std::size_t>(slot)].get();
  request->reuse(lc::Request::ReuseBuffers);
  (void)impl_->camera->queueRequest(request);  // fails only when stopping or gone: acquire() reports that
}

void LibcameraCamera::stop() {
  if (!impl_ || !impl_->started) return;
  impl_->started = false;
  impl_->camera->stop();  // completes every queued request as cancelled, on this thread
  std::lock_guard lock(impl_->mutex);
  impl_->count = 0;
  impl_->head = 0;
}

void LibcameraCamera::close() {
  if (!impl_) return;
  stop();
  for (auto& map : impl_->mappings) {
    for (int p = 0; p < map.planes; ++p) munmap(map.base[p], map.length[p]);
    map.planes = 0;
  }
  impl_->requests.clear();
  if (impl_->allocator && impl_->stream != nullptr) impl_->allocator->free(impl_->stream);
  impl_->allocator.reset();
  if (impl_->acquired) impl_->camera->release();
  impl_->configuration.reset();
  impl_->camera.reset();
  impl_->manager.reset();  // the last camera out stops the manager
  saved_stats_ = impl_->stats;
  impl_.reset();
}

}  // namespace fovea::hal::libcam
