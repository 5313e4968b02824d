// The NT4 client's protocol state, without sockets: topics and their newest values, per-connection ids, time
// sync, keep-alive and the frames to send next. The WebSocket transport (client.hpp) feeds it and drains it;
// the unit tests drive it directly.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/fw/nt4/codec.hpp"
#include "fovea/fw/nt4/messages.hpp"
#include "fovea/fw/nt4/time_sync.hpp"
#include "fovea/fw/nt4/value.hpp"

namespace fovea::fw::nt4 {

/// Which subprotocol the server chose.
enum class Protocol : std::uint8_t { kV40, kV41 };

inline constexpr std::string_view kSubprotocolV41 = "v4.1.networktables.first.wpi.edu";
inline constexpr std::string_view kSubprotocolV40 = "networktables.first.wpi.edu";

/// A topic this client publishes.
struct TopicSpec {
  std::string name;
  std::string type_string;  ///< "double", "int[]", "photonstruct:PhotonPipelineResult:<uuid>", "structschema"...
  nlohmann::json properties = nlohmann::json::object();
  /// Capacity of the encoded `type, value` (bytes), reserved once; a larger value is refused and counted.
  std::size_t max_value_bytes = 64;
};

struct CoreOptions {
  /// Largest frame we combine messages into: Ethernet 1500 - IPv4 20 - TCP 20 (+12 timestamps) - WebSocket
  /// header 14 (client frames are masked) - margin. A single larger message goes alone in its own frame.
  std::size_t mtu_bytes = 1400;
  std::int64_t ping_interval_us = 200'000;   ///< 4.1: WebSocket PING period (spec recommends 200 ms)
  std::int64_t ping_timeout_us = 1'000'000;  ///< 4.1: no PONG for this long: disconnect (spec: 1 s)
  std::int64_t rtt_interval_us = 1'000'000;  ///< 4.0: RTT probes double as keep-alive (spec: 1 s)
  std::int64_t rtt_timeout_us = 3'000'000;   ///< 4.0: no RTT reply for this long: disconnect (spec: 3 s)
  std::int64_t resync_interval_us = 1'000'000;  ///< 4.1: periodic RTT probes for the time sync
  /// Probes exchanged one after another right after connecting, before any control message: the lowest RTT of
  /// these sets the first offset (one probe alone may catch a busy server and be off by half its RTT).
  int initial_probes = 8;
};

/// A latency histogram in 10 us bins up to 100 ms (larger samples land in the last bin).
class LatencyHistogram {
 public:
  static constexpr std::size_t kBins = 10'000;
  static constexpr std::int64_t kBinUs = 10;
  void add(std::int64_t us) {
    const auto bin = static_cast<std::size_t>(us < 0 ? 0 : us / kBinUs);
    ++bins_[bin < kBins ? bin : kBins - 1];
    ++count_;
  }
  [[nodiscard]] std::uint64_t count() const { return count_; }
  /// The q-quantile (0..1) in us: the upper edge of the bin holding it; 0 without samples.
  [[nodiscard]] std::int64_t quantileUs(double q) const;
  void clear() { *this = LatencyHistogram{}; }

 private:
  std::array<std::uint32_t, kBins> bins_{};
  std::uint64_t count_ = 0;
};

struct CoreStats {
  std::uint64_t connections = 0;        ///< connections opened
  std::uint64_t values_set = 0;
  std::uint64_t values_replaced = 0;    ///< a newer value replaced one not yet sent (newest wins)
  std::uint64_t values_refused = 0;     ///< larger than the topic's capacity, or an unknown handle
  std::uint64_t values_sent = 0;
  std::uint64_t frames_sent = 0;
  std::uint64_t bytes_sent = 0;
  std::uint64_t text_ignored = 0;       ///< malformed or unknown control messages received
  std::uint64_t binary_skipped = 0;     ///< malformed value messages received
  std::uint64_t binary_frames_bad = 0;  ///< binary frames that were not MessagePack
  std::uint64_t type_conflicts = 0;     ///< topics announced with another type than ours (not sent)
};

/// The newest value of a robot input (a subscribed topic) as numbers: a numeric scalar is one element, a
/// numeric array up to kMaxElements. Written by the network thread, read lock-free by any thread (seqlock).
class InputSlot {
 public:
  static constexpr std::size_t kMaxElements = 8;  // robot_orientation_set has 6
  struct Sample {
    std::array<double, kMaxElements> values{};
    std::uint8_t count = 0;
    std::int64_t server_time_us = 0;
    bool valid = false;
  };
  void write(const Sample& sample);
  /// The newest sample; retries while a write is in progress (a write takes nanoseconds, never a lock).
  [[nodiscard]] Sample read() const;

 private:
  std::atomic<std::uint32_t> sequence_{0};
  std::array<std::atomic<std::uint64_t>, kMaxElements> bits_{};
  std::atomic<std::uint8_t> count_{0};
  std::atomic<std::int64_t> server_time_us_{0};
  std::atomic<bool> valid_{false};
};

class ClientCore {
 public:
  explicit ClientCore(const CoreOptions& options = {});

  // --- Start-up (may allocate) ---
  /// Registers a topic to publish; returns its handle.
  int addTopic(TopicSpec spec);
  /// The sweep period a robot input is subscribed with (the spec's `periodic`, seconds).
  static constexpr double kInputPeriodS = 0.01;
  /// Registers a robot input: a topic subscribed to whose newest numeric value is kept in an InputSlot.
  int addInput(std::string topic);
  /// Adds a subscription whose values are not kept (e.g. `$sub$` meta-topics, for the server's bookkeeping).
  void addSubscription(std::vector<std::string> topics, SubscribeOptions options);
  [[nodiscard]] std::size_t topicCount() const { return topics_.size(); }
  [[nodiscard]] const TopicSpec& topic(int handle) const { return topics_[static_cast<std::size_t>(handle)].spec; }

  // --- Values (network thread; never allocates) ---
  /// Stores `value` as the topic's newest value, stamped with the local time `local_ts_us` (CLOCK_MONOTONIC),
  /// converted to server time when sent. `enqueue_us` (local) is when the result entered the publisher, for
  /// the latency statistics (0: not measured). A value not yet sent is replaced (newest wins). False when the
  /// encoded value exceeds the topic's capacity.
  bool setValue(int handle, const ValueRef& value, std::int64_t local_ts_us, std::int64_t enqueue_us = 0);

  // --- Connection (network thread) ---
  void onConnected(Protocol protocol, std::int64_t now_us);
  void onDisconnected();
  [[nodiscard]] bool connected() const { return connected_; }
  [[nodiscard]] Protocol protocol() const { return protocol_; }
  void onText(std::string_view text);
  void onBinary(std::span<const std::uint8_t> frame, std::int64_t now_us);
  void onPong(std::int64_t now_us);

  enum class FrameKind : std::uint8_t { kNone, kText, kBinary };
  /// The next frame to send, written into `text` or `binary` (whose capacity is kept; it grows once to the
  /// largest frame). Order: RTT probe, control messages, values. kNone when there is nothing to send now.
  FrameKind nextFrame(std::int64_t now_us, std::string& text, std::vector<std::uint8_t>& binary);
  /// The frame last returned by nextFrame() is on the wire (its write completed).
  void onFrameWritten(std::int64_t now_us);
  /// 4.1 only: whether a WebSocket PING is due; call onPingSent() when sending it.
  [[nodiscard]] bool pingDue(std::int64_t now_us) const;
  void onPingSent(std::int64_t now_us);
  /// The connection is dead by the spec's aliveness rules (no PONG within 1 s on 4.1, no RTT reply in 3 s).
  [[nodiscard]] bool timedOut(std::int64_t now_us) const;

  [[nodiscard]] const TimeSync& timeSync() const { return sync_; }
  /// Values are only sent once this is true (spec: nothing but timestamp-0 values before the clock is synced).
  [[nodiscard]] bool ready() const { return connected_ && sync_.synced() && phase_ != Phase::kSyncing; }
  [[nodiscard]] const CoreStats& stats() const { return stats_; }
  [[nodiscard]] const LatencyHistogram& latency() const { return latency_; }
  void clearLatency() { latency_.clear(); }
  [[nodiscard]] const InputSlot& input(int handle) const { return *inputs_[static_cast<std::size_t>(handle)].slot; }
  /// The server's topic id of a published topic on this connection (after its announce), for tests.
  [[nodiscard]] std::optional<std::int64_t> announcedId(int handle) const;
  /// The pubuid of a topic on this connection.
  [[nodiscard]] std::int64_t pubuid(int handle) const { return topics_[static_cast<std::size_t>(handle)].pubuid; }

 private:
  struct Topic {
    TopicSpec spec;
    ValueType type = ValueType::kDouble;
    std::vector<std::uint8_t> encoded;  // type code + value, capacity max_value_bytes
    std::size_t encoded_size = 0;
    bool has_value = false;
    bool dirty = false;
    std::int64_t local_ts_us = 0;
    std::int64_t enqueue_us = 0;
    std::int64_t pubuid = 0;
    std::optional<std::int64_t> server_id;
    bool conflict = false;
  };
  struct Input {
    std::string topic;
    std::unique_ptr<InputSlot> slot;
    std::optional<std::int64_t> server_id;
  };
  struct Subscription {
    std::vector<std::string> topics;
    SubscribeOptions options;
  };
  enum class Phase : std::uint8_t { kSyncing, kControl, kReady };

  void queueControlMessages();
  void sendProbe(std::int64_t now_us, std::vector<std::uint8_t>& binary);
  FrameKind valuesFrame(std::vector<std::uint8_t>& binary);

  CoreOptions options_;
  std::vector<Topic> topics_;
  std::vector<Input> inputs_;
  std::vector<Subscription> subscriptions_;
  std::vector<int> dirty_;           // handles in the order they became dirty
  std::vector<std::int64_t> inflight_enqueue_;
  std::vector<std::string> pending_text_;
  std::size_t pending_text_next_ = 0;
  TimeSync sync_;
  CoreStats stats_;
  LatencyHistogram latency_;
  Protocol protocol_ = Protocol::kV41;
  Phase phase_ = Phase::kSyncing;
  bool connected_ = false;
  bool probe_outstanding_ = false;
  int initial_replies_ = 0;
  std::int64_t connected_at_us_ = 0;
  std::int64_t last_probe_us_ = 0;
  std::int64_t last_ping_us_ = 0;
  std::int64_t last_pong_us_ = 0;
  std::int64_t next_uid_ = 1;  // pubuids and subuids; never reused, not even across connections
};

}  // namespace fovea::fw::nt4
