// The C++ side of the NT4 interop test (tests/nt4/run_interop.py): a hidden test that publishes one synthetic
// camera with every topic set to a server on loopback for a bounded time, then writes the client's status.
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "fovea/fw/nt4/publisher.hpp"
#include "fovea/hal/clock.hpp"

using namespace fovea::fw::nt4;

namespace {

/// A deterministic frame: the robot drives along x, two tags in view, one note; the interop test checks the
/// topic values against each other, so only their consistency matters.
CameraSnapshot frame(std::uint64_t seq, std::int64_t now_us) {
  CameraSnapshot s;
  s.sequence = seq;
  s.processing_latency_us = 5'000;
  s.capture_us = now_us - s.processing_latency_us;  // the frame was captured 5 ms before its result is ready
  s.fps = 50;
  s.has_pose = true;
  const double yaw = 0.001 * static_cast<double>(seq % 1000);
  s.T_field_robot = {2.0 + 0.01 * static_cast<double>(seq % 500), 4.0, 0.0, std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)};
  s.std_devs = {0.05, 0.05, 0.1, 0.02, 0.02, 0.03};
  s.tag_count = 2;
  for (int i = 0; i < 2; ++i) {
    TagObservation& t = s.tags[static_cast<std::size_t>(i)];
    t.id = 7 + i;
    t.tx_deg = -5.0 + 10.0 * i;
    t.ty_deg = 3.0;
    t.area_percent = 0.6 - 0.2 * i;
    t.ambiguity = 0.05;
    t.distance_camera_m = 3.0 + i;
    t.distance_robot_m = 3.2 + i;
    t.T_camera_tag_best = {3.0 + i, 0.5 - i, 0.3, 1, 0, 0, 0};
    t.T_camera_tag_alt = t.T_camera_tag_best;
    t.corners_px = {{{100, 100}, {140, 100}, {140, 140}, {100, 140}}};
    t.used_in_pose = true;
  }
  s.has_multitag = true;
  s.T_field_camera = {1, 2, 0.5, 1, 0, 0, 0};
  s.multitag_reprojection_px = 0.4;
  s.note_count = 1;
  s.notes[0] = {1.5, -0.2, std::hypot(1.5, 0.2), std::atan2(-0.2, 1.5), 3.0};
  s.sfm_state = -1;
  return s;
}

}  // namespace

TEST_CASE("NT4 interop publisher for tests/nt4", "[.nt4interop]") {
  const char* port = std::getenv("FOVEA_NT4_PORT");
  if (port == nullptr) {
    WARN("FOVEA_NT4_PORT is not set: this test is run by tests/nt4/run_interop.py");
    return;
  }
  const char* seconds_env = std::getenv("FOVEA_NT4_SECONDS");
  const double seconds = seconds_env != nullptr ? std::atof(seconds_env) : 10.0;
  PublisherOptions options;
  options.client.port = static_cast<std::uint16_t>(std::atoi(port));
  options.client.client_name = "fovea-interop";
  options.version = "fovea-interop";
  options.cameras.push_back({"front", TopicSets{.fovea = true, .seed = true, .limelight = true, .photonvision = true,
                                                .limelight_name = "front", .photon_name = "front"}});
  auto created = Publisher::create(options);
  REQUIRE(created.has_value());
  Publisher& publisher = **created;
  REQUIRE(publisher.start().has_value());

  // The "capture thread": 50 results per second for the given time (bounded; stops by itself).
  const auto start = std::chrono::steady_clock::now();
  auto next = start;
  std::uint64_t seq = 0;
  while (std::chrono::steady_clock::now() - start < std::chrono::duration<double>(seconds)) {
    publisher.publish(0, frame(++seq, fovea::hal::monotonicUs()));
    next += std::chrono::milliseconds(20);
    std::this_thread::sleep_until(next);
  }
  const ClientStatus st = publisher.status();
  const InputSlot::Sample orientation = publisher.robotOrientation(0);
  publisher.stop();

  nlohmann::json out = {
      {"frames", seq},
      {"connected", st.connected},
      {"synced", st.synced},
      {"protocol", st.protocol == Protocol::kV41 ? "4.1" : "4.0"},
      {"offset_us", st.offset_us},
      {"rtt_us", st.rtt_us},
      {"reconnects", st.reconnects},
      {"connections", st.core.connections},
      {"values_sent", st.core.values_sent},
      {"frames_sent", st.core.frames_sent},
      {"replaced", publisher.replaced(0)},
      {"latency_p50_us", st.latency_p50_us},
      {"latency_p99_us", st.latency_p99_us},
      {"orientation_valid", orientation.valid},
      {"orientation", std::vector<double>(orientation.values.begin(), orientation.values.begin() + orientation.count)},
  };
  if (const char* path = std::getenv("FOVEA_NT4_OUT")) {
    std::ofstream(path) << out.dump(1) << "\n";
  }
  CHECK(st.core.values_sent > 0);
}
