// Replay of recordings, image folders and video files as a Camera, with pacing, looping and fault injection.
#include "fovea/hal/replay/replay_camera.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <span>
#include <thread>
#include <tuple>

#include "fovea/hal/clock.hpp"
#include "fovea/hal/decode/mjpeg_decoder.hpp"
#include "fovea/hal/image_file.hpp"
#include "fovea/hal/replay/video_reader.hpp"

namespace fovea::hal {
namespace fs = std::filesystem;

struct ReplayCamera::Codec {
  std::optional<decode::MjpegDecoder> jpeg;  // JPEG frames straight into the slot, no allocation (null: none)
  cv::Mat decoded;
  std::unique_ptr<VideoReader> video;  // null until a video is opened
  double video_fps = 0;
};

namespace {

bool isImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  // .bmp is listed so a folder of them is found and each frame says it is a format fovea does not read.
  return isReadableImageName(p.filename().string()) || ext == ".bmp";
}

Status parsePositive(std::string_view text, int& out, std::string_view spec) {
  auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  if (ec != std::errc() || ptr != text.data() + text.size() || out < 0) {
    return std::unexpected(makeError(Errc::kInvalidArgument,
                                     "fault: expected drop:N, corrupt:N, duplicate-ts:N or disconnect:AT:MS", "'%.*s'",
                                     static_cast<int>(spec.size()), spec.data()));
  }
  return {};
}

}  // namespace

Status addFault(FaultPlan& plan, std::string_view spec) {
  const auto colon = spec.find(':');
  const std::string_view mode = spec.substr(0, colon);
  const std::string_view arg = colon == std::string_view::npos ? std::string_view() : spec.substr(colon + 1);
  int value = 0;
  if (mode == "drop" || mode == "corrupt" || mode == "duplicate-ts") {
    FOVEA_TRY(parsePositive(arg, value, spec));
    if (value < 1) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "fault: N must be at least 1", "'%.*s'",
                                       static_cast<int>(spec.size()), spec.data()));
    }
    (mode == "drop" ? plan.drop_every : mode == "corrupt" ? plan.corrupt_every : plan.duplicate_ts_every) = value;
    return {};
  }
  if (mode == "disconnect") {
    const auto second = arg.find(':');
    if (second == std::string_view::npos) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "fault: expected disconnect:AT:MS", "'%.*s'",
                                       static_cast<int>(spec.size()), spec.data()));
    }
    FOVEA_TRY(parsePositive(arg.substr(0, second), plan.disconnect_at, spec));
    FOVEA_TRY(parsePositive(arg.substr(second + 1), plan.disconnect_ms, spec));
    return {};
  }
  return std::unexpected(makeError(Errc::kInvalidArgument,
                                   "unknown fault (drop:N, corrupt:N, duplicate-ts:N, disconnect:AT:MS)", "'%.*s'",
                                   static_cast<int>(spec.size()), spec.data()));
}

std::string_view replaySourceKindName(ReplaySourceKind kind) {
  switch (kind) {
    case ReplaySourceKind::kRecording: return "recording";
    case ReplaySourceKind::kImageFolder: return "image-folder";
    case ReplaySourceKind::kVideo: return "video";
  }
  return "recording";
}

Expected<ReplaySource> openReplaySource(const std::string& path, const std::string& camera_file) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    return std::unexpected(makeError(Errc::kNotFound, "replay source does not exist", "%s", path.c_str()));
  }
  ReplaySource source;
  source.path = path;
  if (!camera_file.empty()) {
    auto camera = readCameraJson(camera_file);
    if (!camera) return std::unexpected(camera.error());
    source.camera = *camera;
    source.has_intrinsics = true;
    source.camera_origin = camera_file;
  }
  if (fs::is_directory(path, ec)) {
    const fs::path dir(path);
    if (fs::exists(dir / "frames.csv", ec)) {
      source.kind = ReplaySourceKind::kRecording;
      if (camera_file.empty()) {
        const std::string camera_path = (dir / "camera.json").string();
        if (!fs::exists(camera_path, ec)) {
          return std::unexpected(makeError(Errc::kBadInput, "recording has no camera.json (give --camera or --calibration)",
                                           "%s", path.c_str()));
        }
        auto camera = readCameraJson(camera_path);
        if (!camera) return std::unexpected(camera.error());
        source.camera = *camera;
        source.has_intrinsics = true;
        source.camera_origin = camera_path;
      }
      auto frames = readFramesCsv((dir / "frames.csv").string());
      if (!frames) return std::unexpected(frames.error());
      source.frames = std::move(*frames);
      return source;
    }
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      if (entry.is_regular_file(ec) && isImageFile(entry.path())) names.push_back(entry.path().filename().string());
    }
    if (ec) return std::unexpected(makeError(Errc::kIo, "cannot list directory", "%s: %s", path.c_str(), ec.message().c_str()));
    if (names.empty()) {
      return std::unexpected(makeError(Errc::kBadInput,
                                       "not a recording (no frames.csv) and no images (.png .jpg .jpeg .pgm .ppm .bmp)",
                                       "%s", path.c_str()));
    }
    std::sort(names.begin(), names.end());
    source.kind = ReplaySourceKind::kImageFolder;
    if (camera_file.empty()) {
      source.camera.name = dir.filename().empty() ? "folder" : dir.filename().string();
      source.camera_origin = "none";
    }
    const double fps = source.camera.fps > 0 ? source.camera.fps : 30;
    for (std::size_t i = 0; i < names.size(); ++i) {
      source.frames.push_back(
          {static_cast<std::int64_t>(i), static_cast<std::int64_t>(static_cast<double>(i) * 1e6 / fps), names[i], 0, 0});
    }
    return source;
  }
  // Anything else that is a file: a video.
  auto capture = openVideo(path);
  if (!capture) {
    if (capture.error().code == Errc::kBadInput) {
      return std::unexpected(makeError(Errc::kBadInput, "not a recording, an image folder or a video FFmpeg can open",
                                       "%s", path.c_str()));
    }
    return std::unexpected(capture.error());
  }
  source.kind = ReplaySourceKind::kVideo;
  if (camera_file.empty()) {
    source.camera.name = fs::path(path).stem().string();
    source.camera.intrinsics.width_px = (*capture)->width();
    source.camera.intrinsics.height_px = (*capture)->height();
    const double fps = (*capture)->fps();
    if (fps > 0 && fps < 10000) source.camera.fps = fps;
    source.camera_origin = "none";
  }
  return source;
}

Expected<std::unique_ptr<ReplayCamera>> ReplayCamera::create(ReplaySource source, ReplayOptions options) {
  if (options.slots < 1 || options.slots > 64) return fail(Errc::kInvalidConfig, "replay slots must be 1..64");
  if (options.start_index < 0) return fail(Errc::kInvalidConfig, "start index must not be negative");
  if (options.stop_index >= 0 && options.stop_index < options.start_index) {
    return fail(Errc::kInvalidConfig, "stop index is before the start index");
  }
  if (source.kind != ReplaySourceKind::kVideo && options.start_index > static_cast<int>(source.frames.size())) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "start index beyond the last frame", "%d of %zu frames",
                                     options.start_index, source.frames.size()));
  }
  std::unique_ptr<ReplayCamera> camera(new ReplayCamera());
  camera->source_ = std::move(source);
  camera->options_ = options;
  camera->format_ = options.pixel_format.value_or(camera->source_.camera.pixel_format);
  if (camera->format_ != PixelFormat::kBgr8 && camera->format_ != PixelFormat::kGray8) {
    return fail(Errc::kUnsupported, "replay hands out bgr8 or gray8 frames");
  }
  camera->codec_ = std::make_unique<Codec>();
  if (auto jpeg = decode::MjpegDecoder::create()) camera->codec_->jpeg.emplace(std::move(*jpeg));
  return camera;
}

ReplayCamera::~ReplayCamera() = default;

Status ReplayCamera::open() {
  if (lost_) {
    const auto lost_ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - lost_since_).count();
    if (lost_ms < options_.faults.disconnect_ms) {
      return std::unexpected(makeError(Errc::kDeviceLost, "replay camera disconnected (fault injection)",
                                       "%s: back in %lld ms", source_.camera.name.c_str(),
                                       static_cast<long long>(options_.faults.disconnect_ms - lost_ms)));
    }
    lost_ = false;
    ++stats_.reconnects;
    opened_ = true;
    return {};
  }
  if (opened_) return {};
  width_ = source_.camera.intrinsics.width_px;
  height_ = source_.camera.intrinsics.height_px;
  if (source_.kind == ReplaySourceKind::kVideo) {
    auto video = openVideo(source_.path);
    if (!video) return std::unexpected(video.error());
    codec_->video = std::move(*video);
    codec_->video_fps = codec_->video->fps();
    if (!(codec_->video_fps > 0 && codec_->video_fps < 10000)) codec_->video_fps = source_.camera.fps;
    if (width_ <= 0 || height_ <= 0) {
      width_ = codec_->video->width();
      height_ = codec_->video->height();
    }
  } else if (width_ <= 0 || height_ <= 0) {
    // An image folder without a calibration: the first image that decodes sets the size.
    std::string first_error;
    for (const auto& f : source_.frames) {
      const std::string file = (fs::path(source_.path) / f.file).string();
      auto first = readImageFile(file, {.mode = ImageMode::kUnchanged});
      if (first) {
        width_ = first->cols;
        height_ = first->rows;
        break;
      }
      if (first_error.empty()) first_error = std::string(first.error().message) + " (" + std::string(first.error().contextView()) + ")";
    }
    if (width_ <= 0) {
      return std::unexpected(makeError(Errc::kBadInput, "no image in the folder decodes", "%s: the first says %s",
                                       source_.path.c_str(), first_error.c_str()));
    }
  }
  if (width_ <= 0 || height_ <= 0 || width_ > 16384 || height_ > 16384) {
    return std::unexpected(makeError(Errc::kBadInput, "bad frame size", "%s: %dx%d", source_.path.c_str(), width_, height_));
  }
  const std::size_t bytes = static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_) *
                            (format_ == PixelFormat::kBgr8 ? 3U : 1U);
  slots_.resize(static_cast<std::size_t>(options_.slots));
  for (auto& slot : slots_) slot.data.assign(bytes, 0);
  position_ = options_.start_index;
  if (source_.kind == ReplaySourceKind::kVideo) {
    for (int i = 0; i < options_.start_index && codec_->video->grab(); ++i) ++video_frame_;
  }
  opened_ = true;
  finished_ = false;
  return {};
}

Status ReplayCamera::start() {
  if (!opened_) return fail(Errc::kState, "replay camera not opened");
  started_ = true;
  return {};
}

void ReplayCamera::stop() { started_ = false; }

void ReplayCamera::close() {
  started_ = false;
  opened_ = false;
  if (codec_ != nullptr) codec_->video.reset();
  video_frame_ = 0;
}

void ReplayCamera::releaseSlot(int slot) {
  if (slot >= 0 && slot < static_cast<int>(slots_.size())) slots_[static_cast<std::size_t>(slot)].leased = false;
}

const RecordingFrame* ReplayCamera::frameRow(const FrameInfo& info) const {
  if (source_.kind == ReplaySourceKind::kVideo) return nullptr;
  // Recordings and image folders: source_index is the frames.csv index (frames are sorted by index).
  const auto it = std::lower_bound(source_.frames.begin(), source_.frames.end(), info.source_index,
                                   [](const RecordingFrame& f, std::int64_t v) { return f.index < v; });
  return it != source_.frames.end() && it->index == info.source_index ? &*it : nullptr;
}

std::string ReplayCamera::frameSource(const FrameInfo& info) const {
  if (source_.kind == ReplaySourceKind::kVideo) return "video:" + std::to_string(info.source_index);
  const RecordingFrame* row = frameRow(info);
  return row != nullptr ? row->file : std::string();
}

std::optional<double> ReplayCamera::robotYawDeg(const FrameInfo& info) const {
  const RecordingFrame* row = frameRow(info);
  return row != nullptr ? row->robot_yaw_deg : std::nullopt;
}

Status ReplayCamera::decodeInto(int position, Slot& slot, std::string& source, std::string& reason) {
  cv::Mat& decoded = codec_->decoded;
  if (source_.kind == ReplaySourceKind::kVideo) {
    source = "video:" + std::to_string(video_frame_);
    if (!codec_->video->read(decoded)) return fail(Errc::kNotFound, "end of video");
    if (format_ == PixelFormat::kGray8 && decoded.channels() == 3) {
      cv::cvtColor(decoded, decoded, cv::COLOR_BGR2GRAY);
    }
  } else {
    const RecordingFrame& frame = source_.frames[static_cast<std::size_t>(position)];
    source = frame.file;
    const std::string file = (fs::path(source_.path) / frame.file).string();
    std::FILE* f = std::fopen(file.c_str(), "rb");
    if (f == nullptr) {
      reason = std::string("cannot open image: ") + std::strerror(errno);
      return fail(Errc::kBadInput, "frame cannot be read");
    }
    std::fseek(f, 0, SEEK_END);
    const long size = std::ftell(f);
    std::fseek(f, 0, SEEK_SET);
    if (size <= 0) {
      std::fclose(f);
      reason = "image file is empty";
      return fail(Errc::kBadInput, "frame cannot be read");
    }
    file_bytes_.resize(static_cast<std::size_t>(size));
    const std::size_t got = std::fread(file_bytes_.data(), 1, file_bytes_.size(), f);
    std::fclose(f);
    if (got != file_bytes_.size()) {
      reason = "image file cannot be read completely";
      return fail(Errc::kBadInput, "frame cannot be read");
    }
    // JPEG (what the simulator and MJPG recordings hold): fovea's decoder, straight into the slot, as a live
    // MJPG camera decodes. Anything it refuses (other formats, progressive JPEG, damage) goes to the image-file
    // decoder (image_file.hpp), which decides whether the file decodes at all.
    if (codec_->jpeg && file_bytes_.size() >= 2 && file_bytes_[0] == 0xFF && file_bytes_[1] == 0xD8) {
      const std::span<const std::uint8_t> bytes(file_bytes_.data(), file_bytes_.size());
      auto header = codec_->jpeg->header(bytes);
      if (header && header->width_px == width_ && header->height_px == height_) {
        const Status done =
            format_ == PixelFormat::kBgr8
                ? codec_->jpeg->decodeBgr(bytes, MutableBgrView(reinterpret_cast<Bgr8*>(slot.data.data()), width_, height_))
                : codec_->jpeg->decodeGray(bytes, MutableGrayView(slot.data.data(), width_, height_));
        if (done) return {};
      }
    }
    const ImageReadOptions read{.mode = format_ == PixelFormat::kBgr8 ? ImageMode::kBgr : ImageMode::kGray};
    // The file name is the skip's source already: the decoder's context is only its detail.
    if (auto done = decodeImage(file_bytes_, read, decoded, ""); !done) {
      reason = "image cannot be decoded (" + std::string(done.error().message) + std::string(done.error().contextView()) + ")";
      return fail(Errc::kBadInput, "frame cannot be decoded");
    }
  }
  if (decoded.cols != width_ || decoded.rows != height_) {
    char text[128];
    std::snprintf(text, sizeof(text), "frame is %dx%d, the camera is %dx%d", decoded.cols, decoded.rows, width_, height_);
    reason = text;
    return fail(Errc::kBadInput, "frame has the wrong size");
  }
  const int type = format_ == PixelFormat::kBgr8 ? CV_8UC3 : CV_8UC1;
  if (decoded.type() != type) {
    reason = "frame has the wrong pixel format";
    return fail(Errc::kBadInput, "frame has the wrong pixel format");
  }
  cv::Mat dst(height_, width_, type, slot.data.data());
  decoded.copyTo(dst);
  return {};
}

Expected<FrameLease> ReplayCamera::acquire(int timeout_ms) {
  if (lost_) return std::unexpected(makeError(Errc::kDeviceLost, "replay camera disconnected (fault injection)", "%s",
                                              source_.camera.name.c_str()));
  if (!opened_ || !started_) return fail(Errc::kState, "replay camera not started");
  for (;;) {
    if (finished_) return fail(Errc::kNotFound, "end of replay");
    const bool is_video = source_.kind == ReplaySourceKind::kVideo;
    const int count = static_cast<int>(source_.frames.size());
    const int stop = options_.stop_index >= 0 ? (is_video ? options_.stop_index : std::min(options_.stop_index, count))
                                              : (is_video ? -1 : count);
    if (stop >= 0 && position_ >= stop) {
      if (!options_.loop || position_ == options_.start_index) {
        finished_ = true;
        return fail(Errc::kNotFound, "end of replay");
      }
      // Loop: capture times continue one span (plus one frame period) later.
      if (!is_video && count > 0) {
        const auto& first = source_.frames[static_cast<std::size_t>(options_.start_index)];
        const auto& last = source_.frames[static_cast<std::size_t>(stop - 1)];
        const int n = stop - options_.start_index;
        const std::int64_t span = last.capture_us - first.capture_us;
        // One more frame interval (the mean over the range) after the last frame.
        loop_offset_us_ += span + (n > 1 ? span / (n - 1) : static_cast<std::int64_t>(1e6 / source_.camera.fps));
      } else {
        codec_->video->seek(options_.start_index);
        video_frame_ = options_.start_index;
      }
      position_ = options_.start_index;
      ++replay_stats_.loops;
    }
    const int read_index = static_cast<int>(replay_stats_.positions_read);
    const FaultPlan& faults = options_.faults;
    if (faults.disconnect_at >= 0 && !disconnect_done_ && read_index == faults.disconnect_at) {
      disconnect_done_ = true;
      lost_ = true;
      opened_ = false;
      started_ = false;
      lost_since_ = std::chrono::steady_clock::now();
      ++stats_.disconnects;
      return std::unexpected(makeError(Errc::kDeviceLost, "replay camera disconnected (fault injection)", "%s at frame %d",
                                       source_.camera.name.c_str(), read_index));
    }
    int slot_index = -1;
    for (std::size_t i = 0; i < slots_.size(); ++i) {
      if (!slots_[i].leased) {
        slot_index = static_cast<int>(i);
        break;
      }
    }
    if (slot_index < 0) {
      ++stats_.timeouts;
      return fail(Errc::kTimeout, "every replay slot is leased");
    }
    // Capture time of this position (before decoding, so pacing can wait first).
    std::int64_t capture_us = 0;
    std::int64_t frame_index = 0;
    FrameInfo info;
    if (is_video) {
      frame_index = video_frame_;
      capture_us = static_cast<std::int64_t>(static_cast<double>(video_frame_) * 1e6 / codec_->video_fps) + loop_offset_us_;
    } else {
      const auto& f = source_.frames[static_cast<std::size_t>(position_)];
      frame_index = f.index;
      capture_us = f.capture_us + loop_offset_us_;
      info.exposure_us = f.exposure_us;
      info.gain = f.gain;
    }
    if (options_.realtime) {
      const auto now = std::chrono::steady_clock::now();
      if (!pace_started_) {
        pace_started_ = true;
        const std::int64_t now_local_us = monotonicUs();
        std::int64_t recorded_us = capture_us, local_us = now_local_us;
        if (options_.live_clock && options_.clock_origin) {
          std::tie(recorded_us, local_us) = options_.clock_origin->claim(capture_us, now_local_us);
        }
        pace_first_us_ = recorded_us;
        pace_start_local_us_ = local_us;
        pace_start_ = now + std::chrono::microseconds(local_us - now_local_us);  // the origin on the steady clock
      }
      const auto due = pace_start_ + std::chrono::microseconds(capture_us - pace_first_us_);
      if (options_.drop_late_after_us > 0 && now - due > std::chrono::microseconds(options_.drop_late_after_us)) {
        // The consumer fell behind: a device would have overwritten this frame. Skip it unread, as a gap in the
        // sequence numbers, like V4L2's.
        ++position_;
        if (is_video) {
          codec_->video->grab();
          ++video_frame_;
        }
        ++sequence_;
        ++stats_.driver_drops;
        continue;
      }
      if (due > now) {
        const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(due - now);
        if (wait.count() > timeout_ms) {
          std::this_thread::sleep_for(std::chrono::milliseconds(std::max(0, timeout_ms)));
          ++stats_.timeouts;
          return fail(Errc::kTimeout, "next replay frame not due yet");
        }
        std::this_thread::sleep_until(due);
      }
      if (options_.live_clock) capture_us = pace_start_local_us_ + (capture_us - pace_first_us_);
    }
    ++replay_stats_.positions_read;
    const int position = position_;
    ++position_;
    if (is_video) ++video_frame_;
    const std::uint64_t sequence = sequence_++;
    if (faults.drop_every > 0 && (read_index + 1) % faults.drop_every == 0) {
      if (is_video) codec_->video->grab();
      ++stats_.driver_drops;
      continue;
    }
    if (faults.corrupt_every > 0 && (read_index + 1) % faults.corrupt_every == 0) {
      if (is_video) codec_->video->grab();
      ++stats_.corrupt_frames;
      last_skip_ = {position, is_video ? "video:" + std::to_string(frame_index) : source_.frames[static_cast<std::size_t>(position)].file,
                    "corrupted by fault injection"};
      return fail(Errc::kBadInput, "corrupt frame (fault injection)");
    }
    Slot& slot = slots_[static_cast<std::size_t>(slot_index)];
    std::string source, reason;
    if (auto decoded = decodeInto(position, slot, source, reason); !decoded) {
      if (decoded.error().code == Errc::kNotFound && is_video) {  // the video ended
        --position_;
        if (options_.loop && position > options_.start_index) {
          options_.stop_index = position;  // now we know where it ends
          continue;
        }
        finished_ = true;
        return fail(Errc::kNotFound, "end of replay");
      }
      ++stats_.corrupt_frames;
      last_skip_ = {position, source, reason};
      return std::unexpected(decoded.error());
    }
    if (faults.duplicate_ts_every > 0 && (read_index + 1) % faults.duplicate_ts_every == 0 && have_last_capture_) {
      capture_us = last_capture_us_;
    }
    if (have_last_capture_ && capture_us == last_capture_us_) ++replay_stats_.duplicate_timestamps;
    last_capture_us_ = capture_us;
    have_last_capture_ = true;
    info.sequence = sequence;
    info.capture_us = capture_us;
    info.source_index = static_cast<std::int32_t>(frame_index);
    Frame frame;
    const GrayView plane(slot.data.data(), format_ == PixelFormat::kBgr8 ? width_ * 3 : width_, height_);
    frame.planes.format = format_;
    frame.planes.width_px = width_;
    frame.planes.height_px = height_;
    frame.planes.plane_count = 1;
    frame.planes.planes[0] = plane;
    frame.info = info;
    slot.leased = true;
    ++stats_.frames;
    return FrameLease(this, slot_index, frame);
  }
}

std::pair<std::int64_t, std::int64_t> ReplayClockOrigin::claim(std::int64_t recorded_us, std::int64_t local_us) {
  const std::lock_guard lock(mutex_);
  if (!set_) {
    set_ = true;
    recorded_us_ = recorded_us;
    local_us_ = local_us;
  }
  // Joined only by a camera on the same timeline, near the origin in both clocks: a recording of another time
  // (a replay camera beside the simulated ones) would otherwise wait for its first frame as long as the two
  // recordings' times are apart.
  const bool late = local_us - local_us_ > join_window_us_;
  const bool other_timeline = std::abs(recorded_us - recorded_us_) > join_window_us_;
  if (late || other_timeline) return {recorded_us, local_us};
  return {recorded_us_, local_us_};
}

}  // namespace fovea::hal
