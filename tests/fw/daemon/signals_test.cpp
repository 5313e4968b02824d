// Tests for SignalWatch (SIGHUP -> reload, SIGTERM -> stop) and the systemd notification datagram.
#include "fovea/fw/daemon/signals.hpp"

#include <pthread.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdlib>
#include <string>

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
