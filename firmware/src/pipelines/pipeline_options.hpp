// Pipeline options ("<pipeline>.<key>=<value>" from a board file or --set): the parsers every pipeline uses and
// the one error they give, which names the option, its value and the form expected.
#pragma once

#include <charconv>
#include <cmath>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::fw {

/// kInvalidConfig "bad value for a pipeline option", context "<pipeline>.<key>=<value>: expected <expected>".
[[nodiscard]] inline std::unexpected<Error> badOptionValue(const char* pipeline, const std::string& key,
                                                           const std::string& value, const char* expected) {
  return std::unexpected(makeError(Errc::kInvalidConfig, "bad value for a pipeline option", "%s.%s=%s: expected %s",
                                   pipeline, key.c_str(), value.c_str(), expected));
}

/// The whole of `text` as one number (integers exactly, floating point finite); false otherwise.
template <class T>
[[nodiscard]] bool parseOptionNumber(std::string_view text, T& out) {
  const char* first = text.data();
  const char* last = text.data() + text.size();
  const auto res = std::from_chars(first, last, out);
  if (res.ec != std::errc() || res.ptr != last) return false;
  if constexpr (std::is_floating_point_v<T>) return std::isfinite(out);
  return true;
}

/// true/1/on or false/0/off.
[[nodiscard]] inline bool parseOptionBool(std::string_view text, bool& out) {
  if (text == "true" || text == "1" || text == "on") {
    out = true;
    return true;
  }
  if (text == "false" || text == "0" || text == "off") {
    out = false;
    return true;
  }
  return false;
}

/// A comma-separated list of numbers (spaces after commas allowed) of exactly `count` entries (count 0: at
/// least one).
template <class T>
[[nodiscard]] bool parseOptionList(std::string_view text, std::vector<T>& out, std::size_t count) {
  out.clear();
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = text.find(',', start);
    std::string_view item = text.substr(start, comma == std::string_view::npos ? text.size() - start : comma - start);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    T value{};
    if (!parseOptionNumber(item, value)) return false;
    out.push_back(value);
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return count == 0 ? !out.empty() : out.size() == count;
}

}  // namespace fovea::fw
