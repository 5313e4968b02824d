// TSP v1 client: wire format byte for byte, the windowed offset estimate, and a loopback exchange with a test
// TimeSyncServer whose clock runs 5 s ahead.
#include "fovea/fw/nt4/tsp.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <thread>
#include <vector>

#include "fovea/hal/clock.hpp"

using namespace fovea::fw::nt4;

namespace {

// qemu-user does not pass SO_TIMESTAMPNS through (the cross areas run these tests under it); Linux does. There
// the client times pongs at recv's return, and these tests say the kernel-stamp half was skipped.
bool kernelStampsAvailable() {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  const bool ok = fd >= 0 && tsp::enableReceiveStamps(fd);
  if (fd >= 0) close(fd);
  if (!ok) WARN("SKIPPED the kernel receive stamp checks: this platform refuses SO_TIMESTAMPNS (qemu-user?)");
  return ok;
}

// A UDP socket bound to an ephemeral loopback port, whose address `addr` gets.
int boundLoopbackSocket(sockaddr_in& addr) {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  REQUIRE(fd >= 0);
  addr = {};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  socklen_t len = sizeof addr;
  REQUIRE(getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0);
  return fd;
}

}  // namespace

TEST_CASE("TSP ping and pong wire format", "[nt4][tsp]") {
  std::array<std::uint8_t, tsp::kPingBytes> ping{};
  tsp::encodePing(0x0102030405060708ULL, ping);
  CHECK(std::vector<int>(ping.begin(), ping.end()) == std::vector<int>{1, 1, 8, 7, 6, 5, 4, 3, 2, 1});

  const std::array<std::uint8_t, tsp::kPongBytes> pong = {1, 2, 0x10, 0, 0, 0, 0, 0, 0, 0, 0x20, 0x01, 0, 0, 0, 0, 0, 0x80};
  auto decoded = tsp::decodePong(pong);
  REQUIRE(decoded.has_value());
  CHECK(decoded->client_local_us == 0x10);
  CHECK(decoded->server_us == 0x8000000000000120ULL);

  auto bad = pong;
  bad[0] = 2;  // version 2
  CHECK_FALSE(tsp::decodePong(bad).has_value());
  bad = pong;
  bad[1] = 1;  // a ping, not a pong
  CHECK_FALSE(tsp::decodePong(bad).has_value());
  CHECK_FALSE(tsp::decodePong(std::span<const std::uint8_t>(pong).first(17)).has_value());
  CHECK_FALSE(tsp::decodePong(std::span<const std::uint8_t>()).has_value());
}

TEST_CASE("TSP offset: lowest RTT of the window, and a server clock jump is followed", "[nt4][tsp]") {
  tsp::OffsetEstimator e;
  CHECK_FALSE(e.synced());
  // Server = local + 1000; a 400 us RTT sample whose server stamp is taken at the midpoint.
  REQUIRE(e.add({1000, 1200 + 1000}, 1400));
  CHECK(e.offsetUs() == 1000);
  CHECK(e.rttUs() == 400);
  // A slower sample (RTT 2000) with an asymmetric delay does not replace it.
  REQUIRE(e.add({5000, 6900 + 1000}, 7000));
  CHECK(e.offsetUs() == 1000);
  CHECK(e.rttUs() == 400);
  CHECK_FALSE(e.add({9000, 0}, 8000));  // arrived before it was sent
  CHECK_FALSE(e.synced());  // two pongs: not yet trusted
  // The server reboots: its clock now reads local - 50 s. After a window of slower samples the old best leaves.
  const std::int64_t jumped = -50'000'000;
  for (std::size_t i = 0; i < tsp::OffsetEstimator::kWindow; ++i) {
    const std::int64_t sent = 100'000 + static_cast<std::int64_t>(i) * 10'000;
    REQUIRE(e.add({static_cast<std::uint64_t>(sent), static_cast<std::uint64_t>(sent + 300 + jumped)}, sent + 600));
  }
  CHECK(e.synced());
  CHECK(e.offsetUs() == jumped);
  CHECK(e.rttUs() == 600);
}

TEST_CASE("TSP client syncs to a loopback TimeSyncServer within 1 ms", "[nt4][tsp]") {
  sockaddr_in addr{};
  const int server = boundLoopbackSocket(addr);
  const std::int64_t server_ahead_us = 5'000'000;
  std::atomic<bool> done{false};
  std::atomic<int> answered{0};
  std::thread responder([&] {
    while (!done) {
      pollfd p{server, POLLIN, 0};
      if (poll(&p, 1, 20) <= 0) continue;
      std::array<std::uint8_t, 64> in{};
      sockaddr_in from{};
      socklen_t from_len = sizeof from;
      const ssize_t n = recvfrom(server, in.data(), in.size(), 0, reinterpret_cast<sockaddr*>(&from), &from_len);
      if (n != static_cast<ssize_t>(tsp::kPingBytes) || in[0] != 1 || in[1] != 1) continue;
      if (answered == 1) {  // one forged pong for a ping never sent: must be dropped
        std::array<std::uint8_t, tsp::kPongBytes> forged = {1, 2, 9, 9, 9, 9, 9, 9, 9, 9, 0, 0, 0, 0, 0, 0, 0, 0};
        sendto(server, forged.data(), forged.size(), 0, reinterpret_cast<sockaddr*>(&from), from_len);
      }
      std::array<std::uint8_t, tsp::kPongBytes> out{};
      out[0] = 1;
      out[1] = 2;
      std::copy(in.begin() + 2, in.begin() + 10, out.begin() + 2);
      const auto now = static_cast<std::uint64_t>(fovea::hal::monotonicUs() + server_ahead_us);
      for (int i = 0; i < 8; ++i) out[static_cast<std::size_t>(10 + i)] = static_cast<std::uint8_t>(now >> (8 * i));
      sendto(server, out.data(), out.size(), 0, reinterpret_cast<sockaddr*>(&from), from_len);
      ++answered;
    }
  });
  tsp::ClientOptions options;
  options.port = ntohs(addr.sin_port);
  options.fast_period_us = 20'000;
  tsp::Client client(options);
  REQUIRE(client.start().has_value());
  tsp::ClientStatus st;
  for (int i = 0; i < 200 && st.pongs_received < 5; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    st = client.status();
  }
  client.stop();
  done = true;
  responder.join();
  close(server);
  REQUIRE(st.synced);
  CHECK(st.pongs_received >= 5);
  CHECK(st.pongs_dropped >= 1);  // the forged one
  CHECK(std::abs(st.offset_us - server_ahead_us) < 1000);
  CHECK(st.rtt_us < 1000 * 50);
  CHECK(st.last_pong_local_us > 0);
  CHECK(st.kernel_stamped == (kernelStampsAvailable() ? st.pongs_received : 0));
}

TEST_CASE("TSP pongs are timed by the kernel's receive stamp, not by when the reader woke", "[nt4][tsp]") {
  // A reader that wakes 40 ms late (a busy coprocessor) must still see the datagram's true arrival: with
  // recv's return time instead, Cristian's algorithm would be 20 ms off.
  if (!kernelStampsAvailable()) return;
  sockaddr_in addr{};
  const int rx = boundLoopbackSocket(addr);
  const int tx = socket(AF_INET, SOCK_DGRAM, 0);
  REQUIRE(tx >= 0);
  REQUIRE(tsp::enableReceiveStamps(rx));
  // Linux turns arrival stamping on lazily: the first socket that asks schedules work that flips a static key,
  // and until it has run (tens of ms on a loaded CI machine: CI saw it) a datagram is stamped when recvmsg
  // reads it instead. So the measurement is repeated until one datagram is stamped at its arrival; a client
  // that ignored the stamp would never be, and fails. Loopback delivery is stamped inside sendto, so the stamp
  // must fall between clock reads on both sides of the send.
  const std::array<std::uint8_t, 3> hello = {1, 2, 3};
  std::array<std::uint8_t, 16> buffer{};
  bool stamped_at_arrival = false;
  std::int64_t before_send_us = 0, after_send_us = 0, read_us = 0;
  tsp::Received got;
  for (int attempt = 0; attempt < 25 && !stamped_at_arrival; ++attempt) {
    before_send_us = fovea::hal::monotonicUs();
    REQUIRE(sendto(tx, hello.data(), hello.size(), 0, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 3);
    after_send_us = fovea::hal::monotonicUs();
    std::this_thread::sleep_for(std::chrono::milliseconds(40));
    got = tsp::receiveStamped(rx, buffer);
    read_us = fovea::hal::monotonicUs();
    REQUIRE(got.bytes == 3);
    CHECK(buffer[2] == 3);
    REQUIRE(got.kernel_stamped);
    // The two clocks' mapping is good to well under a millisecond.
    stamped_at_arrival = got.arrived_us >= before_send_us - 1000 && got.arrived_us <= after_send_us + 1000;
  }
  close(rx);
  close(tx);
  INFO("send window " << before_send_us << ".." << after_send_us << " us, stamp " << got.arrived_us << ", read "
                      << read_us);
  CHECK(stamped_at_arrival);
  CHECK(read_us - got.arrived_us > 30'000);  // recv's own return time would fail this: it is 40 ms later
}

TEST_CASE("TSP client with nobody listening keeps pinging and stays unsynced", "[nt4][tsp]") {
  tsp::ClientOptions options;
  options.port = 9;  // discard: nothing answers on loopback
  options.fast_period_us = 10'000;
  tsp::Client client(options);
  REQUIRE(client.start().has_value());
  std::this_thread::sleep_for(std::chrono::milliseconds(80));
  const auto st = client.status();
  client.stop();
  CHECK_FALSE(st.synced);
  CHECK(st.pings_sent >= 2);
}
