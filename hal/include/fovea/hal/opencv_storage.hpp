// A strict reader for the subset of OpenCV's FileStorage YAML and XML that calibration files use, so fovea never
// hands an outside file to OpenCV's own parser (which crashes and hangs on malformed input: docs/RELIABILITY.md).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"

namespace fovea::hal::ocv {

/// Bounds on what the reader accepts, so a hostile file costs little memory and time.
inline constexpr std::size_t kMaxBytes = 1 << 20;  ///< a calibration is a few KiB; 1 MiB holds 100 views' points
inline constexpr int kMaxDepth = 16;               ///< OpenCV's calibration files nest 2 deep (root, matrix)
inline constexpr std::size_t kMaxNodes = 1 << 16;  ///< 100 views x 88 corners x 2 image points is 17 600 values

/// One node of a FileStorage document: a scalar, a sequence, a map, or nothing (an empty value).
struct StorageNode {
  enum class Kind : std::uint8_t { kNone, kScalar, kSeq, kMap };
  Kind kind = Kind::kNone;
  bool quoted = false;         ///< a scalar written in quotes: a string, never a number
  std::string tag;             ///< YAML's `!!opencv-matrix` or XML's type_id="opencv-matrix" ("" when none)
  std::string text;            ///< a scalar's value, quotes and escapes removed
  std::size_t offset = 0;      ///< where the node starts in the text (lineAt gives its line)
  std::vector<std::string> keys;    ///< a map's keys, in file order, parallel to `items`
  std::vector<StorageNode> items;   ///< a map's values or a sequence's elements

  /// The value of `key` in a map, nullptr when absent or when this is not a map.
  [[nodiscard]] const StorageNode* find(std::string_view key) const;
};

/// The 1-based line of `offset` in `text`.
[[nodiscard]] int lineAt(std::string_view text, std::size_t offset);

/// Parses FileStorage YAML: an optional `%YAML:1.x` directive and `---`, then a block map of `key: value` with
/// plain, single- or double-quoted scalars, `[...]` and `{...}` flow collections (which may span lines),
/// nested block maps and `- ` sequences by indentation, `!!tag`s and `#` comments. Anchors, aliases, block
/// scalars, tabs in indentation, duplicate keys and more than one document are refused. kBadInput with
/// "<origin>:<line>: <what was wrong>" in the context.
[[nodiscard]] Expected<StorageNode> parseYaml(std::string_view text, std::string_view origin);

/// Parses FileStorage XML: the `<?xml ...?>` declaration, then `<opencv_storage>` holding elements whose
/// content is text (one token: a scalar; several, split at spaces with "..." kept whole: a sequence) or child
/// elements (named: a map; all named `_`: a sequence); `type_id` attributes become tags; comments are skipped
/// and the five predefined entities and character references below 128 are decoded. DOCTYPE, CDATA,
/// processing instructions, mixed text and elements, and duplicate keys are refused. Errors as parseYaml.
[[nodiscard]] Expected<StorageNode> parseXml(std::string_view text, std::string_view origin);

}  // namespace fovea::hal::ocv
