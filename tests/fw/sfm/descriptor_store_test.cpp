// Tests for the descriptor store of `fovea sfm` (firmware/src/sfm/descriptor_store.cpp): what is put is read back
// bit for bit, from any thread, and every failure is an error naming what went wrong.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "sfm/descriptor_store.hpp"

using fovea::Errc;
using fovea::fw::sfm::DescriptorStore;

namespace {

cv::Mat randomDescriptors(int rows, int cols, int type, std::uint64_t seed) {
  cv::Mat m(rows, cols, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

bool same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

// Sets an environment variable for one scope.
struct ScopedEnv {
  ScopedEnv(const char* name, const char* value) : name_(name) {
    const char* old = std::getenv(name);
    had_ = old != nullptr;
    if (had_) old_ = old;
    ::setenv(name, value, 1);
  }
  ~ScopedEnv() {
    if (had_) {
      ::setenv(name_, old_.c_str(), 1);
    } else {
      ::unsetenv(name_);
    }
  }
  const char* name_;
  bool had_ = false;
  std::string old_;
};

}  // namespace

TEST_CASE("the descriptor store reads back what was put, whatever the order, type or layout", "[fw][sfm]") {
  auto store = DescriptorStore::create(4);
  REQUIRE(store);
  const cv::Mat sift = randomDescriptors(3000, 128, CV_8U, 1);
  const cv::Mat orb = randomDescriptors(500, 32, CV_8U, 2);
  const cv::Mat floats = randomDescriptors(7, 128, CV_32F, 3);
  const cv::Mat wide = randomDescriptors(40, 256, CV_8U, 4);
  const cv::Mat strided = wide.colRange(64, 192);  // not continuous
  REQUIRE_FALSE(strided.isContinuous());
  REQUIRE(store->put(2, orb));
  REQUIRE(store->put(0, sift));
  REQUIRE(store->put(3, strided));
  REQUIRE(store->put(1, floats));
  CHECK(store->bytes() == 3000u * 128 + 500u * 32 + 40u * 128 + 7u * 128 * 4);
  cv::Mat out;
  REQUIRE(store->get(0, out));
  CHECK(same(out, sift));
  REQUIRE(store->get(1, out));
  CHECK(same(out, floats));
  REQUIRE(store->get(2, out));
  CHECK(same(out, orb));
  REQUIRE(store->get(3, out));
  CHECK(same(out, strided));
  CHECK(store->rows(0) == 3000);

  // Readers in parallel, as the matching workers are.
  std::vector<std::thread> readers;
  std::vector<int> wrong(4, 0);
  for (int t = 0; t < 4; ++t) {
    readers.emplace_back([&, t] {
      cv::Mat m;
      for (int k = 0; k < 50; ++k) {
        if (!store->get(0, m) || !same(m, sift)) ++wrong[static_cast<std::size_t>(t)];
      }
    });
  }
  for (auto& r : readers) r.join();
  CHECK(wrong == std::vector<int>(4, 0));
}

TEST_CASE("the descriptor store refuses unknown images and says when its directory is unusable", "[fw][sfm]") {
  auto store = DescriptorStore::create(2);
  REQUIRE(store);
  cv::Mat out;
  auto missing = store->get(1, out);
  REQUIRE_FALSE(missing);
  CHECK(missing.error().code == Errc::kInvalidArgument);
  CHECK(std::string(missing.error().message).find("not stored") != std::string::npos);
  CHECK_FALSE(store->put(2, randomDescriptors(2, 128, CV_8U, 5)));
  CHECK_FALSE(store->get(-1, out));

  const ScopedEnv env("TMPDIR", "/nonexistent/fovea-test-dir");
  auto bad = DescriptorStore::create(2);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code == Errc::kIo);
  CHECK(std::string(bad.error().contextView()).find("/nonexistent/fovea-test-dir") != std::string::npos);
}
