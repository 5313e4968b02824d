// Tests for SlotQueue: ownership moves with the index, the oldest is reused when full, two threads agree.
#include "fovea/algo/core/slot_queue.hpp"

#include <catch2/catch.hpp>
#include <cstring>
#include <thread>

#include "support/alloc_counter.hpp"

namespace {
void fill(std::span<std::byte> bytes, std::uint64_t value) {
  for (std::size_t i = 0; i + sizeof value <= bytes.size(); i += sizeof value) std::memcpy(&bytes[i], &value, sizeof value);
}
bool uniform(std::span<std::byte> bytes, std::uint64_t& value) {
  std::memcpy(&value, bytes.data(), sizeof value);
  for (std::size_t i = 0; i + sizeof value <= bytes.size(); i += sizeof value) {
    std::uint64_t v = 0;
    std::memcpy(&v, &bytes[i], sizeof v);
    if (v != value) return false;
  }
  return true;
}
}  // namespace

TEST_CASE("SlotQueue hands slots over in order and reuses the oldest when full", "[algo][core]") {
  fovea::SlotQueue queue(3, 100);
  CHECK(queue.slotBytes() % alignof(std::max_align_t) == 0);
  for (std::uint64_t v = 1; v <= 5; ++v) {
    const int slot = queue.acquire();
    REQUIRE(slot >= 0);
    fill(queue.bytes(slot), v);
    queue.publish(slot);
  }
  CHECK(queue.dropped() == 2);
  std::uint64_t seen = 0;
  for (std::uint64_t expect = 3; expect <= 5; ++expect) {
    const int slot = queue.next();
    REQUIRE(slot >= 0);
    REQUIRE(uniform(queue.bytes(slot), seen));
    CHECK(seen == expect);
    queue.recycle(slot);
  }
  CHECK(queue.next() == -1);
}

TEST_CASE("SlotQueue between two threads delivers whole slots in order", "[algo][core]") {
  fovea::SlotQueue queue(4, 256);
  constexpr std::uint64_t kCount = 100000;
  bool torn = false, ordered = true;
  std::uint64_t received = 0, last = 0;
  std::atomic<bool> done{false};
  std::thread consumer([&] {
    for (;;) {
      int slot = queue.next();
      if (slot < 0) {
        if (!done) continue;
        slot = queue.next();  // everything was published before `done`: drain what is left, then stop
        if (slot < 0) break;
      }
      std::uint64_t v = 0;
      if (!uniform(queue.bytes(slot), v)) torn = true;
      if (v <= last) ordered = false;
      last = v;
      ++received;
      queue.recycle(slot);
    }
  });
  for (std::uint64_t v = 1; v <= kCount; ++v) {
    const int slot = queue.acquire();
    if (slot < 0) continue;
    fill(queue.bytes(slot), v);
    queue.publish(slot);
  }
  done = true;
  consumer.join();
  CHECK_FALSE(torn);
  CHECK(ordered);
  CHECK(received + queue.dropped() == kCount);
}

TEST_CASE("SlotQueue does not allocate after construction", "[algo][core][nomalloc]") {
  fovea::SlotQueue queue(8, 512);
  fovea::test::AllocGuard guard;
  for (int i = 0; i < 1000; ++i) {
    const int slot = queue.acquire();
    queue.publish(slot);
    if (i % 2 == 0) queue.recycle(queue.next());
  }
  CHECK(guard.counts().allocations == 0);
}
