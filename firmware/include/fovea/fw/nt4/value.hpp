// NetworkTables 4 value types: the wire type codes, their type strings, and borrowed/owned value holders.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fovea::fw::nt4 {

/// The MessagePack data type codes of NT 4.1 ("Supported Data Types" table of the spec).
enum class ValueType : std::uint8_t {
  kBoolean = 0,
  kDouble = 1,
  kInt = 2,
  kFloat = 3,
  kString = 4,  ///< also "json"
  kRaw = 5,     ///< also "raw", "msgpack", "protobuf", "structschema", "photonstruct:..." and any unknown string
  kBooleanArray = 16,
  kDoubleArray = 17,
  kIntArray = 18,
  kFloatArray = 19,
  kStringArray = 20,
};

/// The canonical type string of a type code ("double", "int[]", ...).
[[nodiscard]] std::string_view typeString(ValueType type);

/// The wire type for a topic type string: the table's strings map to their codes, "json" to string, and every
/// other string (a struct or photonstruct type) to raw, as the spec requires.
[[nodiscard]] ValueType typeFromString(std::string_view type_string);

/// The wire type for a received type code; nullopt for codes the spec does not define.
[[nodiscard]] std::optional<ValueType> typeFromCode(std::uint64_t code);

/// A value to send, borrowing its storage (the caller keeps it alive until the value is encoded). Plain data,
/// so building one never allocates. Boolean arrays are bytes of 0 or 1.
struct ValueRef {
  ValueType type = ValueType::kDouble;
  bool boolean = false;
  double number = 0;  ///< kDouble
  std::int64_t integer = 0;
  float single = 0;  ///< kFloat
  std::string_view text = {};                         ///< kString
  std::span<const std::uint8_t> bytes = {};           ///< kRaw, kBooleanArray (0/1 per element)
  std::span<const double> doubles = {};               ///< kDoubleArray
  std::span<const std::int64_t> integers = {};        ///< kIntArray
  std::span<const float> singles = {};                ///< kFloatArray
  std::span<const std::string_view> texts = {};       ///< kStringArray

  static ValueRef ofBoolean(bool v) { return {.type = ValueType::kBoolean, .boolean = v}; }
  static ValueRef ofDouble(double v) { return {.type = ValueType::kDouble, .number = v}; }
  static ValueRef ofInt(std::int64_t v) { return {.type = ValueType::kInt, .integer = v}; }
  static ValueRef ofFloat(float v) { return {.type = ValueType::kFloat, .single = v}; }
  static ValueRef ofString(std::string_view v) { return {.type = ValueType::kString, .text = v}; }
  static ValueRef ofRaw(std::span<const std::uint8_t> v) { return {.type = ValueType::kRaw, .bytes = v}; }
  static ValueRef ofBooleans(std::span<const std::uint8_t> v) { return {.type = ValueType::kBooleanArray, .bytes = v}; }
  static ValueRef ofDoubles(std::span<const double> v) { return {.type = ValueType::kDoubleArray, .doubles = v}; }
  static ValueRef ofInts(std::span<const std::int64_t> v) { return {.type = ValueType::kIntArray, .integers = v}; }
  static ValueRef ofFloats(std::span<const float> v) { return {.type = ValueType::kFloatArray, .singles = v}; }
  static ValueRef ofStrings(std::span<const std::string_view> v) {
    return {.type = ValueType::kStringArray, .texts = v};
  }
};

/// A received value, owning its storage (decoding is off the frame path and may allocate).
struct Value {
  ValueType type = ValueType::kDouble;
  bool boolean = false;
  double number = 0;
  std::int64_t integer = 0;
  float single = 0;
  std::string text;
  std::vector<std::uint8_t> bytes;  ///< raw, or boolean array as 0/1
  std::vector<double> doubles;
  std::vector<std::int64_t> integers;
  std::vector<float> singles;
  std::vector<std::string> texts;

  /// A numeric scalar as double (boolean, double, int, float); nullopt for other types.
  [[nodiscard]] std::optional<double> asDouble() const;

  bool operator==(const Value&) const = default;
};

}  // namespace fovea::fw::nt4
