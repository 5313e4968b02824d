// TSP v1 client: the codec, the windowed offset estimate and the UDP thread (see tsp.hpp).
#include "fovea/fw/nt4/tsp.hpp"

#include <netdb.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <ctime>
#include <limits>

#include "fovea/hal/clock.hpp"
#include "nt4/le_bytes.hpp"

namespace fovea::fw::nt4::tsp {
namespace {

// A UDP socket connected to host:port (so only the server's datagrams arrive), or -1.
int openSocket(const ClientOptions& options) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* found = nullptr;
  const std::string port = std::to_string(options.port);
  if (getaddrinfo(options.host.c_str(), port.c_str(), &hints, &found) != 0) return -1;
  int fd = -1;
  for (addrinfo* a = found; a != nullptr && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
    if (fd >= 0 && connect(fd, a->ai_addr, a->ai_addrlen) != 0) {
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(found);
  if (fd >= 0) enableReceiveStamps(fd);  // without them the estimate falls back to recv's return time
  return fd;
}

// The wall clock at monotonic time `monotonic_us` (a moment just past), from the tightest of three
// monotonic-realtime-monotonic reads: a thread preempted mid-read would otherwise skew the mapping by the
// preemption.
std::int64_t realtimeAt(std::int64_t monotonic_us) {
  std::int64_t best_width_us = std::numeric_limits<std::int64_t>::max();
  std::int64_t realtime_minus_monotonic_us = 0;
  for (int attempt = 0; attempt < 3 && best_width_us > 20; ++attempt) {
    const std::int64_t before_us = hal::monotonicUs();
    const std::int64_t realtime_us = hal::realtimeUs();
    const std::int64_t after_us = hal::monotonicUs();
    if (after_us - before_us < best_width_us) {
      best_width_us = after_us - before_us;
      realtime_minus_monotonic_us = realtime_us - (before_us + after_us) / 2;
    }
  }
  return monotonic_us + realtime_minus_monotonic_us;
}

}  // namespace

bool enableReceiveStamps(int fd) {
  const int on = 1;
  return setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on) == 0;
}

Received receiveStamped(int fd, std::span<std::uint8_t> buffer) {
  iovec io{buffer.data(), buffer.size()};
  alignas(cmsghdr) std::array<char, CMSG_SPACE(sizeof(timespec))> control{};
  msghdr msg{};
  msg.msg_iov = &io;
  msg.msg_iovlen = 1;
  msg.msg_control = control.data();
  msg.msg_controllen = control.size();
  Received r;
  r.bytes = recvmsg(fd, &msg, 0);
  r.arrived_us = hal::monotonicUs();
  if (r.bytes < 0) return r;
  const std::int64_t realtime_now_us = realtimeAt(r.arrived_us);
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level != SOL_SOCKET || c->cmsg_type != SCM_TIMESTAMPNS) continue;
    timespec stamp{};
    std::memcpy(&stamp, CMSG_DATA(c), sizeof stamp);
    const std::int64_t stamp_us = static_cast<std::int64_t>(stamp.tv_sec) * 1'000'000 + stamp.tv_nsec / 1'000;
    const std::int64_t lag_us = realtime_now_us - stamp_us;
    // A negative lag, or one over a second, means the wall clock moved between the two reads: keep recv's time.
    if (lag_us >= 0 && lag_us < 1'000'000) {
      r.arrived_us -= lag_us;
      r.kernel_stamped = true;
    }
  }
  return r;
}

void encodePing(std::uint64_t client_local_us, std::span<std::uint8_t, kPingBytes> out) {
  LeWriter w(out);
  w.put(kVersion);
  w.put(kPingId);
  w.put(client_local_us);
}

std::optional<Pong> decodePong(std::span<const std::uint8_t> d) {
  if (d.size() != kPongBytes || d[0] != kVersion || d[1] != kPongId) return std::nullopt;
  return Pong{readLe<std::uint64_t>(&d[2]), readLe<std::uint64_t>(&d[10])};
}

bool OffsetEstimator::add(const Pong& pong, std::int64_t now_local_us) {
  const auto sent_us = static_cast<std::int64_t>(pong.client_local_us);
  const std::int64_t rtt = now_local_us - sent_us;
  if (rtt < 0) return false;
  // The server stamped its pong about half an RTT before it arrived.
  samples_[next_] = {rtt, static_cast<std::int64_t>(pong.server_us) + rtt / 2 - now_local_us};
  next_ = (next_ + 1) % kWindow;
  count_ = std::min(count_ + 1, kWindow);
  const auto best = std::min_element(samples_.begin(), samples_.begin() + static_cast<std::ptrdiff_t>(count_),
                                     [](const Sample& a, const Sample& b) { return a.rtt_us < b.rtt_us; });
  offset_us_ = best->offset_us;
  rtt_us_ = best->rtt_us;
  return true;
}

Client::Client(ClientOptions options) : options_(std::move(options)) {}

Client::~Client() { stop(); }

Status Client::start() {
  if (thread_.joinable()) return {};
  wake_fd_ = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  if (wake_fd_ < 0) return fail(Errc::kIo, "TSP: cannot create an eventfd");
  stop_ = false;
  thread_ = std::thread([this] { run(); });
  return {};
}

void Client::stop() {
  if (!thread_.joinable()) return;
  stop_ = true;
  const std::uint64_t one = 1;
  [[maybe_unused]] const auto n = write(wake_fd_, &one, sizeof one);
  thread_.join();
  close(wake_fd_);
  wake_fd_ = -1;
}

ClientStatus Client::status() const {
  std::lock_guard lock(mutex_);
  return status_;
}

void Client::run() {
  OffsetEstimator estimator;
  int fd = -1;
  int pings = 0;
  std::uint64_t in_flight_us = 0;  // the ping a pong must answer (0: none)
  std::int64_t next_ping_us = hal::monotonicUs();
  while (!stop_.load()) {
    const std::int64_t now = hal::monotonicUs();
    if (now >= next_ping_us) {
      if (fd < 0) fd = openSocket(options_);  // retried every period: DNS and routes come and go
      if (fd >= 0) {
        std::array<std::uint8_t, kPingBytes> ping{};
        in_flight_us = static_cast<std::uint64_t>(hal::monotonicUs());
        encodePing(in_flight_us, ping);
        if (send(fd, ping.data(), ping.size(), 0) == static_cast<ssize_t>(ping.size())) {
          std::lock_guard lock(mutex_);
          ++status_.pings_sent;
        }
      }
      ++pings;
      next_ping_us = now + (pings < options_.fast_pings ? options_.fast_period_us : options_.period_us);
    }
    pollfd fds[2] = {{wake_fd_, POLLIN, 0}, {fd, POLLIN, 0}};
    const int timeout_ms = static_cast<int>(std::max<std::int64_t>(1, (next_ping_us - hal::monotonicUs()) / 1000));
    if (poll(fds, fd >= 0 ? 2 : 1, timeout_ms) <= 0 || fd < 0 || (fds[1].revents & (POLLIN | POLLERR)) == 0) continue;
    std::array<std::uint8_t, 64> buffer{};
    const Received got = receiveStamped(fd, buffer);
    if (got.bytes < 0) {  // e.g. ECONNREFUSED from an ICMP port-unreachable: nobody listens yet
      continue;
    }
    const std::int64_t arrived_us = got.arrived_us;
    const auto pong = decodePong(std::span<const std::uint8_t>(buffer.data(), static_cast<std::size_t>(got.bytes)));
    std::lock_guard lock(mutex_);
    // The spec: a pong that does not answer the ping in flight is dropped (late, duplicated or forged).
    if (!pong || pong->client_local_us != in_flight_us || !estimator.add(*pong, arrived_us)) {
      ++status_.pongs_dropped;
      continue;
    }
    in_flight_us = 0;
    ++status_.pongs_received;
    if (got.kernel_stamped) ++status_.kernel_stamped;
    status_.synced = estimator.synced();
    status_.offset_us = estimator.offsetUs();
    status_.rtt_us = estimator.rttUs();
    status_.last_pong_local_us = arrived_us;
  }
  if (fd >= 0) close(fd);
}

}  // namespace fovea::fw::nt4::tsp
