// NT4 binary frames: MessagePack `[id, timestamp_us, type, value]` messages written into fixed buffers, and
// decoding of received frames with bounded memory (msgpack-cxx does the MessagePack work).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/fw/nt4/value.hpp"

namespace fovea::fw::nt4 {

/// The topic/publisher id reserved for time synchronisation (spec, "Timestamps").
inline constexpr std::int64_t kRttId = -1;

/// Appends MessagePack messages to a caller-owned byte buffer; never allocates. A message that does not fit is
/// not written at all (the buffer keeps its previous, complete content) and append returns false.
class MessageWriter {
 public:
  explicit MessageWriter(std::span<std::uint8_t> storage) : storage_(storage) {}

  /// Appends `[id, timestamp_us, type, value]`. Timestamps and ids use the smallest signed MessagePack integer
  /// format (the spec's example writes 120000000 as `D2 07 27 0E 00`).
  bool append(std::int64_t id, std::int64_t timestamp_us, const ValueRef& value);

  /// Appends a message whose type code and value are already encoded (`encodeTypeAndValue`).
  bool appendEncoded(std::int64_t id, std::int64_t timestamp_us, std::span<const std::uint8_t> type_and_value);

  [[nodiscard]] std::span<const std::uint8_t> bytes() const { return storage_.first(size_); }
  [[nodiscard]] std::size_t size() const { return size_; }
  [[nodiscard]] std::size_t capacity() const { return storage_.size(); }
  void clear() { size_ = 0; }

 private:
  std::span<std::uint8_t> storage_;
  std::size_t size_ = 0;
};

/// Encodes only the `type, value` part of a message into `out`; returns the byte count, 0 when it does not fit.
[[nodiscard]] std::size_t encodeTypeAndValue(const ValueRef& value, std::span<std::uint8_t> out);

/// Bytes `[id, timestamp]` plus the array header can take at most (fixarray 1 + int64 9 + int64 9).
inline constexpr std::size_t kMaxMessageHeaderBytes = 19;

/// One decoded binary message.
struct BinaryMessage {
  std::int64_t id = 0;
  std::int64_t timestamp_us = 0;
  Value value;
};

/// Limits on what one received frame may make the decoder hold: anything larger is malformed.
struct DecodeLimits {
  std::size_t max_array_elements = 65536;
  std::size_t max_string_bytes = 1 << 20;
  std::size_t max_binary_bytes = 1 << 20;
};

/// Decodes every message of a binary frame and calls `on_message` for each well-formed one. Messages that are
/// not 4-element arrays, or whose value does not match its type code, are skipped and counted in the return
/// value's `skipped`; a frame that is not valid MessagePack stops decoding with kBadInput (the messages before
/// the fault have been delivered). Never throws.
struct DecodeCounts {
  std::size_t delivered = 0;
  std::size_t skipped = 0;
};
[[nodiscard]] Expected<DecodeCounts> decodeBinaryFrame(std::span<const std::uint8_t> frame,
                                                       const std::function<void(const BinaryMessage&)>& on_message,
                                                       const DecodeLimits& limits = {});

}  // namespace fovea::fw::nt4
