// Tests for fovea/hal/opencv_storage.hpp: the YAML and XML that cv::FileStorage writes parse into the expected
// tree (checked against files OpenCV itself writes), and malformed text is refused with the file and line named.
#include "fovea/hal/opencv_storage.hpp"

#include <catch2/catch.hpp>
#include <opencv2/core/persistence.hpp>
#include <string>

using fovea::hal::ocv::parseXml;
using fovea::hal::ocv::parseYaml;
using fovea::hal::ocv::StorageNode;
using Kind = StorageNode::Kind;

namespace {

std::string context(const fovea::Error& e) { return std::string(e.message) + " | " + std::string(e.contextView()); }

// The error for `text` (YAML, or XML when `xml`), which must not parse.
std::string failure(const std::string& text, bool xml = false) {
  auto node = xml ? parseXml(text, "f.txt") : parseYaml(text, "f.txt");
  REQUIRE_FALSE(node.has_value());
  CHECK(node.error().code == fovea::Errc::kBadInput);
  return context(node.error());
}

// A document with every kind of node OpenCV writes, through cv::FileStorage (in memory), in `format`.
std::string writtenByOpenCv(int format) {
  cv::FileStorage fs(".txt", cv::FileStorage::WRITE | cv::FileStorage::MEMORY | format);
  fs << "calibration_time" << "Sat Dec 12 23:59:00 2026";
  fs.writeComment("a comment, as the calibration sample writes its flags", false);
  fs << "nframes" << 25 << "square_size" << 0.0254 << "neg" << -3;
  fs << "name" << "with: colon, comma [and] {braces} # hash";
  fs << "quote" << "say \"hi\"";
  fs << "M" << cv::Mat(cv::Matx23d(1.5, 0, -2.25e-7, 3, 4e10, 5));
  fs << "Mf" << cv::Mat(cv::Matx12f(0.1f, 0.2f));
  fs << "points" << cv::Mat(2, 3, CV_32FC2, cv::Scalar(1.5, -2));
  fs << "list" << "[" << 1 << 2.5 << "three" << "]";
  fs << "nested" << "{" << "a" << 1 << "inner" << "{" << "b" << "x" << "}" << "seq" << "[:" << 1 << 2 << "]" << "}";
  fs << "maps" << "[" << "{:" << "x" << 41 << "y" << 227 << "}" << "{" << "x" << 1 << "}" << "]";
  fs << "empty_list" << "[" << "]";
  return fs.releaseAndGetString();
}

void checkTree(const StorageNode& root) {
  REQUIRE(root.kind == Kind::kMap);
  REQUIRE(root.find("calibration_time") != nullptr);
  CHECK(root.find("calibration_time")->text == "Sat Dec 12 23:59:00 2026");
  CHECK(root.find("nframes")->text == "25");
  CHECK_FALSE(root.find("nframes")->quoted);
  CHECK(std::stod(root.find("square_size")->text) == 0.0254);
  CHECK(root.find("neg")->text == "-3");
  CHECK(root.find("name")->text == "with: colon, comma [and] {braces} # hash");
  CHECK(root.find("quote")->text == "say \"hi\"");
  const StorageNode* m = root.find("M");
  REQUIRE(m != nullptr);
  CHECK(m->kind == Kind::kMap);
  CHECK(m->tag == "opencv-matrix");
  CHECK(m->find("rows")->text == "2");
  CHECK(m->find("cols")->text == "3");
  CHECK(m->find("dt")->text == "d");
  const StorageNode* data = m->find("data");
  REQUIRE(data->kind == Kind::kSeq);
  REQUIRE(data->items.size() == 6);
  CHECK(std::stod(data->items[0].text) == 1.5);
  CHECK(std::stod(data->items[2].text) == -2.25e-7);
  CHECK(std::stod(data->items[4].text) == 4e10);
  CHECK(root.find("Mf")->find("dt")->text == "f");
  const StorageNode* points = root.find("points");
  CHECK(points->find("dt")->text == "2f");
  CHECK(points->find("data")->items.size() == 12);
  const StorageNode* list = root.find("list");
  REQUIRE(list->kind == Kind::kSeq);
  REQUIRE(list->items.size() == 3);
  CHECK(list->items[2].text == "three");
  const StorageNode* nested = root.find("nested");
  REQUIRE(nested->kind == Kind::kMap);
  CHECK(nested->find("a")->text == "1");
  CHECK(nested->find("inner")->find("b")->text == "x");
  CHECK(nested->find("seq")->items.size() == 2);
  const StorageNode* maps = root.find("maps");
  REQUIRE(maps->kind == Kind::kSeq);
  REQUIRE(maps->items.size() == 2);
  CHECK(maps->items[0].find("y")->text == "227");
  CHECK(maps->items[1].find("x")->text == "1");
  CHECK(root.find("empty_list")->items.empty());
  CHECK(root.find("absent") == nullptr);
}

}  // namespace

TEST_CASE("FileStorage YAML and XML written by OpenCV parse into the tree OpenCV wrote", "[hal][calibration]") {
  const std::string yaml = writtenByOpenCv(cv::FileStorage::FORMAT_YAML);
  INFO(yaml);
  auto y = parseYaml(yaml, "mem.yaml");
  if (!y) FAIL(context(y.error()));
  checkTree(*y);
  const std::string xml = writtenByOpenCv(cv::FileStorage::FORMAT_XML);
  INFO(xml);
  auto x = parseXml(xml, "mem.xml");
  if (!x) FAIL(context(x.error()));
  checkTree(*x);
}

TEST_CASE("FileStorage YAML variants OpenCV reads: no header, CRLF, comments, quotes, compact sequences",
          "[hal][calibration]") {
  auto doc = parseYaml("# top comment\r\na: 1\r\nb: 'it''s'   # trailing\r\nc:\r\n   - 1\r\n   - [2, 3]\r\n"
                       "   - k: v\r\n     l: w\r\nd: \"\\x41\\t\"\r\n...\r\n",
                       "v.yaml");
  if (!doc) FAIL(context(doc.error()));
  CHECK(doc->find("a")->text == "1");
  CHECK(doc->find("b")->text == "it's");
  CHECK(doc->find("b")->quoted);
  const StorageNode* c = doc->find("c");
  REQUIRE(c->kind == Kind::kSeq);
  REQUIRE(c->items.size() == 3);
  CHECK(c->items[1].items.size() == 2);
  CHECK(c->items[2].find("l")->text == "w");
  CHECK(doc->find("d")->text == "A\t");
  auto empty = parseYaml("%YAML:1.0\n---\n", "e.yaml");
  REQUIRE(empty.has_value());
  CHECK(empty->kind == Kind::kMap);
  CHECK(empty->keys.empty());
}

TEST_CASE("Malformed FileStorage YAML is refused with the file, the line and the problem", "[hal][calibration]") {
  CHECK_THAT(failure("a: 1\nb: [1, 2\n"), Catch::Matchers::Contains("f.txt:2: unclosed '['"));
  CHECK_THAT(failure("a: 1\n  b: 2\n"), Catch::Matchers::Contains("f.txt:2: unexpected indentation"));
  CHECK_THAT(failure("a: 1\n\tb: 2\n"), Catch::Matchers::Contains("f.txt:2: tab in indentation"));
  CHECK_THAT(failure("a: 1\na: 2\n"), Catch::Matchers::Contains("f.txt:2: duplicate key 'a'"));
  CHECK_THAT(failure("a: &x 1\n"), Catch::Matchers::Contains("unsupported YAML"));
  CHECK_THAT(failure("a: *x\n"), Catch::Matchers::Contains("unsupported YAML"));
  CHECK_THAT(failure("a: |\n  text\n"), Catch::Matchers::Contains("unsupported YAML"));
  CHECK_THAT(failure("a: b: c\n"), Catch::Matchers::Contains("f.txt:1: unexpected ': '"));
  CHECK_THAT(failure("a: \"open\nb: 1\n"), Catch::Matchers::Contains("f.txt:1: unclosed '\"'"));
  CHECK_THAT(failure("a: \"bad \\q\"\n"), Catch::Matchers::Contains("unknown escape"));
  CHECK_THAT(failure("a: [1,, 2]\n"), Catch::Matchers::Contains("expected a value"));
  CHECK_THAT(failure("a: [1 [2]]\n"), Catch::Matchers::Contains("expected ',' or ']'"));
  CHECK_THAT(failure("a: [1] x\n"), Catch::Matchers::Contains("unexpected 'x' after the value"));
  CHECK_THAT(failure("a: {x 1}\n"), Catch::Matchers::Contains("expected 'key:'"));
  CHECK_THAT(failure("- 1\n"), Catch::Matchers::Contains("f.txt:1: a '- ' sequence item where a key was expected"));
  CHECK_THAT(failure("  a: 1\n"), Catch::Matchers::Contains("first column"));
  CHECK_THAT(failure("a: 1\n---\nb: 2\n"), Catch::Matchers::Contains("f.txt:2: more than one document"));
  CHECK_THAT(failure("%YAML:1.: 3\na: 1\n"), Catch::Matchers::Contains("f.txt:1: malformed %YAML directive"));
  CHECK_THAT(failure("%TAG ! x\na: 1\n"), Catch::Matchers::Contains("unknown directive"));
  CHECK_THAT(failure("a: !!\n"), Catch::Matchers::Contains("malformed tag"));
  // Nesting and size are bounded: a deep list is refused, not recursed into until the stack ends.
  CHECK_THAT(failure("a: " + std::string(10000, '[') + "\n"), Catch::Matchers::Contains("nested more than"));
  std::string many = "a: [";
  for (int i = 0; i < 70000; ++i) many += "1,";
  many += "1]\n";
  CHECK_THAT(failure(many), Catch::Matchers::Contains("more than 65536 values"));
}

TEST_CASE("Malformed FileStorage XML is refused with the file, the line and the problem", "[hal][calibration]") {
  const std::string head = "<?xml version=\"1.0\"?>\n<opencv_storage>\n";
  CHECK_THAT(failure("<opencv_storage></opencv_storage>", true), Catch::Matchers::Contains("<?xml"));
  CHECK_THAT(failure("<?xml ioYrsioYAMLn=", true), Catch::Matchers::Contains("f.txt:1:"));
  CHECK_THAT(failure("<?xml version=\"1.0\"><opencv_storage/>", true), Catch::Matchers::Contains("?>"));
  CHECK_THAT(failure(head + "<a>1</b>\n</opencv_storage>\n", true),
             Catch::Matchers::Contains("f.txt:3: expected </a> to close the element on line 3"));
  CHECK_THAT(failure(head + "<a>1</a>\n<a>2</a>\n</opencv_storage>\n", true),
             Catch::Matchers::Contains("f.txt:4: duplicate key 'a'"));
  CHECK_THAT(failure(head + "<a>1<b>2</b></a>\n</opencv_storage>\n", true), Catch::Matchers::Contains("mixes text"));
  CHECK_THAT(failure(head + "<a><_>1</_><b>2</b></a>\n</opencv_storage>\n", true),
             Catch::Matchers::Contains("mixes <_> items"));
  CHECK_THAT(failure(head + "<a>&nbsp;</a>\n</opencv_storage>\n", true), Catch::Matchers::Contains("unknown entity"));
  CHECK_THAT(failure(head + "<a><![CDATA[x]]></a>\n</opencv_storage>\n", true), Catch::Matchers::Contains("CDATA"));
  CHECK_THAT(failure("<?xml version=\"1.0\"?>\n<!DOCTYPE x>\n<opencv_storage/>\n", true),
             Catch::Matchers::Contains("DOCTYPE"));
  CHECK_THAT(failure(head + "<a>1</a>\n", true), Catch::Matchers::Contains("f.txt:2: unclosed <opencv_storage>"));
  CHECK_THAT(failure(head + "</opencv_storage>\n<b/>\n", true), Catch::Matchers::Contains("after </opencv_storage>"));
  CHECK_THAT(failure("<?xml version=\"1.0\"?>\n<other/>\n", true), Catch::Matchers::Contains("<opencv_storage>"));
  CHECK_THAT(failure(head + "<a type_id=\"x\" type_id=\"y\">1</a></opencv_storage>", true),
             Catch::Matchers::Contains("duplicate attribute"));
  CHECK_THAT(failure(head + "<a>\"open</a></opencv_storage>", true), Catch::Matchers::Contains("unclosed '\"'"));
  CHECK_THAT(failure(head + "<!-- never closed", true), Catch::Matchers::Contains("unclosed <!--"));
  std::string deep = head;
  for (int i = 0; i < 10000; ++i) deep += "<a>";
  CHECK_THAT(failure(deep, true), Catch::Matchers::Contains("nested more than"));
  auto ok = parseXml(head + "<!-- c --><a>&lt;&#65;&#x42;&gt;</a><b/><c type_id=\"t\">\"x y\" z</c></opencv_storage>",
                     "f.xml");
  if (!ok) FAIL(context(ok.error()));
  CHECK(ok->find("a")->text == "<AB>");
  CHECK(ok->find("b")->kind == Kind::kNone);
  CHECK(ok->find("c")->tag == "t");
  REQUIRE(ok->find("c")->items.size() == 2);
  CHECK(ok->find("c")->items[0].text == "x y");
  CHECK(ok->find("c")->items[0].quoted);
}
