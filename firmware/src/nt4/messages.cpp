// NT4 JSON control messages: builders for the client's and a tolerant parser for the server's.
#include "fovea/fw/nt4/messages.hpp"

namespace fovea::fw::nt4 {
namespace {

using nlohmann::json;

json message(std::string_view method, json params) {
  return json{{"method", std::string(method)}, {"params", std::move(params)}};
}

bool readInt(const json& params, const char* key, std::int64_t& out) {
  const auto it = params.find(key);
  if (it == params.end() || !it->is_number_integer()) return false;
  out = it->get<std::int64_t>();
  return true;
}

bool readString(const json& params, const char* key, std::string& out) {
  const auto it = params.find(key);
  if (it == params.end() || !it->is_string()) return false;
  out = it->get<std::string>();
  return true;
}

/// One message of a text frame, or nullopt when it must be ignored (spec, "Text Data Frames").
std::optional<ServerMessage> parseOne(const json& m) {
  if (!m.is_object()) return std::nullopt;
  const auto method_it = m.find("method");
  const auto params_it = m.find("params");
  if (method_it == m.end() || params_it == m.end() || !method_it->is_string() || !params_it->is_object()) {
    return std::nullopt;
  }
  const std::string& method = method_it->get_ref<const std::string&>();
  const json& params = *params_it;
  if (method == "announce") {
    AnnounceMessage a;
    if (!readString(params, "name", a.name) || !readInt(params, "id", a.id) || !readString(params, "type", a.type)) {
      return std::nullopt;
    }
    std::int64_t pubuid = 0;
    if (readInt(params, "pubuid", pubuid)) a.pubuid = pubuid;
    if (const auto it = params.find("properties"); it != params.end() && it->is_object()) a.properties = *it;
    return a;
  }
  if (method == "unannounce") {
    UnannounceMessage u;
    if (!readString(params, "name", u.name) || !readInt(params, "id", u.id)) return std::nullopt;
    return u;
  }
  if (method == "properties") {
    PropertiesMessage p;
    if (!readString(params, "name", p.name)) return std::nullopt;
    if (const auto it = params.find("ack"); it != params.end() && it->is_boolean()) p.ack = it->get<bool>();
    if (const auto it = params.find("update"); it != params.end() && it->is_object()) p.update = *it;
    return p;
  }
  return std::nullopt;
}

/// Depth of the JSON value, stopping at `limit` (a hostile frame of nested arrays must not recurse for ever
/// in later processing; nlohmann's parser itself is iterative).
bool deeperThan(std::string_view text, int limit) {
  int depth = 0;
  bool in_string = false;
  bool escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped) escaped = false;
      else if (c == '\\') escaped = true;
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    else if (c == '[' || c == '{') {
      if (++depth > limit) return true;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return false;
}

}  // namespace

json publishMessage(std::string_view name, std::int64_t pubuid, std::string_view type, const json& properties) {
  return message("publish", json{{"name", std::string(name)},
                                 {"pubuid", pubuid},
                                 {"type", std::string(type)},
                                 {"properties", properties.is_object() ? properties : json::object()}});
}

json unpublishMessage(std::int64_t pubuid) { return message("unpublish", json{{"pubuid", pubuid}}); }

json setPropertiesMessage(std::string_view name, const json& update) {
  return message("setproperties", json{{"name", std::string(name)}, {"update", update}});
}

json subscribeMessage(const std::vector<std::string>& topics, std::int64_t subuid, const SubscribeOptions& options) {
  json opts = json::object();
  if (options.periodic_s) opts["periodic"] = *options.periodic_s;
  if (options.all) opts["all"] = *options.all;
  if (options.topics_only) opts["topicsonly"] = *options.topics_only;
  if (options.prefix) opts["prefix"] = *options.prefix;
  return message("subscribe", json{{"topics", topics}, {"subuid", subuid}, {"options", opts}});
}

ParsedText parseTextFrame(std::string_view text) {
  ParsedText out;
  if (deeperThan(text, 64)) {
    out.valid_json = false;
    return out;
  }
  const json doc = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) {
    out.valid_json = false;
    return out;
  }
  auto take = [&](const json& m) {
    if (auto parsed = parseOne(m)) {
      out.messages.push_back(std::move(*parsed));
    } else {
      ++out.ignored;
    }
  };
  if (doc.is_array()) {
    for (const auto& m : doc) take(m);
  } else {
    take(doc);
  }
  return out;
}

}  // namespace fovea::fw::nt4
