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

TEST_CASE("The board's nt4 object: team addresses, overrides and errors", "[fw][board][nt4]") {
  const std::string cameras = std::string(R"("cameras":[)") + kCamera + "]";
  auto parse = [&](const std::string& nt4) {
    auto doc = fovea::hal::json::parse(R"({"name":"bot",)" + nt4 + cameras + "}", "test.json");
    REQUIRE(doc.has_value());
    return fovea::fw::parseBoard(*doc, "test.json");
  };
  auto none = parse("");
  REQUIRE(none.has_value());
  CHECK_FALSE(none->nt4.enabled);
  CHECK(none->nt4.client_name == "fovea-bot");  // what `fovea run --nt4 HOST` uses on such a board

  auto team = parse(R"("nt4":{"team":639},)");
  REQUIRE(team.has_value());
  CHECK(team->nt4.enabled);
  CHECK(team->nt4.server == "10.6.39.2");
  CHECK(team->nt4.port == 5810);
  CHECK(team->nt4.client_name == "fovea-bot");
  CHECK(team->nt4.offer_v41);
  CHECK(parse(R"("nt4":{"team":25},)")->nt4.server == "10.0.25.2");
  CHECK(parse(R"("nt4":{"team":12345},)")->nt4.server == "10.123.45.2");

  auto server = parse(R"("nt4":{"server":"roborio-639-frc.local","port":5811,"client_name":"cam","protocol":"4.0"},)");
  REQUIRE(server.has_value());
  CHECK(server->nt4.server == "roborio-639-frc.local");
  CHECK(server->nt4.port == 5811);
  CHECK(server->nt4.client_name == "cam");
  CHECK_FALSE(server->nt4.offer_v41);
  CHECK_FALSE(parse(R"("nt4":{"enabled":false},)")->nt4.enabled);

  CHECK(errorOf(R"({"name":"x","nt4":{},)" + cameras + "}") ==
        "nt4 needs a server address or a team number | test.json: $.nt4");
  CHECK(errorOf(R"({"name":"x","nt4":{"team":1,"server":"a"},)" + cameras + "}") ==
        "give either server or team, not both | test.json: $.nt4");
  CHECK(errorOf(R"({"name":"x","nt4":{"team":1,"port":70000},)" + cameras + "}") ==
        "port must be 1..65535 | test.json: $.nt4.port");
  CHECK(errorOf(R"({"name":"x","nt4":{"team":1,"client_name":"a@b"},)" + cameras + "}") ==
        "client_name must be non-empty and without '@' | test.json: $.nt4.client_name");
  CHECK(errorOf(R"({"name":"x","nt4":{"team":1,"protocol":"3"},)" + cameras + "}") ==
        "protocol must be 4.1 or 4.0 | test.json: $.nt4.protocol");
  CHECK(errorOf(R"({"name":"x","nt4":{"team":-3},)" + cameras + "}") == "team must be 1..25599 | test.json: $.nt4.team");
}

TEST_CASE("A camera's nt4 topic sets are read from the board", "[fw][board][nt4]") {
  std::string cam = kCamera;
  cam.insert(cam.size() - 1, R"(,"nt4":{"sets":["seed","limelight"],"limelight_name":"ll"})");
  auto doc = fovea::hal::json::parse(R"({"name":"bot","cameras":[)" + cam + "]}", "test.json");
  REQUIRE(doc.has_value());
  auto board = fovea::fw::parseBoard(*doc, "test.json");
  REQUIRE(board.has_value());
  const auto& sets = board->cameras[0].nt4;
  CHECK_FALSE(sets.fovea);
  CHECK(sets.seed);
  CHECK(sets.limelight);
  CHECK_FALSE(sets.photonvision);
  CHECK(sets.limelight_name == "ll");
  cam = kCamera;
  cam.insert(cam.size() - 1, R"(,"nt4":{"sets":["ntcore"]})");
  CHECK(errorOf(R"({"name":"x","cameras":[)" + cam + "]}") ==
        "unknown topic set (fovea, seed, limelight, photonvision) | test.json: $.cameras[0].nt4.sets[0]");
}

TEST_CASE("Per-camera pipeline options are read as text in file order", "[fw][board]") {
  std::string cam = kCamera;
  cam.insert(cam.size() - 1, R"(,"options":{"tags.roi":true,"tags.roi_full_every":10,"tags.decimate":1.5,"tags.note":["x","y"]})");
  auto doc = fovea::hal::json::parse(R"({"name":"bot","cameras":[)" + cam + "]}", "test.json");
  REQUIRE(doc.has_value());
  auto board = fovea::fw::parseBoard(*doc, "test.json");
  REQUIRE(board.has_value());
  // Keys apply in name order (JSON objects are unordered); a repeated option is an array of strings, in order.
  using Option = std::pair<std::string, std::string>;
  const auto tags = board->cameras[0].optionsFor("tags");
  REQUIRE(tags.size() == 5);
  CHECK(tags[0] == Option{"decimate", "1.5"});
  CHECK(tags[1] == Option{"note", "x"});
  CHECK(tags[2] == Option{"note", "y"});
  CHECK(tags[3] == Option{"roi", "true"});
  CHECK(tags[4] == Option{"roi_full_every", "10"});
  CHECK(board->cameras[0].optionsFor("note").empty());

  auto withOptions = [](const std::string& options) {
    std::string c = kCamera;
    c.insert(c.size() - 1, R"(,"options":)" + options);
    return errorOf(R"({"name":"x","cameras":[)" + c + "]}");
  };
  CHECK(withOptions(R"({"note.hsv_low":[3,90,111]})") ==
        "an option is <pipeline>.<key> for a pipeline this camera runs | test.json: $.cameras[0].options.note.hsv_low");
  CHECK(withOptions(R"({"roi":true})") ==
        "an option is <pipeline>.<key> for a pipeline this camera runs | test.json: $.cameras[0].options.roi");
  CHECK(withOptions(R"({"tags.x":{"a":1}})") ==
        "option values are strings, numbers, booleans, arrays of numbers or arrays of strings | "
        "test.json: $.cameras[0].options.tags.x");
  CHECK(withOptions(R"([1])") == "expected an object | test.json: $.cameras[0].options (found an array)");
}

TEST_CASE("libcamera cameras: pixel formats by fourcc name, their controls, errors naming the JSON path",
          "[fw][board][libcamera]") {
  const auto board = [](const std::string& extra, const std::string& pipelines) {
    std::string camera = kCamera;
    camera.replace(camera.find("\"sim\""), 5, "\"libcamera\"");
    camera.replace(camera.find("[\"tags\"]"), 8, pipelines);
    camera.insert(camera.size() - 1, extra);
    return std::string(R"({"name":"x","cameras":[)") + camera + "]}";
  };
  const auto format = [&](const std::string& extra, const std::string& pipelines) {
    auto doc = fovea::hal::json::parse(board(extra, pipelines), "test.json");
    REQUIRE(doc.has_value());
    auto parsed = fovea::fw::parseBoard(*doc, "test.json");
    REQUIRE(parsed.has_value());
    return fovea::fw::libcameraPixelFormat(parsed->cameras[0]).value_or("none");
  };
  // The default follows the pipelines: colour for notes, YUV420's Y plane for tags.
  CHECK(format("", R"(["tags"])") == "YUV420");
  CHECK(format("", R"(["tags","note"])") == "RGB888");
  CHECK(format(R"(,"pixel_format":"GREY")", R"(["tags"])") == "R8");
  CHECK(format(R"(,"pixel_format":"YU12")", R"(["sfm"])") == "YUV420");
  CHECK(format(R"(,"pixel_format":"BGR3")", R"(["note"])") == "RGB888");
  CHECK(format(R"(,"controls":{"ExposureTime":8000,"AnalogueGain":4})", R"(["tags"])") == "YUV420");
  CHECK(errorOf(board(R"(,"pixel_format":"GREY")", R"(["note"])")) ==
        "libcamera cameras take GREY, YUYV, NV12, YU12 or BGR3; BGR3 (or none) with the note pipeline | "
        "test.json: $.cameras[0].pixel_format");
  CHECK(errorOf(board(R"(,"pixel_format":"H264")", R"(["tags"])")).find("$.cameras[0].pixel_format") !=
        std::string::npos);
  CHECK(errorOf(board(R"(,"controls":{"exposure_time_absolute":100})", R"(["tags"])")) ==
        "libcamera cameras take the controls ExposureTime (us) and AnalogueGain | "
        "test.json: $.cameras[0].controls.exposure_time_absolute");
}
