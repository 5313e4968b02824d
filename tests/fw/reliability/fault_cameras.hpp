// Scripted cameras for the reliability fault tests: an MJPG camera whose frames go through the real decoder
// (hal/decode) and can be truncated or damaged per frame, with capture times given by a script (duplicates,
// steps backward). Like the V4L2 backend, a frame that does not decode is counted in corrupt_frames and
// acquire() fails with kBadInput for it; the next acquire() goes on.
#pragma once

#include <turbojpeg.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "fovea/hal/camera.hpp"
#include "fovea/hal/clock.hpp"
#include "fovea/hal/decode/mjpeg_decoder.hpp"

namespace fovea::test {

/// What happens to the JPEG bytes of one frame.
enum class Damage : std::uint8_t { kNone, kTruncated, kHeaderZeroed, kJunk };

class ScriptedMjpegCamera final : public hal::Camera {
 public:
  using DamageScript = std::function<Damage(std::uint64_t sequence)>;
  /// Capture time of frame `sequence` given the monotonic time it was read (default: that time).
  using TimeScript = std::function<std::int64_t(std::uint64_t sequence, std::int64_t now_us)>;

  ScriptedMjpegCamera(int width, int height, DamageScript damage = {}, TimeScript times = {})
      : width_(width), height_(height), damage_(std::move(damage)), times_(std::move(times)) {}

  int period_us = 0;  ///< > 0: paces frames at 1e6 / period_us fps

  [[nodiscard]] std::string_view name() const override { return "scripted-mjpeg"; }
  [[nodiscard]] Status open() override {
    if (!jpeg_.empty()) return {};
    auto decoder = hal::decode::MjpegDecoder::create();
    if (!decoder) return std::unexpected(decoder.error());
    decoder_.emplace(std::move(*decoder));
    std::vector<std::uint8_t> card(static_cast<std::size_t>(width_ * height_));
    for (int y = 0; y < height_; ++y)
      for (int x = 0; x < width_; ++x) card[static_cast<std::size_t>(y * width_ + x)] = static_cast<std::uint8_t>((x ^ y) * 4);
    tjhandle tj = tjInitCompress();
    unsigned char* out = nullptr;
    unsigned long size = 0;
    const int rc = tjCompress2(tj, card.data(), width_, 0, height_, TJPF_GRAY, &out, &size, TJSAMP_GRAY, 80, 0);
    tjDestroy(tj);
    if (rc != 0) return fail(Errc::kIo, "tjCompress2 failed");
    jpeg_.assign(out, out + size);
    tjFree(out);
    work_.resize(jpeg_.size());
    pixels_.assign(static_cast<std::size_t>(width_ * height_), 0);
    return {};
  }
  [[nodiscard]] Status start() override { return {}; }
  [[nodiscard]] Expected<hal::FrameLease> acquire(int /*timeout_ms*/) override {
    if (period_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(period_us));
    const std::uint64_t sequence = sequence_++;
    const Damage damage = damage_ ? damage_(sequence) : Damage::kNone;
    std::memcpy(work_.data(), jpeg_.data(), jpeg_.size());
    std::size_t size = jpeg_.size();
    switch (damage) {
      case Damage::kNone: break;
      case Damage::kTruncated: size /= 2; break;
      case Damage::kHeaderZeroed: std::memset(work_.data(), 0, 4); break;
      case Damage::kJunk:
        for (std::size_t i = 0; i < size; ++i) work_[i] = static_cast<std::uint8_t>(i * 131 + sequence);
        break;
    }
    auto decoded = decoder_->decodeGray({work_.data(), size}, MutableGrayView(pixels_.data(), width_, height_));
    if (!decoded) {
      ++stats_.corrupt_frames;
      return std::unexpected(decoded.error());
    }
    hal::Frame frame;
    frame.planes = grayPlanes(GrayView(pixels_.data(), width_, height_));
    frame.info.sequence = sequence;
    const std::int64_t now = hal::monotonicUs();
    frame.info.capture_us = times_ ? times_(sequence, now) : now;
    ++stats_.frames;
    ++good_;
    return hal::FrameLease(this, 0, frame);
  }
  void stop() override {}
  void close() override {}
  [[nodiscard]] hal::CameraStats stats() const override { return stats_; }
  /// Frames handed out (the worker's thread writes it; read after join()).
  [[nodiscard]] std::uint64_t good() const { return good_; }

 protected:
  void releaseSlot(int /*slot*/) override {}

 private:
  int width_, height_;
  DamageScript damage_;
  TimeScript times_;
  std::optional<hal::decode::MjpegDecoder> decoder_;
  std::vector<std::uint8_t> jpeg_, work_, pixels_;
  std::uint64_t sequence_ = 0;
  std::uint64_t good_ = 0;
  hal::CameraStats stats_{};
};

}  // namespace fovea::test
