// The NT4 WebSocket client: one network thread (Boost.Beast) that connects, negotiates 4.1 or 4.0, keeps the
// connection alive, reconnects with backoff and moves ClientCore's frames to the socket.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "fovea/algo/core/error.hpp"
#include "fovea/fw/nt4/client_core.hpp"

namespace fovea::fw::nt4 {

struct ClientOptions {
  std::string host = "127.0.0.1";  ///< the roboRIO: 10.TE.AM.2 or roborio-TEAM-frc.local
  std::uint16_t port = 5810;       ///< NT4's unsecure port (spec, "WebSockets Protocol Configuration")
  std::string client_name = "fovea";  ///< resource /nt/<client_name>; should not contain '@'
  bool offer_v41 = true;              ///< offer 4.1 with 4.0 as fallback; false offers 4.0 only
  std::int64_t backoff_min_us = 100'000;   ///< first reconnect delay, doubled per failure ...
  std::int64_t backoff_max_us = 1'000'000;  ///< ... up to this (a restarted server is found within ~1 s)
  std::int64_t connect_timeout_us = 1'000'000;
  std::int64_t tick_us = 20'000;  ///< housekeeping period: pings, probes, timeouts, statistics
  CoreOptions core;
};

/// What the network thread last reported (copied under a mutex every tick).
struct ClientStatus {
  bool connected = false;
  bool synced = false;
  Protocol protocol = Protocol::kV41;
  std::int64_t offset_us = 0;   ///< server time - local time
  std::int64_t rtt_us = 0;      ///< lowest RTT of this connection
  std::int64_t last_pong_local_us = 0;  ///< local time of the last RTT reply (0: none yet)
  std::uint64_t reconnects = 0;
  CoreStats core;
  std::int64_t latency_p50_us = 0;  ///< enqueue-to-wire, per value message
  std::int64_t latency_p99_us = 0;
  std::uint64_t latency_samples = 0;
  std::int64_t thread_cpu_us = 0;   ///< CPU time used by the network thread so far
};

class Client {
 public:
  /// Work the network thread does whenever it is woken (wake()) or ticks: typically moving the newest results
  /// into the core's topics. Runs on the network thread only.
  using Pump = std::function<void(ClientCore& core, std::int64_t now_us)>;

  explicit Client(ClientOptions options);
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  /// The protocol state: register topics and inputs here before start(); afterwards only the pump touches it.
  ClientCore& core();
  void setPump(Pump pump);

  /// Starts the network thread (kIo when the wake-up eventfd cannot be made).
  [[nodiscard]] Status start();
  /// Closes the connection and joins the thread. Idempotent.
  void stop();
  /// Asks the network thread to run the pump and send soon. Any thread; never blocks, never allocates.
  void wake();

  [[nodiscard]] ClientStatus status() const;
  /// Server time - local time as of the last tick (0 before the first sync). Lock-free: any thread.
  [[nodiscard]] std::int64_t offsetUs() const;
  /// Resets the enqueue-to-wire histogram (benchmarks, after warm-up).
  void clearLatency();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fovea::fw::nt4
