// PhotonVision's Time Synchronization Protocol, version 1 (TSP v1), client side: UDP pings to the robot's
// TimeSyncServer (PhotonLib runs it on the roboRIO, UDP port 5810) give the offset from the local clock to the
// robot's time base and the "time since last pong" PhotonLib checks in every PhotonPipelineResult.
//
// Wire format (little-endian, packed like a WPILib struct):
//   ping: u8 version = 1, u8 message id = 1, u64 client local time (us)                     = 10 bytes
//   pong: u8 version = 1, u8 message id = 2, u64 client local time of the ping, u64 server time = 18 bytes
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <thread>

#include "fovea/algo/core/error.hpp"

namespace fovea::fw::nt4::tsp {

inline constexpr std::size_t kPingBytes = 10;
inline constexpr std::size_t kPongBytes = 18;
inline constexpr std::uint8_t kVersion = 1;
inline constexpr std::uint8_t kPingId = 1;
inline constexpr std::uint8_t kPongId = 2;

void encodePing(std::uint64_t client_local_us, std::span<std::uint8_t, kPingBytes> out);

struct Pong {
  std::uint64_t client_local_us = 0;  ///< the ping's time, echoed
  std::uint64_t server_us = 0;        ///< the server's clock when it replied
};
/// A pong, or nullopt for anything else (wrong size, version or message id).
[[nodiscard]] std::optional<Pong> decodePong(std::span<const std::uint8_t> datagram);

/// The offset estimate: Cristian's algorithm over the last kWindow pongs. The lowest-RTT sample of the window
/// wins (the spec's rule), and because old samples leave the window, a server whose clock jumps (a rebooted
/// roboRIO) is followed within kWindow pings instead of being shadowed forever by a pre-reboot sample.
class OffsetEstimator {
 public:
  static constexpr std::size_t kWindow = 8;
  /// Pongs needed before the offset is used (400 ms of the fast pings). The first replies come while the robot's
  /// server is busiest (every topic announced at once); one slow pong alone ruled for 100 ms in a CI run and put
  /// the packed capture times 1.2 ms off. Until then the NT4 sync stands in.
  static constexpr std::size_t kSyncPongs = 4;
  /// Adds a pong that arrived at `now_local_us`; false when it is not plausible (arrived before it was sent).
  bool add(const Pong& pong, std::int64_t now_local_us);
  [[nodiscard]] bool synced() const { return count_ >= kSyncPongs; }
  /// server time = local time + offset
  [[nodiscard]] std::int64_t offsetUs() const { return offset_us_; }
  [[nodiscard]] std::int64_t rttUs() const { return rtt_us_; }

 private:
  struct Sample {
    std::int64_t rtt_us = 0;
    std::int64_t offset_us = 0;
  };
  std::array<Sample, kWindow> samples_{};
  std::size_t count_ = 0;
  std::size_t next_ = 0;
  std::int64_t offset_us_ = 0;
  std::int64_t rtt_us_ = 0;
};

struct ClientOptions {
  std::string host = "127.0.0.1";
  std::uint16_t port = 5810;                ///< UDP; the spec's port (NT4 uses TCP 5810, no clash)
  std::int64_t fast_period_us = 100'000;    ///< first pings close together, to sync quickly ...
  int fast_pings = 10;
  std::int64_t period_us = 1'000'000;       ///< ... then one a second ("every few seconds" in the spec)
};

struct ClientStatus {
  bool synced = false;
  std::int64_t offset_us = 0;           ///< robot time - local CLOCK_MONOTONIC
  std::int64_t rtt_us = 0;              ///< of the sample in use
  std::int64_t last_pong_local_us = 0;  ///< 0: none yet
  std::uint64_t pings_sent = 0;
  std::uint64_t pongs_received = 0;
  std::uint64_t pongs_dropped = 0;      ///< malformed, or not the answer to the ping in flight
  std::uint64_t kernel_stamped = 0;     ///< pongs timed by the kernel's receive stamp (the rest: by recv's return)
};

/// A datagram read from `fd` (made by openSocket, SO_TIMESTAMPNS on) and when it reached the socket, on the
/// local CLOCK_MONOTONIC. The arrival is the kernel's receive stamp, not the time the reading thread woke: on a
/// busy 2-core coprocessor the wake-up can lag by milliseconds, and Cristian's algorithm would take half of that
/// lag as clock offset. The kernel stamps in CLOCK_REALTIME; it is moved to CLOCK_MONOTONIC by the two clocks'
/// difference read right after the read (exact unless the wall clock is stepped in between, which the caller's
/// plausibility check catches; then recv's return time is used).
struct Received {
  long bytes = -1;              ///< recv's result: -1 on error (errno set)
  std::int64_t arrived_us = 0;  ///< CLOCK_MONOTONIC
  bool kernel_stamped = false;
};
[[nodiscard]] Received receiveStamped(int fd, std::span<std::uint8_t> buffer);
/// Turns on the kernel's receive stamps on a datagram socket; false when the kernel refuses.
bool enableReceiveStamps(int fd);

/// One thread with one UDP socket; never touches the capture threads. Errors (host not found, network down)
/// are retried every period and counted, never fatal: a robot may come up after the coprocessor.
class Client {
 public:
  explicit Client(ClientOptions options);
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  [[nodiscard]] Status start();
  void stop();
  [[nodiscard]] ClientStatus status() const;

 private:
  void run();
  ClientOptions options_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  int wake_fd_ = -1;  // eventfd: stop() wakes the thread out of poll()
  mutable std::mutex mutex_;
  ClientStatus status_;
};

}  // namespace fovea::fw::nt4::tsp
