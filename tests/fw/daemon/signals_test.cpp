// Tests for SignalWatch (SIGHUP -> reload, SIGTERM -> stop), a stop signal during the sim cameras' first render,
// and the systemd notification datagram.
#include "fovea/fw/daemon/signals.hpp"

#include <pthread.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/fw/board.hpp"
#include "fovea/fw/daemon/camera_factory.hpp"

TEST_CASE("SignalWatch turns SIGHUP into reload and SIGTERM into stop", "[fw][daemon]") {
  auto watch = fovea::fw::SignalWatch::create();
  REQUIRE(watch.has_value());
  CHECK(watch->wait(0) == fovea::fw::SignalEvent::kNone);
  REQUIRE(pthread_kill(pthread_self(), SIGHUP) == 0);  // to this thread: see daemon_signals_test.cpp
  CHECK(watch->wait(1000) == fovea::fw::SignalEvent::kReload);
  REQUIRE(pthread_kill(pthread_self(), SIGTERM) == 0);
  CHECK(watch->wait(1000) == fovea::fw::SignalEvent::kStop);
  CHECK(watch->wait(10) == fovea::fw::SignalEvent::kNone);
}

TEST_CASE("notifySystemd sends its state to NOTIFY_SOCKET", "[fw][daemon]") {
  const std::string path = "/tmp/fovea-notify-" + std::to_string(getpid());
  ::unlink(path.c_str());
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", path.c_str());
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  ::setenv("NOTIFY_SOCKET", path.c_str(), 1);
  ::setenv("WATCHDOG_USEC", "2000000", 1);
  fovea::fw::notifySystemd("READY=1\nSTATUS=2 cameras");
  char buffer[64] = {};
  const ssize_t n = ::recv(fd, buffer, sizeof buffer - 1, MSG_DONTWAIT);
  CHECK(std::string(buffer, n > 0 ? static_cast<std::size_t>(n) : 0) == "READY=1\nSTATUS=2 cameras");
  CHECK(fovea::fw::systemdWatchdogUs() == 1000000);
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("WATCHDOG_USEC");
  fovea::fw::notifySystemd("WATCHDOG=1");  // no socket: nothing happens
  CHECK(fovea::fw::systemdWatchdogUs() == 0);
  ::close(fd);
  ::unlink(path.c_str());
}

TEST_CASE("SIGTERM during a sim camera's first render stops it at once, leaving no cache entry", "[fw][daemon][signals]") {
  auto board = fovea::fw::builtinBoard("host-sim");
  REQUIRE(board.has_value());
  fovea::fw::BoardCamera camera = board->cameras.front();
  camera.width_px = 160;  // small, so the frame another render thread may have begun ends quickly under emulation
  camera.height_px = 120;
  const auto intrinsics = fovea::geo::intrinsicsFromHfov(160, 120, 70.0 * 3.14159265358979 / 180.0);
  const std::string cache = "/tmp/fovea-cancel-cache-" + std::to_string(getpid());
  const char* previous = std::getenv("FOVEA_CACHE");
  const std::string saved = previous != nullptr ? previous : "";
  ::setenv("FOVEA_CACHE", cache.c_str(), 1);

  // Blocked and pending for this thread, as SignalWatch leaves a SIGTERM that arrives during start-up.
  sigset_t term;
  sigemptyset(&term);
  sigaddset(&term, SIGTERM);
  sigset_t old_mask;
  REQUIRE(pthread_sigmask(SIG_BLOCK, &term, &old_mask) == 0);
  CHECK_FALSE(fovea::fw::stopSignalPending());
  REQUIRE(pthread_kill(pthread_self(), SIGTERM) == 0);
  CHECK(fovea::fw::stopSignalPending());
  auto made = fovea::fw::makeBoardCamera(*board, camera, intrinsics);
  REQUIRE_FALSE(made.has_value());
  CHECK(std::string(made.error().message) == "rendering stopped on request");
  // Nothing half-rendered is left for the next start to replay as if complete.
  std::error_code ec;
  const std::filesystem::path sim = std::filesystem::path(cache) / "sim";
  const bool left_over = std::filesystem::exists(sim, ec) && !std::filesystem::is_empty(sim, ec);
  CHECK_FALSE(left_over);

  const timespec now{0, 0};
  CHECK(sigtimedwait(&term, nullptr, &now) == SIGTERM);  // consumed: the rest of the tests run on
  REQUIRE(pthread_sigmask(SIG_SETMASK, &old_mask, nullptr) == 0);
  if (previous != nullptr) {
    ::setenv("FOVEA_CACHE", saved.c_str(), 1);
  } else {
    ::unsetenv("FOVEA_CACHE");
  }
  std::filesystem::remove_all(cache, ec);
}
