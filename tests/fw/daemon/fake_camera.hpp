// A scriptable in-memory camera and a counting pipeline for daemon tests (no files, no devices).
#pragma once

#include <atomic>
#include <chrono>
#include <cstring>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "fovea/fw/pipeline.hpp"
#include "fovea/hal/camera.hpp"
#include "fovea/hal/clock.hpp"

namespace fovea::test {

/// Hands out gray frames from a buffer allocated at open(), uniform gray unless `fill` draws each one. `lose_at`
/// makes acquire() report the device lost at that frame number, after which open() fails `failed_reopens` times
/// before it succeeds. Frames carry no source_index, as a live camera's.
class FakeCamera final : public hal::Camera {
 public:
  int period_us = 0;  ///< > 0: acquire() paces frames like a camera at 1e6 / period_us fps
  /// Draws frame `sequence` into the width x height buffer (set before the daemon starts; camera thread only).
  std::function<void(std::uint64_t sequence, std::vector<std::uint8_t>& pixels)> fill;
  explicit FakeCamera(int width = 64, int height = 48) : width_(width), height_(height) {}

  std::atomic<int> lose_at{-1};
  std::atomic<int> failed_reopens{0};
  std::atomic<int> opens{0};
  std::atomic<int> absent_opens{0};  ///< open() fails kNotFound this many times first (unplugged at boot)

  [[nodiscard]] std::string_view name() const override { return "fake"; }
  [[nodiscard]] Status open() override {
    ++opens;
    if (absent_opens.load() > 0) {
      --absent_opens;
      return fail(Errc::kNotFound, "fake camera not plugged in");
    }
    if (lost_ && failed_reopens.load() > 0) {
      --failed_reopens;
      return fail(Errc::kDeviceLost, "fake device absent");
    }
    lost_ = false;
    if (pixels_.empty()) pixels_.assign(static_cast<std::size_t>(width_ * height_), 128);
    return {};
  }
  [[nodiscard]] Status start() override { return {}; }
  [[nodiscard]] Expected<hal::FrameLease> acquire(int /*timeout_ms*/) override {
    if (lost_) return fail(Errc::kDeviceLost, "fake device gone");
    if (static_cast<int>(sequence_) == lose_at.load()) {
      lose_at = -1;
      lost_ = true;
      ++stats_.disconnects;
      return fail(Errc::kDeviceLost, "fake device unplugged");
    }
    if (period_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(period_us));
    if (fill) fill(sequence_, pixels_);
    hal::Frame frame;
    frame.planes = grayPlanes(GrayView(pixels_.data(), width_, height_));
    frame.info.sequence = sequence_++;
    frame.info.capture_us = hal::monotonicUs();
    ++stats_.frames;
    return hal::FrameLease(this, 0, frame);
  }
  void stop() override {}
  void close() override {}
  [[nodiscard]] hal::CameraStats stats() const override { return stats_; }

 protected:
  void releaseSlot(int /*slot*/) override {}

 private:
  int width_, height_;
  std::vector<std::uint8_t> pixels_;
  std::uint64_t sequence_ = 0;
  bool lost_ = false;
  hal::CameraStats stats_{};
};

/// Counts frames; sleeps `stall_ms` on frame `stall_at` (a stuck pipeline for the watchdog). Its snapshot is
/// the frame count and a made-up robot pose that moves with it, written as a `tags`-style field pose.
class CountingPipeline final : public fw::FramePipeline {
 public:
  explicit CountingPipeline(std::string name = "count") : name_(std::move(name)) {}
  std::atomic<int> frames{0};
  int stall_at = -1;
  int stall_ms = 0;

  struct Snapshot {
    int frames;
    double x_m;
  };

  [[nodiscard]] std::string_view name() const override { return name_; }
  [[nodiscard]] std::size_t snapshotBytes() const override { return sizeof(Snapshot); }
  void snapshot(void* dst) const override {
    const Snapshot s{frames.load(), 0.01 * frames.load()};
    std::memcpy(dst, &s, sizeof s);
  }
  void snapshotJson(const void* src, nlohmann::json& out) const override {
    Snapshot s{};
    std::memcpy(&s, src, sizeof s);
    out = {{"frames", s.frames},
           {"field_pose", {{"T_field_robot", {{"t", {s.x_m, 2.0, 0.0}}, {"q", {1.0, 0.0, 0.0, 0.0}}}}}}};
  }
  [[nodiscard]] Status process(const hal::Frame& frame) override {
    if (frame.planes.luma().empty()) return fail(Errc::kBadInput, "no luma");
    if (frames.load() == stall_at) std::this_thread::sleep_for(std::chrono::milliseconds(stall_ms));
    ++frames;
    return {};
  }
  void resultJson(nlohmann::json& out) const override { out["frames"] = frames.load(); }
  void configJson(nlohmann::json& out) const override { out["stall_at"] = stall_at; }

 private:
  std::string name_;
};

}  // namespace fovea::test
