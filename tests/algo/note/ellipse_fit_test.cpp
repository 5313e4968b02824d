// Tests of the direct ellipse fit (Halir-Flusser) against exact ellipses, cv::fitEllipse, partial arcs and degenerate input.
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "fovea/algo/note/ellipse_fit.hpp"

using fovea::note::Ellipse;
using fovea::note::fitEllipseDirect;
using fovea::note::Point2d;

namespace {
std::vector<Point2d> sample(const Ellipse& e, double t0, double t1, int n, double noise, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, noise);
  std::vector<Point2d> pts;
  const double c = std::cos(e.angle_rad), s = std::sin(e.angle_rad);
  for (int i = 0; i < n; ++i) {
    const double t = t0 + (t1 - t0) * i / n;
    const double u = e.a * std::cos(t), v = e.b * std::sin(t);
    pts.emplace_back(e.cx + c * u - s * v + g(rng), e.cy + s * u + c * v + g(rng));
  }
  return pts;
}
double angleDiff(double a, double b) {
  double d = std::fmod(std::abs(a - b), std::numbers::pi);
  return std::min(d, std::numbers::pi - d);
}
}  // namespace

TEST_CASE("Direct ellipse fit recovers exact ellipses", "[algo][note]") {
  for (const Ellipse truth : {Ellipse{640, 360, 80, 30, 0.2}, Ellipse{10, 20, 5, 4, -1.0}, Ellipse{300, 100, 200, 20, 1.4}}) {
    const auto pts = sample(truth, 0, 2 * std::numbers::pi, 60, 0.0, 1);
    const auto e = fitEllipseDirect(pts);
    REQUIRE(e.has_value());
    CHECK(e->cx == Approx(truth.cx).margin(1e-6));
    CHECK(e->cy == Approx(truth.cy).margin(1e-6));
    CHECK(e->a == Approx(truth.a).epsilon(1e-6));
    CHECK(e->b == Approx(truth.b).epsilon(1e-6));
    CHECK(angleDiff(e->angle_rad, truth.angle_rad) < 1e-6);
  }
}

TEST_CASE("Direct ellipse fit matches cv::fitEllipseDirect on noisy points", "[algo][note]") {
  // OpenCV's own implementation of the same method is the independent reference; tolerance 1e-3 of the size.
  const Ellipse truth{200, 150, 60, 25, 0.5};
  const auto pts = sample(truth, 0, 2 * std::numbers::pi, 80, 0.7, 7);
  std::vector<cv::Point2f> cv_pts;
  for (const auto& p : pts) cv_pts.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
  const cv::RotatedRect ref = cv::fitEllipseDirect(cv_pts);
  const auto e = fitEllipseDirect(pts);
  REQUIRE(e.has_value());
  CHECK(e->cx == Approx(ref.center.x).margin(0.06));
  CHECK(e->cy == Approx(ref.center.y).margin(0.06));
  CHECK(2 * e->a == Approx(std::max(ref.size.width, ref.size.height)).epsilon(2e-3));
  CHECK(2 * e->b == Approx(std::min(ref.size.width, ref.size.height)).epsilon(2e-3));
}

TEST_CASE("Direct ellipse fit works on a partial arc as a hidden ring leaves it", "[algo][note]") {
  // 200 degrees of arc (a tag in front of the rest), 0.3 px noise: the fit still finds the ring.
  const Ellipse truth{100, 80, 40, 18, 0.05};
  const auto pts = sample(truth, -0.3, -0.3 + 200.0 * std::numbers::pi / 180.0, 50, 0.3, 3);
  const auto e = fitEllipseDirect(pts);
  REQUIRE(e.has_value());
  CHECK(e->cx == Approx(truth.cx).margin(1.5));
  CHECK(e->cy == Approx(truth.cy).margin(1.5));
  CHECK(e->a == Approx(truth.a).epsilon(0.05));
  CHECK(e->b == Approx(truth.b).epsilon(0.08));
}

TEST_CASE("Direct ellipse fit refuses degenerate input", "[algo][note]") {
  std::vector<Point2d> few{{0, 0}, {1, 1}, {2, 0}};
  CHECK_FALSE(fitEllipseDirect(few).has_value());
  std::vector<Point2d> line;
  for (int i = 0; i < 20; ++i) line.emplace_back(i, 2 * i + 1);
  const auto e = fitEllipseDirect(line);
  CHECK_FALSE(e.has_value());
  std::vector<Point2d> same(10, Point2d(3, 3));
  CHECK_FALSE(fitEllipseDirect(same).has_value());
}

TEST_CASE("Moments ellipse of a filled ellipse has its semi-axes", "[algo][note]") {
  // Rasterise an ellipse a = 30, b = 12, rotated 0.4 rad; the moments give a, b within a pixel.
  const Ellipse truth{50, 40, 30, 12, 0.4};
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0;
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; ++x)
      if (fovea::note::ellipseImplicit(truth, x, y) < 0) {
        n += 1; sx += x; sy += y; sxx += double(x) * x; sxy += double(x) * y; syy += double(y) * y;
      }
  const auto e = fovea::note::ellipseFromMoments(n, sx, sy, sxx, sxy, syy);
  REQUIRE(e.has_value());
  CHECK(e->a == Approx(30).margin(0.6));
  CHECK(e->b == Approx(12).margin(0.6));
  CHECK(angleDiff(e->angle_rad, 0.4) < 0.02);
}
