// fovea's reader for OpenCV FileStorage YAML and XML (the subset calibration files use), bounded in size, depth
// and node count, every error naming the file and line.
#include "fovea/hal/opencv_storage.hpp"

#include <algorithm>
#include <cstdarg>
#include <cstdio>

namespace fovea::hal::ocv {

const StorageNode* StorageNode::find(std::string_view key) const {
  if (kind != Kind::kMap) return nullptr;
  for (std::size_t i = 0; i < keys.size(); ++i) {
    if (keys[i] == key) return &items[i];
  }
  return nullptr;
}

int lineAt(std::string_view text, std::size_t offset) {
  offset = std::min(offset, text.size());
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(offset), '\n'));
}

namespace {

using Kind = StorageNode::Kind;

// `c` for a message: itself when printable ASCII, else '?' (error contexts stay plain text).
char shown(char c) { return c >= 0x20 && c < 0x7f ? c : '?'; }

bool isKeyChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-' ||
         c == '.';
}

// What both parsers share: the text, a cursor, the node budget and errors naming the file and line.
class Reader {
 public:
  Reader(std::string_view text, std::string_view origin, const char* what) : s_(text), origin_(origin), what_(what) {}

 protected:
  [[nodiscard]] bool atEnd() const { return i_ >= s_.size(); }
  [[nodiscard]] char peek(std::size_t ahead = 0) const { return i_ + ahead < s_.size() ? s_[i_ + ahead] : '\0'; }
  [[nodiscard]] bool startsWith(std::string_view prefix) const { return s_.substr(i_).starts_with(prefix); }

  // An error at `offset`: "<origin>:<line>: <formatted>".
  [[gnu::format(printf, 3, 4)]] std::unexpected<Error> failAt(std::size_t offset, const char* format, ...) const {
    char what[160];
    va_list args;
    va_start(args, format);
    std::vsnprintf(what, sizeof what, format, args);
    va_end(args);
    return std::unexpected(makeError(Errc::kBadInput, what_, "%.*s:%d: %s", static_cast<int>(origin_.size()),
                                     origin_.data(), lineAt(s_, offset), what));
  }

  // Counts one node against kMaxNodes.
  Status count() {
    if (++nodes_ > kMaxNodes) return failAt(i_, "more than %zu values", kMaxNodes);
    return {};
  }

  Status deeper(int depth) const {
    if (depth > kMaxDepth) return failAt(i_, "nested more than %d deep", kMaxDepth);
    return {};
  }

  // A map's keys must be unique (checked once the map is complete, in O(n log n)).
  Status uniqueKeys(const StorageNode& map) const {
    std::vector<std::size_t> order(map.keys.size());
    for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return map.keys[a] != map.keys[b] ? map.keys[a] < map.keys[b] : a < b;
    });
    for (std::size_t k = 1; k < order.size(); ++k) {
      if (map.keys[order[k]] == map.keys[order[k - 1]]) {
        return failAt(map.items[order[k]].offset, "duplicate key '%.60s'", map.keys[order[k]].c_str());
      }
    }
    return {};
  }

  std::string_view s_;
  std::string_view origin_;
  const char* what_;
  std::size_t i_ = 0;
  std::size_t nodes_ = 0;
};

// ---------------------------------------------------------------------------------------------------------------
// YAML. Block structure is by indentation (spaces only); the cursor is always either at a line's start or inside
// the line being read, and `line_start_` is where that line starts (for columns).
class YamlReader : Reader {
 public:
  YamlReader(std::string_view text, std::string_view origin) : Reader(text, origin, "malformed OpenCV YAML") {}

  Expected<StorageNode> document() {
    if (startsWith("%")) {
      if (!startsWith("%YAML")) return failAt(i_, "unknown directive (only %%YAML:1.x)");
      // %YAML:1.<digits> or %YAML 1.<digits>, then the end of the line.
      std::size_t j = i_ + 5;
      const bool sep = j < s_.size() && (s_[j] == ':' || s_[j] == ' ');
      j += sep ? 1 : 0;
      bool ok = sep && s_.substr(j, 2) == "1.";
      j += 2;
      const std::size_t digits_at = j;
      while (ok && j < s_.size() && s_[j] >= '0' && s_[j] <= '9') ++j;
      ok = ok && j > digits_at;
      while (ok && j < s_.size() && (s_[j] == ' ' || s_[j] == '\t' || s_[j] == '\r')) ++j;
      ok = ok && j < s_.size() && s_[j] == '\n';
      if (!ok) return failAt(i_, "malformed %%YAML directive (expected %%YAML:1.0 alone on its line)");
      i_ = j;
      newline();
    }
    FOVEA_TRY(skipBlankLines());
    if (markerLine("---")) {
      i_ += 3;
      FOVEA_TRY(lineEnd());
      FOVEA_TRY(skipBlankLines());
    }
    StorageNode root;
    root.kind = Kind::kMap;
    root.offset = i_;
    if (!atEnd() && !markerLine("...")) {
      auto indent = indentation();
      if (!indent) return std::unexpected(indent.error());
      if (*indent != 0) return failAt(i_, "the top-level keys must start at the first column");
      auto map = blockMap(0, 1);
      if (!map) return std::unexpected(map.error());
      root = std::move(*map);
    }
    FOVEA_TRY(skipBlankLines());
    if (markerLine("...")) {
      i_ += 3;
      FOVEA_TRY(lineEnd());
      FOVEA_TRY(skipBlankLines());
    }
    if (!atEnd()) {
      if (markerLine("---")) return failAt(i_, "more than one document");
      return failAt(i_, "unexpected content (check the indentation)");
    }
    return root;
  }

 private:
  void newline() {  // the cursor is at '\n': step over it
    ++i_;
    line_start_ = i_;
  }
  [[nodiscard]] std::size_t column() const { return i_ - line_start_; }
  [[nodiscard]] bool space(char c) const { return c == ' ' || c == '\t'; }
  void skipSpaces() {
    while (space(peek())) ++i_;
  }
  // At a line's start: whether the line is `marker` (---, ...) alone or followed by a space.
  [[nodiscard]] bool markerLine(std::string_view marker) const {
    if (i_ != line_start_ || !startsWith(marker)) return false;
    const char c = peek(marker.size());
    return c == '\0' || c == ' ' || c == '\t' || c == '\r' || c == '\n';
  }
  // Whether the cursor is at the end of the line's content: EOF, a newline, '\r' or a comment.
  [[nodiscard]] bool atLineEnd() const {
    const char c = peek();
    if (atEnd() || c == '\n' || c == '\r') return true;
    return c == '#' && (i_ == line_start_ || space(s_[i_ - 1]));
  }
  // Requires that only spaces and a comment are left on this line, and steps onto the next line.
  Status lineEnd() {
    skipSpaces();
    if (!atLineEnd()) return failAt(i_, "unexpected '%c' after the value", shown(peek()));
    while (!atEnd() && peek() != '\n') ++i_;
    if (!atEnd()) newline();
    return {};
  }
  // At a line's start: skips lines that are empty, spaces only or comments only; stops at the start of the next
  // line with content (or EOF).
  Status skipBlankLines() {
    while (!atEnd()) {
      std::size_t j = i_;
      while (j < s_.size() && (s_[j] == ' ' || s_[j] == '\t' || s_[j] == '\r')) ++j;
      if (j < s_.size() && s_[j] != '\n' && s_[j] != '#') return {};
      while (j < s_.size() && s_[j] != '\n') ++j;
      i_ = j;
      if (atEnd()) return {};
      newline();
    }
    return {};
  }
  // At a line's start with content: the number of leading spaces (a tab there is an error). Does not move.
  Expected<std::size_t> indentation() const {
    std::size_t j = i_;
    while (j < s_.size() && s_[j] == ' ') ++j;
    if (j < s_.size() && s_[j] == '\t') return failAt(j, "tab in indentation (YAML indents with spaces)");
    return j - i_;
  }
  // Whether a `key:` (key characters, ':', then a space or the line's end) starts at the cursor.
  [[nodiscard]] bool keyAhead() const {
    std::size_t j = i_;
    while (j < s_.size() && isKeyChar(s_[j])) ++j;
    if (j == i_ || j >= s_.size() || s_[j] != ':') return false;
    const char c = j + 1 < s_.size() ? s_[j + 1] : '\0';
    return c == '\0' || c == ' ' || c == '\t' || c == '\r' || c == '\n';
  }

  // A block map whose keys are at column `indent`; the cursor is at its first key.
  Expected<StorageNode> blockMap(std::size_t indent, int depth) {
    FOVEA_TRY(deeper(depth));
    StorageNode map;
    map.kind = Kind::kMap;
    map.offset = i_;
    for (;;) {
      const std::size_t key_at = i_;
      if (!keyAhead()) {
        if (peek() == '-' && (peek(1) == ' ' || peek(1) == '\n' || peek(1) == '\0')) {
          return failAt(i_, "a '- ' sequence item where a key was expected");
        }
        return failAt(i_, "expected 'key: value' (a key is letters, digits, '_', '-' or '.', then ': ')");
      }
      while (isKeyChar(peek())) ++i_;
      std::string key(s_.substr(key_at, i_ - key_at));
      ++i_;  // ':'
      FOVEA_TRY(count());
      auto value = blockValue(indent, depth + 1, key_at);
      if (!value) return std::unexpected(value.error());
      map.keys.push_back(std::move(key));
      map.items.push_back(std::move(*value));
      FOVEA_TRY(skipBlankLines());
      if (atEnd() || markerLine("---") || markerLine("...")) break;
      auto next = indentation();
      if (!next) return std::unexpected(next.error());
      if (*next < indent) break;
      if (*next > indent) return failAt(i_ + *next, "unexpected indentation (more than the keys above)");
      i_ += *next;
    }
    FOVEA_TRY(uniqueKeys(map));
    return map;
  }

  // A block sequence whose '-' are at column `indent`; the cursor is at the first '-'.
  Expected<StorageNode> blockSeq(std::size_t indent, int depth) {
    FOVEA_TRY(deeper(depth));
    StorageNode seq;
    seq.kind = Kind::kSeq;
    seq.offset = i_;
    for (;;) {
      const std::size_t item_at = i_;
      ++i_;  // '-'
      FOVEA_TRY(count());
      skipSpaces();
      Expected<StorageNode> item;
      if (!atLineEnd() && keyAhead()) {
        item = blockMap(column(), depth + 1);  // "- key: value" starts a map at the key's column
      } else {
        item = blockValue(indent, depth + 1, item_at);
      }
      if (!item) return std::unexpected(item.error());
      seq.items.push_back(std::move(*item));
      FOVEA_TRY(skipBlankLines());
      if (atEnd() || markerLine("---") || markerLine("...")) break;
      auto next = indentation();
      if (!next) return std::unexpected(next.error());
      if (*next < indent) break;
      if (*next > indent) return failAt(i_ + *next, "unexpected indentation (more than the '-' above)");
      if (s_[i_ + *next] != '-') break;  // a key at the same column ends the sequence (the map above decides)
      i_ += *next;
      if (!(peek(1) == ' ' || peek(1) == '\n' || peek(1) == '\r' || peek(1) == '\0')) {
        return failAt(i_, "expected '- ' for the next sequence item");
      }
    }
    return seq;
  }

  // The value after `key:` or `- ` (the cursor just past it), for an entry at column `indent`: an optional tag,
  // then a value on the same line or a block on the lines below, indented more. Leaves the cursor at the start
  // of the line after the value.
  Expected<StorageNode> blockValue(std::size_t indent, int depth, std::size_t entry_at) {
    skipSpaces();
    std::string tag;
    if (peek() == '!') {
      const std::size_t tag_at = i_;
      ++i_;
      if (peek() == '!') ++i_;
      const std::size_t name_at = i_;
      while (!atEnd() && (isKeyChar(peek()) || peek() == ':' || peek() == '/')) ++i_;
      if (i_ == name_at || !(atEnd() || space(peek()) || peek() == '\n' || peek() == '\r')) {
        return failAt(tag_at, "malformed tag (expected e.g. !!opencv-matrix)");
      }
      tag = std::string(s_.substr(name_at, i_ - name_at));
      skipSpaces();
    }
    if (atLineEnd()) {
      FOVEA_TRY(lineEnd());
      FOVEA_TRY(skipBlankLines());
      StorageNode node;
      node.offset = entry_at;
      node.tag = std::move(tag);
      if (atEnd() || markerLine("---") || markerLine("...")) return node;
      auto child = indentation();
      if (!child) return std::unexpected(child.error());
      if (*child <= indent) return node;  // nothing below: an empty value
      i_ += *child;
      Expected<StorageNode> block;
      if (peek() == '-' && (peek(1) == ' ' || peek(1) == '\n' || peek(1) == '\r' || peek(1) == '\0')) {
        block = blockSeq(*child, depth);
      } else if (keyAhead()) {
        block = blockMap(*child, depth);
      } else {
        // A value alone on the next line (OpenCV writes an empty list as "key:\n   []").
        block = inlineValue(depth);
        if (block) FOVEA_TRY(lineEnd());
      }
      if (!block) return std::unexpected(block.error());
      block->tag = node.tag;
      block->offset = entry_at;
      return block;
    }
    auto node = inlineValue(depth);
    if (!node) return std::unexpected(node.error());
    node->tag = std::move(tag);
    FOVEA_TRY(lineEnd());
    return node;
  }

  // A value written on the current line (flow collections may continue on the next lines).
  Expected<StorageNode> inlineValue(int depth) {
    const char c = peek();
    if (c == '[' || c == '{' || c == '"' || c == '\'') return flowItem(depth);
    if (c == '&' || c == '*' || c == '|' || c == '>' || c == '%' || c == '@' || c == '`' || c == '?') {
      return failAt(i_, "unsupported YAML ('%c': anchors, aliases, block scalars and complex keys are not used "
                        "by OpenCV)", c);
    }
    if (c == ',' || c == ']' || c == '}') return failAt(i_, "unexpected '%c'", c);
    // A plain scalar: the rest of the line, up to a comment, trailing spaces removed.
    StorageNode node;
    node.kind = Kind::kScalar;
    node.offset = i_;
    const std::size_t from = i_;
    while (!atLineEnd()) {
      if (peek() == ':' && (space(peek(1)) || peek(1) == '\n' || peek(1) == '\r' || peek(1) == '\0')) {
        return failAt(i_, "unexpected ': ' inside a value (quote it)");
      }
      ++i_;
    }
    std::size_t to = i_;
    while (to > from && (s_[to - 1] == ' ' || s_[to - 1] == '\t')) --to;
    node.text = std::string(s_.substr(from, to - from));
    return node;
  }

  // Skips spaces, newlines and comments inside a flow collection.
  void skipFlowSpace() {
    for (;;) {
      const char c = peek();
      if (c == ' ' || c == '\t' || c == '\r') {
        ++i_;
      } else if (c == '\n') {
        newline();
      } else if (c == '#' && (i_ == line_start_ || space(s_[i_ - 1]))) {
        while (!atEnd() && peek() != '\n') ++i_;
      } else {
        return;
      }
    }
  }

  // One value inside (or opening) a flow collection.
  Expected<StorageNode> flowItem(int depth) {
    const char c = peek();
    if (c == '[') return flowSeq(depth);
    if (c == '{') return flowMap(depth);
    if (c == '"') return doubleQuoted();
    if (c == '\'') return singleQuoted();
    if (c == '\0' || c == ',' || c == ']' || c == '}' || c == '&' || c == '*' || c == '!' || c == '|' ||
        c == '>' || c == '%' || c == '@' || c == '`' || c == '?' || c == '#') {
      if (atEnd()) return failAt(i_, "unexpected end of file (expected a value)");
      return failAt(i_, "expected a value, found '%c'", shown(c));
    }
    StorageNode node;
    node.kind = Kind::kScalar;
    node.offset = i_;
    const std::size_t from = i_;
    while (!atEnd()) {
      const char d = peek();
      if (d == ',' || d == ']' || d == '}' || d == '[' || d == '{' || d == '\n' || d == '\r') break;
      if (d == '#' && space(s_[i_ - 1])) break;
      if (d == ':') return failAt(i_, "unexpected ':' inside a value (quote it)");
      ++i_;
    }
    std::size_t to = i_;
    while (to > from && space(s_[to - 1])) --to;
    node.text = std::string(s_.substr(from, to - from));
    return node;
  }

  Expected<StorageNode> flowSeq(int depth) {
    FOVEA_TRY(deeper(depth));
    StorageNode seq;
    seq.kind = Kind::kSeq;
    seq.offset = i_;
    ++i_;  // '['
    skipFlowSpace();
    if (peek() == ']') {
      ++i_;
      return seq;
    }
    for (;;) {
      if (atEnd()) return failAt(seq.offset, "unclosed '['");
      FOVEA_TRY(count());
      auto item = flowItem(depth + 1);
      if (!item) return std::unexpected(item.error());
      seq.items.push_back(std::move(*item));
      skipFlowSpace();
      if (atEnd()) return failAt(seq.offset, "unclosed '['");
      if (peek() == ']') {
        ++i_;
        return seq;
      }
      if (peek() != ',') return failAt(i_, "expected ',' or ']' in a list, found '%c'", shown(peek()));
      ++i_;
      skipFlowSpace();
    }
  }

  Expected<StorageNode> flowMap(int depth) {
    FOVEA_TRY(deeper(depth));
    StorageNode map;
    map.kind = Kind::kMap;
    map.offset = i_;
    ++i_;  // '{'
    skipFlowSpace();
    if (peek() == '}') {
      ++i_;
      return map;
    }
    for (;;) {
      if (atEnd()) return failAt(map.offset, "unclosed '{'");
      const std::size_t key_at = i_;
      while (isKeyChar(peek())) ++i_;
      if (i_ == key_at || peek() != ':') return failAt(key_at, "expected 'key:' in a {...} map");
      std::string key(s_.substr(key_at, i_ - key_at));
      ++i_;  // ':'
      skipFlowSpace();
      FOVEA_TRY(count());
      auto item = flowItem(depth + 1);
      if (!item) return std::unexpected(item.error());
      item->offset = key_at;
      map.keys.push_back(std::move(key));
      map.items.push_back(std::move(*item));
      skipFlowSpace();
      if (atEnd()) return failAt(map.offset, "unclosed '{'");
      if (peek() == '}') {
        ++i_;
        break;
      }
      if (peek() != ',') return failAt(i_, "expected ',' or '}' in a map, found '%c'", shown(peek()));
      ++i_;
      skipFlowSpace();
    }
    FOVEA_TRY(uniqueKeys(map));
    return map;
  }

  static int hexDigit(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  }

  // "..." with the escapes OpenCV writes (\\ \" \n \t \r \xHH and a few more); on one line.
  Expected<StorageNode> doubleQuoted() {
    StorageNode node;
    node.kind = Kind::kScalar;
    node.quoted = true;
    node.offset = i_;
    ++i_;
    for (;;) {
      if (atEnd() || peek() == '\n') return failAt(node.offset, "unclosed '\"' (strings stay on one line)");
      const char c = peek();
      if (c == '"') {
        ++i_;
        return node;
      }
      if (c != '\\') {
        node.text.push_back(c);
        ++i_;
        continue;
      }
      if (i_ + 1 >= s_.size()) return failAt(node.offset, "unclosed '\"'");
      const char e = peek(1);
      i_ += 2;
      switch (e) {
        case '\\': node.text.push_back('\\'); break;
        case '"': node.text.push_back('"'); break;
        case '\'': node.text.push_back('\''); break;
        case '/': node.text.push_back('/'); break;
        case 'n': node.text.push_back('\n'); break;
        case 't': node.text.push_back('\t'); break;
        case 'r': node.text.push_back('\r'); break;
        case 'x': {
          const int hi = hexDigit(peek()), lo = hexDigit(peek(1));
          if (hi < 0 || lo < 0 || hi > 7) return failAt(i_ - 2, "bad \\x escape (two hex digits, below 80)");
          const char v = static_cast<char>(hi * 16 + lo);
          if (v == '\0') return failAt(i_ - 2, "\\x00 in a string");
          node.text.push_back(v);
          i_ += 2;
          break;
        }
        default: return failAt(i_ - 2, "unknown escape in a string");
      }
    }
  }

  // '...' with '' for a quote; on one line.
  Expected<StorageNode> singleQuoted() {
    StorageNode node;
    node.kind = Kind::kScalar;
    node.quoted = true;
    node.offset = i_;
    ++i_;
    for (;;) {
      if (atEnd() || peek() == '\n') return failAt(node.offset, "unclosed \"'\" (strings stay on one line)");
      if (peek() == '\'') {
        if (peek(1) != '\'') {
          ++i_;
          return node;
        }
        ++i_;
      }
      node.text.push_back(peek());
      ++i_;
    }
  }

  std::size_t line_start_ = 0;
};

// ---------------------------------------------------------------------------------------------------------------
// XML.
class XmlReader : Reader {
 public:
  XmlReader(std::string_view text, std::string_view origin) : Reader(text, origin, "malformed OpenCV XML") {}

  Expected<StorageNode> document() {
    skipWhitespace();
    if (!startsWith("<?xml") || !(peek(5) == ' ' || peek(5) == '\t' || peek(5) == '\r' || peek(5) == '\n' ||
                                   peek(5) == '?')) {
      return failAt(i_, "expected the <?xml version=\"1.0\"?> declaration");
    }
    const std::size_t decl_at = i_;
    i_ += 5;
    std::string ignored_tag;
    FOVEA_TRY(attributes(ignored_tag, true));
    if (!startsWith("?>")) return failAt(decl_at, "malformed <?xml declaration (expected ?> at its end)");
    i_ += 2;
    FOVEA_TRY(skipMisc());
    if (atEnd() || peek() != '<') return failAt(i_, "expected <opencv_storage>");
    const std::size_t root_at = i_;
    std::string name;
    auto root = element(1, name);
    if (!root) return std::unexpected(root.error());
    if (name != "opencv_storage") return failAt(root_at, "the root element must be <opencv_storage>");
    if (root->kind == Kind::kSeq || root->kind == Kind::kScalar) {
      return failAt(root_at, "<opencv_storage> must hold named elements");
    }
    root->kind = Kind::kMap;
    FOVEA_TRY(skipMisc());
    if (!atEnd()) return failAt(i_, "content after </opencv_storage>");
    return root;
  }

 private:
  [[nodiscard]] static bool whitespace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }
  void skipWhitespace() {
    while (!atEnd() && whitespace(peek())) ++i_;
  }
  [[nodiscard]] static bool nameStart(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_'; }

  // At "<!--": steps past the comment.
  Status comment() {
    const std::size_t at = i_;
    const std::size_t end = s_.find("-->", i_ + 4);
    if (end == std::string_view::npos) return failAt(at, "unclosed <!-- comment");
    i_ = end + 3;
    return {};
  }

  // Whitespace and comments between elements; anything else that starts with "<!" or "<?" is refused.
  Status skipMisc() {
    for (;;) {
      skipWhitespace();
      if (startsWith("<!--")) {
        FOVEA_TRY(comment());
      } else if (startsWith("<!") || startsWith("<?")) {
        return failAt(i_, "unsupported XML (DOCTYPE, CDATA and processing instructions are not used by OpenCV)");
      } else {
        return {};
      }
    }
  }

  Expected<std::string> name() {
    const std::size_t at = i_;
    if (!nameStart(peek())) return failAt(at, "expected an element or attribute name");
    while (!atEnd() && isKeyChar(peek())) ++i_;
    return std::string(s_.substr(at, i_ - at));
  }

  // Decodes the entity at s[k] ('&') into `out` and steps k past its ';'. nullptr on success, else the problem.
  static const char* entity(std::string_view s, std::size_t& k, std::string& out) {
    const std::size_t semi = s.find(';', k);
    if (semi == std::string_view::npos || semi - k > 8) return "malformed entity (expected &...;)";
    const std::string_view name = s.substr(k + 1, semi - k - 1);
    k = semi + 1;
    if (name == "lt") {
      out.push_back('<');
    } else if (name == "gt") {
      out.push_back('>');
    } else if (name == "amp") {
      out.push_back('&');
    } else if (name == "quot") {
      out.push_back('"');
    } else if (name == "apos") {
      out.push_back('\'');
    } else if (name.size() >= 2 && name[0] == '#') {
      const bool hex = name[1] == 'x';
      const std::string_view digits = name.substr(hex ? 2 : 1);
      if (digits.empty()) return "malformed character reference";
      int v = 0;
      for (char d : digits) {
        const int dv = (d >= '0' && d <= '9')         ? d - '0'
                       : hex && d >= 'a' && d <= 'f' ? d - 'a' + 10
                       : hex && d >= 'A' && d <= 'F' ? d - 'A' + 10
                                                     : -1;
        if (dv < 0) return "malformed character reference";
        v = v * (hex ? 16 : 10) + dv;
        if (v >= 128) return "character reference beyond ASCII";
      }
      if (v < 32 && v != '\t' && v != '\n' && v != '\r') return "character reference to a control character";
      out.push_back(static_cast<char>(v));
    } else {
      return "unknown entity (only &lt; &gt; &amp; &quot; &apos; &#N;)";
    }
    return nullptr;
  }

  // Appends the text from the cursor up to the first of `stops` (not consumed) or EOF to `out`: decoded when
  // `decode`, else as written (its entities checked, so decoding it later cannot fail).
  Status text(std::string& out, std::string_view stops, bool decode) {
    std::string scratch;
    while (!atEnd() && stops.find(peek()) == std::string_view::npos) {
      if (peek() != '&') {
        out.push_back(peek());
        ++i_;
        continue;
      }
      const std::size_t at = i_;
      scratch.clear();
      if (const char* problem = entity(s_, i_, decode ? out : scratch)) return failAt(at, "%s", problem);
      if (!decode) out.append(s_.substr(at, i_ - at));
    }
    return {};
  }

  // Attributes up to '>' or "/>" (or "?>" in the declaration); `type_id` becomes `tag`.
  Status attributes(std::string& tag, bool declaration) {
    std::vector<std::string> seen;
    for (;;) {
      const std::size_t before = i_;
      skipWhitespace();
      if (atEnd()) return failAt(i_, "unexpected end of file inside a tag");
      if (peek() == '>' || startsWith("/>") || (declaration && startsWith("?>"))) return {};
      if (i_ == before) return failAt(i_, "expected a space before an attribute");
      const std::size_t at = i_;
      auto attr = name();
      if (!attr) return std::unexpected(attr.error());
      skipWhitespace();
      if (peek() != '=') return failAt(i_, "expected '=' after attribute %.40s", attr->c_str());
      ++i_;
      skipWhitespace();
      const char quote = peek();
      if (quote != '"' && quote != '\'') return failAt(i_, "expected a quoted attribute value");
      ++i_;
      std::string value;
      FOVEA_TRY(text(value, quote == '"' ? "\"<" : "'<", true));
      if (atEnd() || peek() != quote) return failAt(at, "unclosed attribute value");
      ++i_;
      if (std::find(seen.begin(), seen.end(), *attr) != seen.end()) {
        return failAt(at, "duplicate attribute %.40s", attr->c_str());
      }
      seen.push_back(*attr);
      if (*attr == "type_id") tag = std::move(value);
    }
  }

  // Splits an element's text as written into tokens (whitespace-separated; "..." is one token, quotes removed,
  // \-escapes and entities decoded, so &quot; inside is a quote, not the end) and makes a scalar of one token, a
  // sequence of several, nothing of none.
  Expected<StorageNode> textNode(const std::string& content, std::size_t offset) {
    StorageNode seq;
    seq.kind = Kind::kSeq;
    seq.offset = offset;
    std::size_t k = 0;
    while (k < content.size()) {
      if (whitespace(content[k])) {
        ++k;
        continue;
      }
      FOVEA_TRY(count());
      StorageNode token;
      token.kind = Kind::kScalar;
      token.offset = offset;
      if (content[k] == '"') {
        token.quoted = true;
        ++k;
        for (;;) {
          if (k >= content.size()) return failAt(offset, "unclosed '\"' in an element's text");
          const char c = content[k];
          if (c == '"') break;
          if (c == '&') {
            (void)entity(content, k, token.text);  // checked when the text was read
            continue;
          }
          if (c == '\\' && k + 1 < content.size()) {
            const char e = content[k + 1];
            token.text.push_back(e == 'n' ? '\n' : e == 't' ? '\t' : e == 'r' ? '\r' : e);
            k += 2;
            continue;
          }
          token.text.push_back(c);
          ++k;
        }
        ++k;
        if (k < content.size() && !whitespace(content[k])) {
          return failAt(offset, "expected a space after a quoted string");
        }
      } else {
        while (k < content.size() && !whitespace(content[k])) {
          if (content[k] == '"') return failAt(offset, "'\"' inside a value");
          if (content[k] == '&') {
            (void)entity(content, k, token.text);  // checked when the text was read
            continue;
          }
          token.text.push_back(content[k]);
          ++k;
        }
      }
      seq.items.push_back(std::move(token));
    }
    if (seq.items.empty()) {
      StorageNode none;
      none.offset = offset;
      return none;
    }
    if (seq.items.size() == 1) return std::move(seq.items[0]);
    return seq;
  }

  // An element at '<'; its name goes to `element_name`.
  Expected<StorageNode> element(int depth, std::string& element_name) {
    FOVEA_TRY(deeper(depth));
    const std::size_t at = i_;
    ++i_;  // '<'
    auto tag_name = name();
    if (!tag_name) return std::unexpected(tag_name.error());
    element_name = *tag_name;
    std::string tag;
    FOVEA_TRY(attributes(tag, false));
    StorageNode node;
    node.offset = at;
    node.tag = tag;
    if (startsWith("/>")) {
      i_ += 2;
      return node;
    }
    ++i_;  // '>'
    std::string content;
    const std::size_t text_at = i_;
    bool has_text = false;
    std::vector<std::string> child_names;
    for (;;) {
      const std::size_t before = content.size();
      FOVEA_TRY(text(content, "<", false));
      for (std::size_t k = before; k < content.size(); ++k) has_text = has_text || !whitespace(content[k]);
      if (atEnd()) return failAt(at, "unclosed <%.40s>", element_name.c_str());
      if (startsWith("<!--")) {
        FOVEA_TRY(comment());
        continue;
      }
      if (startsWith("</")) {
        i_ += 2;
        const std::size_t close_at = i_;
        auto close = name();
        if (!close || *close != element_name) {
          return failAt(close_at, "expected </%.40s> to close the element on line %d", element_name.c_str(),
                        lineAt(s_, at));
        }
        skipWhitespace();
        if (peek() != '>') return failAt(i_, "expected '>'");
        ++i_;
        break;
      }
      if (startsWith("<!") || startsWith("<?")) {
        return failAt(i_, "unsupported XML (DOCTYPE, CDATA and processing instructions are not used by OpenCV)");
      }
      FOVEA_TRY(count());
      std::string child_name;
      auto child = element(depth + 1, child_name);
      if (!child) return std::unexpected(child.error());
      node.items.push_back(std::move(*child));
      child_names.push_back(std::move(child_name));
    }
    if (node.items.empty()) {
      auto scalar = textNode(content, text_at);
      if (!scalar) return std::unexpected(scalar.error());
      scalar->offset = at;
      scalar->tag = std::move(node.tag);
      return scalar;
    }
    if (has_text) return failAt(at, "<%.40s> mixes text with elements", element_name.c_str());
    const auto anonymous = static_cast<std::size_t>(std::count(child_names.begin(), child_names.end(), "_"));
    if (anonymous == child_names.size()) {
      node.kind = Kind::kSeq;
      return node;
    }
    if (anonymous != 0) return failAt(at, "<%.40s> mixes <_> items with named elements", element_name.c_str());
    node.kind = Kind::kMap;
    node.keys = std::move(child_names);
    FOVEA_TRY(uniqueKeys(node));
    return node;
  }
};

}  // namespace

Expected<StorageNode> parseYaml(std::string_view text, std::string_view origin) {
  return YamlReader(text, origin).document();
}

Expected<StorageNode> parseXml(std::string_view text, std::string_view origin) {
  return XmlReader(text, origin).document();
}

}  // namespace fovea::hal::ocv
