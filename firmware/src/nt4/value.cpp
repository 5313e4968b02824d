// NT4 type codes and type strings.
#include "fovea/fw/nt4/value.hpp"

namespace fovea::fw::nt4 {

std::string_view typeString(ValueType type) {
  switch (type) {
    case ValueType::kBoolean: return "boolean";
    case ValueType::kDouble: return "double";
    case ValueType::kInt: return "int";
    case ValueType::kFloat: return "float";
    case ValueType::kString: return "string";
    case ValueType::kRaw: return "raw";
    case ValueType::kBooleanArray: return "boolean[]";
    case ValueType::kDoubleArray: return "double[]";
    case ValueType::kIntArray: return "int[]";
    case ValueType::kFloatArray: return "float[]";
    case ValueType::kStringArray: return "string[]";
  }
  return "raw";
}

ValueType typeFromString(std::string_view s) {
  if (s == "boolean") return ValueType::kBoolean;
  if (s == "double") return ValueType::kDouble;
  if (s == "int") return ValueType::kInt;
  if (s == "float") return ValueType::kFloat;
  if (s == "string" || s == "json") return ValueType::kString;
  if (s == "boolean[]") return ValueType::kBooleanArray;
  if (s == "double[]") return ValueType::kDoubleArray;
  if (s == "int[]") return ValueType::kIntArray;
  if (s == "float[]") return ValueType::kFloatArray;
  if (s == "string[]") return ValueType::kStringArray;
  return ValueType::kRaw;
}

std::optional<ValueType> typeFromCode(std::uint64_t code) {
  switch (code) {
    case 0: case 1: case 2: case 3: case 4: case 5: case 16: case 17: case 18: case 19: case 20:
      return static_cast<ValueType>(code);
    default: return std::nullopt;
  }
}

std::optional<double> Value::asDouble() const {
  switch (type) {
    case ValueType::kBoolean: return boolean ? 1.0 : 0.0;
    case ValueType::kDouble: return number;
    case ValueType::kInt: return static_cast<double>(integer);
    case ValueType::kFloat: return static_cast<double>(single);
    default: return std::nullopt;
  }
}

}  // namespace fovea::fw::nt4
