// Tests for NT4 MessagePack encoding and decoding: the spec's own example, round trips of every value type,
// bounded buffers, and malformed frames.
#include "fovea/fw/nt4/codec.hpp"

#include <array>
#include <catch2/catch.hpp>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"

using namespace fovea::fw::nt4;

namespace {

std::vector<BinaryMessage> decodeAll(std::span<const std::uint8_t> bytes, DecodeCounts* counts = nullptr) {
  std::vector<BinaryMessage> out;
  auto r = decodeBinaryFrame(bytes, [&](const BinaryMessage& m) { out.push_back(m); });
  REQUIRE(r.has_value());
  if (counts != nullptr) *counts = *r;
  return out;
}

Value roundTrip(const ValueRef& v) {
  std::array<std::uint8_t, 4096> buffer{};
  MessageWriter w(buffer);
  REQUIRE(w.append(7, 123456789, v));
  auto messages = decodeAll(w.bytes());
  REQUIRE(messages.size() == 1);
  CHECK(messages[0].id == 7);
  CHECK(messages[0].timestamp_us == 123456789);
  return messages[0].value;
}

}  // namespace

TEST_CASE("The spec's 17-byte double update decodes and encodes byte for byte", "[fw][nt4]") {
  // NT 4.1 spec, "Binary Data Frames": id 50, timestamp 2 minutes, type double, value 0.1234.
  const std::array<std::uint8_t, 17> spec = {0x94, 0x32, 0xD2, 0x07, 0x27, 0x0E, 0x00, 0x01, 0xCB,
                                             0x3F, 0xBF, 0x97, 0x24, 0x74, 0x53, 0x8E, 0xF3};
  auto messages = decodeAll(spec);
  REQUIRE(messages.size() == 1);
  CHECK(messages[0].id == 50);
  CHECK(messages[0].timestamp_us == 120'000'000);
  CHECK(messages[0].value.type == ValueType::kDouble);
  CHECK(messages[0].value.number == 0.1234);

  std::array<std::uint8_t, 64> buffer{};
  MessageWriter w(buffer);
  REQUIRE(w.append(50, 120'000'000, ValueRef::ofDouble(0.1234)));
  REQUIRE(w.size() == 17);
  CHECK(std::equal(spec.begin(), spec.end(), w.bytes().begin()));
}

TEST_CASE("An RTT probe is id -1 timestamp 0 with the local time as an int", "[fw][nt4]") {
  std::array<std::uint8_t, 32> buffer{};
  MessageWriter w(buffer);
  REQUIRE(w.append(kRttId, 0, ValueRef::ofInt(5'000'000)));
  // 94 | ff (-1) | 00 | 02 (int) | ce 00 4c 4b 40
  const std::array<std::uint8_t, 9> expected = {0x94, 0xFF, 0x00, 0x02, 0xCE, 0x00, 0x4C, 0x4B, 0x40};
  REQUIRE(w.size() == expected.size());
  CHECK(std::equal(expected.begin(), expected.end(), w.bytes().begin()));
}

TEST_CASE("Every value type round-trips", "[fw][nt4]") {
  CHECK(roundTrip(ValueRef::ofBoolean(true)).boolean);
  CHECK_FALSE(roundTrip(ValueRef::ofBoolean(false)).boolean);
  for (double d : {0.0, -1.5, 1e300, -4.9e-324, 3.141592653589793}) CHECK(roundTrip(ValueRef::ofDouble(d)).number == d);
  for (std::int64_t i : {std::int64_t{0}, std::int64_t{-1}, std::int64_t{127}, std::int64_t{-33}, std::int64_t{65536},
                         std::int64_t{-2147483649LL}, std::int64_t{9223372036854775807LL},
                         std::int64_t{-9223372036854775807LL - 1}}) {
    const Value v = roundTrip(ValueRef::ofInt(i));
    CHECK(v.type == ValueType::kInt);
    CHECK(v.integer == i);
  }
  CHECK(roundTrip(ValueRef::ofFloat(2.5F)).single == 2.5F);
  CHECK(roundTrip(ValueRef::ofString("h\xC3\xA9llo \"nt\"")).text == "h\xC3\xA9llo \"nt\"");
  CHECK(roundTrip(ValueRef::ofString("")).text.empty());
  const std::array<std::uint8_t, 5> raw = {0, 255, 1, 0, 7};
  CHECK(roundTrip(ValueRef::ofRaw(raw)).bytes == std::vector<std::uint8_t>(raw.begin(), raw.end()));
  const std::array<std::uint8_t, 3> bools = {1, 0, 1};
  CHECK(roundTrip(ValueRef::ofBooleans(bools)).bytes == std::vector<std::uint8_t>{1, 0, 1});
  const std::array<double, 3> doubles = {1.0, -2.5, 1e-9};
  CHECK(roundTrip(ValueRef::ofDoubles(doubles)).doubles == std::vector<double>(doubles.begin(), doubles.end()));
  CHECK(roundTrip(ValueRef::ofDoubles({})).doubles.empty());
  const std::array<std::int64_t, 3> ints = {-5, 0, 1LL << 40};
  CHECK(roundTrip(ValueRef::ofInts(ints)).integers == std::vector<std::int64_t>(ints.begin(), ints.end()));
  const std::array<float, 2> floats = {0.5F, -8.0F};
  CHECK(roundTrip(ValueRef::ofFloats(floats)).singles == std::vector<float>(floats.begin(), floats.end()));
  const std::array<std::string_view, 3> texts = {"a", "", "longer text"};
  CHECK(roundTrip(ValueRef::ofStrings(texts)).texts == std::vector<std::string>{"a", "", "longer text"});
  // Each type code is the spec's.
  CHECK(roundTrip(ValueRef::ofStrings(texts)).type == ValueType::kStringArray);
  CHECK(static_cast<int>(ValueType::kStringArray) == 20);
}

TEST_CASE("Type strings map to the spec's codes", "[fw][nt4]") {
  CHECK(typeFromString("double[]") == ValueType::kDoubleArray);
  CHECK(typeFromString("json") == ValueType::kString);
  CHECK(typeFromString("photonstruct:PhotonPipelineResult:4b2ff16a964b5e2bf04be0c1454d91c4") == ValueType::kRaw);
  CHECK(typeFromString("structschema") == ValueType::kRaw);
  CHECK(typeString(ValueType::kIntArray) == "int[]");
  CHECK_FALSE(typeFromCode(6).has_value());
  CHECK(typeFromCode(19) == ValueType::kFloatArray);
}

TEST_CASE("Several messages in one frame decode in order", "[fw][nt4]") {
  std::array<std::uint8_t, 256> buffer{};
  MessageWriter w(buffer);
  REQUIRE(w.append(1, 10, ValueRef::ofInt(1)));
  REQUIRE(w.append(2, 20, ValueRef::ofString("two")));
  REQUIRE(w.append(3, 30, ValueRef::ofBoolean(true)));
  auto messages = decodeAll(w.bytes());
  REQUIRE(messages.size() == 3);
  CHECK(messages[1].value.text == "two");
  CHECK(messages[2].timestamp_us == 30);
}

TEST_CASE("A message that does not fit leaves the buffer as it was", "[fw][nt4]") {
  std::array<std::uint8_t, 24> buffer{};
  MessageWriter w(buffer);
  REQUIRE(w.append(1, 1, ValueRef::ofDouble(1.0)));
  const std::size_t before = w.size();
  const std::array<double, 4> big = {1, 2, 3, 4};
  CHECK_FALSE(w.append(2, 2, ValueRef::ofDoubles(big)));
  CHECK(w.size() == before);
  CHECK(decodeAll(w.bytes()).size() == 1);
}

TEST_CASE("Encoding a message allocates nothing", "[fw][nt4][nomalloc]") {
  std::array<std::uint8_t, 2048> buffer{};
  const std::array<double, 64> doubles{};
  const std::array<std::string_view, 2> texts = {"x", "y"};
  fovea::test::AllocGuard guard;
  for (int i = 0; i < 100; ++i) {
    MessageWriter w(buffer);
    w.append(i, 1000 + i, ValueRef::ofDoubles(doubles));
    w.append(i, 1000 + i, ValueRef::ofStrings(texts));
    (void)encodeTypeAndValue(ValueRef::ofInt(i), buffer);
  }
  CHECK(guard.counts().allocations == 0);
}

TEST_CASE("Messages of the wrong shape are skipped and counted", "[fw][nt4]") {
  // fixarray(3) [1, 2, 3]; a map; [1, 2, 99 (unknown type), 0]; [1, 2, 1 (double), "str"]; then a good one.
  std::vector<std::uint8_t> frame = {0x93, 0x01, 0x02, 0x03, 0x80, 0x94, 0x01, 0x02, 0x63, 0x00,
                                     0x94, 0x01, 0x02, 0x01, 0xA3, 's', 't', 'r'};
  std::array<std::uint8_t, 32> buffer{};
  MessageWriter w(buffer);
  REQUIRE(w.append(9, 9, ValueRef::ofBoolean(true)));
  frame.insert(frame.end(), w.bytes().begin(), w.bytes().end());
  DecodeCounts counts;
  auto messages = decodeAll(frame, &counts);
  CHECK(messages.size() == 1);
  CHECK(counts.skipped == 4);
  CHECK(messages[0].id == 9);
}

TEST_CASE("Malformed MessagePack never crashes and never holds unbounded memory", "[fw][nt4]") {
  // A declared 4-billion-element array, a truncated double, a 4 GiB binary header, reserved byte 0xc1.
  const std::vector<std::vector<std::uint8_t>> hostile = {
      {0xDD, 0xFF, 0xFF, 0xFF, 0xFF},
      {0x94, 0x01, 0x02, 0x01, 0xCB, 0x3F},
      {0x94, 0x01, 0x02, 0x05, 0xC6, 0xFF, 0xFF, 0xFF, 0xFF},
      {0xC1},
  };
  for (const auto& frame : hostile) {
    fovea::test::AllocGuard guard;
    auto r = decodeBinaryFrame(frame, [](const BinaryMessage&) {});
    CHECK((!r.has_value() || r->delivered == 0));
    CHECK(guard.counts().bytes < (1U << 20));
  }
  // Random frames and random mutations of a valid one: any result is fine as long as nothing crashes.
  std::mt19937 rng(12345);
  std::array<std::uint8_t, 256> valid_buffer{};
  MessageWriter w(valid_buffer);
  const std::array<double, 6> doubles = {1, 2, 3, 4, 5, 6};
  w.append(3, 1'000'000, ValueRef::ofDoubles(doubles));
  w.append(4, 2'000'000, ValueRef::ofString("abc"));
  std::size_t delivered = 0;
  for (int round = 0; round < 3000; ++round) {
    std::vector<std::uint8_t> frame(w.bytes().begin(), w.bytes().end());
    if (round % 2 == 0) {
      frame.resize(rng() % 64);
      for (auto& b : frame) b = static_cast<std::uint8_t>(rng());
    } else {
      for (int k = 0; k < 3; ++k) frame[rng() % frame.size()] = static_cast<std::uint8_t>(rng());
    }
    auto r = decodeBinaryFrame(frame, [&](const BinaryMessage&) { ++delivered; });
    (void)r;
  }
  CHECK(delivered > 0);  // some mutations leave messages intact: the decoder still delivers those
}
