// The five-point solver (see five_point.hpp for the formulation).
#include "fovea/algo/sfm/five_point.hpp"

#include <Eigen/LU>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <tuple>
#include <utility>

namespace fovea::sfm {

namespace {

// Polynomials in x, y, z as coefficient arrays over fixed monomial lists. The cubic list is Nister's order: the
// ten monomials the elimination removes (x^3 y^3 x^2y xy^2 x^2z x^2 y^2z y^2 xyz xy), then the ten it leaves,
// x z^2, x z, x, y z^2, y z, y, z^3, z^2, z, 1: polynomials in x and y whose coefficients are polynomials in z.
struct Exponents {
  int x, y, z;
};
constexpr std::array<Exponents, 4> kLinear = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, 0, 0}}};
constexpr std::array<Exponents, 10> kQuadratic = {
    {{2, 0, 0}, {0, 2, 0}, {0, 0, 2}, {1, 1, 0}, {1, 0, 1}, {0, 1, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, 0, 0}}};
constexpr std::array<Exponents, 20> kCubic = {
    {{3, 0, 0}, {0, 3, 0}, {2, 1, 0}, {1, 2, 0}, {2, 0, 1}, {2, 0, 0}, {0, 2, 1}, {0, 2, 0}, {1, 1, 1}, {1, 1, 0},
     {1, 0, 2}, {1, 0, 1}, {1, 0, 0}, {0, 1, 2}, {0, 1, 1}, {0, 1, 0}, {0, 0, 3}, {0, 0, 2}, {0, 0, 1}, {0, 0, 0}}};

using Linear = std::array<double, kLinear.size()>;
using Quadratic = std::array<double, kQuadratic.size()>;
using Cubic = std::array<double, kCubic.size()>;

// table[i][j]: where monomial a[i] times monomial b[j] sits in the list c (every product is in it).
template <std::size_t NA, std::size_t NB, std::size_t NC>
constexpr auto productTable(const std::array<Exponents, NA>& a, const std::array<Exponents, NB>& b,
                            const std::array<Exponents, NC>& c) {
  std::array<std::array<std::uint8_t, NB>, NA> table{};
  for (std::size_t i = 0; i < NA; ++i) {
    for (std::size_t j = 0; j < NB; ++j) {
      for (std::size_t k = 0; k < NC; ++k) {
        if (c[k].x == a[i].x + b[j].x && c[k].y == a[i].y + b[j].y && c[k].z == a[i].z + b[j].z) {
          table[i][j] = static_cast<std::uint8_t>(k);
        }
      }
    }
  }
  return table;
}
constexpr auto kLinearTimesLinear = productTable(kLinear, kLinear, kQuadratic);
constexpr auto kQuadraticTimesLinear = productTable(kQuadratic, kLinear, kCubic);

Quadratic mul(const Linear& a, const Linear& b) {
  Quadratic r{};
  for (std::size_t i = 0; i < a.size(); ++i) {
    for (std::size_t j = 0; j < b.size(); ++j) r[kLinearTimesLinear[i][j]] += a[i] * b[j];
  }
  return r;
}

Cubic mul(const Quadratic& a, const Linear& b) {
  Cubic r{};
  for (std::size_t i = 0; i < a.size(); ++i) {
    for (std::size_t j = 0; j < b.size(); ++j) r[kQuadraticTimesLinear[i][j]] += a[i] * b[j];
  }
  return r;
}

// p + s q, coefficient by coefficient.
template <std::size_t N>
std::array<double, N> axpy(const std::array<double, N>& p, const std::array<double, N>& q, double s = 1) {
  std::array<double, N> r;
  for (std::size_t i = 0; i < N; ++i) r[i] = p[i] + s * q[i];
  return r;
}

// Polynomials in z alone, coefficients by ascending power; degree 10 at most.
constexpr int kMaxDegree = 10;
struct Univariate {
  std::array<double, kMaxDegree + 1> c{};
  int degree = 0;

  [[nodiscard]] double at(double z) const {
    double v = c[static_cast<std::size_t>(degree)];
    for (int i = degree - 1; i >= 0; --i) v = v * z + c[static_cast<std::size_t>(i)];
    return v;
  }

  /// The value and the derivative at z, by one Horner loop.
  [[nodiscard]] std::pair<double, double> withDerivative(double z) const {
    double v = c[static_cast<std::size_t>(degree)], dv = 0;
    for (int i = degree - 1; i >= 0; --i) {
      dv = dv * z + v;
      v = v * z + c[static_cast<std::size_t>(i)];
    }
    return {v, dv};
  }
};

Univariate times(const Univariate& a, const Univariate& b) {
  Univariate r;
  r.degree = a.degree + b.degree;
  for (int i = 0; i <= a.degree; ++i) {
    for (int j = 0; j <= b.degree; ++j)
      r.c[static_cast<std::size_t>(i + j)] += a.c[static_cast<std::size_t>(i)] * b.c[static_cast<std::size_t>(j)];
  }
  return r;
}

// a + s b.
Univariate combine(const Univariate& a, const Univariate& b, double s) {
  Univariate r;
  r.degree = std::max(a.degree, b.degree);
  for (int i = 0; i <= r.degree; ++i) {
    const auto k = static_cast<std::size_t>(i);
    r.c[k] = (i <= a.degree ? a.c[k] : 0) + s * (i <= b.degree ? b.c[k] : 0);
  }
  return r;
}
Univariate plus(const Univariate& a, const Univariate& b) {
  return combine(a, b, 1);
}
Univariate minus(const Univariate& a, const Univariate& b) {
  return combine(a, b, -1);
}

// Sign changes along a Sturm sequence evaluated at z: the number of distinct real roots above z, up to a
// constant (Sturm's theorem), so count(a) - count(b) is how many lie in (a, b].
struct SturmSequence {
  std::array<Univariate, kMaxDegree + 1> p;
  int length = 0;

  [[nodiscard]] int signChanges(double z) const {
    int changes = 0;
    double last = 0;
    for (int i = 0; i < length; ++i) {
      const double x = p[static_cast<std::size_t>(i)].at(z);
      if (x == 0) continue;
      if (last != 0 && (x < 0) != (last < 0)) ++changes;
      last = x;
    }
    return changes;
  }
};

// p_0 = f, p_1 = f', p_{k+1} = -(p_{k-1} mod p_k), ending at a constant or at a remainder that vanishes against
// the sequence's scale (a repeated root).
SturmSequence sturmSequence(const Univariate& f) {
  SturmSequence s;
  s.p[0] = f;
  Univariate& d = s.p[1];
  d.degree = f.degree - 1;
  for (int i = 1; i <= f.degree; ++i) d.c[static_cast<std::size_t>(i - 1)] = i * f.c[static_cast<std::size_t>(i)];
  s.length = 2;
  while (s.p[static_cast<std::size_t>(s.length - 1)].degree > 0) {
    Univariate r = s.p[static_cast<std::size_t>(s.length - 2)];
    const Univariate& q = s.p[static_cast<std::size_t>(s.length - 1)];
    double scale = 0;
    for (int i = 0; i <= r.degree; ++i) scale = std::max(scale, std::abs(r.c[static_cast<std::size_t>(i)]));
    const double lead = q.c[static_cast<std::size_t>(q.degree)];
    for (int top = r.degree; top >= q.degree; --top) {
      const double k = r.c[static_cast<std::size_t>(top)] / lead;
      for (int i = 0; i <= q.degree; ++i)
        r.c[static_cast<std::size_t>(top - q.degree + i)] -= k * q.c[static_cast<std::size_t>(i)];
    }
    r.degree = q.degree - 1;
    while (r.degree > 0 && std::abs(r.c[static_cast<std::size_t>(r.degree)]) <= 1e-14 * scale) --r.degree;
    if (std::abs(r.c[static_cast<std::size_t>(r.degree)]) <= 1e-14 * scale) break;
    for (int i = 0; i <= r.degree; ++i) r.c[static_cast<std::size_t>(i)] = -r.c[static_cast<std::size_t>(i)];
    s.p[static_cast<std::size_t>(s.length++)] = r;
  }
  return s;
}

// The root of f in (a, b], where f changes sign, to about 1e-10 relative (the solver's Newton steps on the three
// equations finish it): Newton steps, and a bisection instead whenever a step would leave the bracket or
// shrinks slower than a bisection would (Newton creeps from far away: a tenth of the way a step on a degree-10
// polynomial).
double polishRoot(const Univariate& f, double a, double b) {
  const bool negative_at_a = f.at(a) < 0;
  double step_before = b - a, step = step_before;
  double z = 0.5 * (a + b);
  auto [fz, dz] = f.withDerivative(z);
  for (int it = 0; it < 100; ++it) {
    const bool leaves = ((z - b) * dz - fz) * ((z - a) * dz - fz) > 0;
    if (leaves || std::abs(2 * fz) > std::abs(step_before * dz)) {
      step_before = step;
      step = 0.5 * (b - a);
      z = a + step;
    } else {
      step_before = step;
      step = fz / dz;
      z -= step;
    }
    if (std::abs(step) <= 1e-10 * std::max(1.0, std::abs(z))) return z;
    std::tie(fz, dz) = f.withDerivative(z);
    if (fz == 0) return z;
    if ((fz < 0) == negative_at_a) {
      a = z;
    } else {
      b = z;
    }
  }
  return z;
}

// The real roots of f (degree >= 1), isolated by Sturm's theorem and bisection inside Cauchy's bound, then
// polished; at most kMaxDegree. Returns how many.
int realRoots(Univariate f, std::array<double, kMaxDegree>& roots) {
  double scale = 0;
  for (int i = 0; i <= f.degree; ++i) scale = std::max(scale, std::abs(f.c[static_cast<std::size_t>(i)]));
  while (f.degree > 0 && std::abs(f.c[static_cast<std::size_t>(f.degree)]) <= 1e-14 * scale) --f.degree;
  if (f.degree < 1) return 0;
  const double lead = f.c[static_cast<std::size_t>(f.degree)];
  for (int i = 0; i <= f.degree; ++i) f.c[static_cast<std::size_t>(i)] /= lead;
  double bound = 0;
  for (int i = 0; i < f.degree; ++i) bound = std::max(bound, std::abs(f.c[static_cast<std::size_t>(i)]));
  bound += 1;
  const SturmSequence s = sturmSequence(f);
  struct Interval {
    double a, b;
    int ca, cb;  // sign changes at a and at b
    int depth;
  };
  std::array<Interval, 64> stack;
  int top = 0, count = 0;
  stack[static_cast<std::size_t>(top++)] = {-bound, bound, s.signChanges(-bound), s.signChanges(bound), 0};
  while (top > 0 && count < kMaxDegree) {
    const Interval v = stack[static_cast<std::size_t>(--top)];
    const int inside = v.ca - v.cb;
    if (inside <= 0) continue;
    if (inside == 1 && (f.at(v.a) < 0) != (f.at(v.b) < 0)) {
      roots[static_cast<std::size_t>(count++)] = polishRoot(f, v.a, v.b);
      continue;
    }
    // Still unresolved after 50 halvings (the counts say roots, f keeps its sign): a double root, or, in double,
    // a complex pair close to the axis that the counts take for two real roots. Neither is kept.
    if (v.depth >= 50 || top + 2 > static_cast<int>(stack.size())) continue;
    const double mid = 0.5 * (v.a + v.b);
    const int cm = s.signChanges(mid);
    stack[static_cast<std::size_t>(top++)] = {v.a, mid, v.ca, cm, v.depth + 1};
    stack[static_cast<std::size_t>(top++)] = {mid, v.b, cm, v.cb, v.depth + 1};
  }
  return count;
}

}  // namespace

int solveFivePoint(const FivePointSample& s, std::array<Eigen::Matrix3d, 10>& out) {
  // x2^T E x1 = sum_rc x2_r E_rc x1_c: one row per pair over E's entries in row-major order.
  Eigen::Matrix<double, 9, 5> At;
  for (int i = 0; i < 5; ++i) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) At(3 * r + c, i) = s.x2[static_cast<std::size_t>(i)](r) * s.x1[static_cast<std::size_t>(i)](c);
    }
  }
  // The null space of the 5x9 system: the last four columns of Q in the QR of its transpose. E = x X + y Y +
  // z Z + W over those columns.
  const Eigen::HouseholderQR<Eigen::Matrix<double, 9, 5>> qr(At);
  const Eigen::Matrix<double, 9, 9> Q = qr.householderQ();
  std::array<std::array<Linear, 3>, 3> E{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      const int k = 3 * r + c;
      E[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)] = {Q(k, 5), Q(k, 6), Q(k, 7), Q(k, 8)};
    }
  }
  // The ten cubic constraints: det(E) = 0 and 2 E E^T E - tr(E E^T) E = 0.
  Eigen::Matrix<double, 10, 20> M;
  const auto& e = E;
  const Cubic det = axpy(axpy(mul(axpy(mul(e[1][1], e[2][2]), mul(e[1][2], e[2][1]), -1), e[0][0]),
                              mul(axpy(mul(e[1][0], e[2][2]), mul(e[1][2], e[2][0]), -1), e[0][1]), -1),
                         mul(axpy(mul(e[1][0], e[2][1]), mul(e[1][1], e[2][0]), -1), e[0][2]));
  for (int k = 0; k < 20; ++k) M(0, k) = det[static_cast<std::size_t>(k)];
  std::array<std::array<Quadratic, 3>, 3> EEt{};
  for (std::size_t i = 0; i < 3; ++i) {
    for (std::size_t j = i; j < 3; ++j) {
      EEt[i][j] = axpy(axpy(mul(e[i][0], e[j][0]), mul(e[i][1], e[j][1])), mul(e[i][2], e[j][2]));
      EEt[j][i] = EEt[i][j];
    }
  }
  const Quadratic trace = axpy(axpy(EEt[0][0], EEt[1][1]), EEt[2][2]);
  for (std::size_t i = 0; i < 3; ++i) {
    for (std::size_t j = 0; j < 3; ++j) {
      Cubic c = mul(trace, e[i][j]);
      for (std::size_t k = 0; k < 3; ++k) c = axpy(c, mul(EEt[i][k], e[k][j]), -2);
      for (int m = 0; m < 20; ++m) M(static_cast<int>(1 + 3 * i + j), m) = c[static_cast<std::size_t>(m)];
    }
  }
  // Gauss-Jordan over the first ten monomials: row r reads monomial_r + G.row(r) . (x z^2, x z, x, y z^2, y z,
  // y, z^3, z^2, z, 1) = 0.
  const Eigen::PartialPivLU<Eigen::Matrix<double, 10, 10>> lu(M.leftCols<10>());
  if (!(std::abs(lu.determinant()) > 1e-300)) return 0;
  const Eigen::Matrix<double, 10, 10> G = lu.solve(M.rightCols<10>());
  if (!G.allFinite()) return 0;
  // Rows (x^2 z, x^2), (y^2 z, y^2) and (xyz, xy) each pair a monomial with z times another: the first row
  // minus z times the second has no eliminated monomial left, x p_x(z) + y p_y(z) + p_1(z) = 0 with p_x and p_y
  // cubic and p_1 quartic. The three such equations hold at a solution for (x, y, 1): det B(z) = 0, degree 10.
  std::array<std::array<Univariate, 3>, 3> B;
  for (int row = 0; row < 3; ++row) {
    const auto a = G.row(4 + 2 * row), b = G.row(5 + 2 * row);
    Univariate& px = B[static_cast<std::size_t>(row)][0];
    Univariate& py = B[static_cast<std::size_t>(row)][1];
    Univariate& p1 = B[static_cast<std::size_t>(row)][2];
    px.degree = py.degree = 3;
    p1.degree = 4;
    px.c = {a(2), a(1) - b(2), a(0) - b(1), -b(0)};
    py.c = {a(5), a(4) - b(5), a(3) - b(4), -b(3)};
    p1.c = {a(9), a(8) - b(9), a(7) - b(8), a(6) - b(7), -b(6)};
  }
  const Univariate cofactor0 = minus(times(B[1][1], B[2][2]), times(B[1][2], B[2][1]));
  const Univariate cofactor1 = minus(times(B[1][2], B[2][0]), times(B[1][0], B[2][2]));
  const Univariate cofactor2 = minus(times(B[1][0], B[2][1]), times(B[1][1], B[2][0]));
  const Univariate d = plus(plus(times(B[0][0], cofactor0), times(B[0][1], cofactor1)), times(B[0][2], cofactor2));
  std::array<double, kMaxDegree> zs;
  const int n_roots = realRoots(d, zs);
  // B(z) and its derivative, entry by entry.
  const auto evaluate = [&B](double z, Eigen::Matrix3d& Bz, Eigen::Matrix3d& dBz) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        std::tie(Bz(r, c), dBz(r, c)) = B[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)].withDerivative(z);
      }
    }
  };
  int count = 0;
  for (int k = 0; k < n_roots; ++k) {
    double z = zs[static_cast<std::size_t>(k)];
    // (x, y, 1) spans the null space of B(z): the largest cross product of two of its rows.
    Eigen::Matrix3d Bz, dBz;
    evaluate(z, Bz, dBz);
    Eigen::Vector3d v = Bz.row(0).cross(Bz.row(1));
    for (const Eigen::Vector3d& w :
         {Eigen::Vector3d(Bz.row(0).cross(Bz.row(2))), Eigen::Vector3d(Bz.row(1).cross(Bz.row(2)))}) {
      if (w.squaredNorm() > v.squaredNorm()) v = w;
    }
    if (!(std::abs(v(2)) > 1e-12 * v.norm())) continue;  // a solution at infinity
    double x = v(0) / v(2), y = v(1) / v(2);
    // Newton on B(z) (x, y, 1) = 0 in (x, y, z) together: the determinant's root is ill-conditioned where roots
    // cluster, the three equations much less so.
    for (int it = 0; it < 8; ++it) {
      evaluate(z, Bz, dBz);
      const Eigen::Vector3d f = Bz * Eigen::Vector3d(x, y, 1);
      Eigen::Matrix3d J;
      J.col(0) = Bz.col(0);
      J.col(1) = Bz.col(1);
      J.col(2) = dBz * Eigen::Vector3d(x, y, 1);
      const Eigen::Vector3d step = J.partialPivLu().solve(f);
      if (!step.allFinite()) break;
      x -= step(0);
      y -= step(1);
      z -= step(2);
      if (step.cwiseAbs().maxCoeff() <= 1e-10 * std::max({1.0, std::abs(x), std::abs(y), std::abs(z)})) break;
    }
    Eigen::Matrix3d sol;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c)
        sol(r, c) = x * Q(3 * r + c, 5) + y * Q(3 * r + c, 6) + z * Q(3 * r + c, 7) + Q(3 * r + c, 8);
    }
    const double norm = sol.norm();
    if (!(norm > 0) || !std::isfinite(norm)) continue;
    sol /= norm;
    // Where the counts took a complex pair close to the axis for two real roots, Newton ends on no solution:
    // kept only if E is essential, 2 E E^T E - tr(E E^T) E = 0 (about 1e-15 at a solution, for |E| = 1).
    const Eigen::Matrix3d EEt = sol * sol.transpose();
    if (!((2 * EEt * sol - EEt.trace() * sol).norm() <= 1e-9)) continue;
    out[static_cast<std::size_t>(count++)] = sol;
  }
  return count;
}

}  // namespace fovea::sfm
