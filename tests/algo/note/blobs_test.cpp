// Tests of run-based connected components and the binary mask filters.
#include <catch2/catch.hpp>
#include <vector>

#include "fovea/algo/note/blobs.hpp"
#include "fovea/algo/note/mask.hpp"

using namespace fovea;

TEST_CASE("Blob labeller finds 8-connected components with their areas and boxes", "[algo][note]") {
  std::vector<std::uint8_t> px(20 * 10, 0);
  auto set = [&](int x, int y) { px[y * 20 + x] = 0xFF; };
  // A 3x3 square, a diagonal chain (8-connected only), a U shape whose arms join at the bottom row.
  for (int y = 1; y < 4; ++y)
    for (int x = 1; x < 4; ++x) set(x, y);
  for (int i = 0; i < 5; ++i) set(6 + i, 1 + i);
  for (int y = 2; y < 9; ++y) { set(13, y); set(17, y); }
  for (int x = 13; x <= 17; ++x) set(x, 9);
  note::BlobLabeler labeler(20, 10, 8);
  const auto stats = labeler.label(GrayView(px.data(), 20, 10), 1);
  CHECK(stats.components == 3);
  REQUIRE(labeler.blobs().size() == 3);
  CHECK(labeler.blobs()[0].area_px == 9);
  CHECK(labeler.blobs()[0].centroidX() == Approx(2.0));
  CHECK(labeler.blobs()[1].area_px == 5);
  CHECK(labeler.blobs()[2].area_px == 7 * 2 + 5);
  CHECK(labeler.blobs()[2].x_min == 13);
  CHECK(labeler.blobs()[2].y_max == 9);
  CHECK(labeler.blobs()[2].touches_border);
  CHECK_FALSE(labeler.blobs()[0].touches_border);
  const auto big_only = labeler.label(GrayView(px.data(), 20, 10), 8);
  CHECK(big_only.too_small == 1);
  CHECK(labeler.blobs().size() == 2);
}

TEST_CASE("Blob labeller's worst case checkerboard fits its run buffer", "[algo][note]") {
  std::vector<std::uint8_t> px(31 * 7, 0);
  for (int y = 0; y < 7; ++y)
    for (int x = y % 2; x < 31; x += 2) px[y * 31 + x] = 1;
  note::BlobLabeler labeler(31, 7, 4);
  const auto stats = labeler.label(GrayView(px.data(), 31, 7), 1);
  CHECK(stats.dropped_runs == 0);
  CHECK(stats.components == 1);  // a checkerboard is one 8-connected component
}

TEST_CASE("Majority filter is the binary median", "[algo][note]") {
  // Brute-force reference: count the in-image window pixels directly.
  std::vector<std::uint8_t> in(23 * 17), out(23 * 17);
  unsigned s = 7;
  for (auto& v : in) { s = s * 1103515245u + 12345u; v = (s >> 16) % 3 == 0 ? 0xFF : 0; }
  std::vector<std::uint16_t> cols(23);
  for (int radius : {1, 3}) {
    note::majorityFilter(GrayView(in.data(), 23, 17), radius, cols, MutableGrayView(out.data(), 23, 17));
    int wrong = 0;
    for (int y = 0; y < 17; ++y)
      for (int x = 0; x < 23; ++x) {
        int n = 0, set = 0;
        for (int v = y - radius; v <= y + radius; ++v)
          for (int u = x - radius; u <= x + radius; ++u)
            if (u >= 0 && v >= 0 && u < 23 && v < 17) { ++n; set += in[v * 23 + u] != 0; }
        if ((2 * set > n) != (out[y * 23 + x] != 0)) ++wrong;
      }
    CHECK(wrong == 0);
  }
}

TEST_CASE("Exclusion polygons cover exactly their pixels", "[algo][note]") {
  const auto rect = note::rectangleRegion(2, 3, 4, 2);
  CHECK(validate(rect).has_value());
  std::vector<std::uint8_t> keep(10 * 8);
  note::rasterizeKeep(std::span(&rect, 1), 1, MutableGrayView(keep.data(), 10, 8));
  int excluded = 0;
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 10; ++x)
      if (keep[y * 10 + x] == 0) {
        ++excluded;
        CHECK((x >= 2 && x < 6 && y >= 3 && y < 5));
      }
  CHECK(excluded == 8);
  note::ExclusionRegion tri;
  tri.xy = {0, 0, 9, 0, 0, 7};
  tri.vertex_count = 3;
  CHECK(note::insidePolygon(tri, 1, 1));
  CHECK_FALSE(note::insidePolygon(tri, 8, 6));
  note::ExclusionRegion bad;
  bad.vertex_count = 2;
  CHECK_FALSE(validate(bad).has_value());
}

TEST_CASE("blobAt names the blob holding a pixel", "[algo][note]") {
  std::vector<std::uint8_t> m(20 * 10, 0);
  for (int x = 2; x < 6; ++x) m[3 * 20 + x] = 0xFF;   // blob of 4 px, row 3
  for (int y = 5; y < 9; ++y) m[y * 20 + 12] = 0xFF;  // blob of 4 px, column 12
  m[0] = 0xFF;                                         // a speck below the minimum
  note::BlobLabeler labeler(20, 10, 8);
  const auto stats = labeler.label(GrayView(m.data(), 20, 10), 2);
  REQUIRE(stats.too_small == 1);
  REQUIRE(labeler.blobs().size() == 2);
  const std::int32_t a = labeler.blobAt(3, 3), b = labeler.blobAt(12, 7);
  REQUIRE(a >= 0);
  REQUIRE(b >= 0);
  CHECK(a != b);
  CHECK(labeler.blobs()[static_cast<std::size_t>(a)].area_px == 4);
  CHECK(labeler.blobAt(0, 0) == -1);  // too small: not in the table
  CHECK(labeler.blobAt(7, 3) == -1);  // clear
  CHECK(labeler.blobAt(3, -1) == -1);
  CHECK(labeler.blobAt(3, 10) == -1);
}

TEST_CASE("The clear-only majority filter removes specks but bridges no gap", "[algo][note]") {
  // Two 10x10 squares 2 px apart and a lone pixel: the majority filter (radius 3) fills the gap and drops the
  // speck; clear_only drops the speck and keeps the gap.
  const int w = 40, h = 20;
  std::vector<std::uint8_t> in(w * h, 0), out(w * h, 0);
  for (int y = 5; y < 15; ++y) {
    for (int x = 5; x < 15; ++x) in[y * w + x] = 0xFF;
    for (int x = 17; x < 27; ++x) in[y * w + x] = 0xFF;
  }
  in[2 * w + 35] = 0xFF;
  std::vector<std::uint16_t> counts(w);
  note::majorityFilter(GrayView(in.data(), w, h), 3, counts, MutableGrayView(out.data(), w, h));
  CHECK(out[10 * w + 15] != 0);  // the gap, filled
  CHECK(out[2 * w + 35] == 0);
  note::majorityFilter(GrayView(in.data(), w, h), 3, counts, MutableGrayView(out.data(), w, h), true);
  CHECK(out[10 * w + 15] == 0);
  CHECK(out[10 * w + 16] == 0);
  CHECK(out[2 * w + 35] == 0);
  CHECK(out[10 * w + 10] != 0);  // inside a square, kept
  for (int i = 0; i < w * h; ++i) {
    if (out[i] != 0) CHECK(in[i] != 0);  // never sets a clear pixel
  }
}
