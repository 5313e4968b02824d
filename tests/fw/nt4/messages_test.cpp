// Tests for NT4 JSON control messages: the client's messages have the spec's shape, the server's parse, and
// malformed text is ignored without crashing.
#include "fovea/fw/nt4/messages.hpp"

#include <catch2/catch.hpp>
#include <random>
#include <string>

using namespace fovea::fw::nt4;
using nlohmann::json;

TEST_CASE("Client control messages have the spec's fields", "[fw][nt4]") {
  const json p = publishMessage("/fovea/front/fps", 7, "double", json{{"retained", false}});
  CHECK(p["method"] == "publish");
  CHECK(p["params"]["name"] == "/fovea/front/fps");
  CHECK(p["params"]["pubuid"] == 7);
  CHECK(p["params"]["type"] == "double");
  CHECK(p["params"]["properties"]["retained"] == false);
  CHECK(unpublishMessage(7)["params"]["pubuid"] == 7);
  const json sp = setPropertiesMessage("/x", json{{"persistent", nullptr}});
  CHECK(sp["method"] == "setproperties");
  CHECK(sp["params"]["update"]["persistent"].is_null());
  const json s = subscribeMessage({"/limelight-front/robot_orientation_set"}, 3,
                                  SubscribeOptions{.periodic_s = 0.02, .all = true, .topics_only = {}, .prefix = {}});
  CHECK(s["method"] == "subscribe");
  CHECK(s["params"]["subuid"] == 3);
  CHECK(s["params"]["topics"][0] == "/limelight-front/robot_orientation_set");
  CHECK(s["params"]["options"]["periodic"] == 0.02);
  CHECK(s["params"]["options"]["all"] == true);
  CHECK_FALSE(s["params"]["options"].contains("prefix"));
}

TEST_CASE("Server announce unannounce and properties parse", "[fw][nt4]") {
  const ParsedText parsed = parseTextFrame(
      R"([{"method":"announce","params":{"name":"/a","id":5,"type":"double","pubuid":2,"properties":{"retained":true}}},
          {"method":"unannounce","params":{"name":"/a","id":5}},
          {"method":"properties","params":{"name":"/a","ack":true,"update":{"cached":false}}}])");
  REQUIRE(parsed.valid_json);
  REQUIRE(parsed.messages.size() == 3);
  CHECK(parsed.ignored == 0);
  const auto& a = std::get<AnnounceMessage>(parsed.messages[0]);
  CHECK(a.name == "/a");
  CHECK(a.id == 5);
  CHECK(a.pubuid == 2);
  CHECK(a.properties["retained"] == true);
  CHECK(std::get<UnannounceMessage>(parsed.messages[1]).id == 5);
  CHECK(std::get<PropertiesMessage>(parsed.messages[2]).ack);
}

TEST_CASE("Messages the spec says to ignore are ignored", "[fw][nt4]") {
  const ParsedText parsed = parseTextFrame(
      R"([1, "x", {"method":"announce"}, {"params":{}}, {"method":5,"params":{}}, {"method":"announce","params":[]},
          {"method":"frobnicate","params":{}}, {"method":"announce","params":{"name":"/a","id":"5","type":"int"}},
          {"method":"announce","params":{"name":"/ok","id":1,"type":"int"}}])");
  CHECK(parsed.valid_json);
  CHECK(parsed.ignored == 8);
  REQUIRE(parsed.messages.size() == 1);
  CHECK(std::get<AnnounceMessage>(parsed.messages[0]).name == "/ok");
}

TEST_CASE("Malformed JSON is rejected without crashing", "[fw][nt4]") {
  CHECK_FALSE(parseTextFrame("").valid_json);
  CHECK_FALSE(parseTextFrame("[{\"method\":").valid_json);
  CHECK_FALSE(parseTextFrame(std::string(100000, '[')).valid_json);  // nesting far past the limit
  CHECK(parseTextFrame("{}").ignored == 1);
  // Random bytes and random cuts of a valid frame.
  const std::string valid = R"([{"method":"announce","params":{"name":"/a","id":5,"type":"double"}}])";
  std::mt19937 rng(99);
  std::size_t parsed_ok = 0;
  for (int round = 0; round < 3000; ++round) {
    std::string text = valid;
    if (round % 3 == 0) {
      text.resize(rng() % valid.size());
    } else if (round % 3 == 1) {
      for (int k = 0; k < 2; ++k) text[rng() % text.size()] = static_cast<char>(rng());
    } else {
      text.assign(rng() % 80, ' ');
      for (auto& c : text) c = static_cast<char>(rng());
    }
    const ParsedText p = parseTextFrame(text);
    parsed_ok += p.messages.size();
  }
  CHECK(parsed_ok > 0);
}
