// Tests for fovea/algo/core/error.hpp: codes, static messages, bounded context, FOVEA_TRY.
#include "fovea/algo/core/error.hpp"

#include <catch2/catch.hpp>
#include <string>

#include "support/alloc_counter.hpp"

namespace {

fovea::Expected<int> parsePositive(int x) {
  if (x <= 0) return std::unexpected(fovea::makeError(fovea::Errc::kInvalidArgument, "must be positive", "x=%d", x));
  return x;
}

fovea::Expected<int> doubled(int x) {
  FOVEA_TRY(parsePositive(x));
  return 2 * x;
}

}  // namespace

TEST_CASE("Error carries code, static message and formatted context", "[algo][core]") {
  const fovea::Error e = fovea::makeError(fovea::Errc::kBadInput, "malformed field", "%s: %d", "board.json", 42);
  CHECK(e.code == fovea::Errc::kBadInput);
  CHECK(std::string(e.message) == "malformed field");
  CHECK(e.contextView() == "board.json: 42");
  std::array<char, 320> text{};
  CHECK(fovea::describe(e, text) == "malformed field (board.json: 42)");
  CHECK(fovea::errcName(fovea::Errc::kDeviceLost) == "device-lost");
}

TEST_CASE("Error context is cut, not overflowed, when too long", "[algo][core]") {
  const std::string longer(1000, 'x');
  const fovea::Error e = fovea::makeError(fovea::Errc::kIo, "long", "%s", longer.c_str());
  CHECK(e.contextView().size() == fovea::Error::kContextCapacity - 1);
}

TEST_CASE("FOVEA_TRY forwards errors and values", "[algo][core]") {
  REQUIRE(doubled(3).has_value());
  CHECK(*doubled(3) == 6);
  const auto bad = doubled(-1);
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().contextView() == "x=-1");
}

TEST_CASE("Making and passing errors does not allocate", "[algo][core][nomalloc]") {
  fovea::test::AllocGuard guard;
  int failures = 0;
  for (int i = 0; i < 1000; ++i) failures += doubled(-i).has_value() ? 0 : 1;
  CHECK(failures == 1000);
  CHECK(guard.counts().allocations == 0);
}
