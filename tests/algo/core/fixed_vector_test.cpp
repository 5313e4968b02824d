// Tests for fovea/algo/core/fixed_vector.hpp, with std::vector as the oracle for random operation sequences.
#include "fovea/algo/core/fixed_vector.hpp"

#include <catch2/catch.hpp>
#include <random>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"

TEST_CASE("FixedVector matches std::vector under random operations until full", "[algo][core]") {
  constexpr std::size_t kCapacity = 37;
  std::mt19937 rng(1234);
  fovea::FixedVector<int> fixed(kCapacity);
  std::vector<int> oracle;
  std::uint64_t expected_drops = 0;
  for (int step = 0; step < 20000; ++step) {
    const int op = static_cast<int>(rng() % 10);
    if (op < 6) {
      const int value = static_cast<int>(rng());
      const bool stored = fixed.push_back(value);
      if (oracle.size() < kCapacity) {
        REQUIRE(stored);
        oracle.push_back(value);
      } else {
        REQUIRE_FALSE(stored);
        ++expected_drops;
      }
    } else if (op < 8 && !oracle.empty()) {
      fixed.pop_back();
      oracle.pop_back();
    } else if (op == 8 && !oracle.empty()) {
      const std::size_t index = rng() % oracle.size();
      fixed.eraseUnordered(index);
      oracle[index] = oracle.back();
      oracle.pop_back();
    } else if (op == 9 && rng() % 50 == 0) {
      fixed.clear();
      oracle.clear();
    }
    REQUIRE(fixed.size() == oracle.size());
    REQUIRE(std::equal(fixed.begin(), fixed.end(), oracle.begin(), oracle.end()));
  }
  CHECK(fixed.dropped() == expected_drops);
  CHECK(expected_drops > 0);
  CHECK(fixed.capacity() == kCapacity);
}

TEST_CASE("FixedVector never allocates after construction", "[algo][core][nomalloc]") {
  fovea::FixedVector<std::string> names(8);  // std::string: elements are constructed and destroyed properly
  fovea::test::AllocGuard guard;
  for (int round = 0; round < 1000; ++round) {
    for (int i = 0; i < 10; ++i) names.emplace_back("tag");  // short strings stay in the SSO buffer
    names.clear();
  }
  CHECK(names.dropped() == 2000);
  CHECK(guard.counts().allocations == 0);
}

TEST_CASE("FixedVector moves without copying elements", "[algo][core]") {
  fovea::FixedVector<int> a(4);
  a.push_back(1);
  a.push_back(2);
  const int* storage = a.data();
  fovea::FixedVector<int> b(std::move(a));
  CHECK(b.data() == storage);
  CHECK(b.size() == 2);
  CHECK(a.size() == 0);  // NOLINT(bugprone-use-after-move): the moved-from state is specified as empty
  CHECK(a.capacity() == 0);
  a = std::move(b);
  CHECK(a.size() == 2);
  CHECK(a.span()[1] == 2);
}

TEST_CASE("A zero-capacity FixedVector refuses everything", "[algo][core]") {
  fovea::FixedVector<int> none(0);
  CHECK(none.full());
  CHECK(none.emplace_back(3) == nullptr);
  CHECK(none.dropped() == 1);
}
