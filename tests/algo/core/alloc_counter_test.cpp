// Tests for the allocation counter itself: it must see allocations, or every [nomalloc] test proves nothing.
#include "support/alloc_counter.hpp"

#include <catch2/catch.hpp>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <thread>
#include <vector>

namespace {
// Called through a volatile pointer so the compiler cannot elide the allocation it makes.
void* (*volatile g_malloc)(std::size_t) = std::malloc;
}  // namespace

TEST_CASE("AllocGuard is active in test binaries", "[algo][core][nomalloc]") { CHECK(fovea::test::allocCountingActive()); }

TEST_CASE("AllocGuard catches operator new", "[algo][core][nomalloc]") {
  fovea::test::AllocGuard guard;
  auto p = std::make_unique<std::vector<int>>(100);
  const auto counts = guard.counts();
  CHECK(counts.allocations == 2);  // the vector object and its 100 ints
  CHECK(counts.bytes >= 100 * sizeof(int));
}

TEST_CASE("AllocGuard catches the malloc family and C library allocations", "[algo][core][nomalloc]") {
  fovea::test::AllocGuard guard;
  void* a = g_malloc(64);
  char* s = strdup("fovea");  // allocates inside libc
  std::free(a);
  std::free(s);
  CHECK(guard.counts().allocations == 2);
}

TEST_CASE("A [nomalloc]-style check fails when the code allocates", "[algo][core][nomalloc]") {
  // The check every [nomalloc] test makes, applied to code that does allocate: it must report a non-zero count.
  auto allocationsOf = [](auto&& work) {
    fovea::test::AllocGuard guard;
    work();
    return guard.counts().allocations;
  };
  CHECK(allocationsOf([] { std::vector<double> v(3); }) == 1);
  CHECK(allocationsOf([] { std::string s(100, 'x'); }) == 1);
  CHECK(allocationsOf([] { int x = 3; (void)x; }) == 0);
}

TEST_CASE("AllocGuard per thread ignores other threads and all-threads mode sees them", "[algo][core][nomalloc]") {
  std::atomic<bool> go{false};
  std::atomic<bool> done{false};
  std::thread other([&] {
    while (!go) std::this_thread::yield();
    for (int i = 0; i < 10; ++i) std::free(g_malloc(32));
    done = true;
  });
  {
    fovea::test::AllocGuard mine(fovea::test::AllocScope::kThisThread);
    go = true;
    while (!done) std::this_thread::yield();
    CHECK(mine.counts().allocations == 0);
  }
  other.join();

  done = false;
  fovea::test::AllocGuard all(fovea::test::AllocScope::kAllThreads);
  std::thread again([&] {
    for (int i = 0; i < 10; ++i) std::free(g_malloc(32));
  });
  again.join();
  CHECK(all.counts().allocations >= 10);
}
