// Fault tests of the daemon (docs/RELIABILITY.md, "Faults"): damaged MJPG frames, duplicate and backward capture
// times, SIGTERM while a pipeline is mid-frame, a log device that refuses writes, the systemd watchdog withheld
// while a pipeline is stuck, and an NT4 server that is not there. Each runs in well under a second natively.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "../daemon/daemon_fixtures.hpp"
#include "../daemon/fake_camera.hpp"
#include "fault_cameras.hpp"
#include "fovea/fw/daemon/daemon.hpp"
#include "fovea/fw/daemon/signals.hpp"
#include "fovea/hal/clock.hpp"

namespace fs = std::filesystem;
using fovea::test::countLines;
using fovea::test::Damage;
using fovea::test::ScriptedMjpegCamera;
using fovea::test::smallBoard;

namespace {

// A fresh directory for one test, removed at the end.
struct ScratchDir {
  fs::path path;
  explicit ScratchDir(const char* name)
      : path(fs::temp_directory_path() / (std::string("fovea-rel-") + name + "-" + std::to_string(getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

fovea::fw::PipelineMaker countingPipelines() {
  return [](std::string_view name, const fovea::fw::PipelineSetup&)
             -> fovea::Expected<std::unique_ptr<fovea::fw::FramePipeline>> {
    return std::make_unique<fovea::test::CountingPipeline>(std::string(name));
  };
}

// Every line of a file.
std::vector<std::string> readLines(const fs::path& p) {
  std::ifstream in(p);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// Captures what the process writes to stdout (the daemon's summary lines) while alive.
class StdoutCapture {
 public:
  explicit StdoutCapture(const fs::path& file) {
    std::fflush(stdout);
    saved_ = ::dup(STDOUT_FILENO);
    const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    ::dup2(fd, STDOUT_FILENO);
    ::close(fd);
  }
  ~StdoutCapture() { restore(); }
  void restore() {
    if (saved_ < 0) return;
    std::fflush(stdout);
    ::dup2(saved_, STDOUT_FILENO);
    ::close(saved_);
    saved_ = -1;
  }

 private:
  int saved_ = -1;
};

}  // namespace

TEST_CASE("Damaged and truncated MJPG frames are counted and skipped, and the other camera never notices",
          "[reliability][daemon][faults]") {
  ScratchDir logs("damaged");
  fovea::fw::RunOptions options;
  options.frames = 200;
  options.log_dir = logs.path.string();
  options.quiet = true;
  // Frame n of "damaged": every 10th from 3 truncated, every 10th from 6 with its SOI/APP0 zeroed, every 17th junk.
  auto damage = [](std::uint64_t n) {
    if (n % 17 == 16) return Damage::kJunk;
    if (n % 10 == 3) return Damage::kTruncated;
    if (n % 10 == 6) return Damage::kHeaderZeroed;
    return Damage::kNone;
  };
  std::uint64_t expected_bad = 0;
  for (std::uint64_t n = 0, good = 0; good < options.frames; ++n) (damage(n) == Damage::kNone ? good : expected_bad)++;

  ScriptedMjpegCamera* damaged = nullptr;
  auto cameras = [&](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<ScriptedMjpegCamera>(
        cam.width_px, cam.height_px, cam.name == "damaged" ? ScriptedMjpegCamera::DamageScript(damage) : nullptr);
    camera->period_us = 1'000;  // paced, so the log queue keeps up and the logs can be checked whole
    if (cam.name == "damaged") damaged = camera.get();
    return camera;
  };
  auto daemon = fovea::fw::Daemon::create(smallBoard("damaged-frames", {"steady", "damaged"}), options, cameras,
                                          countingPipelines());
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->start().has_value());
  CHECK((*daemon)->run(nullptr, {}) == 0);
  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 2);
  for (const auto& h : health) {
    INFO("camera " << h.camera);
    CHECK(h.frames == 200);  // every good frame was processed: a bad one never stops the camera
    CHECK(h.pipeline_errors == 0);
    CHECK(h.disconnects == 0);  // a bad frame is not a lost device: no reopen
  }
  CHECK(health[0].bad_frames == 0);
  REQUIRE(damaged != nullptr);
  CHECK(damaged->stats().corrupt_frames == expected_bad);
  // The health line's bad count: the camera counts its corrupt frames and the worker counts the kBadInput it got
  // for each; the daemon reports the larger, not the sum (each bad frame once).
  CHECK(health[1].bad_frames == expected_bad);
  const std::uint64_t dropped = health[0].queue_drops + health[1].queue_drops;
  CHECK(countLines(logs.path / "results.jsonl") + dropped == 400);
}

TEST_CASE("Duplicate and backward capture times are logged as given and never break the frame rate",
          "[reliability][daemon][faults]") {
  ScratchDir logs("timestamps");
  fovea::fw::RunOptions options;
  options.frames = 120;
  options.log_dir = logs.path.string();
  options.quiet = true;
  // 100 fps capture times; every 10th frame repeats the previous time, every 25th steps 50 ms back (a driver
  // or clock glitch); the script is deterministic, so the test knows each frame's stamp.
  auto stamp = [](std::uint64_t n) -> std::int64_t {
    const auto base = static_cast<std::int64_t>(1'000'000 + 10'000 * n);
    if (n > 0 && n % 10 == 0) return 1'000'000 + 10'000 * static_cast<std::int64_t>(n - 1);
    if (n > 0 && n % 25 == 0) return base - 50'000;
    return base;
  };
  auto cameras = [&](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<ScriptedMjpegCamera>(cam.width_px, cam.height_px, nullptr,
                                                        [&](std::uint64_t n, std::int64_t) { return stamp(n); });
    camera->period_us = 2'000;
    return camera;
  };
  auto daemon =
      fovea::fw::Daemon::create(smallBoard("timestamps", {"glitchy"}), options, cameras, countingPipelines());
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->start().has_value());
  CHECK((*daemon)->run(nullptr, {}) == 0);
  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 1);
  CHECK(health[0].frames == 120);
  CHECK(health[0].pipeline_errors == 0);
  // results.jsonl keeps every frame in capture order with the camera's own stamp (nothing reordered or fixed up).
  const auto results = readLines(logs.path / "results.jsonl");
  REQUIRE(results.size() + health[0].queue_drops == 120);
  std::uint64_t checked = 0;
  for (const auto& line : results) {
    const auto j = nlohmann::json::parse(line);
    CHECK(j["capture_us"].get<std::int64_t>() == stamp(j["sequence"].get<std::uint64_t>()));
    ++checked;
  }
  CHECK(checked == results.size());
  // The pose CSV's fps column (the worker's average over positive intervals only) stays finite and near 100.
  const auto poses = readLines(logs.path / "poses.csv");
  REQUIRE(poses.size() > 50);
  for (std::size_t i = 20; i < poses.size(); ++i) {
    const auto fields = poses[i];
    const auto c4 = fields.rfind(',');
    const auto c3 = fields.rfind(',', c4 - 1);
    const double fps = std::stod(fields.substr(c3 + 1, c4 - c3 - 1));
    INFO(fields);
    CHECK(std::isfinite(fps));
    CHECK(fps > 50);
    CHECK(fps < 200);
  }
}

TEST_CASE("SIGTERM while a pipeline is mid-frame: the frame finishes, every processed frame is logged, exit < 1 s",
          "[reliability][daemon][faults][signals]") {
  auto signals = fovea::fw::SignalWatch::create();
  REQUIRE(signals.has_value());
  ScratchDir logs("sigterm");
  fovea::fw::RunOptions options;
  options.log_dir = logs.path.string();
  options.quiet = true;
  fovea::test::CountingPipeline* slow = nullptr;
  auto cameras = [](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<fovea::test::FakeCamera>(cam.width_px, cam.height_px);
    camera->period_us = 5'000;
    return camera;
  };
  auto pipelines = [&](std::string_view name, const fovea::fw::PipelineSetup& setup)
      -> fovea::Expected<std::unique_ptr<fovea::fw::FramePipeline>> {
    auto p = std::make_unique<fovea::test::CountingPipeline>(std::string(name));
    if (setup.camera_name == "slow") {
      p->stall_at = 40;  // ~200 ms in, a 300 ms frame: SIGTERM lands in the middle of it
      p->stall_ms = 300;
      slow = p.get();
    }
    return p;
  };
  auto daemon = fovea::fw::Daemon::create(smallBoard("sigterm", {"fast", "slow"}), options, cameras, pipelines);
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->start().has_value());
  const pthread_t waiter = pthread_self();
  std::chrono::steady_clock::time_point term_sent;
  std::thread sender([&] {
    while (slow->frames.load() < 40) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));  // inside the stalled frame
    term_sent = std::chrono::steady_clock::now();
    pthread_kill(waiter, SIGTERM);
  });
  const int code = (*daemon)->run(&*signals, {});
  const auto returned = std::chrono::steady_clock::now();
  sender.join();
  CHECK(code == 0);
  const double stop_s = std::chrono::duration<double>(returned - term_sent).count();
  INFO("SIGTERM to run() returning: " << stop_s << " s");
  CHECK(stop_s < 1.0);
  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 2);
  CHECK(health[1].frames == 41);  // the frame in flight at SIGTERM was finished and counted, then nothing more
  // Acknowledged = counted by a worker: every one is in results.jsonl unless the queue said it dropped it.
  std::uint64_t frames = 0, dropped = 0;
  for (const auto& h : health) {
    frames += h.frames;
    dropped += h.queue_drops;
  }
  CHECK(countLines(logs.path / "results.jsonl") == frames - dropped);
  CHECK(countLines(logs.path / "poses.csv") == frames - dropped + 1);
}

TEST_CASE("A log device that refuses every write degrades logging only: capture and counts go on",
          "[reliability][daemon][faults]") {
  if (!fs::exists("/dev/full")) {
    WARN("SKIPPED: /dev/full is not available");
    return;
  }
  ScratchDir logs("diskfull");
  // results.jsonl is /dev/full (every write fails with ENOSPC, as on a full disk); poses.csv is a normal file.
  fs::create_symlink("/dev/full", logs.path / "results.jsonl");
  fovea::fw::RunOptions options;
  options.frames = 100;
  options.log_dir = logs.path.string();
  options.quiet = true;
  auto cameras = [](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    return std::make_unique<fovea::test::FakeCamera>(cam.width_px, cam.height_px);
  };
  auto daemon = fovea::fw::Daemon::create(smallBoard("diskfull", {"a", "b"}), options, cameras, countingPipelines());
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->start().has_value());
  const fs::path out = logs.path / "stdout.txt";
  int code = -1;
  {
    StdoutCapture capture(out);
    code = (*daemon)->run(nullptr, {});
  }
  CHECK(code == 0);
  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 2);
  std::uint64_t dropped = 0;
  for (const auto& h : health) {
    CHECK(h.frames == 100);
    dropped += h.queue_drops;
  }
  CHECK(countLines(logs.path / "poses.csv") + dropped == 201);  // the other log is whole
  // The final summary counts one failed write per result line.
  std::string summary;
  for (const auto& line : readLines(out)) {
    if (line.find("log errors") != std::string::npos) summary = line;
  }
  INFO(summary);
  const auto at = summary.find("log errors ");
  REQUIRE(at != std::string::npos);
  CHECK(std::stoull(summary.substr(at + 11)) == 200 - dropped);
}

TEST_CASE("A log directory that cannot be created refuses start-up with the path named",
          "[reliability][daemon][faults]") {
  fovea::fw::RunOptions options;
  options.log_dir = "/dev/null/fovea-logs";  // under a file: mkdir and open fail (ENOTDIR)
  options.quiet = true;
  auto cameras = [](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    return std::make_unique<fovea::test::FakeCamera>(cam.width_px, cam.height_px);
  };
  auto daemon = fovea::fw::Daemon::create(smallBoard("nolog", {"a"}), options, cameras, countingPipelines());
  REQUIRE(daemon.has_value());
  auto started = (*daemon)->start();
  REQUIRE_FALSE(started.has_value());
  CHECK(started.error().code == fovea::Errc::kIo);
  CHECK(std::string(started.error().contextView()).find("/dev/null/fovea-logs") != std::string::npos);
}

TEST_CASE("The systemd watchdog is withheld while a pipeline is stuck and resumes after",
          "[reliability][daemon][faults][watchdog]") {
  ScratchDir dir("watchdog");
  const std::string socket_path = (dir.path / "notify.sock").string();
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  REQUIRE(fd >= 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  REQUIRE(socket_path.size() < sizeof(addr.sun_path));
  std::memcpy(addr.sun_path, socket_path.c_str(), socket_path.size());
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  timeval timeout{0, 20'000};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);

  struct Message {
    std::string text;
    std::int64_t at_us;
  };
  std::vector<Message> messages;
  std::mutex messages_mutex;
  std::atomic<bool> listening{true};
  std::thread listener([&] {
    char buf[256];
    while (listening.load()) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) continue;
      std::lock_guard lock(messages_mutex);
      messages.push_back({std::string(buf, static_cast<std::size_t>(n)), fovea::hal::monotonicUs()});
    }
  });

  ::setenv("NOTIFY_SOCKET", socket_path.c_str(), 1);
  ::setenv("WATCHDOG_USEC", "100000", 1);  // the daemon pings at half of it: every 50 ms
  fovea::fw::RunOptions options;
  options.frames = 60;
  options.quiet = true;
  options.stuck_periods = 10;  // 10 x 10 ms
  auto cameras = [](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<fovea::test::FakeCamera>(cam.width_px, cam.height_px);
    camera->period_us = 10'000;
    return camera;
  };
  auto pipelines = [](std::string_view name, const fovea::fw::PipelineSetup&)
      -> fovea::Expected<std::unique_ptr<fovea::fw::FramePipeline>> {
    auto p = std::make_unique<fovea::test::CountingPipeline>(std::string(name));
    p->stall_at = 30;
    p->stall_ms = 500;
    return p;
  };
  auto daemon = fovea::fw::Daemon::create(smallBoard("watchdog", {"stuck"}), options, cameras, pipelines);
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->start().has_value());
  CHECK((*daemon)->run(nullptr, {}) == 0);
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("WATCHDOG_USEC");
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  listening = false;
  listener.join();
  ::close(fd);

  const auto health = (*daemon)->healthLines();
  REQUIRE(health.size() == 1);
  CHECK(health[0].stuck_reports == 1);
  CHECK(health[0].frames == 60);
  std::lock_guard lock(messages_mutex);
  REQUIRE(messages.size() >= 3);
  CHECK(messages.front().text == "READY=1");
  CHECK(messages.back().text == "STOPPING=1");
  std::vector<std::int64_t> pings;
  for (const auto& m : messages) {
    if (m.text == "WATCHDOG=1") pings.push_back(m.at_us);
  }
  REQUIRE(pings.size() >= 4);
  std::int64_t longest_gap_us = 0;
  std::size_t after_gap = 0;
  for (std::size_t i = 1; i < pings.size(); ++i) {
    if (pings[i] - pings[i - 1] > longest_gap_us) {
      longest_gap_us = pings[i] - pings[i - 1];
      after_gap = pings.size() - i;
    }
  }
  INFO("watchdog pings " << pings.size() << ", longest gap " << longest_gap_us / 1000 << " ms");
  // The 500 ms stall is "stuck" after 100 ms: at least ~350 ms without a ping (systemd would restart the
  // process if it lasted WatchdogSec), and pings resume once the frame completes.
  CHECK(longest_gap_us > 300'000);
  CHECK(after_gap >= 1);
}

TEST_CASE("With no NT4 server listening the cameras run at their rate and the publisher keeps retrying",
          "[reliability][daemon][faults][nt4]") {
  // A loopback port nobody listens on: bound, then closed.
  const int probe = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  REQUIRE(probe >= 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(::bind(probe, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  socklen_t len = sizeof addr;
  REQUIRE(::getsockname(probe, reinterpret_cast<sockaddr*>(&addr), &len) == 0);
  const int port = ntohs(addr.sin_port);
  ::close(probe);

  auto board = smallBoard("no-server", {"a", "b"});
  board.nt4.enabled = true;
  board.nt4.server = "127.0.0.1";
  board.nt4.port = port;
  board.nt4.client_name = "fovea-reliability";
  fovea::fw::RunOptions options;
  options.frames = 150;
  options.quiet = true;
  auto cameras = [](const fovea::fw::BoardCamera& cam, const fovea::geo::CameraIntrinsics&)
      -> fovea::Expected<std::unique_ptr<fovea::hal::Camera>> {
    auto camera = std::make_unique<fovea::test::FakeCamera>(cam.width_px, cam.height_px);
    camera->period_us = 4'000;  // 250 fps: 150 frames in ~0.6 s, long enough for a few reconnect attempts
    return camera;
  };
  auto daemon = fovea::fw::Daemon::create(board, options, cameras, countingPipelines());
  REQUIRE(daemon.has_value());
  REQUIRE((*daemon)->publisher() != nullptr);
  REQUIRE((*daemon)->start().has_value());
  const auto t0 = std::chrono::steady_clock::now();
  CHECK((*daemon)->run(nullptr, {}) == 0);
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto status = (*daemon)->publisher()->status();
  INFO("run " << run_s << " s, NT4 reconnect attempts " << status.reconnects);
  CHECK_FALSE(status.connected);
  CHECK(status.reconnects >= 1);
  for (const auto& h : (*daemon)->healthLines()) {
    CHECK(h.frames == 150);
    CHECK(h.pipeline_errors == 0);
  }
  CHECK(run_s < 5.0);  // 0.6 s of frames natively: a missing server costs the cameras nothing (slack for qemu)
}
