// Reading JSON from outside (board files, calibrations, recordings): parse errors with line and column, typed
// field access whose errors name the file and the JSON path.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "fovea/algo/core/error.hpp"

namespace fovea::hal::json {

using Json = nlohmann::json;

/// Parses `text`; `origin` (a file name) prefixes the error, which gives the line and column of the fault.
[[nodiscard]] Expected<Json> parse(std::string_view text, std::string_view origin);

/// Reads and parses the file at `path` (kNotFound when it cannot be opened, kBadInput when malformed).
[[nodiscard]] Expected<Json> readFile(const std::string& path);

/// A position in a JSON document, for messages: "board.json: $.cameras[1].mount".
class Where {
 public:
  Where(std::string_view origin, const Json& node) : origin_(origin), path_("$"), node_(&node) {}

  [[nodiscard]] const Json& node() const { return *node_; }
  [[nodiscard]] std::string str() const { return origin_ + ": " + path_; }
  [[nodiscard]] bool has(std::string_view key) const {
    return node_->is_object() && node_->contains(key);
  }

  /// The member `key` of this object (kBadInput when this is not an object or `key` is missing).
  [[nodiscard]] Expected<Where> member(std::string_view key) const;
  /// The element `index` of this array.
  [[nodiscard]] Where element(std::size_t index) const;

  /// Typed reads of the member `key`. Missing or wrongly typed members are kBadInput errors naming the path.
  [[nodiscard]] Expected<double> number(std::string_view key) const;
  [[nodiscard]] Expected<long long> integer(std::string_view key) const;
  [[nodiscard]] Expected<bool> boolean(std::string_view key) const;
  [[nodiscard]] Expected<std::string> string(std::string_view key) const;
  /// The member `key`, which must be an array (kBadInput otherwise).
  [[nodiscard]] Expected<Where> array(std::string_view key) const;
  /// The member `key`, which must be an object.
  [[nodiscard]] Expected<Where> object(std::string_view key) const;

  /// Optional variants: the default when `key` is absent, an error when present with the wrong type.
  [[nodiscard]] Expected<double> numberOr(std::string_view key, double fallback) const;
  [[nodiscard]] Expected<long long> integerOr(std::string_view key, long long fallback) const;
  [[nodiscard]] Expected<bool> booleanOr(std::string_view key, bool fallback) const;
  [[nodiscard]] Expected<std::string> stringOr(std::string_view key, std::string_view fallback) const;

  /// An error at this position: "<origin>: <path>: <what>".
  [[nodiscard]] Error error(const char* what) const;
  /// An error at the member `key` of this position.
  [[nodiscard]] Error errorAt(std::string_view key, const char* what) const;

 private:
  Where(std::string origin, std::string path, const Json* node)
      : origin_(std::move(origin)), path_(std::move(path)), node_(node) {}

  std::string origin_;
  std::string path_;
  const Json* node_;
};

}  // namespace fovea::hal::json
