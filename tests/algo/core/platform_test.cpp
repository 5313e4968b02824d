// Proof of where the tests ran: the machine as the kernel (or qemu-user) reports it, checked against the build.
#include <sys/utsname.h>

#include <catch2/catch.hpp>
#include <string>

TEST_CASE("The test binary runs on the architecture it was built for", "[algo][platform]") {
  utsname u{};
  REQUIRE(uname(&u) == 0);
  const std::string machine = u.machine;
  WARN("uname -m seen by this test binary: " << machine);
#if defined(__aarch64__)
  CHECK(machine == "aarch64");
#elif defined(__arm__)
  CHECK(machine.rfind("armv", 0) == 0);
#elif defined(__x86_64__)
  CHECK(machine == "x86_64");
#endif
  CHECK(sizeof(void*) == (machine == "aarch64" || machine == "x86_64" ? 8U : 4U));
}
