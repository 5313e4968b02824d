// The NT4 client's socket-free protocol state: what to send next, what the server told us.
#include "fovea/fw/nt4/client_core.hpp"

#include <algorithm>
#include <bit>
#include <cstring>

namespace fovea::fw::nt4 {

std::int64_t LatencyHistogram::quantileUs(double q) const {
  if (count_ == 0) return 0;
  const auto target = static_cast<std::uint64_t>(q * static_cast<double>(count_ - 1)) + 1;
  std::uint64_t seen = 0;
  for (std::size_t i = 0; i < kBins; ++i) {
    seen += bins_[i];
    if (seen >= target) return static_cast<std::int64_t>(i + 1) * kBinUs;
  }
  return static_cast<std::int64_t>(kBins) * kBinUs;
}

void InputSlot::write(const Sample& sample) {
  const std::uint32_t s = sequence_.load(std::memory_order_relaxed);
  sequence_.store(s + 1, std::memory_order_relaxed);  // odd: a write is in progress
  std::atomic_thread_fence(std::memory_order_release);
  for (std::size_t i = 0; i < kMaxElements; ++i) {
    bits_[i].store(std::bit_cast<std::uint64_t>(sample.values[i]), std::memory_order_relaxed);
  }
  count_.store(sample.count, std::memory_order_relaxed);
  server_time_us_.store(sample.server_time_us, std::memory_order_relaxed);
  valid_.store(sample.valid, std::memory_order_relaxed);
  sequence_.store(s + 2, std::memory_order_release);
}

InputSlot::Sample InputSlot::read() const {
  Sample out;
  for (;;) {
    const std::uint32_t before = sequence_.load(std::memory_order_acquire);
    if ((before & 1U) != 0) continue;
    for (std::size_t i = 0; i < kMaxElements; ++i) {
      out.values[i] = std::bit_cast<double>(bits_[i].load(std::memory_order_relaxed));
    }
    out.count = count_.load(std::memory_order_relaxed);
    out.server_time_us = server_time_us_.load(std::memory_order_relaxed);
    out.valid = valid_.load(std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_acquire);
    if (sequence_.load(std::memory_order_relaxed) == before) return out;
  }
}

ClientCore::ClientCore(const CoreOptions& options) : options_(options) {}

int ClientCore::addTopic(TopicSpec spec) {
  Topic t;
  t.type = typeFromString(spec.type_string);
  t.encoded.resize(std::max<std::size_t>(spec.max_value_bytes, 16));
  t.spec = std::move(spec);
  topics_.push_back(std::move(t));
  dirty_.reserve(topics_.size());
  inflight_enqueue_.reserve(topics_.size());
  return static_cast<int>(topics_.size() - 1);
}

int ClientCore::addInput(std::string topic) {
  Input in;
  in.topic = std::move(topic);
  in.slot = std::make_unique<InputSlot>();
  inputs_.push_back(std::move(in));
  return static_cast<int>(inputs_.size() - 1);
}

void ClientCore::addSubscription(std::vector<std::string> topics, SubscribeOptions options) {
  subscriptions_.push_back(Subscription{std::move(topics), options});
}

bool ClientCore::setValue(int handle, const ValueRef& value, std::int64_t local_ts_us, std::int64_t enqueue_us) {
  if (handle < 0 || static_cast<std::size_t>(handle) >= topics_.size()) {
    ++stats_.values_refused;
    return false;
  }
  Topic& t = topics_[static_cast<std::size_t>(handle)];
  const std::size_t n = encodeTypeAndValue(value, t.encoded);
  if (n == 0 || value.type != t.type) {
    ++stats_.values_refused;
    return false;
  }
  ++stats_.values_set;
  t.encoded_size = n;
  t.has_value = true;
  t.local_ts_us = local_ts_us;
  t.enqueue_us = enqueue_us;
  if (t.dirty) {
    ++stats_.values_replaced;
  } else {
    t.dirty = true;
    dirty_.push_back(handle);
  }
  return true;
}

void ClientCore::onConnected(Protocol protocol, std::int64_t now_us) {
  connected_ = true;
  protocol_ = protocol;
  phase_ = Phase::kSyncing;
  sync_.reset();
  probe_outstanding_ = false;
  initial_replies_ = 0;
  connected_at_us_ = now_us;
  last_probe_us_ = 0;
  last_ping_us_ = now_us;
  last_pong_us_ = now_us;
  pending_text_.clear();
  pending_text_next_ = 0;
  inflight_enqueue_.clear();
  ++stats_.connections;
  // Topic ids are connection-specific: forget the old ones, take fresh pubuids (never reused).
  for (Topic& t : topics_) {
    t.server_id.reset();
    t.conflict = false;
    t.pubuid = next_uid_++;
  }
  for (Input& in : inputs_) in.server_id.reset();
  // Full republish: every value we hold goes out again once the clock is synced, with its original time.
  dirty_.clear();
  for (std::size_t i = 0; i < topics_.size(); ++i) {
    topics_[i].dirty = topics_[i].has_value;
    if (topics_[i].dirty) dirty_.push_back(static_cast<int>(i));
  }
}

void ClientCore::onDisconnected() {
  connected_ = false;
  probe_outstanding_ = false;
  inflight_enqueue_.clear();
}

void ClientCore::queueControlMessages() {
  // Control messages combined into text frames of at most about one MTU (spec, "Fragmentation").
  pending_text_.clear();
  pending_text_next_ = 0;
  nlohmann::json batch = nlohmann::json::array();
  std::size_t batch_bytes = 2;
  auto add = [&](nlohmann::json m) {
    std::string s = m.dump();
    if (!batch.empty() && batch_bytes + s.size() + 1 > options_.mtu_bytes) {
      pending_text_.push_back(batch.dump());
      batch = nlohmann::json::array();
      batch_bytes = 2;
    }
    batch_bytes += s.size() + 1;
    batch.push_back(std::move(m));
  };
  for (const Topic& t : topics_) add(publishMessage(t.spec.name, t.pubuid, t.spec.type_string, t.spec.properties));
  // A robot input is sent every 10 ms, not at the spec's default sweep of 100 ms: robot code sets the heading
  // every 20 ms loop, and a heading 100 ms late is older than the pipelines take (sfm.gyro_max_age_ms, 100) and
  // than a recording writes (docs/NT4.md, "Robot inputs").
  for (const Input& in : inputs_) {
    add(subscribeMessage({in.topic}, next_uid_++,
                         SubscribeOptions{.periodic_s = kInputPeriodS, .all = {}, .topics_only = {}, .prefix = {}}));
  }
  for (const Subscription& s : subscriptions_) add(subscribeMessage(s.topics, next_uid_++, s.options));
  if (!batch.empty()) pending_text_.push_back(batch.dump());
}

void ClientCore::sendProbe(std::int64_t now_us, std::vector<std::uint8_t>& binary) {
  binary.resize(32);
  MessageWriter w(binary);
  w.append(kRttId, 0, ValueRef::ofInt(now_us));
  binary.resize(w.size());
  probe_outstanding_ = true;
  last_probe_us_ = now_us;
}

ClientCore::FrameKind ClientCore::nextFrame(std::int64_t now_us, std::string& text,
                                            std::vector<std::uint8_t>& binary) {
  if (!connected_) return FrameKind::kNone;
  inflight_enqueue_.clear();
  if (phase_ == Phase::kSyncing) {
    // RTT first, before any control message, so nothing else delays the measurement (spec 4.1).
    if (!probe_outstanding_) {
      sendProbe(now_us, binary);
      return FrameKind::kBinary;
    }
    return FrameKind::kNone;
  }
  const std::int64_t probe_period =
      protocol_ == Protocol::kV41 ? options_.resync_interval_us : options_.rtt_interval_us;
  if (now_us - last_probe_us_ >= probe_period) {
    sendProbe(now_us, binary);
    return FrameKind::kBinary;
  }
  if (pending_text_next_ < pending_text_.size()) {
    text.assign(pending_text_[pending_text_next_++]);
    if (pending_text_next_ == pending_text_.size()) phase_ = Phase::kReady;
    return FrameKind::kText;
  }
  if (phase_ != Phase::kReady) phase_ = Phase::kReady;
  return valuesFrame(binary);
}

ClientCore::FrameKind ClientCore::valuesFrame(std::vector<std::uint8_t>& binary) {
  if (dirty_.empty() || !sync_.synced()) return FrameKind::kNone;
  // Capacity: one MTU, or the largest single message when that is larger (grows once, then stays).
  std::size_t need = options_.mtu_bytes;
  for (int h : dirty_) {
    need = std::max(need, topics_[static_cast<std::size_t>(h)].encoded_size + kMaxMessageHeaderBytes);
  }
  if (binary.capacity() < need) binary.reserve(need);
  binary.resize(binary.capacity());
  MessageWriter w(binary);
  std::size_t taken = 0;
  for (; taken < dirty_.size(); ++taken) {
    Topic& t = topics_[static_cast<std::size_t>(dirty_[taken])];
    if (t.conflict) {
      t.dirty = false;
      continue;
    }
    const std::int64_t ts = t.local_ts_us == 0 ? 0 : *sync_.toServer(t.local_ts_us);
    const std::size_t before = w.size();
    // Combine up to the MTU; a message larger than the MTU alone may exceed it.
    if (before > 0 && before + t.encoded_size + kMaxMessageHeaderBytes > options_.mtu_bytes) break;
    if (!w.appendEncoded(t.pubuid, std::max<std::int64_t>(ts, 0), std::span(t.encoded).first(t.encoded_size))) {
      break;
    }
    t.dirty = false;
    if (t.enqueue_us != 0) inflight_enqueue_.push_back(t.enqueue_us);
    ++stats_.values_sent;
  }
  dirty_.erase(dirty_.begin(), dirty_.begin() + static_cast<std::ptrdiff_t>(taken));
  if (w.size() == 0) return FrameKind::kNone;
  binary.resize(w.size());
  return FrameKind::kBinary;
}

void ClientCore::onFrameWritten(std::int64_t now_us) {
  ++stats_.frames_sent;
  for (std::int64_t enq : inflight_enqueue_) latency_.add(now_us - enq);
  inflight_enqueue_.clear();
}

bool ClientCore::pingDue(std::int64_t now_us) const {
  return connected_ && protocol_ == Protocol::kV41 && now_us - last_ping_us_ >= options_.ping_interval_us;
}

void ClientCore::onPingSent(std::int64_t now_us) { last_ping_us_ = now_us; }

void ClientCore::onPong(std::int64_t now_us) { last_pong_us_ = now_us; }

bool ClientCore::timedOut(std::int64_t now_us) const {
  if (!connected_) return false;
  if (protocol_ == Protocol::kV41) {
    if (now_us - last_pong_us_ > options_.ping_timeout_us) return true;
  }
  // Both versions: the RTT probes must be answered (on 4.0 this is the keep-alive).
  const std::int64_t last_reply = sync_.lastReplyLocalUs().value_or(connected_at_us_);
  return probe_outstanding_ && now_us - std::max(last_reply, last_probe_us_) > options_.rtt_timeout_us;
}

std::optional<std::int64_t> ClientCore::announcedId(int handle) const {
  return topics_[static_cast<std::size_t>(handle)].server_id;
}

void ClientCore::onText(std::string_view text) {
  ParsedText parsed = parseTextFrame(text);
  if (!parsed.valid_json) {
    ++stats_.text_ignored;
    return;
  }
  stats_.text_ignored += parsed.ignored;
  for (const ServerMessage& m : parsed.messages) {
    if (const auto* a = std::get_if<AnnounceMessage>(&m)) {
      for (Topic& t : topics_) {
        if (t.spec.name != a->name) continue;
        if (a->pubuid && *a->pubuid != t.pubuid) continue;
        t.server_id = a->id;
        // The announce carries the topic's real type; a mismatch means the server ignores our values.
        if (a->type != t.spec.type_string && typeFromString(a->type) != t.type) {
          if (!t.conflict) ++stats_.type_conflicts;
          t.conflict = true;
        }
      }
      for (Input& in : inputs_) {
        if (in.topic == a->name) in.server_id = a->id;
      }
    } else if (const auto* u = std::get_if<UnannounceMessage>(&m)) {
      for (Input& in : inputs_) {
        if (in.server_id && *in.server_id == u->id) {
          in.server_id.reset();
          in.slot->write(InputSlot::Sample{});  // the value is gone with the topic
        }
      }
      for (Topic& t : topics_) {
        if (t.server_id && *t.server_id == u->id) t.server_id.reset();
      }
    }
    // properties: nothing fovea acts on yet (the spec lets clients ignore unknown properties).
  }
}

void ClientCore::onBinary(std::span<const std::uint8_t> frame, std::int64_t now_us) {
  auto result = decodeBinaryFrame(frame, [&](const BinaryMessage& m) {
    if (m.id == kRttId) {
      const auto probe = m.value.asDouble();
      if (probe && m.value.type == ValueType::kInt) {
        probe_outstanding_ = false;
        sync_.onReply(m.timestamp_us, m.value.integer, now_us);
        if (phase_ == Phase::kSyncing) ++initial_replies_;
        if (phase_ == Phase::kSyncing && sync_.synced() && initial_replies_ >= options_.initial_probes) {
          phase_ = Phase::kControl;
          queueControlMessages();
        }
      }
      return;
    }
    for (Input& in : inputs_) {
      if (!in.server_id || *in.server_id != m.id) continue;
      InputSlot::Sample s;
      s.server_time_us = m.timestamp_us;
      if (const auto v = m.value.asDouble()) {
        s.values[0] = *v;
        s.count = 1;
        s.valid = true;
      } else if (m.value.type == ValueType::kDoubleArray || m.value.type == ValueType::kFloatArray ||
                 m.value.type == ValueType::kIntArray) {
        const std::size_t n = m.value.type == ValueType::kDoubleArray ? m.value.doubles.size()
                              : m.value.type == ValueType::kFloatArray ? m.value.singles.size()
                                                                       : m.value.integers.size();
        s.count = static_cast<std::uint8_t>(std::min(n, InputSlot::kMaxElements));
        for (std::size_t i = 0; i < s.count; ++i) {
          s.values[i] = m.value.type == ValueType::kDoubleArray  ? m.value.doubles[i]
                        : m.value.type == ValueType::kFloatArray ? static_cast<double>(m.value.singles[i])
                                                                 : static_cast<double>(m.value.integers[i]);
        }
        s.valid = true;
      }
      if (s.valid) in.slot->write(s);
    }
  });
  if (!result) {
    ++stats_.binary_frames_bad;
    return;
  }
  stats_.binary_skipped += result->skipped;
}

}  // namespace fovea::fw::nt4
