// The NT4 WebSocket transport on Boost.Beast: connect, subprotocol negotiation, keep-alive, reconnect with
// backoff, and the write loop that drains ClientCore. Everything runs on one network thread.
#include "fovea/fw/nt4/client.hpp"

#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/posix/stream_descriptor.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <mutex>
#include <optional>
#include <thread>

#include "fovea/hal/clock.hpp"

namespace fovea::fw::nt4 {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = boost::beast::http;
namespace websocket = boost::beast::websocket;
using tcp = asio::ip::tcp;

std::int64_t threadCpuUs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

/// One WebSocket connection; handlers hold it alive, and a connection marked dead ignores every completion.
struct Connection {
  explicit Connection(asio::io_context& io) : resolver(io), ws(io) {}
  tcp::resolver resolver;
  websocket::stream<beast::tcp_stream> ws;
  websocket::response_type response;
  beast::flat_buffer read_buffer;
  std::string text_out;
  std::vector<std::uint8_t> binary_out;
  bool open = false;
  bool dead = false;
  bool writing = false;
  bool pinging = false;
};

}  // namespace

struct Client::Impl {
  explicit Impl(ClientOptions o) : options(std::move(o)), core(options.core) {}

  ClientOptions options;
  ClientCore core;
  Pump pump;
  asio::io_context io;
  std::optional<asio::steady_timer> tick_timer;
  std::optional<asio::steady_timer> reconnect_timer;
  std::optional<asio::posix::stream_descriptor> wake_stream;
  int wake_fd = -1;
  std::shared_ptr<Connection> conn;
  std::int64_t backoff_us = 0;
  std::thread thread;
  std::atomic<bool> running{false};
  std::atomic<bool> wake_pending{false};
  mutable std::mutex status_mutex;
  ClientStatus status;
  std::atomic<std::int64_t> offset_us{0};  // server - local, for lock-free readers (capture threads)
  bool clear_latency = false;

  void runPump(std::int64_t now) {
    if (pump) pump(core, now);
  }

  void connect() {
    if (!running) return;
    auto c = std::make_shared<Connection>(io);
    conn = c;
    c->resolver.async_resolve(options.host, std::to_string(options.port),
                              [this, c](beast::error_code ec, tcp::resolver::results_type results) {
                                if (c->dead) return;
                                if (ec) return fail(c);
                                auto& stream = beast::get_lowest_layer(c->ws);
                                stream.expires_after(std::chrono::microseconds(options.connect_timeout_us));
                                stream.async_connect(results, [this, c](beast::error_code ec2, const tcp::endpoint&) {
                                  if (c->dead) return;
                                  if (ec2) return fail(c);
                                  handshake(c);
                                });
                              });
  }

  void handshake(const std::shared_ptr<Connection>& c) {
    auto& stream = beast::get_lowest_layer(c->ws);
    stream.socket().set_option(tcp::no_delay(true));  // small frames must not wait for Nagle
    const std::string offer = options.offer_v41
                                  ? std::string(kSubprotocolV41) + ", " + std::string(kSubprotocolV40)
                                  : std::string(kSubprotocolV40);
    c->ws.set_option(websocket::stream_base::decorator([offer](websocket::request_type& req) {
      req.set(http::field::sec_websocket_protocol, offer);
      req.set(http::field::user_agent, "fovea-nt4");
    }));
    c->ws.read_message_max(1U << 20);  // bounds what one received message can make us hold
    c->ws.auto_fragment(false);
    // A raw pointer: the callback lives inside c->ws, so holding c here would keep c alive for ever.
    Connection* raw = c.get();
    c->ws.control_callback([this, raw](websocket::frame_type kind, beast::string_view) {
      if (kind == websocket::frame_type::pong && !raw->dead) core.onPong(hal::monotonicUs());
    });
    const std::string host = options.host + ":" + std::to_string(options.port);
    c->ws.async_handshake(c->response, host, "/nt/" + options.client_name, [this, c](beast::error_code ec) {
      if (c->dead) return;
      if (ec) return fail(c);
      beast::get_lowest_layer(c->ws).expires_never();
      const auto field = c->response[http::field::sec_websocket_protocol];
      const std::string_view chosen(field.data(), field.size());
      Protocol protocol = Protocol::kV41;
      if (chosen == kSubprotocolV41 && options.offer_v41) {
        protocol = Protocol::kV41;
      } else if (chosen == kSubprotocolV40) {
        protocol = Protocol::kV40;
      } else {
        return fail(c);  // no common subprotocol: the spec says terminate
      }
      c->open = true;
      core.onConnected(protocol, hal::monotonicUs());
      read(c);
      runPump(hal::monotonicUs());
      flush(c);
    });
  }

  void read(const std::shared_ptr<Connection>& c) {
    c->ws.async_read(c->read_buffer, [this, c](beast::error_code ec, std::size_t) {
      if (c->dead) return;
      if (ec) return fail(c);
      const auto data = c->read_buffer.cdata();
      const std::int64_t now = hal::monotonicUs();
      if (c->ws.got_text()) {
        core.onText(std::string_view(static_cast<const char*>(data.data()), data.size()));
      } else {
        core.onBinary(std::span(static_cast<const std::uint8_t*>(data.data()), data.size()), now);
      }
      c->read_buffer.consume(c->read_buffer.size());
      if (core.ready()) backoff_us = 0;  // a working connection resets the backoff
      flush(c);
      read(c);
    });
  }

  void flush(const std::shared_ptr<Connection>& c) {
    if (!c->open || c->dead || c->writing) return;
    const std::int64_t now = hal::monotonicUs();
    const auto kind = core.nextFrame(now, c->text_out, c->binary_out);
    if (kind == ClientCore::FrameKind::kNone) return;
    c->writing = true;
    c->ws.text(kind == ClientCore::FrameKind::kText);
    auto buffer = kind == ClientCore::FrameKind::kText ? asio::buffer(c->text_out) : asio::buffer(c->binary_out);
    c->ws.async_write(buffer, [this, c](beast::error_code ec, std::size_t n) {
      c->writing = false;
      if (c->dead) return;
      if (ec) return fail(c);
      core.onFrameWritten(hal::monotonicUs());
      (void)n;
      flush(c);
    });
  }

  void ping(const std::shared_ptr<Connection>& c, std::int64_t now) {
    if (!c->open || c->dead || c->pinging || !core.pingDue(now)) return;
    c->pinging = true;
    core.onPingSent(now);
    c->ws.async_ping({}, [this, c](beast::error_code ec) {
      c->pinging = false;
      if (c->dead) return;
      if (ec) fail(c);
    });
  }

  void fail(const std::shared_ptr<Connection>& c) {
    if (c->dead) return;
    c->dead = true;
    const bool was_open = c->open;
    c->open = false;
    beast::error_code ignored;
    beast::get_lowest_layer(c->ws).socket().close(ignored);
    if (was_open) core.onDisconnected();
    if (!running) return;
    {
      std::lock_guard lock(status_mutex);
      ++status.reconnects;
    }
    backoff_us = backoff_us == 0 ? options.backoff_min_us : std::min(backoff_us * 2, options.backoff_max_us);
    reconnect_timer->expires_after(std::chrono::microseconds(backoff_us));
    reconnect_timer->async_wait([this](beast::error_code ec) {
      if (!ec) connect();
    });
  }

  void armWake() {
    wake_stream->async_wait(asio::posix::stream_descriptor::wait_read, [this](beast::error_code ec) {
      if (ec || !running) return;
      std::uint64_t counter = 0;
      [[maybe_unused]] const auto got = ::read(wake_fd, &counter, sizeof counter);
      wake_pending.store(false, std::memory_order_release);
      runPump(hal::monotonicUs());
      if (conn) flush(conn);
      armWake();
    });
  }

  void tick() {
    tick_timer->expires_after(std::chrono::microseconds(options.tick_us));
    tick_timer->async_wait([this](beast::error_code ec) {
      if (ec || !running) return;
      const std::int64_t now = hal::monotonicUs();
      runPump(now);
      if (conn && conn->open) {
        if (core.timedOut(now)) {
          fail(conn);
        } else {
          ping(conn, now);
          flush(conn);
        }
      }
      publishStatus();
      tick();
    });
  }

  void publishStatus() {
    std::lock_guard lock(status_mutex);
    if (clear_latency) {
      core.clearLatency();
      clear_latency = false;
    }
    status.connected = core.connected();
    status.synced = core.ready();
    status.protocol = core.protocol();
    status.offset_us = core.timeSync().offsetUs();
    offset_us.store(status.offset_us, std::memory_order_relaxed);
    status.rtt_us = core.timeSync().bestRttUs();
    status.last_pong_local_us = core.timeSync().lastReplyLocalUs().value_or(0);
    status.core = core.stats();
    status.latency_p50_us = core.latency().quantileUs(0.50);
    status.latency_p99_us = core.latency().quantileUs(0.99);
    status.latency_samples = core.latency().count();
    status.thread_cpu_us = threadCpuUs();
  }
};

Client::Client(ClientOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}

Client::~Client() { stop(); }

ClientCore& Client::core() { return impl_->core; }

void Client::setPump(Pump pump) { impl_->pump = std::move(pump); }

Status Client::start() {
  Impl& m = *impl_;
  if (m.running) return fail(Errc::kState, "NT4 client already started");
  m.wake_fd = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (m.wake_fd < 0) {
    return std::unexpected(makeError(Errc::kIo, "cannot create the NT4 wake-up eventfd", "%s", std::strerror(errno)));
  }
  m.tick_timer.emplace(m.io);
  m.reconnect_timer.emplace(m.io);
  m.wake_stream.emplace(m.io, m.wake_fd);
  m.running = true;
  m.wake_pending = false;  // wake-ups before start went nowhere; the first connection pumps anyway
  m.thread = std::thread([&m] {
    m.connect();
    m.armWake();
    m.tick();
    m.io.run();
    m.publishStatus();
  });
  return {};
}

void Client::stop() {
  Impl& m = *impl_;
  if (!m.running.exchange(false)) return;
  asio::post(m.io, [&m] {
    if (m.conn) m.fail(m.conn);
    m.tick_timer->cancel();
    m.reconnect_timer->cancel();
    beast::error_code ignored;
    m.wake_stream->cancel(ignored);
  });
  if (m.thread.joinable()) m.thread.join();
  m.wake_stream.reset();  // closes wake_fd
  m.wake_fd = -1;
}

void Client::wake() {
  Impl& m = *impl_;
  // One pending wake-up is enough: the pump takes every camera's newest result at once.
  if (m.wake_pending.exchange(true, std::memory_order_acq_rel)) return;
  const std::uint64_t one = 1;
  [[maybe_unused]] const auto put = ::write(m.wake_fd, &one, sizeof one);
}

std::int64_t Client::offsetUs() const { return impl_->offset_us.load(std::memory_order_relaxed); }

ClientStatus Client::status() const {
  std::lock_guard lock(impl_->status_mutex);
  return impl_->status;
}

void Client::clearLatency() {
  std::lock_guard lock(impl_->status_mutex);
  impl_->clear_latency = true;
}

}  // namespace fovea::fw::nt4
