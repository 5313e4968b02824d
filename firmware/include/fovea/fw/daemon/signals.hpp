// Process signals for the daemon: SIGTERM/SIGINT (stop) and SIGHUP (reload), read synchronously by one thread.
#pragma once

#include "fovea/algo/core/error.hpp"

namespace fovea::fw {

enum class SignalEvent { kNone, kStop, kReload };

/// Blocks SIGTERM, SIGINT and SIGHUP in the calling thread and every thread it starts afterwards, and reads
/// them through a signalfd, so no handler ever runs in a camera thread and nothing async-signal-unsafe happens.
/// Create it in main() before any thread starts.
class SignalWatch {
 public:
  [[nodiscard]] static Expected<SignalWatch> create();
  SignalWatch(SignalWatch&& other) noexcept : fd_(other.fd_) { other.fd_ = -1; }
  SignalWatch(const SignalWatch&) = delete;
  SignalWatch& operator=(const SignalWatch&) = delete;
  SignalWatch& operator=(SignalWatch&&) = delete;
  ~SignalWatch();

  /// Waits up to `timeout_ms` for a signal; kNone when none came.
  [[nodiscard]] SignalEvent wait(int timeout_ms) const;

 private:
  explicit SignalWatch(int fd) : fd_(fd) {}
  int fd_ = -1;
};

/// Whether SIGTERM or SIGINT is pending (blocked by SignalWatch and not read yet): for long start-up work, such
/// as rendering simulated frames, to stop early. Any thread; leaves the signal pending for SignalWatch.
[[nodiscard]] bool stopSignalPending();

/// Tells systemd (Type=notify) about the daemon's state through $NOTIFY_SOCKET: READY=1 once cameras run,
/// WATCHDOG=1 periodically, STOPPING=1 on shutdown, STATUS=<text>. Does nothing outside systemd.
void notifySystemd(const char* state);

/// The watchdog period systemd expects (half of WatchdogSec, in microseconds), or 0 when not supervised.
[[nodiscard]] long long systemdWatchdogUs();

}  // namespace fovea::fw
