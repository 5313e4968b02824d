// Tests for fovea/algo/core/result_queue.hpp: order, drop-oldest accounting, and a two-thread run.
#include "fovea/algo/core/result_queue.hpp"

#include <catch2/catch.hpp>
#include <thread>
#include <vector>

#include "support/alloc_counter.hpp"

namespace {
struct Result {
  std::uint64_t sequence = 0;
  std::uint64_t check = 0;  // a function of sequence: a torn copy would not match
  double payload[16] = {};
};
Result makeResult(std::uint64_t seq) {
  Result r;
  r.sequence = seq;
  r.check = seq * 2654435761U + 17;
  for (int i = 0; i < 16; ++i) r.payload[i] = static_cast<double>(seq) + i;
  return r;
}
}  // namespace

TEST_CASE("ResultQueue keeps order and drops the oldest when full", "[algo][core]") {
  fovea::ResultQueue<int> queue(4);
  REQUIRE(queue.capacity() == 4);
  for (int i = 0; i < 4; ++i) CHECK(queue.push(i));
  CHECK_FALSE(queue.push(4));  // drops 0
  CHECK_FALSE(queue.push(5));  // drops 1
  CHECK(queue.dropped() == 2);
  int out = -1;
  std::vector<int> seen;
  while (queue.pop(out)) seen.push_back(out);
  CHECK(seen == std::vector<int>{2, 3, 4, 5});
  CHECK_FALSE(queue.pop(out));
}

TEST_CASE("ResultQueue rounds its capacity up to a power of two", "[algo][core]") {
  CHECK(fovea::ResultQueue<int>(5).capacity() == 8);
  CHECK(fovea::ResultQueue<int>(0).capacity() == 2);
}

TEST_CASE("ResultQueue between two threads loses nothing it does not count", "[algo][core]") {
  constexpr std::uint64_t kCount = 200000;
  fovea::ResultQueue<Result> queue(8);
  std::uint64_t received = 0;
  std::uint64_t last = 0;
  bool ordered = true;
  bool intact = true;
  std::atomic<bool> done{false};
  std::thread consumer([&] {
    Result r;
    for (;;) {
      if (queue.pop(r)) {
        ++received;
        if (received > 1 && r.sequence <= last) ordered = false;
        if (r.check != r.sequence * 2654435761U + 17 || r.payload[15] != static_cast<double>(r.sequence) + 15) {
          intact = false;
        }
        last = r.sequence;
      } else if (done.load()) {
        if (!queue.pop(r)) break;
        ++received;
        last = r.sequence;
      }
    }
  });
  for (std::uint64_t i = 1; i <= kCount; ++i) queue.push(makeResult(i));
  done = true;
  consumer.join();
  CHECK(ordered);
  CHECK(intact);
  CHECK(received + queue.dropped() == kCount);
  CHECK(received > 0);
}

TEST_CASE("ResultQueue push and pop do not allocate", "[algo][core][nomalloc]") {
  fovea::ResultQueue<Result> queue(16);
  fovea::test::AllocGuard guard;
  Result out;
  for (std::uint64_t i = 0; i < 1000; ++i) {
    queue.push(makeResult(i));
    if (i % 3 == 0) queue.pop(out);
  }
  CHECK(guard.counts().allocations == 0);
}
