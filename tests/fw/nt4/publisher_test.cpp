// Tests for the NT4 publisher: the lock-free hand-over (newest wins, no allocation on the capture side) and
// the topics each set produces, driven through a hand-synced ClientCore without sockets.
#include "fovea/fw/nt4/publisher.hpp"

#include <array>
#include <catch2/catch.hpp>
#include <cstring>
#include <map>
#include <set>
#include <string>
#include <thread>

#include "support/alloc_counter.hpp"

using namespace fovea::fw::nt4;
using nlohmann::json;

namespace {

CameraSnapshot sample(std::uint64_t sequence) {
  CameraSnapshot s;
  s.sequence = sequence;
  s.capture_us = 1'000'000 + static_cast<std::int64_t>(sequence) * 20'000;
  s.processing_latency_us = 8'000;
  s.fps = 50;
  s.has_pose = true;
  s.T_field_robot = {4.0, 2.0, 0.0, 1, 0, 0, 0};
  s.tag_count = 1;
  s.tags[0].id = 7;
  s.tags[0].tx_deg = 3;
  s.tags[0].area_percent = 0.8;
  s.tags[0].T_camera_tag_best = {3, 0, 0, 1, 0, 0, 0};
  s.note_count = 1;
  s.notes[0] = {1.0, 0.5, 1.118, 0.4636, 2.0};
  s.sfm_state = 1;
  s.sfm_map_points = 640;
  s.has_sfm_pose = true;
  s.T_field_robot_sfm = {4.1, 2.05, 0.0, 1, 0, 0, 0};
  return s;
}

/// Connects and syncs the publisher's core by hand (server time = local + 1'000'000'000).
void syncCore(ClientCore& core) {
  std::string text;
  std::vector<std::uint8_t> binary;
  core.onConnected(Protocol::kV41, 100);
  for (int probe = 0; probe < CoreOptions{}.initial_probes; ++probe) {
    REQUIRE(core.nextFrame(100, text, binary) == ClientCore::FrameKind::kBinary);
    std::vector<std::uint8_t> reply(64);
    MessageWriter w(reply);
    w.append(kRttId, 1'000'000'100, ValueRef::ofInt(100));
    reply.resize(w.size());
    core.onBinary(reply, 100);  // zero RTT: offset exactly 1e9
  }
  REQUIRE(core.ready());
}

/// Every value message the core sends now, by topic name.
std::map<std::string, BinaryMessage> drain(ClientCore& core, const std::map<std::int64_t, std::string>& names) {
  std::map<std::string, BinaryMessage> out;
  std::string text;
  std::vector<std::uint8_t> binary;
  for (;;) {
    const auto kind = core.nextFrame(200, text, binary);
    if (kind == ClientCore::FrameKind::kNone) break;
    if (kind == ClientCore::FrameKind::kBinary) {
      auto r = decodeBinaryFrame(binary, [&](const BinaryMessage& m) { out[names.at(m.id)] = m; });
      REQUIRE(r.has_value());
    }
    core.onFrameWritten(200);
  }
  return out;
}

std::map<std::int64_t, std::string> pubuidNames(const ClientCore& core) {
  std::map<std::int64_t, std::string> names;
  for (std::size_t i = 0; i < core.topicCount(); ++i) names[core.pubuid(static_cast<int>(i))] = core.topic(static_cast<int>(i)).name;
  return names;
}

}  // namespace

TEST_CASE("The snapshot slot hands over the newest snapshot and counts replaced ones", "[fw][nt4]") {
  auto slot = std::make_unique<SnapshotSlot>();
  std::int64_t enq = 0;
  CHECK(slot->take(enq) == nullptr);
  slot->write(sample(1), 11);
  slot->write(sample(2), 22);
  const CameraSnapshot* s = slot->take(enq);
  REQUIRE(s != nullptr);
  CHECK(s->sequence == 2);
  CHECK(enq == 22);
  CHECK(slot->replaced() == 1);
  CHECK(slot->take(enq) == nullptr);
}

TEST_CASE("The snapshot slot is safe between a writer and a reader thread", "[fw][nt4]") {
  auto slot = std::make_unique<SnapshotSlot>();
  constexpr std::uint64_t kCount = 20000;
  std::thread writer([&] {
    CameraSnapshot s;
    for (std::uint64_t i = 1; i <= kCount; ++i) {
      s.sequence = i;
      s.capture_us = static_cast<std::int64_t>(i);  // a torn copy would show sequence != capture_us
      slot->write(s, 0);
    }
  });
  std::uint64_t last = 0, taken = 0;
  bool ordered = true, intact = true;
  while (last < kCount) {
    std::int64_t enq = 0;
    if (const CameraSnapshot* s = slot->take(enq)) {
      ordered = ordered && s->sequence > last;
      intact = intact && static_cast<std::int64_t>(s->sequence) == s->capture_us;
      last = s->sequence;
      ++taken;
    }
  }
  writer.join();
  CHECK(ordered);
  CHECK(intact);
  CHECK(taken + slot->replaced() == kCount);
}

TEST_CASE("Publishing from a capture thread allocates nothing", "[fw][nt4][nomalloc]") {
  PublisherOptions options;
  options.cameras.push_back({"front", TopicSets{}});
  auto publisher = Publisher::create(options);
  REQUIRE(publisher.has_value());
  const CameraSnapshot s = sample(1);
  fovea::test::AllocGuard guard;
  for (int i = 0; i < 100; ++i) (*publisher)->publish(0, s);
  CHECK(guard.counts().allocations == 0);
  CHECK((*publisher)->replaced(0) == 99);
}

TEST_CASE("Publisher configuration errors are reported", "[fw][nt4]") {
  CHECK_FALSE(Publisher::create(PublisherOptions{}).has_value());
  PublisherOptions twice;
  twice.cameras = {{"a", TopicSets{}}, {"a", TopicSets{}}};
  auto r = Publisher::create(twice);
  REQUIRE_FALSE(r.has_value());
  CHECK(std::string(r.error().contextView()).find("'a'") != std::string::npos);
}

TEST_CASE("Every camera reads the robot's orientation, whichever sets it publishes, the fused pose none", "[fw][nt4]") {
  PublisherOptions options;
  options.cameras.push_back({"front", TopicSets{}});  // fovea's set only
  options.cameras.push_back({"back", TopicSets{.fovea = true,
                                               .seed = false,
                                               .limelight = true,
                                               .photonvision = false,
                                               .limelight_name = "rear",
                                               .photon_name = ""}});
  options.cameras.push_back({"fused", TopicSets{}, false});
  auto created = Publisher::create(options);
  REQUIRE(created.has_value());
  Publisher& p = **created;
  ClientCore& core = p.client().core();
  syncCore(core);
  // The server announces both cameras' topics (by their Limelight names) and sends a value on each.
  core.onText(R"([{"method":"announce","params":{"name":"/limelight-front/robot_orientation_set","id":40,
                  "type":"double[]","properties":{}}},
                 {"method":"announce","params":{"name":"/limelight-rear/robot_orientation_set","id":41,
                  "type":"double[]","properties":{}}},
                 {"method":"announce","params":{"name":"/limelight-fused/robot_orientation_set","id":42,
                  "type":"double[]","properties":{}}}])");
  std::vector<std::uint8_t> frame(512);
  MessageWriter w(frame);
  const std::array<double, 6> front = {90, 0, 0, 0, 0, 0}, rear = {-45, 10, 0, 0, 0, 0};
  w.append(40, 1'000'500'000, ValueRef::ofDoubles(front));
  w.append(41, 1'000'600'000, ValueRef::ofDoubles(rear));
  w.append(42, 1'000'700'000, ValueRef::ofDoubles(front));
  frame.resize(w.size());
  core.onBinary(frame, 200);
  const InputSlot::Sample f = p.robotOrientation(0), b = p.robotOrientation(1), fused = p.robotOrientation(2);
  REQUIRE(f.valid);
  CHECK(f.values[0] == 90.0);
  CHECK(f.server_time_us == 1'000'500'000);
  REQUIRE(b.valid);
  CHECK(b.values[0] == -45.0);
  CHECK(b.values[1] == 10.0);
  CHECK_FALSE(fused.valid);
}

TEST_CASE("Every topic set produces its topics with capture-time stamps", "[fw][nt4]") {
  PublisherOptions options;
  TopicSets all{.fovea = true, .seed = true, .limelight = true, .photonvision = true, .limelight_name = "",
                .photon_name = "pv"};
  options.cameras.push_back({"front", all});
  auto created = Publisher::create(options);
  REQUIRE(created.has_value());
  Publisher& p = **created;
  ClientCore& core = p.client().core();
  syncCore(core);
  const auto names = pubuidNames(core);
  const auto statics = drain(core, names);  // schemas and version, set at creation
  CHECK(statics.count("/.schema/photonstruct:PhotonPipelineResult:4b2ff16a964b5e2bf04be0c1454d91c4") == 1);
  CHECK(statics.at("/photonvision/version").value.text == "fovea");

  const CameraSnapshot s = sample(5);
  p.publish(0, s);
  p.pump(core, 150);
  const auto v = drain(core, names);
  const std::int64_t capture_server = s.capture_us + 1'000'000'000;
  CHECK(v.at("/fovea/front/robot_pose").value.doubles == std::vector<double>{4, 2, 0, 1, 0, 0, 0});
  CHECK(v.at("/fovea/front/robot_pose").timestamp_us == capture_server);
  CHECK(v.at("/fovea/front/tag_ids").value.integers == std::vector<std::int64_t>{7});
  CHECK(v.at("/fovea/front/notes").value.doubles.size() == 5);
  CHECK(v.at("/fovea/front/note_best").value.doubles.size() == 4);
  CHECK(v.at("/fovea/front/sfm_state").value.integer == 1);
  CHECK(v.at("/fovea/front/sfm_map_points").value.integer == 640);
  CHECK(v.at("/fovea/front/sfm_robot_pose").value.doubles == std::vector<double>{4.1, 2.05, 0, 1, 0, 0, 0});
  CHECK(v.at("/fovea/front/latency_ms").value.number == 8.0);
  CHECK(v.at("/fovea/front/heartbeat").value.integer == 1);
  CHECK(v.at("/fovea/front/rx").value.number == 4.0);
  CHECK(v.at("/fovea/front/theta").value.number == 0.0);
  CHECK(v.at("/fovea/front/time").value.number == static_cast<double>(capture_server) / 1e6);
  CHECK(v.at("/limelight-front/tv").value.number == 1.0);
  CHECK(v.at("/limelight-front/tid").value.number == 7.0);
  CHECK(v.at("/limelight-front/botpose_wpiblue").value.doubles.size() == 18);
  // Limelight values are stamped when the result was ready, so NT time - latency is the capture time.
  CHECK(v.at("/limelight-front/botpose_wpiblue").timestamp_us == capture_server + 8'000);
  CHECK(v.at("/limelight-front/tl").value.number == 8.0);
  const auto& raw = v.at("/photonvision/pv/rawBytes").value.bytes;
  REQUIRE(raw.size() > 34);
  std::int64_t capture_in_metadata = 0;
  std::memcpy(&capture_in_metadata, raw.data() + 8, 8);  // little-endian host in the test machines
  CHECK(capture_in_metadata == capture_server);
  CHECK(v.at("/photonvision/pv/hasTarget").value.boolean);
  CHECK(v.at("/photonvision/pv/targetYaw").value.number == 3.0);

  // A frame without a pose empties the pose arrays instead of repeating zeros.
  CameraSnapshot none = sample(6);
  none.has_pose = false;
  none.tag_count = 0;
  none.note_count = 0;
  none.has_sfm_pose = false;
  p.publish(0, none);
  p.pump(core, 160);
  const auto e = drain(core, names);
  CHECK(e.at("/fovea/front/robot_pose").value.doubles.empty());
  CHECK(e.at("/fovea/front/note_best").value.doubles.empty());
  CHECK(e.at("/fovea/front/sfm_robot_pose").value.doubles.empty());
  CHECK(e.at("/limelight-front/tv").value.number == 0.0);
  CHECK(e.at("/limelight-front/botpose").value.doubles.empty());
  CHECK(e.count("/fovea/front/rx") == 0);  // the seed's pose values only with a pose
  CHECK_FALSE(e.at("/photonvision/pv/hasTarget").value.boolean);
}

TEST_CASE("The publisher's network-side encoding allocates nothing", "[fw][nt4][nomalloc]") {
  PublisherOptions options;
  TopicSets all{.fovea = true, .seed = true, .limelight = true, .photonvision = true, .limelight_name = "",
                .photon_name = ""};
  options.cameras.push_back({"front", all});
  options.cameras.push_back({"back", all});
  auto created = Publisher::create(options);
  REQUIRE(created.has_value());
  Publisher& p = **created;
  ClientCore& core = p.client().core();
  syncCore(core);
  std::string text;
  std::vector<std::uint8_t> binary;
  binary.reserve(1 << 14);
  auto round = [&](std::uint64_t seq) {
    CameraSnapshot s = sample(seq);
    s.tag_count = CameraSnapshot::kMaxTags;
    for (auto& t : s.tags) t = s.tags[0];
    p.publish(0, s);
    p.publish(1, s);
    p.pump(core, 300);
    while (core.nextFrame(300, text, binary) != ClientCore::FrameKind::kNone) core.onFrameWritten(310);
  };
  round(1);
  fovea::test::AllocGuard guard;
  for (std::uint64_t i = 2; i < 50; ++i) round(i);
  CHECK(guard.counts().allocations == 0);
}
