// Tests for firmware board loading: the embedded boards parse, and bad boards get messages naming the JSON path.
#include "fovea/fw/board.hpp"

#include <catch2/catch.hpp>
#include <string>

namespace {
std::string errorOf(const std::string& text) {
  auto doc = fovea::hal::json::parse(text, "test.json");
  if (!doc) return std::string(doc.error().message) + " | " + std::string(doc.error().contextView());
  auto board = fovea::fw::parseBoard(*doc, "test.json");
  if (board) return "ok";
  return std::string(board.error().message) + " | " + std::string(board.error().contextView());
}
const char* kCamera =
    R"({"name":"front","backend":"sim","width_px":640,"height_px":480,"fps":30,"hfov_deg":70,
        "mount":{"x_m":0,"y_m":0,"z_m":0.5,"pitch_deg":-10},"pipelines":["tags"]})";
}  // namespace

TEST_CASE("Every embedded board parses", "[fw][board]") {
  const auto names = fovea::fw::builtinBoardNames();
  REQUIRE_FALSE(names.empty());
  for (auto name : names) {
    INFO("board " << name);
    auto board = fovea::fw::builtinBoard(name);
    REQUIRE(board.has_value());
    CHECK_FALSE(board->cameras.empty());
  }
  auto sim = fovea::fw::builtinBoard("host-sim");
  REQUIRE(sim.has_value());
  CHECK(sim->cameras[0].backend == "sim");
  CHECK(sim->cameras[0].mount.pitch_deg == 10);  // tilted down toward the floor, where the notes are
}

TEST_CASE("Board errors name the file and JSON path", "[fw][board]") {
  CHECK(errorOf(std::string(R"({"name":"x","cameras":[)") + kCamera + "]}") == "ok");
  CHECK(errorOf(R"({"name":"x","cameras":[]})") == "a board needs at least one camera | test.json: $.cameras");
  CHECK(errorOf(R"({"cameras":[]})") == "missing field | test.json: $.name");
  CHECK(errorOf(R"({"name":"x","cameras":[{"name":"a","backend":"usb"}]})") ==
        "unknown backend (sim, replay, v4l2, libcamera) | test.json: $.cameras[0].backend");
  CHECK(errorOf(R"({"name": 3, "cameras": []})") == "expected a string | test.json: $.name (found a number)");
  std::string bad_fps = std::string(R"({"name":"x","cameras":[)") + kCamera + "]}";
  bad_fps.replace(bad_fps.find("\"fps\":30"), 8, "\"fps\":-1");
  CHECK(errorOf(bad_fps) == "fps must be in (0, 1000] | test.json: $.cameras[0].fps");
  std::string twice = std::string(R"({"name":"x","cameras":[)") + kCamera + "," + kCamera + "]}";
  CHECK(errorOf(twice) == "duplicate camera name | test.json: $.cameras[1].name");
}

TEST_CASE("Malformed JSON is reported with line and column", "[fw][board]") {
  const std::string e = errorOf("{\n  \"name\": \"x\",\n  oops\n}");
  CHECK(e.rfind("malformed JSON | test.json:3:3", 0) == 0);
}

TEST_CASE("A number too large for a double is malformed JSON and not an exception", "[fw][board]") {
  // Found by the layout and board fuzz targets: nlohmann throws out_of_range, not parse_error, for this.
  const std::string e = errorOf(R"({"t":7E77775777})");
  CHECK(e.rfind("malformed JSON | test.json: ", 0) == 0);
  CHECK(e.find("number overflow") != std::string::npos);
}

TEST_CASE("A missing board file is a clear error", "[fw][board]") {
  auto board = fovea::fw::loadBoard("/nonexistent/board.json");
  REQUIRE_FALSE(board.has_value());
  CHECK(board.error().code == fovea::Errc::kNotFound);
  CHECK(std::string(board.error().contextView()).find("/nonexistent/board.json") != std::string::npos);
}

TEST_CASE("Paths in a board file resolve against the board file's folder", "[fw][board]") {
  fovea::fw::Board file_board;
  file_board.origin = "boards/x/board.json";
  CHECK(fovea::fw::resolveBoardPath(file_board, "calib/front.json") == "boards/x/calib/front.json");
  CHECK(fovea::fw::resolveBoardPath(file_board, "/etc/fovea/front.json") == "/etc/fovea/front.json");
  CHECK(fovea::fw::resolveBoardPath(file_board, "builtin:2024-crescendo") == "builtin:2024-crescendo");
  fovea::fw::Board builtin;
  builtin.origin = "builtin:host-sim";
  CHECK(fovea::fw::resolveBoardPath(builtin, "rec") == "rec");
}
