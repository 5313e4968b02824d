// Ray-casting renderer of simulated scenes: per-pixel undistorted rays, analytic intersections (planes, boxes,
// ellipsoids, a sphere-traced torus), Lambert shading, procedural texture, then the sensor: blur, exposure,
// gain, noise. Also the exact truth (geo::project on the layout's corners) and visibility tests.
#include "fovea/hal/sim/renderer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "mix64.hpp"

namespace fovea::hal::sim {
namespace {

using V3 = Eigen::Vector3f;
using M3 = Eigen::Matrix3f;

constexpr int kTile = 32;
constexpr int kMaxItemsPerTile = 96;  // tags, posts, boxes, notes, blobs in one 32x32 tile; beyond: test all
constexpr int kNoiseSize = 256;       // procedural texture tile, texels per side (periodic)
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr std::size_t kRadianceChannels = 4;  // B, G, R and a pad, so a pixel is one SIMD register

enum class Kind : std::uint8_t { kTag, kBox, kNote, kBlob };

struct Item {
  Kind kind;
  int index;
};

struct TagItem {
  V3 c, n, ey, ez;
  float bit = 0;
  float half = 0;
  int tw = 0;
  const std::uint8_t* cells = nullptr;
};

struct BoxItem {
  M3 Rt;  // field -> box
  M3 R;
  V3 c, h;
  Albedo side, top;
  float texture = 0;
  float offset = 0;  // texture offset so boxes differ
};

struct NoteItem {
  V3 c;
};

struct BlobItem {
  V3 c, inv_r;
  Albedo albedo;
};

struct StripeItem {
  float x0, y0, dx, dy, len2, hw;
  float minx, maxx, miny, maxy;
  Albedo albedo;
};

inline std::uint32_t hash2(int x, int y, std::uint64_t seed) {
  const std::uint64_t key = (static_cast<std::uint64_t>(static_cast<std::uint32_t>(x)) << 32) ^
                            static_cast<std::uint64_t>(static_cast<std::uint32_t>(y));
  return static_cast<std::uint32_t>(mix64(key ^ mix64(seed)) >> 32);
}

inline V3 mul(const Albedo& a, float s) { return V3(a.b * s, a.g * s, a.r * s); }

inline float clamp01(float v) { return v < 0 ? 0 : (v > 1 ? 1 : v); }

inline float smoothstep(float e0, float e1, float x) {
  const float t = clamp01((x - e0) / (e1 - e0));
  return t * t * (3 - 2 * t);
}

// xorshift64* (Vigna 2016) for sensor noise; one state per frame, advanced in pixel order.
struct NoiseRng {
  std::uint64_t state;
  explicit NoiseRng(std::uint64_t seed) : state(mix64(seed) | 1ULL) {}
  std::uint64_t next() {
    state ^= state >> 12;
    state ^= state << 25;
    state ^= state >> 27;
    return state * 0x2545F4914F6CDD1DULL;
  }
  // A standard normal deviate, approximately: the sum of four uniform 16-bit variates (Irwin-Hall), rescaled.
  float gauss() {
    const std::uint64_t r = next();
    const float s = static_cast<float>(r & 0xFFFF) + static_cast<float>((r >> 16) & 0xFFFF) +
                    static_cast<float>((r >> 32) & 0xFFFF) + static_cast<float>((r >> 48) & 0xFFFF);
    constexpr float kScale = 1.7320508F / 65536.0F;  // sqrt(12 / 4) / 2^16
    return (s - 2.0F * 65535.0F) * kScale;
  }
};

struct Hit {
  float t = kInf;
  int item = -1;  // -1: the room
  int face = 0;   // room face (0 -x, 1 +x, 2 -y, 3 +y, 4 floor, 5 ceiling) or box face (axis * 2 + positive)
  int cell = 0;   // tag cell value
};

// What a ray hit, as one number: the item (or the room) with its face or tag cell colour. Neighbouring pixels
// with different keys straddle an edge.
inline std::uint32_t hitKey(const Hit& hit) {
  const auto item = static_cast<std::uint32_t>(hit.item + 1);
  return (item << 4) | (static_cast<std::uint32_t>(hit.face) & 7U) | (hit.cell != 0 ? 8U : 0U);
}

}  // namespace

struct Renderer::Impl {
  int width = 0, height = 0;
  int tiles_x = 0, tiles_y = 0;
  std::vector<float> rays;  // 3 floats per pixel: undistorted normalised (x, y, 1) of the pixel centre
  float xn_min = 0, xn_max = 0, yn_min = 0, yn_max = 0;
  float inv_fx = 0;
  std::vector<float> noise;  // kNoiseSize^2 values in [-1, 1]
  std::vector<Item> items;
  std::vector<TagItem> tags;
  std::vector<BoxItem> boxes;
  std::vector<NoteItem> notes;
  std::vector<BlobItem> blobs;
  std::vector<StripeItem> stripes;
  V3 room_min, room_max;
  V3 light;
  float ambient = 0.65F, diffuse = 0.35F;
  float border_h = 0.5F;
  std::uint64_t seed = 1;
  const Scene* scene = nullptr;
  geo::CameraIntrinsics k;

  // Bilinear value noise from the periodic tile; u, v in texels.
  [[nodiscard]] float noiseAt(float u, float v) const {
    const float fu = std::floor(u), fv = std::floor(v);
    const int iu = static_cast<int>(fu), iv = static_cast<int>(fv);
    const float a = u - fu, b = v - fv;
    const int u0 = iu & (kNoiseSize - 1), u1 = (iu + 1) & (kNoiseSize - 1);
    const int v0 = iv & (kNoiseSize - 1), v1 = (iv + 1) & (kNoiseSize - 1);
    const float* n = noise.data();
    const float top = n[v0 * kNoiseSize + u0] * (1 - a) + n[v0 * kNoiseSize + u1] * a;
    const float bot = n[v1 * kNoiseSize + u0] * (1 - a) + n[v1 * kNoiseSize + u1] * a;
    return top * (1 - b) + bot * b;
  }

  // Texture factor around 1 for a surface point with coordinates (u, v) in metres; `fp` is the pixel's footprint
  // in metres, which fades out the octaves it cannot resolve (no shimmering at a distance).
  [[nodiscard]] float texture(float u, float v, float fp, float strength) const {
    const float fine = 1.0F / 0.012F, mid = 1.0F / 0.07F, coarse = 1.0F / 0.45F;
    const float f_fine = clamp01(2.0F - 2.0F * fp * fine);
    const float f_mid = clamp01(2.0F - 2.0F * fp * mid);
    // An octave faded out to zero adds exactly zero: skip its lookup (most of a frame is far enough for the
    // fine one, a good part for the middle one too).
    const float n_fine = f_fine > 0.0F ? 0.5F * f_fine * noiseAt(u * fine, v * fine) : 0.0F;
    const float n_mid = f_mid > 0.0F ? 0.35F * f_mid * noiseAt(v * mid + 17.3F, u * mid + 3.1F) : 0.0F;
    float s = n_fine + n_mid + 0.3F * noiseAt(u * coarse + 91.7F, v * coarse + 40.2F);
    return 1.0F + strength * s;
  }

  [[nodiscard]] float lambert(const V3& n) const { return ambient + diffuse * std::max(0.0F, n.dot(light)); }

  // Nearest intersection among `list` (or every item when list is null) and the room.
  void trace(const V3& o, const V3& d, const std::uint16_t* list, int count, Hit& hit) const {
    // Room: the ray leaves the box through one face.
    hit.t = kInf;
    hit.item = -1;
    for (int axis = 0; axis < 3; ++axis) {
      float t = kInf;
      int face = 0;
      if (d[axis] > 1e-12F) {
        t = (room_max[axis] - o[axis]) / d[axis];
        face = axis == 2 ? 5 : axis * 2 + 1;
      } else if (d[axis] < -1e-12F) {
        t = (room_min[axis] - o[axis]) / d[axis];
        face = axis == 2 ? 4 : axis * 2;
      }
      if (t < hit.t) {
        hit.t = t;
        hit.face = face;
      }
    }
    const int n = list != nullptr ? count : static_cast<int>(items.size());
    for (int i = 0; i < n; ++i) {
      const int id = list != nullptr ? list[i] : i;
      const Item& item = items[static_cast<std::size_t>(id)];
      switch (item.kind) {
        case Kind::kTag: intersectTag(tags[static_cast<std::size_t>(item.index)], o, d, id, hit); break;
        case Kind::kBox: intersectBox(boxes[static_cast<std::size_t>(item.index)], o, d, id, hit); break;
        case Kind::kNote: intersectNote(notes[static_cast<std::size_t>(item.index)], o, d, id, hit); break;
        case Kind::kBlob: intersectBlob(blobs[static_cast<std::size_t>(item.index)], o, d, id, hit); break;
      }
    }
  }

  static void intersectTag(const TagItem& tag, const V3& o, const V3& d, int id, Hit& hit) {
    const float denom = d.dot(tag.n);
    if (denom > -1e-9F) return;  // seen from behind or edge-on: the post behind it is drawn instead
    const float t = (tag.c - o).dot(tag.n) / denom;
    if (!(t > 1e-4F) || t >= hit.t) return;
    const V3 p = o + t * d - tag.c;
    const float u = p.dot(tag.ey) / tag.bit + 0.5F * static_cast<float>(tag.tw);
    const float v = -p.dot(tag.ez) / tag.bit + 0.5F * static_cast<float>(tag.tw);
    if (!(u >= 0 && v >= 0 && u < static_cast<float>(tag.tw) && v < static_cast<float>(tag.tw))) return;
    hit.t = t;
    hit.item = id;
    hit.cell = tag.cells[static_cast<int>(v) * tag.tw + static_cast<int>(u)];
  }

  static void intersectBox(const BoxItem& box, const V3& o, const V3& d, int id, Hit& hit) {
    const V3 lo = box.Rt * (o - box.c);
    const V3 ld = box.Rt * d;
    float tmin = -kInf, tmax = kInf;
    int face = 0;
    for (int a = 0; a < 3; ++a) {
      if (std::abs(ld[a]) < 1e-12F) {
        if (lo[a] < -box.h[a] || lo[a] > box.h[a]) return;
        continue;
      }
      const float inv = 1.0F / ld[a];
      float t1 = (-box.h[a] - lo[a]) * inv, t2 = (box.h[a] - lo[a]) * inv;
      int f = a * 2;  // entering through the negative face
      if (t1 > t2) {
        std::swap(t1, t2);
        f = a * 2 + 1;
      }
      if (t1 > tmin) {
        tmin = t1;
        face = f;
      }
      tmax = std::min(tmax, t2);
      if (tmin > tmax) return;
    }
    if (!(tmin > 1e-4F) || tmin >= hit.t) return;  // behind, or the camera is inside the box
    hit.t = tmin;
    hit.item = id;
    hit.face = face;
  }

  // Sphere tracing (Hart 1996) of the torus's signed distance inside its bounding box.
  static void intersectNote(const NoteItem& note, const V3& o, const V3& d, int id, Hit& hit) {
    constexpr float R = static_cast<float>(kNoteRingRadius_m), r = static_cast<float>(kNoteTubeRadius_m);
    const V3 lo = o - note.c;
    const float h[3] = {R + r, R + r, r};
    float tmin = 0, tmax = hit.t;
    for (int a = 0; a < 3; ++a) {
      if (std::abs(d[a]) < 1e-12F) {
        if (lo[a] < -h[a] || lo[a] > h[a]) return;
        continue;
      }
      const float inv = 1.0F / d[a];
      float t1 = (-h[a] - lo[a]) * inv, t2 = (h[a] - lo[a]) * inv;
      if (t1 > t2) std::swap(t1, t2);
      tmin = std::max(tmin, t1);
      tmax = std::min(tmax, t2);
      if (tmin > tmax) return;
    }
    const float dn = d.norm();
    float t = tmin;
    for (int i = 0; i < 64 && t <= tmax; ++i) {
      const V3 p = lo + t * d;
      const float q = std::sqrt(p.x() * p.x() + p.y() * p.y()) - R;
      const float f = std::sqrt(q * q + p.z() * p.z()) - r;
      if (f < 1e-4F) {
        if (t < hit.t && t > 1e-4F) {
          hit.t = t;
          hit.item = id;
        }
        return;
      }
      t += f / dn;
    }
  }

  static void intersectBlob(const BlobItem& blob, const V3& o, const V3& d, int id, Hit& hit) {
    const V3 lo = (o - blob.c).cwiseProduct(blob.inv_r);
    const V3 ld = d.cwiseProduct(blob.inv_r);
    const float a = ld.dot(ld), b = lo.dot(ld), c = lo.dot(lo) - 1;
    const float disc = b * b - a * c;
    if (disc < 0) return;
    const float t = (-b - std::sqrt(disc)) / a;
    if (!(t > 1e-4F) || t >= hit.t) return;
    hit.t = t;
    hit.item = id;
  }

  // Colour (B, G, R, 0..255 scale) of the surface `hit` on ray o + t d, with footprint per unit distance.
  [[nodiscard]] V3 shade(const V3& o, const V3& d, const Hit& hit, const std::uint16_t* list, int count) const {
    const V3 p = o + hit.t * d;
    const float dn = d.norm();
    const float fp0 = hit.t * dn * inv_fx;
    if (hit.item < 0) return shadeRoom(p, d / dn, hit.face, fp0, list, count);
    const Item& item = items[static_cast<std::size_t>(hit.item)];
    switch (item.kind) {
      case Kind::kTag: {
        const TagItem& tag = tags[static_cast<std::size_t>(item.index)];
        const float value = hit.cell != 0 ? 232.0F : 22.0F;
        const float s = lambert(tag.n);
        return V3(value * s, value * s, value * s);
      }
      case Kind::kBox: {
        const BoxItem& box = boxes[static_cast<std::size_t>(item.index)];
        const int axis = hit.face / 2;
        V3 n_local = V3::Zero();
        n_local[axis] = (hit.face & 1) != 0 ? 1.0F : -1.0F;
        const V3 n = box.R * n_local;
        const V3 lp = box.Rt * (p - box.c);
        const float u = lp[(axis + 1) % 3] + box.offset, v = lp[(axis + 2) % 3] + box.offset * 0.7F;
        const float fp = fp0 / std::max(0.15F, std::abs(n.dot(d) / dn));
        const Albedo& a = axis == 2 ? box.top : box.side;
        return mul(a, lambert(n) * texture(u, v, fp, box.texture));
      }
      case Kind::kNote: {
        constexpr float R = static_cast<float>(kNoteRingRadius_m);
        const NoteItem& note = notes[static_cast<std::size_t>(item.index)];
        const V3 lp = p - note.c;
        const float rho = std::sqrt(lp.x() * lp.x() + lp.y() * lp.y());
        V3 ring = rho > 1e-6F ? V3(lp.x() / rho * R, lp.y() / rho * R, 0) : V3(R, 0, 0);
        const V3 n = (lp - ring).normalized();
        const V3 view = -d / dn;
        const V3 refl = 2.0F * n.dot(light) * n - light;
        const float spec = std::pow(std::max(0.0F, refl.dot(view)), 24.0F) * 0.18F;
        const float tex = 1.0F + 0.04F * noiseAt(lp.x() * 200.0F + 5.0F, lp.y() * 200.0F);
        const Albedo& a = scene->note;
        const float s = (ambient * 0.85F + diffuse * 1.2F * std::max(0.0F, n.dot(light))) * tex;
        return V3(a.b * s + 255.0F * spec, a.g * s + 255.0F * spec, a.r * s + 255.0F * spec);
      }
      case Kind::kBlob: {
        const BlobItem& blob = blobs[static_cast<std::size_t>(item.index)];
        const V3 n = (p - blob.c).cwiseProduct(blob.inv_r).cwiseProduct(blob.inv_r).normalized();
        return mul(blob.albedo, lambert(n));
      }
    }
    return V3::Zero();
  }

  [[nodiscard]] V3 shadeRoom(const V3& p, const V3& d, int face, float fp0, const std::uint16_t* list,
                             int count) const {
    if (face == 4) {  // carpet
      const float fp = fp0 / std::max(0.08F, std::abs(d.z()));
      const float u = p.x() * 0.8F + p.y() * 0.6F, v = p.y() * 0.8F - p.x() * 0.6F;
      V3 c = mul(scene->carpet, lambert(V3(0, 0, 1)) * texture(u, v, fp, 0.22F));
      for (const auto& s : stripes) {
        if (p.x() < s.minx || p.x() > s.maxx || p.y() < s.miny || p.y() > s.maxy) continue;
        const float wx = p.x() - s.x0, wy = p.y() - s.y0;
        const float along = std::clamp((wx * s.dx + wy * s.dy) / s.len2, 0.0F, 1.0F);
        const float ex = wx - along * s.dx, ey = wy - along * s.dy;
        if (ex * ex + ey * ey <= s.hw * s.hw) {
          c = mul(s.albedo, lambert(V3(0, 0, 1)) * texture(u, v, fp, 0.06F));
          break;
        }
      }
      // Contact shadows: the carpet darkens under and around each note.
      constexpr float Ro = static_cast<float>(kNoteOuterDiameter_m / 2);
      const int n = list != nullptr ? count : static_cast<int>(items.size());
      for (int i = 0; i < n; ++i) {
        const Item& item = items[static_cast<std::size_t>(list != nullptr ? list[i] : i)];
        if (item.kind != Kind::kNote) continue;
        const V3& nc = notes[static_cast<std::size_t>(item.index)].c;
        const float dx = p.x() - nc.x(), dy = p.y() - nc.y();
        const float dist2 = dx * dx + dy * dy;
        if (dist2 >= (Ro * 1.35F) * (Ro * 1.35F)) continue;  // outside the shadow: no square root
        const float dist = std::sqrt(dist2);
        if (dist < Ro * 1.35F) c *= 1.0F - 0.45F * (1.0F - smoothstep(Ro * 0.85F, Ro * 1.35F, dist));
      }
      return c;
    }
    if (face == 5) return mul(scene->ceiling, 1.0F + 0.25F * noiseAt(p.x() * 0.8F, p.y() * 0.8F));
    // Walls: the field perimeter up to border_h, banners above.
    const bool x_wall = face < 2;
    const float u = x_wall ? p.y() : p.x();
    V3 n = V3::Zero();
    n[x_wall ? 0 : 1] = (face & 1) != 0 ? -1.0F : 1.0F;
    const float fp = fp0 / std::max(0.1F, std::abs(n.dot(d)));
    const float shade_n = lambert(n);
    const float uo = u + static_cast<float>(face) * 37.0F;
    if (p.z() < border_h) {
      const float post = std::fmod(std::abs(u), 1.22F) < 0.05F ? 0.45F : 1.0F;
      return mul(scene->wall, shade_n * post * texture(uo, p.z(), fp, 0.35F));
    }
    const int cu = static_cast<int>(std::floor(uo / 0.6F)), cv = static_cast<int>(std::floor(p.z() / 0.4F));
    const std::uint32_t h = hash2(cu, cv, seed ^ 0xBA77E5ULL);
    const float level = 0.35F + 0.65F * static_cast<float>(h & 0xFF) / 255.0F;
    const Albedo banner{60.0F + 120.0F * static_cast<float>((h >> 8) & 0xFF) / 255.0F,
                        60.0F + 120.0F * static_cast<float>((h >> 16) & 0xFF) / 255.0F,
                        60.0F + 120.0F * static_cast<float>((h >> 24) & 0xFF) / 255.0F};
    return mul(banner, shade_n * level * texture(uo, p.z(), fp, 0.4F));
  }

  // Screen footprint of the box (centre c, axes R, half extents h) as pixel bounds; false when not in view.
  bool footprint(const geo::Pose3d& T_camera_field, const geo::Mat3<double>& R, const geo::Vec3<double>& c,
                 const geo::Vec3<double>& h, int box[4]) const {
    double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
    bool any_front = false, any_behind = false;
    for (int i = 0; i < 8; ++i) {
      const geo::Vec3<double> local((i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(), (i & 4) ? h.z() : -h.z());
      const geo::Vec3<double> pc = T_camera_field * (c + R * local);
      if (pc.z() < 1e-3) {
        any_behind = true;
        continue;
      }
      any_front = true;
      x0 = std::min(x0, pc.x() / pc.z());
      x1 = std::max(x1, pc.x() / pc.z());
      y0 = std::min(y0, pc.y() / pc.z());
      y1 = std::max(y1, pc.y() / pc.z());
    }
    if (!any_front) return false;
    if (any_behind) {  // straddles the camera plane: its projection is unbounded
      box[0] = 0;
      box[1] = 0;
      box[2] = width - 1;
      box[3] = height - 1;
      return true;
    }
    // In the normalised plane a convex body's image lies in the hull of its corners' images; clip to the
    // image's normalised extent, then map the rectangle's boundary through the distortion (a homeomorphism
    // there, so the boundary's image bounds the interior's).
    x0 = std::max(x0, static_cast<double>(xn_min));
    x1 = std::min(x1, static_cast<double>(xn_max));
    y0 = std::max(y0, static_cast<double>(yn_min));
    y1 = std::min(y1, static_cast<double>(yn_max));
    if (x0 > x1 || y0 > y1) return false;
    double px0 = 1e30, px1 = -1e30, py0 = 1e30, py1 = -1e30;
    constexpr int kSteps = 12;
    for (int s = 0; s <= kSteps; ++s) {
      const double f = static_cast<double>(s) / kSteps;
      const double xs[4] = {x0 + f * (x1 - x0), x0 + f * (x1 - x0), x0, x1};
      const double ys[4] = {y0, y1, y0 + f * (y1 - y0), y0 + f * (y1 - y0)};
      for (int e = 0; e < 4; ++e) {
        const geo::Vec2<double> q = geo::project<double>(k, geo::Vec3<double>(xs[e], ys[e], 1.0));
        px0 = std::min(px0, q.x());
        px1 = std::max(px1, q.x());
        py0 = std::min(py0, q.y());
        py1 = std::max(py1, q.y());
      }
    }
    box[0] = std::max(0, static_cast<int>(std::floor(px0)) - 3);
    box[1] = std::max(0, static_cast<int>(std::floor(py0)) - 3);
    box[2] = std::min(width - 1, static_cast<int>(std::ceil(px1)) + 3);
    box[3] = std::min(height - 1, static_cast<int>(std::ceil(py1)) + 3);
    return box[0] <= box[2] && box[1] <= box[3];
  }

  // Bilinear interpolation of the ray table at pixel coordinates (x, y).
  [[nodiscard]] V3 rayAt(float x, float y) const {
    x = std::clamp(x, 0.0F, static_cast<float>(width - 1));
    y = std::clamp(y, 0.0F, static_cast<float>(height - 1));
    const int ix = std::min(static_cast<int>(x), width - 2 < 0 ? 0 : width - 2);
    const int iy = std::min(static_cast<int>(y), height - 2 < 0 ? 0 : height - 2);
    const float a = x - static_cast<float>(ix), b = y - static_cast<float>(iy);
    const int ix1 = std::min(ix + 1, width - 1), iy1 = std::min(iy + 1, height - 1);
    auto at = [&](int px, int py) {
      const float* r = &rays[(static_cast<std::size_t>(py) * static_cast<std::size_t>(width) + static_cast<std::size_t>(px)) * 3];
      return V3(r[0], r[1], r[2]);
    };
    return (at(ix, iy) * (1 - a) + at(ix1, iy) * a) * (1 - b) + (at(ix, iy1) * (1 - a) + at(ix1, iy1) * a) * b;
  }
};

Renderer::~Renderer() = default;

Expected<std::unique_ptr<Renderer>> Renderer::create(const geo::CameraIntrinsics& intrinsics,
                                                     std::shared_ptr<const Scene> scene, const RenderOptions& options) {
  if (intrinsics.width_px <= 0 || intrinsics.height_px <= 0 || intrinsics.width_px > 16384 ||
      intrinsics.height_px > 16384) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "image size must be 1..16384 px", "%dx%d",
                                     intrinsics.width_px, intrinsics.height_px));
  }
  if (!(intrinsics.fx > 0) || !(intrinsics.fy > 0)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "focal lengths must be positive", "fx %g fy %g",
                                     intrinsics.fx, intrinsics.fy));
  }
  if (scene == nullptr) return fail(Errc::kInvalidArgument, "no scene");
  if (options.tag_supersample < 1 || options.tag_supersample > 8 || options.note_supersample < 1 ||
      options.note_supersample > 8) {
    return fail(Errc::kInvalidConfig, "supersampling must be 1..8 rays per axis");
  }
  if (scene->tags.size() + scene->boxes.size() + scene->notes.size() + scene->blobs.size() > 60000) {
    return fail(Errc::kCapacity, "more than 60000 scene items (tile lists hold 16-bit indices)");
  }
  std::unique_ptr<Renderer> renderer(new Renderer());
  renderer->intrinsics_ = intrinsics;
  renderer->scene_ = scene;
  renderer->options_ = options;
  renderer->impl_ = std::make_unique<Impl>();
  Impl& m = *renderer->impl_;
  m.k = intrinsics;
  m.scene = scene.get();
  m.width = intrinsics.width_px;
  m.height = intrinsics.height_px;
  m.tiles_x = (m.width + kTile - 1) / kTile;
  m.tiles_y = (m.height + kTile - 1) / kTile;
  m.inv_fx = static_cast<float>(1.0 / intrinsics.fx);

  // The ray table: each pixel centre undistorted once (undistortNormalized's fixed-point iteration).
  m.rays.resize(static_cast<std::size_t>(m.width) * static_cast<std::size_t>(m.height) * 3);
  m.xn_min = m.yn_min = 1e30F;
  m.xn_max = m.yn_max = -1e30F;
  for (int y = 0; y < m.height; ++y) {
    for (int x = 0; x < m.width; ++x) {
      const geo::Vec2<double> px(x, y);
      auto xy = geo::undistortNormalized<double>(intrinsics, px, 1e-2);
      geo::Vec2<double> n;
      if (xy) {
        n = *xy;
      } else {  // beyond where the model inverts: the pinhole ray (only the image border of wild calibrations)
        n = geo::Vec2<double>((x - intrinsics.cx) / intrinsics.fx, (y - intrinsics.cy) / intrinsics.fy);
      }
      float* r = &m.rays[(static_cast<std::size_t>(y) * static_cast<std::size_t>(m.width) + static_cast<std::size_t>(x)) * 3];
      r[0] = static_cast<float>(n.x());
      r[1] = static_cast<float>(n.y());
      r[2] = 1.0F;
      m.xn_min = std::min(m.xn_min, r[0]);
      m.xn_max = std::max(m.xn_max, r[0]);
      m.yn_min = std::min(m.yn_min, r[1]);
      m.yn_max = std::max(m.yn_max, r[1]);
    }
  }
  // A little beyond the image so footprints touching the border are not clipped away.
  const float mx = 0.02F * (m.xn_max - m.xn_min), my = 0.02F * (m.yn_max - m.yn_min);
  m.xn_min -= mx;
  m.xn_max += mx;
  m.yn_min -= my;
  m.yn_max += my;

  m.seed = scene->texture_seed;
  m.noise.resize(static_cast<std::size_t>(kNoiseSize) * kNoiseSize);
  for (int i = 0; i < kNoiseSize * kNoiseSize; ++i) {
    m.noise[static_cast<std::size_t>(i)] =
        static_cast<float>(hash2(i % kNoiseSize, i / kNoiseSize, m.seed) & 0xFFFF) / 32767.5F - 1.0F;
  }
  m.room_min = scene->room_min_m.cast<float>();
  m.room_max = scene->room_max_m.cast<float>();
  m.light = scene->light_dir.normalized().cast<float>();
  m.ambient = scene->ambient;
  m.diffuse = scene->diffuse;
  m.border_h = static_cast<float>(scene->wall_border_height_m);

  for (const auto& tag : scene->tags) {
    TagItem t;
    t.c = tag.T_field_tag.t.cast<float>();
    t.n = tag.T_field_tag.R.col(0).cast<float>();
    t.ey = tag.T_field_tag.R.col(1).cast<float>();
    t.ez = tag.T_field_tag.R.col(2).cast<float>();
    t.bit = static_cast<float>(tag.bit_m);
    t.tw = tag.total_width;
    t.half = 0.5F * t.bit * static_cast<float>(t.tw);
    t.cells = tag.cells.data();
    m.items.push_back({Kind::kTag, static_cast<int>(m.tags.size())});
    m.tags.push_back(t);
  }
  for (const auto& box : scene->boxes) {
    BoxItem b;
    b.R = box.T_field_box.R.cast<float>();
    b.Rt = b.R.transpose();
    b.c = box.T_field_box.t.cast<float>();
    b.h = box.half_extents_m.cast<float>();
    b.side = box.side;
    b.top = box.top;
    b.texture = box.texture;
    b.offset = static_cast<float>(m.boxes.size()) * 3.7F;
    m.items.push_back({Kind::kBox, static_cast<int>(m.boxes.size())});
    m.boxes.push_back(b);
  }
  for (const auto& note : scene->notes) {
    m.items.push_back({Kind::kNote, static_cast<int>(m.notes.size())});
    m.notes.push_back({V3(static_cast<float>(note.x_m), static_cast<float>(note.y_m),
                          static_cast<float>(kNoteCenterHeight_m))});
  }
  for (const auto& blob : scene->blobs) {
    m.items.push_back({Kind::kBlob, static_cast<int>(m.blobs.size())});
    m.blobs.push_back({blob.center_m.cast<float>(), blob.radii_m.cwiseInverse().cast<float>(), blob.albedo});
  }
  for (const auto& s : scene->stripes) {
    StripeItem st;
    st.x0 = static_cast<float>(s.x0_m);
    st.y0 = static_cast<float>(s.y0_m);
    st.dx = static_cast<float>(s.x1_m - s.x0_m);
    st.dy = static_cast<float>(s.y1_m - s.y0_m);
    st.len2 = std::max(1e-9F, st.dx * st.dx + st.dy * st.dy);
    st.hw = static_cast<float>(s.half_width_m);
    st.minx = static_cast<float>(std::min(s.x0_m, s.x1_m) - s.half_width_m);
    st.maxx = static_cast<float>(std::max(s.x0_m, s.x1_m) + s.half_width_m);
    st.miny = static_cast<float>(std::min(s.y0_m, s.y1_m) - s.half_width_m);
    st.maxy = static_cast<float>(std::max(s.y0_m, s.y1_m) + s.half_width_m);
    st.albedo = s.albedo;
    m.stripes.push_back(st);
  }
  return renderer;
}

Status Renderer::render(const FrameRequest& request, RenderBuffers& buffers, MutableBgrView out) const {
  const Impl& m = *impl_;
  if (out.width() != m.width || out.height() != m.height || out.data() == nullptr) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "output image has the wrong size", "%dx%d, camera %dx%d",
                                     out.width(), out.height(), m.width, m.height));
  }
  const std::size_t pixels = static_cast<std::size_t>(m.width) * static_cast<std::size_t>(m.height);
  const std::size_t tiles = static_cast<std::size_t>(m.tiles_x) * static_cast<std::size_t>(m.tiles_y);
  if (buffers.radiance_.size() != pixels * kRadianceChannels) {  // first use of these buffers: size them once
    buffers.radiance_.assign(pixels * kRadianceChannels, 0.0F);
    buffers.blurred_.assign(pixels * kRadianceChannels, 0.0F);
    buffers.depth_.assign(pixels, 0.0F);
    buffers.hit_keys_.assign(pixels, 0);
    buffers.supersample_.assign(pixels, 1);
    buffers.tile_items_.assign(tiles * kMaxItemsPerTile, 0);
    buffers.tile_counts_.assign(tiles, 0);
  }
  if (buffers.item_boxes_.size() != m.items.size() * 4) buffers.item_boxes_.assign(m.items.size() * 4, -1);

  // Per-frame culling: every item's screen footprint, binned into tiles.
  const geo::Pose3d T_camera_field = request.T_field_camera.inverse();
  std::fill(buffers.tile_counts_.begin(), buffers.tile_counts_.end(), static_cast<std::uint16_t>(0));
  constexpr std::uint16_t kOverflow = 0xFFFF;
  for (std::size_t i = 0; i < m.items.size(); ++i) {
    const Item& item = m.items[i];
    geo::Mat3<double> R = geo::Mat3<double>::Identity();
    geo::Vec3<double> c, h;
    switch (item.kind) {
      case Kind::kTag: {
        const auto& t = scene_->tags[static_cast<std::size_t>(item.index)];
        R = t.T_field_tag.R;
        c = t.T_field_tag.t;
        const double half = 0.5 * t.bit_m * t.total_width;
        h = geo::Vec3<double>(0.001, half, half);
        break;
      }
      case Kind::kBox: {
        const auto& b = scene_->boxes[static_cast<std::size_t>(item.index)];
        R = b.T_field_box.R;
        c = b.T_field_box.t;
        h = b.half_extents_m;
        break;
      }
      case Kind::kNote: {
        c = m.notes[static_cast<std::size_t>(item.index)].c.cast<double>();
        const double ro = kNoteOuterDiameter_m / 2 * 1.35;  // the contact shadow reaches this far
        h = geo::Vec3<double>(ro, ro, kNoteTubeRadius_m);
        break;
      }
      case Kind::kBlob: {
        const auto& b = scene_->blobs[static_cast<std::size_t>(item.index)];
        c = b.center_m;
        h = b.radii_m;
        break;
      }
    }
    int* box = &buffers.item_boxes_[i * 4];
    if (!m.footprint(T_camera_field, R, c, h, box)) {
      box[0] = box[1] = box[2] = box[3] = -1;
      continue;
    }
    for (int ty = box[1] / kTile; ty <= box[3] / kTile; ++ty) {
      for (int tx = box[0] / kTile; tx <= box[2] / kTile; ++tx) {
        const std::size_t tile = static_cast<std::size_t>(ty) * static_cast<std::size_t>(m.tiles_x) + static_cast<std::size_t>(tx);
        std::uint16_t& count = buffers.tile_counts_[tile];
        if (count == kOverflow) continue;
        if (count >= kMaxItemsPerTile) {
          count = kOverflow;
          continue;
        }
        buffers.tile_items_[tile * kMaxItemsPerTile + count] = static_cast<std::uint16_t>(i);
        ++count;
      }
    }
  }

  // FOVEA_SIM_PROFILE=1 prints the time of each stage of every frame to stderr (docs/RECORDING.md).
  static const bool profile = std::getenv("FOVEA_SIM_PROFILE") != nullptr;
  const auto prof0 = std::chrono::steady_clock::now();
  const M3 R = request.T_field_camera.R.cast<float>();
  const V3 o = request.T_field_camera.t.cast<float>();
  const int tag_ss = options_.tag_supersample, note_ss = options_.note_supersample;
  // The tile list of a pixel (null: the tile overflowed, trace every item).
  auto tileList = [&](int x, int y, int& n) -> const std::uint16_t* {
    const std::size_t tile = static_cast<std::size_t>(y / kTile) * static_cast<std::size_t>(m.tiles_x) +
                             static_cast<std::size_t>(x / kTile);
    const std::uint16_t count = buffers.tile_counts_[tile];
    n = count == kOverflow ? 0 : count;
    return count == kOverflow ? nullptr : &buffers.tile_items_[tile * kMaxItemsPerTile];
  };
  // Pass 1: one ray through each pixel centre. Pixels inside a tag's or a note's footprint remember how finely
  // they would be supersampled, and every pixel what it hit (item and tag cell, or face).
  for (int ty = 0; ty < m.tiles_y; ++ty) {
    for (int tx = 0; tx < m.tiles_x; ++tx) {
      int n = 0;
      const std::uint16_t* list = tileList(tx * kTile, ty * kTile, n);
      // The tile's supersampled footprints, gathered once instead of scanning the whole list per pixel.
      int fine[kMaxItemsPerTile][5];
      int fine_count = 0;
      const int scan = list != nullptr ? n : static_cast<int>(m.items.size());
      for (int i = 0; i < scan && fine_count < kMaxItemsPerTile; ++i) {
        const int id = list != nullptr ? list[i] : i;
        const Kind kind = m.items[static_cast<std::size_t>(id)].kind;
        if (kind != Kind::kTag && kind != Kind::kNote) continue;
        const int* b = &buffers.item_boxes_[static_cast<std::size_t>(id) * 4];
        if (b[0] < 0) continue;
        std::copy(b, b + 4, fine[fine_count]);
        fine[fine_count][4] = kind == Kind::kTag ? tag_ss : note_ss;
        ++fine_count;
      }
      const int x_end = std::min(m.width, (tx + 1) * kTile), y_end = std::min(m.height, (ty + 1) * kTile);
      for (int y = ty * kTile; y < y_end; ++y) {
        for (int x = tx * kTile; x < x_end; ++x) {
          const std::size_t p = static_cast<std::size_t>(y) * static_cast<std::size_t>(m.width) + static_cast<std::size_t>(x);
          int ss = 1;
          for (int i = 0; i < fine_count; ++i) {
            const int* b = fine[i];
            if (x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3]) ss = std::max(ss, b[4]);
          }
          const float* r = &m.rays[p * 3];
          const V3 d = R * V3(r[0], r[1], r[2]);
          Hit hit;
          m.trace(o, d, list, n, hit);
          const V3 colour = m.shade(o, d, hit, list, n);
          buffers.radiance_[p * kRadianceChannels + 0] = colour.x();
          buffers.radiance_[p * kRadianceChannels + 1] = colour.y();
          buffers.radiance_[p * kRadianceChannels + 2] = colour.z();
          buffers.depth_[p] = hit.t;
          buffers.hit_keys_[p] = hitKey(hit);
          buffers.supersample_[p] = static_cast<std::uint8_t>(ss);
        }
      }
    }
  }
  // Pass 2: anti-aliasing where it shows. A pixel to be supersampled is traced again on its ss x ss grid only
  // when a neighbour hit something else (an edge of a tag cell, a silhouette) or lies at a clearly different
  // depth (a note's tube in front of its far side); inside a flat tag cell the extra rays would all agree.
  for (int y = 0; y < m.height; ++y) {
    for (int x = 0; x < m.width; ++x) {
      const std::size_t p = static_cast<std::size_t>(y) * static_cast<std::size_t>(m.width) + static_cast<std::size_t>(x);
      const int ss = buffers.supersample_[p];
      if (ss <= 1) continue;
      const std::uint32_t key = buffers.hit_keys_[p];
      const float t = buffers.depth_[p];
      bool edge = false;
      for (int dy = -1; dy <= 1 && !edge; ++dy) {
        const int yy = y + dy;
        if (yy < 0 || yy >= m.height) continue;
        for (int dx = -1; dx <= 1; ++dx) {
          const int xx = x + dx;
          if (xx < 0 || xx >= m.width) continue;
          const std::size_t q = static_cast<std::size_t>(yy) * static_cast<std::size_t>(m.width) + static_cast<std::size_t>(xx);
          if (buffers.hit_keys_[q] != key || !(std::abs(buffers.depth_[q] - t) <= 0.02F * t)) {
            edge = true;
            break;
          }
        }
      }
      if (!edge) continue;
      int n = 0;
      const std::uint16_t* list = tileList(x, y, n);
      V3 colour = V3::Zero();
      float depth = kInf;
      const float inv = 1.0F / static_cast<float>(ss);
      for (int sy = 0; sy < ss; ++sy) {
        for (int sx = 0; sx < ss; ++sx) {
          const float fx = static_cast<float>(x) + (static_cast<float>(sx) + 0.5F) * inv - 0.5F;
          const float fy = static_cast<float>(y) + (static_cast<float>(sy) + 0.5F) * inv - 0.5F;
          const V3 d = R * m.rayAt(fx, fy);
          Hit hit;
          m.trace(o, d, list, n, hit);
          colour += m.shade(o, d, hit, list, n);
          depth = std::min(depth, hit.t);
        }
      }
      colour *= inv * inv;
      buffers.radiance_[p * kRadianceChannels + 0] = colour.x();
      buffers.radiance_[p * kRadianceChannels + 1] = colour.y();
      buffers.radiance_[p * kRadianceChannels + 2] = colour.z();
      buffers.depth_[p] = depth;
    }
  }

  const auto prof1 = std::chrono::steady_clock::now();
  // Motion blur: each pixel averages the sharp image along its own image motion over the exposure (the scene
  // is static, so the motion comes from the camera's and follows from the pixel's depth).
  const float* sharp = buffers.radiance_.data();
  const float* image = sharp;
  const double motion_t = (request.T_field_camera_open.t - request.T_field_camera_close.t).norm();
  const double motion_r = geo::rotationDistanceRad(request.T_field_camera_open, request.T_field_camera_close);
  if (options_.motion_blur && (motion_t > 1e-6 || motion_r > 1e-7)) {
    const geo::Pose3f T_open_field = request.T_field_camera_open.inverse().cast<float>();
    const geo::Pose3f T_close_field = request.T_field_camera_close.inverse().cast<float>();
    float* blurred = buffers.blurred_.data();
    const float fxf = static_cast<float>(m.k.fx), fyf = static_cast<float>(m.k.fy);
    using Px = Eigen::Array4f;  // B G R and a pad: one SIMD register per pixel (SSE, NEON)
    auto at = [&](int px, int py) {
      return Eigen::Map<const Px>(sharp + (static_cast<std::size_t>(py) * static_cast<std::size_t>(m.width) +
                                           static_cast<std::size_t>(px)) * kRadianceChannels);
    };
    const float x_max = static_cast<float>(m.width - 1), y_max = static_cast<float>(m.height - 1);
    const int ix_max = std::max(0, m.width - 2), iy_max = std::max(0, m.height - 2);
    for (int y = 0; y < m.height; ++y) {
      for (int x = 0; x < m.width; ++x) {
        const std::size_t p = static_cast<std::size_t>(y) * static_cast<std::size_t>(m.width) + static_cast<std::size_t>(x);
        Eigen::Map<Px> dst(blurred + p * kRadianceChannels);
        dst = Eigen::Map<const Px>(sharp + p * kRadianceChannels);
        const float t = buffers.depth_[p];
        if (!std::isfinite(t)) continue;
        const float* r = &m.rays[p * 3];
        const V3 P = o + t * (R * V3(r[0], r[1], r[2]));
        const V3 a3 = T_open_field * P, b3 = T_close_field * P;
        if (a3.z() < 1e-3F || b3.z() < 1e-3F) continue;
        // Pinhole flow (the distortion changes a flow of a few pixels by a few percent): image motion of the
        // point between the shutter's opening and closing, relative to the undistorted pixel position.
        const float ax = fxf * (a3.x() / a3.z() - r[0]), ay = fyf * (a3.y() / a3.z() - r[1]);
        const float bx = fxf * (b3.x() / b3.z() - r[0]), by = fyf * (b3.y() / b3.z() - r[1]);
        const float len = std::sqrt((bx - ax) * (bx - ax) + (by - ay) * (by - ay));  // not hypot: 3x slower here
        if (!(len >= 0.5F) || !std::isfinite(len)) continue;
        const int steps = std::min(16, static_cast<int>(std::ceil(len)) + 1);
        Px acc = Px::Zero();
        for (int s = 0; s < steps; ++s) {
          const float f = (static_cast<float>(s) + 0.5F) / static_cast<float>(steps);
          const float sx = std::clamp(static_cast<float>(x) - (ax + f * (bx - ax)), 0.0F, x_max);
          const float sy = std::clamp(static_cast<float>(y) - (ay + f * (by - ay)), 0.0F, y_max);
          const int ix = std::min(static_cast<int>(sx), ix_max), iy = std::min(static_cast<int>(sy), iy_max);
          const int ix1 = std::min(ix + 1, m.width - 1), iy1 = std::min(iy + 1, m.height - 1);
          const float wa = sx - static_cast<float>(ix), wb = sy - static_cast<float>(iy);
          acc += (at(ix, iy) * (1 - wa) + at(ix1, iy) * wa) * (1 - wb) + (at(ix, iy1) * (1 - wa) + at(ix1, iy1) * wa) * wb;
        }
        dst = acc * (1.0F / static_cast<float>(steps));
      }
    }
    image = blurred;
  }

  const auto prof2 = std::chrono::steady_clock::now();
  // The sensor: exposure and gain scale the signal, then read and shot noise, then 8-bit quantisation.
  const float scale = static_cast<float>(request.exposure_us) * request.gain /
                      static_cast<float>(std::max(1, options_.reference_exposure_us));
  const float gain = std::max(0.0F, request.gain);
  const float read_var = options_.read_noise * options_.read_noise * gain * gain;
  const float shot = options_.shot_noise * gain;
  NoiseRng rng(request.noise_seed);
  for (int y = 0; y < m.height; ++y) {
    Bgr8* row = out.row(y);
    for (int x = 0; x < m.width; ++x) {
      const float* src = image + (static_cast<std::size_t>(y) * static_cast<std::size_t>(m.width) + static_cast<std::size_t>(x)) * kRadianceChannels;
      std::uint8_t v[3];
      for (int ch = 0; ch < 3; ++ch) {
        float s = src[ch] * scale;
        if (options_.noise) s += std::sqrt(read_var + shot * std::max(0.0F, s)) * rng.gauss();
        v[ch] = static_cast<std::uint8_t>(std::clamp(std::lround(s), 0L, 255L));
      }
      row[x] = Bgr8{v[0], v[1], v[2]};
    }
  }
  if (profile) {
    const auto prof3 = std::chrono::steady_clock::now();
    auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
    std::fprintf(stderr, "render: trace %.1f ms, blur %.1f ms, sensor %.1f ms\n", ms(prof0, prof1), ms(prof1, prof2),
                 ms(prof2, prof3));
  }
  return {};
}

bool Renderer::lineOfSight(const geo::Vec3<double>& from_field, const geo::Vec3<double>& to_field,
                           double margin_m) const {
  const geo::Vec3<double> delta = to_field - from_field;
  const double length = delta.norm();
  if (length < 1e-9) return true;
  Hit hit;
  impl_->trace(from_field.cast<float>(), delta.cast<float>(), nullptr, 0, hit);
  return !(static_cast<double>(hit.t) * length < length - margin_m);
}

namespace {

TruthEllipse fitEllipse(const std::vector<cv::Point2f>& points) {
  const cv::RotatedRect rect = cv::fitEllipseDirect(points);
  TruthEllipse e;
  e.center_px = {rect.center.x, rect.center.y};
  double angle = rect.angle * std::numbers::pi / 180.0;
  double major = rect.size.width, minor = rect.size.height;
  if (minor > major) {
    std::swap(major, minor);
    angle += std::numbers::pi / 2;
  }
  angle = std::remainder(angle, std::numbers::pi);  // a direction: (-pi/2, pi/2]
  e.major_px = major;
  e.minor_px = minor;
  e.angle_rad = angle;
  return e;
}

}  // namespace

FrameTruth Renderer::truth(const geo::Pose3d& T_field_robot, const geo::Pose3d& T_robot_camera,
                           const geo::FieldLayout& layout) const {
  FrameTruth truth;
  truth.T_field_robot = T_field_robot;
  truth.T_field_camera = T_field_robot * T_robot_camera;
  const geo::Pose3d T_camera_field = truth.T_field_camera.inverse();
  const geo::Vec3<double> eye = truth.T_field_camera.t;
  const double w = intrinsics_.width_px, h = intrinsics_.height_px;
  auto inside = [&](const geo::Vec2<double>& p) { return p.x() >= 0 && p.y() >= 0 && p.x() <= w - 1 && p.y() <= h - 1; };
  const auto corners_tag = tagCornersInTag(layout.tag_size_m);
  for (const auto& tag : layout.tags) {
    const geo::Pose3d T_camera_tag = T_camera_field * tag.T_field_tag;
    const geo::Vec3<double> eye_in_tag = tag.T_field_tag.inverse() * eye;
    if (!(eye_in_tag.x() > 0)) continue;  // facing away
    TruthTag t;
    t.id = tag.id;
    t.T_camera_tag = T_camera_tag;
    t.distance_m = T_camera_tag.t.norm();
    bool front = true, any_in = false, all_in = true;
    for (int i = 0; i < 4; ++i) {
      const geo::Vec3<double> pc = T_camera_tag * corners_tag[static_cast<std::size_t>(i)];
      if (!(pc.z() > 1e-3)) {
        front = false;
        break;
      }
      t.corners_px[static_cast<std::size_t>(i)] = geo::project<double>(intrinsics_, pc);
      const bool in = inside(t.corners_px[static_cast<std::size_t>(i)]);
      any_in = any_in || in;
      all_in = all_in && in;
    }
    if (!front || !any_in) continue;
    t.center_px = geo::project<double>(intrinsics_, T_camera_tag.t);
    t.in_image = all_in;
    int hidden = 0;
    for (int i = 0; i < 5; ++i) {
      const geo::Vec3<double> local =
          i < 4 ? geo::Vec3<double>(0.98 * corners_tag[static_cast<std::size_t>(i)]) : geo::Vec3<double>::Zero();
      if (!lineOfSight(eye, tag.T_field_tag * local, 2e-3)) ++hidden;
    }
    t.occluded_fraction = hidden / 5.0;
    truth.tags.push_back(t);
  }
  std::sort(truth.tags.begin(), truth.tags.end(), [](const auto& a, const auto& b) { return a.id < b.id; });

  const geo::Pose3d T_robot_field = T_field_robot.inverse();
  constexpr int kCirclePoints = 72;
  std::vector<cv::Point2f> outer, centre;
  for (const auto& note : scene_->notes) {
    const geo::Vec3<double> c(note.x_m, note.y_m, kNoteCenterHeight_m);
    const geo::Vec3<double> cc = T_camera_field * c;
    if (!(cc.z() > 1e-3)) continue;
    TruthNote n;
    n.id = note.id;
    n.field_m = c;
    const geo::Vec3<double> pr = T_robot_field * c;
    n.x_m = pr.x();
    n.y_m = pr.y();
    n.distance_m = std::hypot(n.x_m, n.y_m);
    n.bearing_rad = std::atan2(n.y_m, n.x_m);
    n.center_px = geo::project<double>(intrinsics_, cc);
    outer.clear();
    centre.clear();
    bool any_in = false, all_in = true;
    for (int i = 0; i < kCirclePoints; ++i) {
      const double a = 2 * std::numbers::pi * i / kCirclePoints;
      const geo::Vec3<double> dir(std::cos(a), std::sin(a), 0);
      const geo::Vec3<double> po = T_camera_field * (c + (kNoteOuterDiameter_m / 2) * dir);
      const geo::Vec3<double> pm = T_camera_field * (c + kNoteRingRadius_m * dir);
      if (!(po.z() > 1e-3) || !(pm.z() > 1e-3)) {
        all_in = false;
        continue;
      }
      const geo::Vec2<double> qo = geo::project<double>(intrinsics_, po);
      const geo::Vec2<double> qm = geo::project<double>(intrinsics_, pm);
      const bool in = inside(qo);
      any_in = any_in || in;
      all_in = all_in && in;
      outer.emplace_back(static_cast<float>(qo.x()), static_cast<float>(qo.y()));
      centre.emplace_back(static_cast<float>(qm.x()), static_cast<float>(qm.y()));
    }
    if (!any_in || outer.size() < 6) continue;
    // The torus's silhouette reaches beyond its outer circle (seen from above, the tube's top and its near
    // underside stick out by up to a tube radius): a note is wholly in view only if its whole surface is.
    for (int i = 0; i < kCirclePoints && all_in; ++i) {
      const double a = 2 * std::numbers::pi * i / kCirclePoints;
      for (int j = 0; j < 8 && all_in; ++j) {
        const double v = 2 * std::numbers::pi * j / 8;
        const double rho = kNoteRingRadius_m + kNoteTubeRadius_m * std::cos(v);
        const geo::Vec3<double> ps = T_camera_field * (c + geo::Vec3<double>(rho * std::cos(a), rho * std::sin(a),
                                                                            kNoteTubeRadius_m * std::sin(v)));
        all_in = ps.z() > 1e-3 && inside(geo::project<double>(intrinsics_, ps));
      }
    }
    n.in_image = all_in;
    n.ellipse_outer = fitEllipse(outer);
    n.ellipse_center = fitEllipse(centre);
    int hidden = 0;
    constexpr int kProbe = 8;
    for (int i = 0; i < kProbe; ++i) {
      const double a = 2 * std::numbers::pi * (i + 0.5) / kProbe;
      const geo::Vec3<double> top = c + geo::Vec3<double>(kNoteRingRadius_m * std::cos(a), kNoteRingRadius_m * std::sin(a),
                                                          kNoteTubeRadius_m);
      if (!lineOfSight(eye, top, 3e-3)) ++hidden;
    }
    n.occluded_fraction = hidden / static_cast<double>(kProbe);
    truth.notes.push_back(n);
  }
  std::sort(truth.notes.begin(), truth.notes.end(), [](const auto& a, const auto& b) { return a.id < b.id; });
  return truth;
}

}  // namespace fovea::hal::sim
