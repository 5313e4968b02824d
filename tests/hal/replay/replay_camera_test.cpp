// Tests of the replay camera: frames and timestamps from frames.csv, leases, range and loop, pacing, image
// folders, every fault-injection mode, and unusable frames counted and skipped.
#include "fovea/hal/replay/replay_camera.hpp"

#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "fovea/hal/clock.hpp"
#include "fovea/hal/recording.hpp"

using namespace fovea;
using namespace fovea::hal;

namespace {

constexpr int kW = 32, kH = 24;

// A recording of `frames` gray frames (PNG unless asked); frame i has every pixel = base + 10 * i,
// capture_us = 1000 + 20000 * i.
std::filesystem::path makeRecording(const char* name, int frames,
                                    RecordingWriter::ImageFormat format = RecordingWriter::ImageFormat::kPng,
                                    int base = 0, std::int64_t period_us = 20000) {
  const auto dir = std::filesystem::temp_directory_path() /
                   (std::string("fovea-replay-") + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  RecordingCamera camera;
  camera.name = "cam";
  camera.intrinsics = geo::intrinsicsFromHfov(kW, kH, 1.0);
  camera.pixel_format = PixelFormat::kGray8;
  RecordingWriter writer;
  REQUIRE(writer.open(dir.string(), camera, format).has_value());
  std::vector<std::uint8_t> pixels(kW * kH);
  for (int i = 0; i < frames; ++i) {
    std::fill(pixels.begin(), pixels.end(), static_cast<std::uint8_t>(base + 10 * i));
    REQUIRE(writer.writeImage(i, GrayView(pixels.data(), kW, kH)).has_value());
    writer.addFrame({i, 1000 + period_us * i, writer.frameFile(i), 0, 0});
  }
  REQUIRE(writer.close().has_value());
  return dir;
}

std::unique_ptr<ReplayCamera> openCamera(const std::filesystem::path& dir, ReplayOptions options = {}) {
  auto source = openReplaySource(dir.string());
  REQUIRE(source.has_value());
  auto camera = ReplayCamera::create(std::move(*source), options);
  REQUIRE(camera.has_value());
  REQUIRE((*camera)->open().has_value());
  REQUIRE((*camera)->start().has_value());
  return std::move(*camera);
}

// What one acquire() gave: the pixel value (frame number * 10) or the error code.
struct Got {
  bool ok = false;
  Errc code = Errc::kInvalidArgument;
  int value = -1;
  std::int64_t capture_us = 0;
  std::uint64_t sequence = 0;
};

Got next(ReplayCamera& camera, int timeout_ms = 100) {
  Got got;
  auto lease = camera.acquire(timeout_ms);
  if (!lease) {
    got.code = lease.error().code;
    return got;
  }
  got.ok = true;
  got.value = lease->frame().planes.planes[0].data()[0];
  got.capture_us = lease->frame().info.capture_us;
  got.sequence = lease->frame().info.sequence;
  return got;
}

// Plays to the end; returns the frame numbers handed out, counting errors by code.
std::vector<int> playAll(ReplayCamera& camera, int* bad_input = nullptr) {
  std::vector<int> values;
  for (int guard = 0; guard < 1000; ++guard) {
    const Got g = next(camera);
    if (g.ok) {
      values.push_back(g.value / 10);
    } else if (g.code == Errc::kBadInput) {
      if (bad_input != nullptr) ++*bad_input;
    } else {
      CHECK(g.code == Errc::kNotFound);
      break;
    }
  }
  CHECK(camera.finished());
  return values;
}

}  // namespace

TEST_CASE("Replay hands out every frame with its frames.csv timestamp, then ends", "[hal][replay]") {
  const auto dir = makeRecording("basic", 5);
  auto camera = openCamera(dir);
  CHECK(camera->name() == "cam");
  for (int i = 0; i < 5; ++i) {
    auto lease = camera->acquire(100);
    REQUIRE(lease.has_value());
    const Frame& frame = lease->frame();
    CHECK(frame.planes.format == PixelFormat::kGray8);
    CHECK(frame.planes.width_px == kW);
    CHECK(frame.planes.planes[0].data()[kW * kH - 1] == 10 * i);
    CHECK(frame.info.capture_us == 1000 + 20000 * i);
    CHECK(frame.info.sequence == static_cast<std::uint64_t>(i));
    CHECK(frame.info.source_index == i);
    CHECK(camera->frameSource(frame.info) == "frames/00000" + std::to_string(i) + ".png");
  }
  auto end = camera->acquire(100);
  REQUIRE_FALSE(end.has_value());
  CHECK(end.error().code == Errc::kNotFound);
  CHECK(camera->finished());
  CHECK(camera->stats().frames == 5);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Replay leases: slots are reused after release and exhausted while held", "[hal][replay]") {
  const auto dir = makeRecording("slots", 6);
  ReplayOptions options;
  options.slots = 2;
  auto camera = openCamera(dir, options);
  auto a = camera->acquire(10);
  auto b = camera->acquire(10);
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  auto c = camera->acquire(10);
  REQUIRE_FALSE(c.has_value());
  CHECK(c.error().code == Errc::kTimeout);
  CHECK(camera->stats().timeouts == 1);
  a->release();
  auto d = camera->acquire(10);
  REQUIRE(d.has_value());
  CHECK(d->frame().planes.planes[0].data()[0] == 20);  // the frame after b: nothing was lost
  CHECK(d->slot() == 0);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Replay range and loop", "[hal][replay]") {
  const auto dir = makeRecording("range", 6);
  ReplayOptions options;
  options.start_index = 2;
  options.stop_index = 4;
  {
    auto camera = openCamera(dir, options);
    CHECK(playAll(*camera) == std::vector<int>{2, 3});
  }
  options.loop = true;
  auto camera = openCamera(dir, options);
  std::vector<std::int64_t> stamps;
  for (int i = 0; i < 5; ++i) {
    const Got g = next(*camera);
    REQUIRE(g.ok);
    CHECK(g.value == 10 * (2 + i % 2));
    stamps.push_back(g.capture_us);
  }
  for (std::size_t i = 1; i < stamps.size(); ++i) CHECK(stamps[i] - stamps[i - 1] == 20000);
  CHECK(camera->replayStats().loops == 2);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Replay realtime pacing follows capture_us", "[hal][replay]") {
  const auto dir = makeRecording("pacing", 4);
  ReplayOptions options;
  options.realtime = true;
  auto camera = openCamera(dir, options);
  const auto start = std::chrono::steady_clock::now();
  CHECK(playAll(*camera).size() == 4);
  const double elapsed_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  CHECK(elapsed_ms >= 59.0);  // three gaps of 20 ms
  std::filesystem::remove_all(dir);
}

TEST_CASE("A live-clock replay stamps its frames in CLOCK_MONOTONIC when due, spaced as recorded", "[hal][replay]") {
  // 5 frames 20 ms apart, looped once (the recording's stamps start at 1 s, far from this machine's clock).
  const auto dir = makeRecording("live", 5);
  ReplayOptions options;
  options.realtime = true;
  options.live_clock = true;
  options.loop = true;
  auto camera = openCamera(dir, options);
  const std::int64_t before_us = monotonicUs();
  std::vector<std::int64_t> stamps;
  for (int i = 0; i < 8; ++i) {
    const Got g = next(*camera, 500);
    REQUIRE(g.ok);
    CHECK(g.capture_us <= monotonicUs());  // never from the future ...
    CHECK(g.capture_us >= before_us);      // ... nor from the recording's clock
    stamps.push_back(g.capture_us);
  }
  for (std::size_t i = 1; i < stamps.size(); ++i) CHECK(stamps[i] - stamps[i - 1] == 20000);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Live-clock replays sharing an origin stamp the same recorded instant alike, a late one its own",
          "[hal][replay]") {
  const auto dir = makeRecording("origin", 4);
  ReplayOptions options;
  options.realtime = true;
  options.live_clock = true;
  options.clock_origin = std::make_shared<ReplayClockOrigin>(200'000);
  auto a = openCamera(dir, options);
  auto b = openCamera(dir, options);
  const Got a0 = next(*a, 500);
  std::this_thread::sleep_for(std::chrono::milliseconds(5));  // b starts a little after a, as cameras do
  const Got b0 = next(*b, 500);
  REQUIRE(a0.ok);
  REQUIRE(b0.ok);
  CHECK(b0.capture_us == a0.capture_us);
  const Got a1 = next(*a, 500), b1 = next(*b, 500);
  REQUIRE(a1.ok);
  REQUIRE(b1.ok);
  CHECK(b1.capture_us == a1.capture_us);
  CHECK(a1.capture_us - a0.capture_us == 20000);
  // A camera starting after the join window has its own origin: its first frame is stamped now, not 300 ms ago.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  auto late = openCamera(dir, options);
  const std::int64_t before_us = monotonicUs();
  const Got l0 = next(*late, 500);
  REQUIRE(l0.ok);
  CHECK(l0.capture_us >= before_us);
  std::filesystem::remove_all(dir);
}

TEST_CASE("A replay clock origin is shared only near it in both clocks", "[hal][replay]") {
  ReplayClockOrigin origin(100'000);
  using Pair = std::pair<std::int64_t, std::int64_t>;
  CHECK(origin.claim(1'000'000, 50'000'000) == Pair{1'000'000, 50'000'000});  // the first sets it
  CHECK(origin.claim(1'033'000, 50'020'000) == Pair{1'000'000, 50'000'000});  // same timeline, soon: joins
  CHECK(origin.claim(1'000'000, 50'200'000) == Pair{1'000'000, 50'200'000});  // too late: its own
  // Another recording's timeline (a real recording beside the renders): its own, not hours of waiting.
  CHECK(origin.claim(40'000'000'000, 50'030'000) == Pair{40'000'000'000, 50'030'000});
}

TEST_CASE("A slow reader of a realtime replay loses the frames a device would drop, counted", "[hal][replay]") {
  // 10 frames 60 ms apart; frames due more than 70 ms ago are dropped. The reader takes frame 0, then stalls
  // 200 ms: frames 1 and 2 (due at 60 and 120 ms) are too late by then (140 and 80 ms), frame 3 (180 ms) is
  // still deliverable: 50 ms of slack for a late wake-up on a loaded machine under emulation (15 ms was not
  // enough for qemu-aarch64 beside another build).
  const auto dir = makeRecording("late", 10, RecordingWriter::ImageFormat::kPng, 0, 60000);
  ReplayOptions options;
  options.realtime = true;
  options.drop_late_after_us = 70000;
  auto camera = openCamera(dir, options);
  const Got first = next(*camera, 500);
  REQUIRE(first.ok);
  CHECK(first.value == 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const Got after = next(*camera, 500);
  REQUIRE(after.ok);
  CHECK(after.value == 30);
  CHECK(after.sequence == first.sequence + 3);  // a gap in the sequence numbers, as V4L2 shows a drop
  CHECK(camera->stats().driver_drops == 2);
  // Every later frame is either played or counted (a reader that keeps up loses none of them).
  int played = 0;
  while (next(*camera, 500).ok) ++played;
  CHECK(played + static_cast<int>(camera->stats().driver_drops - 2) == 6);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Fault drop skips every Nth frame and counts it", "[hal][replay]") {
  const auto dir = makeRecording("drop", 10);
  ReplayOptions options;
  REQUIRE(addFault(options.faults, "drop:3").has_value());
  auto camera = openCamera(dir, options);
  std::vector<std::uint64_t> sequences;
  std::vector<int> values;
  for (;;) {
    const Got g = next(*camera);
    if (!g.ok) break;
    values.push_back(g.value / 10);
    sequences.push_back(g.sequence);
  }
  CHECK(values == std::vector<int>{0, 1, 3, 4, 6, 7, 9});
  CHECK(sequences == std::vector<std::uint64_t>{0, 1, 3, 4, 6, 7, 9});  // gaps show the drops
  CHECK(camera->stats().driver_drops == 3);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Fault corrupt fails every Nth acquire with kBadInput and goes on", "[hal][replay]") {
  const auto dir = makeRecording("corrupt", 10);
  ReplayOptions options;
  REQUIRE(addFault(options.faults, "corrupt:4").has_value());
  auto camera = openCamera(dir, options);
  int bad = 0;
  CHECK(playAll(*camera, &bad) == std::vector<int>{0, 1, 2, 4, 5, 6, 8, 9});
  CHECK(bad == 2);
  CHECK(camera->stats().corrupt_frames == 2);
  CHECK(camera->lastSkip().position == 7);
  CHECK(camera->lastSkip().reason.find("fault") != std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Fault duplicate-ts repeats the previous capture time", "[hal][replay]") {
  const auto dir = makeRecording("dupts", 6);
  ReplayOptions options;
  REQUIRE(addFault(options.faults, "duplicate-ts:3").has_value());
  auto camera = openCamera(dir, options);
  std::vector<std::int64_t> stamps;
  for (;;) {
    const Got g = next(*camera);
    if (!g.ok) break;
    stamps.push_back(g.capture_us);
  }
  REQUIRE(stamps.size() == 6);
  CHECK(stamps[2] == stamps[1]);
  CHECK(stamps[5] == stamps[4]);
  CHECK(stamps[3] == 1000 + 3 * 20000);
  CHECK(camera->replayStats().duplicate_timestamps == 2);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Fault disconnect loses the camera and lets it reopen after the given time", "[hal][replay]") {
  const auto dir = makeRecording("disconnect", 6);
  ReplayOptions options;
  REQUIRE(addFault(options.faults, "disconnect:3:80").has_value());
  auto camera = openCamera(dir, options);
  for (int i = 0; i < 3; ++i) REQUIRE(next(*camera).ok);
  Got g = next(*camera);
  CHECK(g.code == Errc::kDeviceLost);
  CHECK(camera->stats().disconnects == 1);
  g = next(*camera);
  CHECK(g.code == Errc::kDeviceLost);
  auto reopened = camera->open();
  REQUIRE_FALSE(reopened.has_value());
  CHECK(reopened.error().code == Errc::kDeviceLost);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  REQUIRE(camera->open().has_value());
  REQUIRE(camera->start().has_value());
  CHECK(camera->stats().reconnects == 1);
  CHECK(playAll(*camera) == std::vector<int>{3, 4, 5});  // resumes where it stopped
  std::filesystem::remove_all(dir);
}

TEST_CASE("Fault specs that are wrong say so", "[hal][replay]") {
  FaultPlan plan;
  for (const char* spec : {"drop", "drop:0", "drop:x", "corrupt:-1", "disconnect:3", "explode:1", "disconnect:a:3"}) {
    CAPTURE(spec);
    auto r = addFault(plan, spec);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == Errc::kInvalidArgument);
  }
}

// Frames 1 and 2 once came out as frame 0 again: OpenCV 4.6's imdecode leaves a reused output Mat untouched
// (and returns it) when a file does not decode.
TEST_CASE("Unreadable truncated and wrong-size frames are counted and skipped", "[hal][replay]") {
  const auto dir = makeRecording("badframes", 5);
  {  // frame 1: truncated PNG; frame 2: garbage; frame 3: wrong size; frame 4 missing
    std::ifstream in(dir / "frames/000001.png", std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    in.close();
    std::ofstream(dir / "frames/000001.png", std::ios::binary) << bytes.substr(0, bytes.size() / 3);
    std::ofstream(dir / "frames/000002.png", std::ios::binary) << "not an image at all";
    RecordingWriter other;
    RecordingCamera small;
    small.intrinsics = geo::intrinsicsFromHfov(8, 8, 1.0);
    const auto tmp = dir / "tmp";
    REQUIRE(other.open(tmp.string(), small, RecordingWriter::ImageFormat::kPng).has_value());
    std::vector<std::uint8_t> px(64, 7);
    REQUIRE(other.writeImage(0, GrayView(px.data(), 8, 8)).has_value());
    std::filesystem::rename(tmp / "frames/000000.png", dir / "frames/000003.png");
    std::filesystem::remove(dir / "frames/000004.png");
  }
  auto camera = openCamera(dir);
  std::vector<std::string> reasons;
  std::vector<int> values;
  for (int guard = 0; guard < 20; ++guard) {
    auto lease = camera->acquire(10);
    if (lease) {
      values.push_back(lease->frame().planes.planes[0].data()[0] / 10);
      continue;
    }
    if (lease.error().code != Errc::kBadInput) break;
    reasons.push_back(camera->lastSkip().source + ": " + camera->lastSkip().reason);
  }
  CHECK(values == std::vector<int>{0});
  REQUIRE(reasons.size() == 4);
  CHECK(reasons[0].find("000001.png: image cannot be decoded") != std::string::npos);
  CHECK(reasons[1].find("000002.png: image cannot be decoded") != std::string::npos);
  CHECK(reasons[2].find("frame is 8x8, the camera is 32x24") != std::string::npos);
  CHECK(reasons[3].find("000004.png: cannot open image") != std::string::npos);
  CHECK(camera->stats().corrupt_frames == 4);
  std::filesystem::remove_all(dir);
}

TEST_CASE("Replay of a plain image folder in name order and of paths that are nothing", "[hal][replay]") {
  const auto rec = makeRecording("folder", 3);
  const auto dir = rec / "frames";  // a plain folder of images: no frames.csv there
  auto source = openReplaySource(dir.string());
  REQUIRE(source.has_value());
  CHECK(source->kind == ReplaySourceKind::kImageFolder);
  CHECK_FALSE(source->has_intrinsics);
  REQUIRE(source->frames.size() == 3);
  CHECK(source->frames[1].file == "000001.png");
  ReplayOptions options;
  options.pixel_format = PixelFormat::kBgr8;
  auto camera = ReplayCamera::create(std::move(*source), options);
  REQUIRE(camera.has_value());
  REQUIRE((*camera)->open().has_value());
  REQUIRE((*camera)->start().has_value());
  auto lease = (*camera)->acquire(10);
  REQUIRE(lease.has_value());
  CHECK(lease->frame().planes.format == PixelFormat::kBgr8);
  CHECK(lease->frame().planes.planes[0].width() == kW * 3);
  CHECK((*camera)->width() == kW);

  auto missing = openReplaySource((rec / "nope").string());
  REQUIRE_FALSE(missing.has_value());
  CHECK(missing.error().code == Errc::kNotFound);
  const auto empty = rec / "empty";
  std::filesystem::create_directories(empty);
  auto nothing = openReplaySource(empty.string());
  REQUIRE_FALSE(nothing.has_value());
  CHECK(std::string(nothing.error().message).find("not a recording") != std::string::npos);
  auto not_video = openReplaySource((rec / "frames.csv").string());
  REQUIRE_FALSE(not_video.has_value());
  CHECK(not_video.error().code == Errc::kBadInput);
  std::filesystem::remove(rec / "camera.json");
  auto no_camera = openReplaySource(rec.string());
  REQUIRE_FALSE(no_camera.has_value());
  CHECK(std::string(no_camera.error().message).find("camera.json") != std::string::npos);
  std::filesystem::remove_all(rec);
}

TEST_CASE("JPEG recordings decode straight into the slot, grey and colour, and damaged ones are skipped", "[hal][replay]") {
  // A 32x24 JPEG recording: frame i is a flat grey of 40 + 10 * i (JPEG keeps flat areas within a level or two).
  const auto dir = makeRecording("jpeg", 4, RecordingWriter::ImageFormat::kJpeg, 40);
  {  // frame 2 truncated to half
    const auto file = dir / "frames/000002.jpg";
    std::ifstream in(file, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    in.close();
    std::ofstream(file, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  }
  for (const PixelFormat format : {PixelFormat::kGray8, PixelFormat::kBgr8}) {
    ReplayOptions options;
    options.pixel_format = format;
    auto cam = openCamera(dir, options);
    std::vector<int> firsts;
    int skipped = 0;
    for (int guard = 0; guard < 10; ++guard) {
      auto lease = cam->acquire(10);
      if (lease) {
        const std::uint8_t* px = lease->frame().planes.planes[0].data();
        firsts.push_back(px[0]);
        if (format == PixelFormat::kBgr8) CHECK(std::abs(int(px[0]) - int(px[2])) <= 2);  // grey in colour
        continue;
      }
      if (lease.error().code != Errc::kBadInput) break;
      ++skipped;
      CHECK(cam->lastSkip().source == "frames/000002.jpg");
    }
    REQUIRE(firsts.size() == 3);
    CHECK(std::abs(firsts[0] - 40) <= 2);
    CHECK(std::abs(firsts[1] - 50) <= 2);
    CHECK(std::abs(firsts[2] - 70) <= 2);  // frame 3: frame 2 was skipped, not replaced by frame 1
    CHECK(skipped == 1);
  }
  std::filesystem::remove_all(dir);
}
