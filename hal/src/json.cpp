// JSON reading with messages that name the file, the line and column, or the JSON path.
#include "fovea/hal/json.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace fovea::hal::json {
namespace {

// Line and column (1-based) of byte offset `offset` in `text`.
std::pair<int, int> lineColumn(std::string_view text, std::size_t offset) {
  int line = 1;
  int column = 1;
  for (std::size_t i = 0; i < offset && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
  }
  return {line, column};
}

// What a JSON value is, for "expected a number, found a string".
const char* kindOf(const Json& value) {
  switch (value.type()) {
    case Json::value_t::null: return "null";
    case Json::value_t::object: return "an object";
    case Json::value_t::array: return "an array";
    case Json::value_t::string: return "a string";
    case Json::value_t::boolean: return "a boolean";
    case Json::value_t::binary: return "binary data";
    case Json::value_t::discarded: return "nothing";
    default: return "a number";
  }
}

}  // namespace

Expected<Json> parse(std::string_view text, std::string_view origin) {
  try {
    return Json::parse(text.begin(), text.end());
  } catch (const Json::parse_error& e) {
    const auto [line, column] = lineColumn(text, e.byte > 0 ? e.byte - 1 : 0);
    // nlohmann's what() is "[json.exception.parse_error.101] parse error at line 1, column 2: ..."; keep its tail.
    const char* detail = std::strstr(e.what(), ": ");
    return std::unexpected(makeError(Errc::kBadInput, "malformed JSON", "%.*s:%d:%d%s",
                                     static_cast<int>(origin.size()), origin.data(), line, column,
                                     detail != nullptr ? detail : ""));
  } catch (const Json::exception& e) {
    // Not a syntax error but a value the parser cannot hold (found by fuzzing: "number overflow parsing '7E777'").
    return std::unexpected(makeError(Errc::kBadInput, "malformed JSON", "%.*s: %s", static_cast<int>(origin.size()),
                                     origin.data(), e.what()));
  }
}

Expected<Json> readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return std::unexpected(makeError(Errc::kNotFound, "cannot open file", "%s: %s", path.c_str(), std::strerror(errno)));
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return std::unexpected(makeError(Errc::kIo, "cannot read file", "%s", path.c_str()));
  return parse(text.str(), path);
}

Error Where::error(const char* what) const {
  return makeError(Errc::kBadInput, what, "%s: %s", origin_.c_str(), path_.c_str());
}

Error Where::errorAt(std::string_view key, const char* what) const {
  return makeError(Errc::kBadInput, what, "%s: %s.%.*s", origin_.c_str(), path_.c_str(), static_cast<int>(key.size()),
                   key.data());
}

Expected<Where> Where::member(std::string_view key) const {
  if (!node_->is_object()) return std::unexpected(error("expected an object"));
  const auto it = node_->find(key);
  if (it == node_->end()) return std::unexpected(errorAt(key, "missing field"));
  return Where(origin_, path_ + "." + std::string(key), &*it);
}

Where Where::element(std::size_t index) const {
  return Where(origin_, path_ + "[" + std::to_string(index) + "]", &(*node_)[index]);
}

namespace {

// Looks up `key` and checks its type with `ok`; `expected` names the type for the message.
template <class Check>
Expected<const Json*> typed(const Where& where, std::string_view key, Check ok, const char* expected) {
  auto field = where.member(key);
  if (!field) return std::unexpected(field.error());
  if (!ok(field->node())) {
    Error e = where.errorAt(key, expected);
    const std::size_t used = std::strlen(e.context.data());
    std::snprintf(e.context.data() + used, e.context.size() - used, " (found %s)", kindOf(field->node()));
    return std::unexpected(e);
  }
  return &field->node();
}

}  // namespace

Expected<double> Where::number(std::string_view key) const {
  auto v = typed(*this, key, [](const Json& j) { return j.is_number(); }, "expected a number");
  if (!v) return std::unexpected(v.error());
  const double x = (*v)->get<double>();
  if (!std::isfinite(x)) return std::unexpected(errorAt(key, "expected a finite number"));
  return x;
}

Expected<long long> Where::integer(std::string_view key) const {
  auto v = typed(*this, key, [](const Json& j) { return j.is_number_integer(); }, "expected an integer");
  if (!v) return std::unexpected(v.error());
  return (*v)->get<long long>();
}

Expected<bool> Where::boolean(std::string_view key) const {
  auto v = typed(*this, key, [](const Json& j) { return j.is_boolean(); }, "expected true or false");
  if (!v) return std::unexpected(v.error());
  return (*v)->get<bool>();
}

Expected<std::string> Where::string(std::string_view key) const {
  auto v = typed(*this, key, [](const Json& j) { return j.is_string(); }, "expected a string");
  if (!v) return std::unexpected(v.error());
  return (*v)->get<std::string>();
}

Expected<Where> Where::array(std::string_view key) const {
  auto v = typed(*this, key, [](const Json& j) { return j.is_array(); }, "expected an array");
  if (!v) return std::unexpected(v.error());
  return Where(origin_, path_ + "." + std::string(key), *v);
}

Expected<Where> Where::object(std::string_view key) const {
  auto v = typed(*this, key, [](const Json& j) { return j.is_object(); }, "expected an object");
  if (!v) return std::unexpected(v.error());
  return Where(origin_, path_ + "." + std::string(key), *v);
}

Expected<double> Where::numberOr(std::string_view key, double fallback) const {
  return has(key) ? number(key) : Expected<double>(fallback);
}
Expected<long long> Where::integerOr(std::string_view key, long long fallback) const {
  return has(key) ? integer(key) : Expected<long long>(fallback);
}
Expected<bool> Where::booleanOr(std::string_view key, bool fallback) const {
  return has(key) ? boolean(key) : Expected<bool>(fallback);
}
Expected<std::string> Where::stringOr(std::string_view key, std::string_view fallback) const {
  return has(key) ? string(key) : Expected<std::string>(std::string(fallback));
}

}  // namespace fovea::hal::json
