// NT4 publisher load: 6 cameras x 50 results/s with every topic set through fovea's publisher to an NT4 server
// on loopback (in this process, its own thread). Reports the enqueue-to-wire latency (publish() to the
// WebSocket write completing) and the publisher's CPU use. Usage: fovea_nt4_bench [--quick]
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "fovea/fw/nt4/codec.hpp"
#include "fovea/fw/nt4/publisher.hpp"
#include "fovea/hal/clock.hpp"

// glibc's documented malloc replacement, counting only on threads that ask (the capture threads here).
extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t n, std::size_t size);
void* __libc_realloc(void* p, std::size_t size);
void __libc_free(void* p);
}
namespace {
thread_local std::uint64_t* t_alloc_counter = nullptr;
}
extern "C" {
void* malloc(std::size_t size) {
  if (t_alloc_counter != nullptr) ++*t_alloc_counter;
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) {
  if (t_alloc_counter != nullptr) ++*t_alloc_counter;
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t size) {
  if (t_alloc_counter != nullptr) ++*t_alloc_counter;
  return __libc_realloc(p, size);
}
void free(void* p) { __libc_free(p); }
}

namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using namespace fovea::fw::nt4;

/// A minimal NT4 server: accepts one client on 4.1, answers RTT probes, counts value messages.
struct LoopbackServer {
  asio::io_context io;
  tcp::acceptor acceptor{io, tcp::endpoint(asio::ip::make_address("127.0.0.1"), 0)};
  std::thread thread;
  std::atomic<std::uint64_t> values{0};
  std::atomic<std::uint64_t> bytes{0};

  std::uint16_t port() const { return acceptor.local_endpoint().port(); }

  void start() {
    thread = std::thread([this] {
      beast::error_code ec;
      tcp::socket socket(io);
      acceptor.accept(socket, ec);
      if (ec) return;
      websocket::stream<tcp::socket> ws(std::move(socket));
      ws.set_option(websocket::stream_base::decorator([](websocket::response_type& res) {
        res.set(beast::http::field::sec_websocket_protocol, std::string(kSubprotocolV41));
      }));
      ws.accept(ec);
      if (ec) return;
      beast::flat_buffer buffer;
      std::vector<std::uint8_t> reply(64);
      for (;;) {
        ws.read(buffer, ec);
        if (ec) return;
        if (ws.got_binary()) {
          const auto data = buffer.cdata();
          bytes += data.size();
          std::int64_t probe = -1;
          auto r = decodeBinaryFrame(std::span(static_cast<const std::uint8_t*>(data.data()), data.size()),
                                     [&](const BinaryMessage& m) {
                                       if (m.id == kRttId) probe = m.value.integer;
                                       else ++values;
                                     });
          (void)r;
          if (probe >= 0) {
            reply.resize(64);
            MessageWriter w(reply);
            w.append(kRttId, fovea::hal::monotonicUs() + 1'000'000'000, ValueRef::ofInt(probe));
            reply.resize(w.size());
            ws.binary(true);
            ws.write(asio::buffer(reply), ec);
            if (ec) return;
          }
        }
        buffer.consume(buffer.size());
      }
    });
  }
  void join() {
    if (thread.joinable()) thread.join();
  }
};

CameraSnapshot frame(std::uint64_t seq, int tags) {
  CameraSnapshot s;
  s.sequence = seq;
  s.processing_latency_us = 10'000;
  s.capture_us = fovea::hal::monotonicUs() - s.processing_latency_us;
  s.fps = 50;
  s.has_pose = true;
  s.T_field_robot = {3.0 + 0.001 * static_cast<double>(seq), 4.0, 0.0, 1, 0, 0, 0};
  s.tag_count = static_cast<std::uint8_t>(tags);
  for (int i = 0; i < tags; ++i) {
    TagObservation& t = s.tags[static_cast<std::size_t>(i)];
    t.id = i + 1;
    t.tx_deg = i;
    t.area_percent = 0.5;
    t.T_camera_tag_best = {3.0 + i, 0.2 * i, 0.3, 1, 0, 0, 0};
    t.T_camera_tag_alt = t.T_camera_tag_best;
    t.used_in_pose = true;
  }
  s.has_multitag = true;
  s.note_count = 2;
  return s;
}

std::int64_t processCpuUs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  constexpr int kCameras = 6;
  constexpr int kRateHz = 50;
  constexpr int kTags = 4;
  const double warmup_s = quick ? 0.5 : 2.0;
  const double measure_s = quick ? 2.0 : 20.0;

  LoopbackServer server;
  server.start();
  PublisherOptions options;
  options.client.port = server.port();
  options.client.client_name = "fovea-bench";
  for (int c = 0; c < kCameras; ++c) {
    options.cameras.push_back({"cam" + std::to_string(c), TopicSets{.fovea = true, .seed = true, .limelight = true,
                                                                     .photonvision = true, .limelight_name = "",
                                                                     .photon_name = ""}});
  }
  auto created = Publisher::create(options);
  if (!created) {
    std::fprintf(stderr, "nt4_bench: %s\n", created.error().message);
    return 1;
  }
  Publisher& publisher = **created;
  if (!publisher.start()) return 1;
  // Wait for the connection and the time sync.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!publisher.status().synced && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (!publisher.status().synced) {
    std::fprintf(stderr, "nt4_bench: no connection to the loopback server\n");
    return 1;
  }

  // One capture thread per camera, 50 results/s each, phases staggered as real cameras are.
  std::atomic<bool> measuring{false};
  std::atomic<bool> running{true};
  std::vector<std::uint64_t> allocs(kCameras, 0);
  std::vector<std::vector<double>> call_us(kCameras);
  std::vector<std::thread> cameras;
  for (int c = 0; c < kCameras; ++c) {
    cameras.emplace_back([&, c] {
      call_us[static_cast<std::size_t>(c)].reserve(static_cast<std::size_t>(kRateHz * (measure_s + warmup_s + 2)));
      auto next = std::chrono::steady_clock::now() + std::chrono::microseconds(c * 1000000 / kRateHz / kCameras);
      std::uint64_t seq = 0;
      while (running) {
        std::this_thread::sleep_until(next);
        next += std::chrono::microseconds(1000000 / kRateHz);
        const CameraSnapshot s = frame(++seq, kTags);
        std::uint64_t count = 0;
        t_alloc_counter = measuring ? &count : nullptr;
        const auto t0 = std::chrono::steady_clock::now();
        publisher.publish(static_cast<std::size_t>(c), s);
        const auto t1 = std::chrono::steady_clock::now();
        t_alloc_counter = nullptr;
        if (measuring) {
          allocs[static_cast<std::size_t>(c)] += count;
          call_us[static_cast<std::size_t>(c)].push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
        }
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(warmup_s));
  publisher.client().clearLatency();
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the clear takes effect on the next tick
  const ClientStatus before = publisher.status();
  const std::uint64_t values_before = server.values;
  const std::int64_t process_cpu_before = processCpuUs();
  const auto wall_before = std::chrono::steady_clock::now();
  measuring = true;
  std::this_thread::sleep_for(std::chrono::duration<double>(measure_s));
  measuring = false;
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const ClientStatus after = publisher.status();
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_before).count();
  const std::int64_t process_cpu_after = processCpuUs();
  const std::uint64_t values_after = server.values;
  running = false;
  for (auto& t : cameras) t.join();

  std::vector<double> calls;
  std::uint64_t total_allocs = 0;
  for (int c = 0; c < kCameras; ++c) {
    calls.insert(calls.end(), call_us[static_cast<std::size_t>(c)].begin(), call_us[static_cast<std::size_t>(c)].end());
    total_allocs += allocs[static_cast<std::size_t>(c)];
  }
  std::sort(calls.begin(), calls.end());
  const double results = static_cast<double>(calls.size());
  // Publisher CPU: the network thread (its CLOCK_THREAD_CPUTIME_ID) plus the capture threads' publish() calls.
  const double network_cpu_us = static_cast<double>(after.thread_cpu_us - before.thread_cpu_us);
  double publish_us = 0;
  for (double v : calls) publish_us += v;
  const double cpu_percent = 100.0 * (network_cpu_us + publish_us) / (wall_s * 1e6);
  const double p50_ms = static_cast<double>(after.latency_p50_us) / 1000.0;
  const double p99_ms = static_cast<double>(after.latency_p99_us) / 1000.0;
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double rss_mb = static_cast<double>(usage.ru_maxrss) / 1024.0;
  const std::string inputs = std::to_string(kCameras) + " cameras x " + std::to_string(kRateHz) +
                             " results/s, " + std::to_string(kTags) +
                             " tags each, sets fovea+seed+limelight+photonvision, loopback WebSocket (4.1), " +
                             std::to_string(static_cast<int>(measure_s)) + " s measured";

  nlohmann::json latency = {
      {"name", "nt4.enqueue_to_wire_p99"},
      {"fovea_ms", p99_ms},
      {"p50_ms", p50_ms},
      {"p99_ms", p99_ms},
      {"samples", after.latency_samples},
      {"baseline", "issue 10 budget: p99 <= 2 ms"},
      {"baseline_ms", 2.0},
      {"ratio", p99_ms > 0 ? 2.0 / p99_ms : 0.0},
      {"peak_rss_mb", rss_mb},
      {"allocs_per_frame", results > 0 ? static_cast<double>(total_allocs) / results : 0.0},
      {"values_per_s", static_cast<double>(values_after - values_before) / wall_s},
      {"frames_per_s", static_cast<double>(after.core.frames_sent - before.core.frames_sent) / wall_s},
      {"results_replaced", after.core.values_replaced - before.core.values_replaced},
      {"reconnects", after.reconnects},
      {"inputs", inputs},
  };
  nlohmann::json cpu = {
      {"name", "nt4.publisher_cpu"},
      {"fovea_ms", results > 0 ? (network_cpu_us + publish_us) / results / 1000.0 : 0.0},
      {"cpu_percent_of_core", cpu_percent},
      {"network_thread_cpu_percent", 100.0 * network_cpu_us / (wall_s * 1e6)},
      {"process_cpu_percent_incl_server", 100.0 * static_cast<double>(process_cpu_after - process_cpu_before) /
                                              (wall_s * 1e6)},
      {"publish_call_median_us", calls.empty() ? 0.0 : calls[calls.size() / 2]},
      {"publish_call_max_us", calls.empty() ? 0.0 : calls.back()},
      {"baseline", "issue 10 budget: <= 5 % of a core"},
      {"baseline_ms", nullptr},
      {"ratio", nullptr},
      {"peak_rss_mb", rss_mb},
      {"allocs_per_frame", results > 0 ? static_cast<double>(total_allocs) / results : 0.0},
      {"inputs", inputs + "; fovea_ms = publisher CPU ms per result"},
  };
  std::printf("%s\n%s\n", latency.dump().c_str(), cpu.dump().c_str());
  publisher.stop();
  server.join();
  return 0;
}
