// NT4 MessagePack encoding into fixed buffers and bounded decoding of received binary frames.
#include "fovea/fw/nt4/codec.hpp"

#include <array>
#include <bit>
#include <cstring>
#include <exception>
#include <limits>
// GCC 12 at -Og (host-debug) reports msgpack::zone's own operator delete, which frees what its operator new
// malloc'ed, as "free called on a pointer from a mismatched allocation function" once unpack() inlines both
// (the same false-positive family as the others FoveaTargets.cmake turns off for GCC < 13). Off for this header
// only, so fovea's code keeps the check; ASan checks mismatched deallocation at run time.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#include <msgpack.hpp>
#pragma GCC diagnostic pop

namespace fovea::fw::nt4 {
namespace {

/// A msgpack-cxx output stream over a fixed span: writes past the end set `overflow` and are dropped.
struct SpanStream {
  std::span<std::uint8_t> storage;
  std::size_t size = 0;
  bool overflow = false;

  void write(const char* data, std::size_t n) {
    if (overflow || n > storage.size() - size) {
      overflow = true;
      return;
    }
    std::memcpy(storage.data() + size, data, n);
    size += n;
  }
};

using Packer = msgpack::packer<SpanStream>;

/// float 64 (0xcb) and float 32 (0xca), big-endian. msgpack-cxx's pack_double/pack_float write integral
/// values as integers, but NT4's double and float types are the float families on the wire.
void packFloat64(SpanStream& out, double v) {
  const auto bits = std::bit_cast<std::uint64_t>(v);
  std::array<char, 9> b{};
  b[0] = static_cast<char>(0xCB);
  for (int i = 0; i < 8; ++i) b[static_cast<std::size_t>(1 + i)] = static_cast<char>((bits >> (56 - 8 * i)) & 0xFF);
  out.write(b.data(), b.size());
}

void packFloat32(SpanStream& out, float v) {
  const auto bits = std::bit_cast<std::uint32_t>(v);
  std::array<char, 5> b{};
  b[0] = static_cast<char>(0xCA);
  for (int i = 0; i < 4; ++i) b[static_cast<std::size_t>(1 + i)] = static_cast<char>((bits >> (24 - 8 * i)) & 0xFF);
  out.write(b.data(), b.size());
}

/// The smallest signed MessagePack integer for `v`: positive/negative fixint, then int8/16/32/64 (0xd0-0xd3).
void packSigned(Packer& pk, std::int64_t v) {
  if (v >= -32 && v <= 127) {
    pk.pack_int64(v);  // msgpack-cxx writes a fixint for this range
  } else if (v >= std::numeric_limits<std::int8_t>::min() && v <= std::numeric_limits<std::int8_t>::max()) {
    pk.pack_fix_int8(static_cast<std::int8_t>(v));
  } else if (v >= std::numeric_limits<std::int16_t>::min() && v <= std::numeric_limits<std::int16_t>::max()) {
    pk.pack_fix_int16(static_cast<std::int16_t>(v));
  } else if (v >= std::numeric_limits<std::int32_t>::min() && v <= std::numeric_limits<std::int32_t>::max()) {
    pk.pack_fix_int32(static_cast<std::int32_t>(v));
  } else {
    pk.pack_fix_int64(v);
  }
}

void packValue(Packer& pk, SpanStream& stream, const ValueRef& value) {
  pk.pack_uint8(static_cast<std::uint8_t>(value.type));
  switch (value.type) {
    case ValueType::kBoolean:
      if (value.boolean) pk.pack_true(); else pk.pack_false();
      break;
    case ValueType::kDouble: packFloat64(stream, value.number); break;
    case ValueType::kInt: pk.pack_int64(value.integer); break;
    case ValueType::kFloat: packFloat32(stream, value.single); break;
    case ValueType::kString:
      pk.pack_str(static_cast<std::uint32_t>(value.text.size()));
      pk.pack_str_body(value.text.data(), static_cast<std::uint32_t>(value.text.size()));
      break;
    case ValueType::kRaw:
      pk.pack_bin(static_cast<std::uint32_t>(value.bytes.size()));
      pk.pack_bin_body(reinterpret_cast<const char*>(value.bytes.data()), static_cast<std::uint32_t>(value.bytes.size()));
      break;
    case ValueType::kBooleanArray:
      pk.pack_array(static_cast<std::uint32_t>(value.bytes.size()));
      for (std::uint8_t b : value.bytes) {
        if (b != 0) pk.pack_true(); else pk.pack_false();
      }
      break;
    case ValueType::kDoubleArray:
      pk.pack_array(static_cast<std::uint32_t>(value.doubles.size()));
      for (double d : value.doubles) packFloat64(stream, d);
      break;
    case ValueType::kIntArray:
      pk.pack_array(static_cast<std::uint32_t>(value.integers.size()));
      for (std::int64_t i : value.integers) pk.pack_int64(i);
      break;
    case ValueType::kFloatArray:
      pk.pack_array(static_cast<std::uint32_t>(value.singles.size()));
      for (float f : value.singles) packFloat32(stream, f);
      break;
    case ValueType::kStringArray:
      pk.pack_array(static_cast<std::uint32_t>(value.texts.size()));
      for (std::string_view s : value.texts) {
        pk.pack_str(static_cast<std::uint32_t>(s.size()));
        pk.pack_str_body(s.data(), static_cast<std::uint32_t>(s.size()));
      }
      break;
  }
}

bool toInt64(const msgpack::object& o, std::int64_t& out) {
  if (o.type == msgpack::type::POSITIVE_INTEGER) {
    if (o.via.u64 > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) return false;
    out = static_cast<std::int64_t>(o.via.u64);
    return true;
  }
  if (o.type == msgpack::type::NEGATIVE_INTEGER) {
    out = o.via.i64;
    return true;
  }
  return false;
}

bool toDouble(const msgpack::object& o, double& out) {
  if (o.type == msgpack::type::FLOAT64 || o.type == msgpack::type::FLOAT32) {
    out = o.via.f64;
    return true;
  }
  std::int64_t i = 0;
  if (toInt64(o, i)) {  // a peer may send an integer where a number is expected
    out = static_cast<double>(i);
    return true;
  }
  return false;
}

/// Fills `out` from `o` for the wire type `type`; false when the value does not match the type.
bool decodeValue(ValueType type, const msgpack::object& o, Value& out) {
  out.type = type;
  switch (type) {
    case ValueType::kBoolean:
      if (o.type != msgpack::type::BOOLEAN) return false;
      out.boolean = o.via.boolean;
      return true;
    case ValueType::kDouble: return toDouble(o, out.number);
    case ValueType::kInt: return toInt64(o, out.integer);
    case ValueType::kFloat: {
      double d = 0;
      if (!toDouble(o, d)) return false;
      out.single = static_cast<float>(d);
      return true;
    }
    case ValueType::kString:
      if (o.type != msgpack::type::STR) return false;
      out.text.assign(o.via.str.ptr, o.via.str.size);
      return true;
    case ValueType::kRaw:
      if (o.type != msgpack::type::BIN && o.type != msgpack::type::STR) return false;
      {
        const auto* p = reinterpret_cast<const std::uint8_t*>(o.type == msgpack::type::BIN ? o.via.bin.ptr : o.via.str.ptr);
        const std::uint32_t n = o.type == msgpack::type::BIN ? o.via.bin.size : o.via.str.size;
        out.bytes.assign(p, p + n);
      }
      return true;
    default: break;
  }
  if (o.type != msgpack::type::ARRAY) return false;
  const std::span<const msgpack::object> items(o.via.array.ptr, o.via.array.size);
  switch (type) {
    case ValueType::kBooleanArray:
      out.bytes.reserve(items.size());
      for (const auto& item : items) {
        if (item.type != msgpack::type::BOOLEAN) return false;
        out.bytes.push_back(item.via.boolean ? 1 : 0);
      }
      return true;
    case ValueType::kDoubleArray:
      out.doubles.reserve(items.size());
      for (const auto& item : items) {
        double d = 0;
        if (!toDouble(item, d)) return false;
        out.doubles.push_back(d);
      }
      return true;
    case ValueType::kIntArray:
      out.integers.reserve(items.size());
      for (const auto& item : items) {
        std::int64_t i = 0;
        if (!toInt64(item, i)) return false;
        out.integers.push_back(i);
      }
      return true;
    case ValueType::kFloatArray:
      out.singles.reserve(items.size());
      for (const auto& item : items) {
        double d = 0;
        if (!toDouble(item, d)) return false;
        out.singles.push_back(static_cast<float>(d));
      }
      return true;
    case ValueType::kStringArray:
      out.texts.reserve(items.size());
      for (const auto& item : items) {
        if (item.type != msgpack::type::STR) return false;
        out.texts.emplace_back(item.via.str.ptr, item.via.str.size);
      }
      return true;
    default: return false;
  }
}

}  // namespace

bool MessageWriter::append(std::int64_t id, std::int64_t timestamp_us, const ValueRef& value) {
  SpanStream stream{storage_.subspan(size_)};
  Packer pk(stream);
  pk.pack_array(4);
  packSigned(pk, id);
  packSigned(pk, timestamp_us);
  packValue(pk, stream, value);
  if (stream.overflow) return false;
  size_ += stream.size;
  return true;
}

bool MessageWriter::appendEncoded(std::int64_t id, std::int64_t timestamp_us,
                                  std::span<const std::uint8_t> type_and_value) {
  SpanStream stream{storage_.subspan(size_)};
  Packer pk(stream);
  pk.pack_array(4);
  packSigned(pk, id);
  packSigned(pk, timestamp_us);
  stream.write(reinterpret_cast<const char*>(type_and_value.data()), type_and_value.size());
  if (stream.overflow) return false;
  size_ += stream.size;
  return true;
}

std::size_t encodeTypeAndValue(const ValueRef& value, std::span<std::uint8_t> out) {
  SpanStream stream{out};
  Packer pk(stream);
  packValue(pk, stream, value);
  return stream.overflow ? 0 : stream.size;
}

Expected<DecodeCounts> decodeBinaryFrame(std::span<const std::uint8_t> frame,
                                         const std::function<void(const BinaryMessage&)>& on_message,
                                         const DecodeLimits& limits) {
  DecodeCounts counts;
  const auto* data = reinterpret_cast<const char*>(frame.data());
  std::size_t offset = 0;
  // Maps and ext are never valid in NT4 value messages; depth 3 allows [id, ts, type, [elements]].
  const msgpack::unpack_limit limit(limits.max_array_elements, 0, limits.max_string_bytes, limits.max_binary_bytes,
                                    0, 3);
  BinaryMessage message;
  while (offset < frame.size()) {
    msgpack::object_handle handle;
    try {
      handle = msgpack::unpack(data, frame.size(), offset, nullptr, nullptr, limit);
    } catch (const std::exception&) {
      return std::unexpected(makeError(Errc::kBadInput, "malformed MessagePack in an NT4 binary frame",
                                       "at byte %zu of %zu, after %zu messages", offset, frame.size(),
                                       counts.delivered + counts.skipped));
    }
    const msgpack::object& o = handle.get();
    std::int64_t type_code = 0;
    if (o.type != msgpack::type::ARRAY || o.via.array.size != 4 || !toInt64(o.via.array.ptr[0], message.id) ||
        !toInt64(o.via.array.ptr[1], message.timestamp_us) || !toInt64(o.via.array.ptr[2], type_code)) {
      ++counts.skipped;
      continue;
    }
    const auto type = typeFromCode(static_cast<std::uint64_t>(type_code));
    message.value = Value{};
    if (type_code < 0 || !type || !decodeValue(*type, o.via.array.ptr[3], message.value)) {
      ++counts.skipped;
      continue;
    }
    on_message(message);
    ++counts.delivered;
  }
  return counts;
}

}  // namespace fovea::fw::nt4
