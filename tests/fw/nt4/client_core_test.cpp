// Tests for the socket-free NT4 client state: sync before anything else, publish/subscribe, newest-wins values,
// MTU combining, keep-alive rules of 4.0 and 4.1, reconnection with fresh ids, robot inputs.
#include "fovea/fw/nt4/client_core.hpp"

#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"

using namespace fovea::fw::nt4;
using nlohmann::json;

namespace {

struct Frames {
  std::string text;
  std::vector<std::uint8_t> binary;
  std::vector<std::vector<std::uint8_t>> values_after_sync;  // value frames sent right after the control frames
};

/// A fake server's reply to the probe in `probe` frame: [-1, server_time, int, probe value].
std::vector<std::uint8_t> rttReply(const std::vector<std::uint8_t>& probe, std::int64_t server_time_us) {
  std::int64_t probe_value = 0;
  auto r = decodeBinaryFrame(probe, [&](const BinaryMessage& m) {
    REQUIRE(m.id == kRttId);
    REQUIRE(m.timestamp_us == 0);
    probe_value = m.value.integer;
  });
  REQUIRE(r.has_value());
  std::vector<std::uint8_t> out(64);
  MessageWriter w(out);
  w.append(kRttId, server_time_us, ValueRef::ofInt(probe_value));
  out.resize(w.size());
  return out;
}

std::vector<BinaryMessage> decode(const std::vector<std::uint8_t>& frame) {
  std::vector<BinaryMessage> out;
  REQUIRE(decodeBinaryFrame(frame, [&](const BinaryMessage& m) { out.push_back(m); }).has_value());
  return out;
}

/// Connects `core` and completes the sync: the probe goes out at local `t0`, the reply (server time `server`)
/// arrives at `t0 + rtt`. Returns the control text frames that follow.
std::vector<json> connectAndSync(ClientCore& core, Frames& f, std::int64_t t0, std::int64_t rtt, std::int64_t server,
                                 Protocol protocol = Protocol::kV41) {
  core.onConnected(protocol, t0);
  // The initial probes go one after another; nothing else goes out before the last reply, not even control
  // messages. The fake server's clock runs at server + (local - t0), each reply arriving rtt after its probe.
  std::int64_t now = t0;
  for (int probe = 0; probe < CoreOptions{}.initial_probes; ++probe) {
    REQUIRE(core.nextFrame(now, f.text, f.binary) == ClientCore::FrameKind::kBinary);
    const auto sent = f.binary;
    core.onFrameWritten(now);
    CHECK(core.nextFrame(now + 1, f.text, f.binary) == ClientCore::FrameKind::kNone);
    CHECK_FALSE(core.ready());
    core.onBinary(rttReply(sent, server + (now - t0) + rtt / 2), now + rtt);
    now += rtt;
  }
  REQUIRE(core.timeSync().synced());
  REQUIRE(core.ready());
  rtt = now - t0;  // the control frames below go out at local t0 + all the probes' time
  std::vector<json> control;
  f.values_after_sync.clear();
  for (;;) {
    const auto kind = core.nextFrame(t0 + rtt, f.text, f.binary);
    if (kind == ClientCore::FrameKind::kNone) break;
    if (kind == ClientCore::FrameKind::kText) {
      CHECK(f.values_after_sync.empty());  // every control message goes before any value
      control.push_back(json::parse(f.text));
    } else {
      f.values_after_sync.push_back(f.binary);
    }
    core.onFrameWritten(t0 + rtt);
  }
  return control;
}

}  // namespace

TEST_CASE("Nothing but the RTT probe goes out before the clock is synced", "[fw][nt4]") {
  ClientCore core;
  const int fps = core.addTopic({"/fovea/front/fps", "double", json::object(), 16});
  core.setValue(fps, ValueRef::ofDouble(30.0), 1'000);
  Frames f;
  core.onConnected(Protocol::kV41, 10'000);
  REQUIRE(core.nextFrame(10'000, f.text, f.binary) == ClientCore::FrameKind::kBinary);
  const auto probe = decode(f.binary);
  REQUIRE(probe.size() == 1);
  CHECK(probe[0].id == -1);
  CHECK(probe[0].value.integer == 10'000);
  CHECK(core.nextFrame(20'000, f.text, f.binary) == ClientCore::FrameKind::kNone);
  CHECK_FALSE(core.ready());
}

TEST_CASE("Time sync uses the lowest RTT sample and converts capture times", "[fw][nt4]") {
  ClientCore core;
  const int fps = core.addTopic({"/fovea/front/fps", "double", json::object(), 16});
  Frames f;
  // Probes 400 us round trip; the fake server's clock reads 5'000'000 at local 1000 and replies stamped at the
  // middle of each round trip, so the offset is exactly 5'000'000 - 1'000.
  connectAndSync(core, f, 1'000, 400, 5'000'000);
  CHECK(core.timeSync().offsetUs() == 5'000'000 - 1'000);
  CHECK(core.timeSync().bestRttUs() == 400);
  // A worse sample does not replace it; a better one does.
  TimeSync sync = core.timeSync();
  CHECK_FALSE(sync.onReply(9'000'000, 2'000, 3'000));
  CHECK(sync.onReply(5'001'000, 2'000, 2'100));
  CHECK(sync.offsetUs() == 5'001'000 + 50 - 2'100);

  core.setValue(fps, ValueRef::ofDouble(29.5), 1'200);  // captured at local 1200
  REQUIRE(core.nextFrame(1'500, f.text, f.binary) == ClientCore::FrameKind::kBinary);
  const auto values = decode(f.binary);
  REQUIRE(values.size() == 1);
  CHECK(values[0].id == core.pubuid(fps));
  CHECK(values[0].timestamp_us == 1'200 + core.timeSync().offsetUs());
  CHECK(values[0].value.number == 29.5);
}

TEST_CASE("Control messages publish every topic and subscribe every input", "[fw][nt4]") {
  ClientCore core;
  core.addTopic({"/fovea/front/fps", "double", json::object(), 16});
  core.addTopic({"/photonvision/front/rawBytes", "photonstruct:PhotonPipelineResult:4b2ff16a964b5e2bf04be0c1454d91c4",
                 json{{"message_uuid", "4b2ff16a964b5e2bf04be0c1454d91c4"}}, 64});
  core.addInput("/limelight-front/robot_orientation_set");
  core.addSubscription({"$sub$/fovea/front/fps"}, SubscribeOptions{.periodic_s = {}, .all = {}, .topics_only = {},
                                                                   .prefix = {}});
  Frames f;
  const auto control = connectAndSync(core, f, 0, 100, 1'000'000);
  std::vector<json> messages;
  for (const json& frame : control) {
    REQUIRE(frame.is_array());
    for (const json& m : frame) messages.push_back(m);
  }
  REQUIRE(messages.size() == 4);
  CHECK(messages[0]["method"] == "publish");
  CHECK(messages[0]["params"]["pubuid"] == core.pubuid(0));
  CHECK(messages[1]["params"]["type"] == "photonstruct:PhotonPipelineResult:4b2ff16a964b5e2bf04be0c1454d91c4");
  CHECK(messages[1]["params"]["properties"]["message_uuid"] == "4b2ff16a964b5e2bf04be0c1454d91c4");
  CHECK(messages[2]["method"] == "subscribe");
  CHECK(messages[2]["params"]["topics"][0] == "/limelight-front/robot_orientation_set");
  // (every 10 ms, not the spec's default 100 ms: a robot's heading must reach the pipelines within a loop)
  CHECK(messages[2]["params"]["options"]["periodic"] == ClientCore::kInputPeriodS);
  CHECK(messages[3]["params"]["topics"][0] == "$sub$/fovea/front/fps");
}

TEST_CASE("The newest value wins and values combine up to the MTU", "[fw][nt4]") {
  CoreOptions options;
  options.mtu_bytes = 200;
  ClientCore core(options);
  std::vector<int> handles;
  for (int i = 0; i < 30; ++i) handles.push_back(core.addTopic({"/t" + std::to_string(i), "double", json::object(), 16}));
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000);
  core.setValue(handles[0], ValueRef::ofDouble(1.0), 10);
  core.setValue(handles[0], ValueRef::ofDouble(2.0), 20);  // replaces the unsent 1.0
  CHECK(core.stats().values_replaced == 1);
  for (int i = 1; i < 30; ++i) core.setValue(handles[static_cast<std::size_t>(i)], ValueRef::ofDouble(i), 30);
  std::size_t total = 0, frames = 0;
  while (core.nextFrame(200, f.text, f.binary) == ClientCore::FrameKind::kBinary) {
    CHECK(f.binary.size() <= options.mtu_bytes);
    const auto values = decode(f.binary);
    if (total == 0) {
      CHECK(values[0].value.number == 2.0);
      CHECK(values[0].timestamp_us == 20 + core.timeSync().offsetUs());
    }
    total += values.size();
    ++frames;
    core.onFrameWritten(300);
  }
  CHECK(total == 30);
  CHECK(frames > 1);  // 30 doubles of ~17 bytes do not fit one 200-byte frame
}

TEST_CASE("A message larger than the MTU goes alone in its own frame", "[fw][nt4]") {
  CoreOptions options;
  options.mtu_bytes = 100;
  ClientCore core(options);
  const int big = core.addTopic({"/big", "raw", json::object(), 1024});
  const int small = core.addTopic({"/small", "int", json::object(), 16});
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000);
  const std::vector<std::uint8_t> payload(500, 0xAB);
  core.setValue(small, ValueRef::ofInt(1), 10);
  core.setValue(big, ValueRef::ofRaw(payload), 10);
  REQUIRE(core.nextFrame(200, f.text, f.binary) == ClientCore::FrameKind::kBinary);
  CHECK(decode(f.binary).size() == 1);
  REQUIRE(core.nextFrame(200, f.text, f.binary) == ClientCore::FrameKind::kBinary);
  const auto values = decode(f.binary);
  REQUIRE(values.size() == 1);
  CHECK(values[0].value.bytes.size() == 500);
  CHECK_FALSE(core.setValue(small, ValueRef::ofDouble(1.0), 10));  // wrong type is refused
  const std::vector<std::uint8_t> too_big(2000, 1);
  CHECK_FALSE(core.setValue(big, ValueRef::ofRaw(too_big), 10));
  CHECK(core.stats().values_refused == 2);
}

TEST_CASE("Reconnection uses fresh ids and republishes every value", "[fw][nt4]") {
  ClientCore core;
  const int a = core.addTopic({"/a", "double", json::object(), 16});
  const int b = core.addTopic({"/b", "int", json::object(), 16});
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000);
  core.setValue(a, ValueRef::ofDouble(1.5), 50);
  core.setValue(b, ValueRef::ofInt(7), 60);
  REQUIRE(core.nextFrame(200, f.text, f.binary) == ClientCore::FrameKind::kBinary);
  core.onFrameWritten(200);
  CHECK(core.nextFrame(200, f.text, f.binary) == ClientCore::FrameKind::kNone);
  const std::int64_t old_a = core.pubuid(a), old_b = core.pubuid(b);
  core.onDisconnected();
  CHECK_FALSE(core.ready());
  // New server, new clock (offset +50 s).
  const auto control = connectAndSync(core, f, 1'000'000, 200, 51'000'000);
  CHECK(core.pubuid(a) != old_a);
  CHECK(core.pubuid(b) != old_b);
  CHECK(core.pubuid(a) > old_b);  // ids only grow: never reused across connections
  REQUIRE_FALSE(control.empty());
  REQUIRE(f.values_after_sync.size() == 1);
  const auto values = decode(f.values_after_sync[0]);
  REQUIRE(values.size() == 2);
  CHECK(values[0].id == core.pubuid(a));
  CHECK(values[0].value.number == 1.5);
  // The retained value keeps its capture time, now in the new server's time base.
  CHECK(values[0].timestamp_us == 50 + core.timeSync().offsetUs());
}

TEST_CASE("4.1 pings every 200 ms and times out after 1 s without a pong", "[fw][nt4]") {
  ClientCore core;
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000, Protocol::kV41);
  CHECK_FALSE(core.pingDue(100'000));
  CHECK(core.pingDue(200'000));
  core.onPingSent(200'000);
  CHECK_FALSE(core.pingDue(300'000));
  core.onPong(210'000);
  CHECK_FALSE(core.timedOut(1'100'000));
  CHECK(core.timedOut(1'300'000));
}

TEST_CASE("4.0 never pings and uses RTT probes as keep-alive", "[fw][nt4]") {
  ClientCore core;
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000, Protocol::kV40);
  CHECK_FALSE(core.pingDue(5'000'000));
  // A probe goes out each second; without a reply for 3 s the connection is dead.
  REQUIRE(core.nextFrame(1'000'800, f.text, f.binary) == ClientCore::FrameKind::kBinary);
  CHECK(decode(f.binary)[0].id == -1);
  core.onFrameWritten(1'000'800);
  CHECK_FALSE(core.timedOut(3'000'000));
  CHECK(core.timedOut(4'100'000));
  core.onBinary(rttReply(f.binary, 2'000'000), 4'000'000);
  CHECK_FALSE(core.timedOut(4'100'000));
}

TEST_CASE("Robot inputs take the announced topic's newest numbers", "[fw][nt4]") {
  ClientCore core;
  const int yaw = core.addInput("/limelight-front/robot_orientation_set");
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000);
  CHECK_FALSE(core.input(yaw).read().valid);
  core.onText(R"([{"method":"announce","params":{"name":"/limelight-front/robot_orientation_set","id":42,
                  "type":"double[]","properties":{}}}])");
  std::vector<std::uint8_t> frame(256);
  MessageWriter w(frame);
  const std::array<double, 6> orientation = {90, 0, 0, 0, 0, 0};
  w.append(42, 1'234'567, ValueRef::ofDoubles(orientation));
  w.append(43, 1'234'567, ValueRef::ofDouble(5.0));  // an id we never heard of: ignored
  frame.resize(w.size());
  core.onBinary(frame, 1'000);
  const InputSlot::Sample s = core.input(yaw).read();
  REQUIRE(s.valid);
  CHECK(s.count == 6);
  CHECK(s.values[0] == 90.0);
  CHECK(s.server_time_us == 1'234'567);
  core.onText(R"([{"method":"unannounce","params":{"name":"/limelight-front/robot_orientation_set","id":42}}])");
  CHECK_FALSE(core.input(yaw).read().valid);
}

TEST_CASE("A topic announced with another type is not sent", "[fw][nt4]") {
  ClientCore core;
  const int a = core.addTopic({"/a", "double", json::object(), 16});
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000);
  core.onText(json::array({{{"method", "announce"},
                            {"params", {{"name", "/a"}, {"id", 3}, {"type", "string"}, {"pubuid", core.pubuid(a)}}}}})
                  .dump());
  CHECK(core.announcedId(a) == 3);
  CHECK(core.stats().type_conflicts == 1);
  core.setValue(a, ValueRef::ofDouble(1.0), 10);
  CHECK(core.nextFrame(200, f.text, f.binary) == ClientCore::FrameKind::kNone);
}

TEST_CASE("Garbage from the server is counted and ignored", "[fw][nt4]") {
  ClientCore core;
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000);
  core.onText("not json");
  core.onText(R"([{"method":"bogus","params":{}}])");
  const std::vector<std::uint8_t> bad = {0xC1, 0xC1};
  core.onBinary(bad, 10);
  CHECK(core.stats().text_ignored == 2);
  CHECK(core.stats().binary_frames_bad == 1);
  CHECK(core.ready());
}

TEST_CASE("Setting and sending values allocates nothing once warm", "[fw][nt4][nomalloc]") {
  ClientCore core;
  std::vector<int> handles;
  for (int i = 0; i < 20; ++i) handles.push_back(core.addTopic({"/t" + std::to_string(i), "double[]", json::object(), 256}));
  Frames f;
  connectAndSync(core, f, 0, 100, 1'000'000);
  f.binary.reserve(4096);
  const std::array<double, 11> values{};
  auto round = [&](std::int64_t t) {
    for (int h : handles) core.setValue(h, ValueRef::ofDoubles(values), t, t);
    while (core.nextFrame(t, f.text, f.binary) != ClientCore::FrameKind::kNone) core.onFrameWritten(t + 5);
  };
  round(1000);  // warm-up (the histogram, buffers)
  fovea::test::AllocGuard guard;
  for (int i = 0; i < 200; ++i) round(2000 + i * 20'000 % 1'000'000);
  CHECK(guard.counts().allocations == 0);
  CHECK(core.latency().count() > 0);
  CHECK(core.latency().quantileUs(0.99) == 10);  // every sample is 5 us: the first 10 us bin
}
