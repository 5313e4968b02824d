// NT4 text frames: JSON control messages the client sends (publish, unpublish, setproperties, subscribe) and
// parsing of the server's (announce, unannounce, properties), ignoring anything malformed as the spec requires.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace fovea::fw::nt4 {

/// `{"method":"publish","params":{"name","pubuid","type","properties"}}`.
[[nodiscard]] nlohmann::json publishMessage(std::string_view name, std::int64_t pubuid, std::string_view type,
                                            const nlohmann::json& properties);
/// `{"method":"unpublish","params":{"pubuid"}}`.
[[nodiscard]] nlohmann::json unpublishMessage(std::int64_t pubuid);
/// `{"method":"setproperties","params":{"name","update"}}`.
[[nodiscard]] nlohmann::json setPropertiesMessage(std::string_view name, const nlohmann::json& update);
/// Subscription options of the spec ("Subscription Options"); unset fields are not sent (server defaults).
struct SubscribeOptions {
  std::optional<double> periodic_s;
  std::optional<bool> all;
  std::optional<bool> topics_only;
  std::optional<bool> prefix;
};
/// `{"method":"subscribe","params":{"topics","subuid","options"}}`.
[[nodiscard]] nlohmann::json subscribeMessage(const std::vector<std::string>& topics, std::int64_t subuid,
                                              const SubscribeOptions& options);

struct AnnounceMessage {
  std::string name;
  std::int64_t id = 0;
  std::string type;
  std::optional<std::int64_t> pubuid;
  nlohmann::json properties = nlohmann::json::object();
};
struct UnannounceMessage {
  std::string name;
  std::int64_t id = 0;
};
struct PropertiesMessage {
  std::string name;
  bool ack = false;
  nlohmann::json update = nlohmann::json::object();
};
using ServerMessage = std::variant<AnnounceMessage, UnannounceMessage, PropertiesMessage>;

/// What parsing a text frame found.
struct ParsedText {
  std::vector<ServerMessage> messages;
  std::size_t ignored = 0;  ///< messages that were malformed or had an unknown method
  bool valid_json = true;   ///< false when the frame was not JSON at all
};

/// Parses a text frame: a JSON array of messages (a single object is accepted too). Never throws; nesting
/// deeper than 64 levels counts as malformed.
[[nodiscard]] ParsedText parseTextFrame(std::string_view text);

}  // namespace fovea::fw::nt4
