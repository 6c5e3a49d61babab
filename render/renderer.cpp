#include "render/renderer.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <type_traits>

#include "camera/internal.hpp"
#include "camera/ray_table.hpp"
#include "core/random.hpp"
#include "scenes/apriltag.hpp"
#include "scenes/pattern.hpp"
#include "scenes/procedural.hpp"

namespace mastsim::render {
namespace {

using geometry::Mat3d;
constexpr float kInf = std::numeric_limits<float>::infinity();

struct Sample {
  double x, y;
};

// `count` stratified jittered positions in pixel (px, py) on a k × k grid; when count < k², the
// strata are a per-pixel random subset.
constexpr int kMaxGrid = 32;  // strata per side: spp up to 1024

int stratified(const CounterRng& rng, uint64_t pixel, uint64_t salt, int k, int count, int px, int py, Sample* out) {
  const int n = k * k;
  int strata[kMaxGrid * kMaxGrid];
  if (k > kMaxGrid || count > n) throw std::logic_error("stratified: more samples than strata");
  for (int i = 0; i < n; ++i) strata[i] = i;
  if (count < n) {
    // Partial Fisher-Yates with counter-addressed randomness.
    for (int i = 0; i < count; ++i) {
      const int j = i + static_cast<int>(rng.uniform(pixel, salt, 1000 + static_cast<uint64_t>(i)) * (n - i));
      std::swap(strata[i], strata[std::min(j, n - 1)]);
    }
  }
  for (int i = 0; i < count; ++i) {
    const int s = strata[i];
    const double jx = rng.uniform(pixel, salt, 2 * static_cast<uint64_t>(i));
    const double jy = rng.uniform(pixel, salt, 2 * static_cast<uint64_t>(i) + 1);
    out[i] = {px - 0.5 + (s % k + jx) / k, py - 0.5 + (s / k + jy) / k};
  }
  return count;
}

// World-to-local of a flat object, relative to the camera-centred frame:
// p_local = rt · p_cc + offset.
struct FlatFrame {
  Mat3d rt;
  Vec3d offset;
  Vec3d front_normal;  // site frame, out of the front face (-z local)
};

FlatFrame flat_frame(const geometry::Rigid3& site_from_local, const Vec3d& origin) {
  const Mat3d rt = site_from_local.rotation.transpose();
  return {rt, rt * (origin - site_from_local.translation), -site_from_local.rotation.col(2)};
}

// A procedural albedo to evaluate: its inputs at a hit. source -1: none (the surface's albedo is
// known); 0: the terrain's; 1 + k: rock k's.
struct AlbedoQuery {
  int source = -1;
  double x = 0, y = 0, z = 0;  // the point in the object's frame
  double range = 0;            // along the ray, metres
  double cos = 1;              // |cos| of the incidence
  double up = 0;               // up · the outward normal, in the object's frame
};

struct Surface {
  float albedo;
  bool retro;
  Vec3d normal;  // unit, facing the incoming ray
  double t;      // refined range
  // The albedo of the radiance that decides adaptive refinement: a procedural albedo's mean (so
  // texture, which the footprint already band-limits, does not refine), else the albedo itself.
  float structure_albedo = -1.0f;  // < 0: albedo
  AlbedoQuery query;               // a procedural albedo: `albedo` is not set, evaluate this
};

// The angle a pixel subtends at the centre of the model: 1 / sqrt(hs · vs) (for the fish-eye
// CAHVORE, hs and vs are its equidistant focal lengths in pixels). A subframe has the same hs and
// vs, so a window and its full frame filter texture alike.
double pixel_angle(const camera::CameraModel& m) {
  const camera::InternalParams p = camera::internal_params(m.a(), m.h(), m.v());
  return 1.0 / std::sqrt(p.hs * p.vs);
}

// The footprint's width at grazing incidence grows as 1 / cos along the ray and not across it:
// texture is band-limited to the geometric mean of the two, range · angle / sqrt(cos), with cos
// floored here (a surface seen edge-on).
constexpr double kMinFootprintCos = 0.05;

// A rock's procedural albedo and its frame: p_rock = rt · p_cc + offset (camera-centred p_cc).
struct RockShade {
  const scenes::ProceduralAlbedo* albedo = nullptr;
  Mat3d rt;
  Vec3d offset;
};

class Shader {
 public:
  // pixel_angle: of the camera whose rays these are (the footprint of texture filtering);
  // fixed_footprint >= 0 replaces the footprint (probe_surface).
  Shader(const World& w, double pixel_angle, double fixed_footprint = -1)
      : world_(w),
        scene_(w.scene()),
        pixel_angle_(pixel_angle),
        fixed_footprint_(fixed_footprint) {
    for (const auto& b : scene_.boards) {
      boards_.push_back(flat_frame(b.site_from_board, w.origin()));
      tags_.emplace_back(b.tag_id);
    }
    for (const auto& b : scene_.bricks) bricks_.push_back(flat_frame(b.site_from_brick, w.origin()));
    to_sun_ = scene_.lighting.to_sun;
    terrain_ = scene_.terrain_mesh();
    if (scene_.terrain) terrain_albedo_ = scene_.terrain->albedo.get();
    for (const auto& r : scene_.rocks) {
      RockShade rs;
      rs.albedo = r.albedo.get();
      rs.rt = r.site_from_rock.rotation.transpose();
      rs.offset = rs.rt * (w.origin() - r.site_from_rock.translation);
      rocks_.push_back(rs);
    }
    caches_.resize(1 + rocks_.size());
  }

  // The surface at an Embree hit of the ray org + t·dir (camera-centred frame, unit dir). Without
  // `shade` only the range and normal (the pixel-centre rays: depth and ids).
  Surface surface(unsigned geom, unsigned prim, float u, float v, const Vec3d& ng_in, const Vec3d& org,
                  const Vec3d& dir, float t_hit, bool shade = true) const {
    const Object& obj = world_.object(geom);
    Surface s{obj.albedo, false, Vec3d::Zero(), t_hit, -1.0f, {}};
    Vec3d ng = ng_in.normalized();
    switch (obj.material) {
      case Material::terrain:
        if (!shade) break;
        if (terrain_albedo_) {
          // The site frame's (x, y) of the hit: the terrain's own plane coordinates.
          const Vec3d p = org + static_cast<double>(t_hit) * dir + world_.origin();
          s.query = {0, p.x(), p.y(), 0.0, static_cast<double>(t_hit), std::abs(ng.dot(dir)), 0.0};
          s.structure_albedo = static_cast<float>(terrain_albedo_->spec().mean);
        } else {
          s.albedo = terrain_->albedo_at(prim, u, v);
        }
        break;
      case Material::rock: {
        if (!shade) break;
        const size_t k = static_cast<size_t>(obj.index);
        const RockShade& r = rocks_[k];
        if (r.albedo) {
          const Vec3d p = r.rt * (org + static_cast<double>(t_hit) * dir) + r.offset;
          // Up (-z, the rock frame is z down like the site's) against the outward normal.
          const Vec3d n = r.rt * (dir.dot(ng) > 0 ? Vec3d(-ng) : ng);
          s.query = {1 + static_cast<int>(k), p.x(), p.y(), p.z(), static_cast<double>(t_hit), std::abs(ng.dot(dir)), -n.z()};
          s.structure_albedo = static_cast<float>(r.albedo->spec().mean);
        } else {
          s.albedo = scene_.rocks[k].mesh->albedo_at(prim, u, v);
        }
        break;
      }
      case Material::board: {
        const FlatFrame& f = boards_[static_cast<size_t>(obj.index)];
        const Vec3d o = f.rt * org + f.offset, d = f.rt * dir;
        if (std::abs(d.z()) > 1e-12) s.t = -o.z() / d.z();
        ng = f.front_normal;
        if (dir.dot(ng) < 0) {  // the front: the pattern
          const Vec3d p = o + s.t * d;
          const size_t k = static_cast<size_t>(obj.index);
          const scenes::PatternPoint pp = scenes::board_pattern(scene_.boards[k], tags_[k], p.x(), p.y());
          s.albedo = pp.albedo;
          s.retro = pp.retro;
        }
        break;
      }
      case Material::brick: {
        const FlatFrame& f = bricks_[static_cast<size_t>(obj.index)];
        if (prim < 2) {  // the front face (World::add_box puts it first)
          const Vec3d o = f.rt * org + f.offset, d = f.rt * dir;
          if (std::abs(d.z()) > 1e-12) s.t = -o.z() / d.z();
          const Vec3d p = o + s.t * d;
          const scenes::PatternPoint pp = scenes::brick_front_pattern(scene_.bricks[static_cast<size_t>(obj.index)], p.x(), p.y());
          s.albedo = pp.albedo;
          s.retro = pp.retro;
          ng = f.front_normal;
        }
        break;
      }
      case Material::prism:
        s.retro = true;
        break;
      case Material::pole:
      case Material::body:
        break;
    }
    s.normal = dir.dot(ng) > 0 ? Vec3d(-ng) : ng;
    return s;
  }

  const Vec3d& to_sun() const { return to_sun_; }
  const scenes::Lighting& lighting() const { return scene_.lighting; }

  // The procedural albedo of a query (source >= 0), band-limited to its footprint.
  float evaluate(const AlbedoQuery& q) const {
    const scenes::ProceduralAlbedo& a = q.source == 0 ? *terrain_albedo_ : *rocks_[static_cast<size_t>(q.source - 1)].albedo;
    return static_cast<float>(a.at(q.x, q.y, q.z, footprint(q.range, q.cos), q.up, caches_[static_cast<size_t>(q.source)]));
  }

 private:
  // The width of surface a pixel sees at range t where the ray meets the surface at |cos| c:
  // t·angle / sqrt(c).
  double footprint(double t, double c) const {
    if (fixed_footprint_ >= 0) return fixed_footprint_;
    return t * pixel_angle_ / std::sqrt(std::max(c, kMinFootprintCos));
  }

  const World& world_;
  const scenes::Scene& scene_;
  double pixel_angle_, fixed_footprint_;
  std::vector<FlatFrame> boards_, bricks_;
  std::vector<scenes::TagPattern> tags_;
  Vec3d to_sun_;
  const scenes::Mesh* terrain_ = nullptr;
  const scenes::ProceduralAlbedo* terrain_albedo_ = nullptr;
  std::vector<RockShade> rocks_;
  // The terrain's, then each rock's: lattice cells last visited (a Shader belongs to one thread).
  mutable std::vector<scenes::AlbedoCache> caches_;
};

// Shadow-ray origin offset off the surface: float geometry in the camera-centred frame is good to
// about 1e-7 of the distance.
double shadow_offset(double t) { return 1e-4 + 2e-6 * t; }

// Embree's packet types and calls for a packet width W (4, 8 or 16).
template <int W>
struct Packet {
  static_assert(W == 4 || W == 8 || W == 16);
  using Ray = std::conditional_t<W == 4, RTCRay4, std::conditional_t<W == 8, RTCRay8, RTCRay16>>;
  using RayHit = std::conditional_t<W == 4, RTCRayHit4, std::conditional_t<W == 8, RTCRayHit8, RTCRayHit16>>;
  static void intersect(const int* v, RTCScene s, RTCIntersectContext* c, RayHit* r) {
    if constexpr (W == 4) {
      rtcIntersect4(v, s, c, r);
    } else if constexpr (W == 8) {
      rtcIntersect8(v, s, c, r);
    } else {
      rtcIntersect16(v, s, c, r);
    }
  }
  static void occluded(const int* v, RTCScene s, RTCIntersectContext* c, Ray* r) {
    if constexpr (W == 4) {
      rtcOccluded4(v, s, c, r);
    } else if constexpr (W == 8) {
      rtcOccluded8(v, s, c, r);
    } else {
      rtcOccluded16(v, s, c, r);
    }
  }
};

// Lane i of a packet: a ray from `org` (camera-centred frame) along `dir`, unbounded.
template <class Ray>
void set_lane(Ray& r, int i, const Vec3d& org, const Vec3d& dir) {
  r.org_x[i] = static_cast<float>(org.x());
  r.org_y[i] = static_cast<float>(org.y());
  r.org_z[i] = static_cast<float>(org.z());
  r.dir_x[i] = static_cast<float>(dir.x());
  r.dir_y[i] = static_cast<float>(dir.y());
  r.dir_z[i] = static_cast<float>(dir.z());
  r.tnear[i] = 0;
  r.tfar[i] = kInf;
  r.time[i] = 0;
  r.mask[i] = 0xffffffffu;
  r.id[i] = static_cast<unsigned>(i);
  r.flags[i] = 0;
}

// Lane i of a packet, inactive: Embree's packet kernels narrower than the call (a 16-wide call
// served by 8-wide AVX2 kernels) and its coherent traversal read every lane, valid or not, and its
// debug assertions (on in Debian's build) require each to be a well-formed ray. So an inactive
// lane is an empty interval (tnear 0 > tfar -inf) on a finite ray, hitting nothing.
template <class Ray>
void clear_lane(Ray& r, int i) {
  set_lane(r, i, Vec3d::Zero(), Vec3d::UnitZ());
  r.tfar[i] = -kInf;
  r.mask[i] = 0;
}

struct PacketResult {
  float radiance[16];    // without a procedural albedo: the radiance; with one: 0 until resolved
  float irradiance[16];  // with a procedural albedo: what it multiplies (gain · (ambient + sun if lit))
  float structure[16];   // the radiance with a procedural albedo's mean for its albedo (adaptive refinement)
  unsigned geom[16];
  bool valid[16];        // the sample had a ray
  AlbedoQuery query[16];
};

template <int W>
class Tracer {
 public:
  using P = Packet<W>;

  Tracer(const World& w, const camera::RayTable& table, bool shadows)
      : world_(w), table_(table), shader_(w, pixel_angle(table.model())), shadows_(shadows) {
    rtcInitIntersectContext(&ctx_);
    ctx_.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;  // a packet holds the samples of one pixel
  }

  // Traces up to W samples; shading == false traces the same rays without any shading (bare).
  void trace(const Sample* s, int n, PacketResult& out, uint64_t& primary, uint64_t& shadow, bool shading) {
    alignas(64) int valid[W];
    alignas(64) typename P::RayHit rh;
    Vec3d org[W], dir[W];
    for (int i = 0; i < W; ++i) {
      valid[i] = 0;
      out.radiance[i] = out.irradiance[i] = 0;
      out.geom[i] = 0;
      out.query[i].source = -1;
      if (i < n && load(s[i].x, s[i].y, rh, i, org[i], dir[i])) {
        valid[i] = -1;
        ++primary;
      } else {
        clear(rh, i);
      }
      out.valid[i] = valid[i] != 0;
    }
    P::intersect(valid, world_.handle(), &ctx_, &rh);

    alignas(64) int svalid[W];
    alignas(64) typename P::Ray sr;
    float lit[W], base[W], slit[W], sbase[W];  // s: with the structure albedo (adaptive refinement)
    float elit[W];                             // a procedural albedo's: the irradiance when lit
    bool any = false;
    for (int i = 0; i < W; ++i) {
      svalid[i] = 0;
      sbase[i] = slit[i] = 0;
      if (!valid[i]) continue;
      const unsigned g = rh.hit.geomID[i];
      if (g == RTC_INVALID_GEOMETRY_ID) {
        out.radiance[i] = sbase[i] = static_cast<float>(shader_.lighting().sky_radiance);
        continue;
      }
      out.geom[i] = g + 1;
      Vec3d p, nrm;
      double cos_sun;
      if (shading) {
        const Surface su = shader_.surface(g, rh.hit.primID[i], rh.hit.u[i], rh.hit.v[i],
                                           Vec3d(rh.hit.Ng_x[i], rh.hit.Ng_y[i], rh.hit.Ng_z[i]), org[i], dir[i],
                                           rh.ray.tfar[i]);
        const float gain = su.retro ? kRetroGain : 1.0f;
        cos_sun = su.normal.dot(shader_.to_sun());
        const float ambient = static_cast<float>(shader_.lighting().sky_ambient);
        const float sun = cos_sun > 0 ? static_cast<float>(shader_.lighting().sun_irradiance * cos_sun) : 0.0f;
        if (su.query.source >= 0) {
          // The albedo comes later (resolve): the radiance is albedo × irradiance.
          out.query[i] = su.query;
          base[i] = lit[i] = 0;
          out.irradiance[i] = gain * ambient;
          elit[i] = gain * sun;
          if (!shadows_) out.irradiance[i] += elit[i];
        } else {
          base[i] = su.albedo * gain * ambient;
          lit[i] = cos_sun > 0 ? su.albedo * gain * sun : 0.0f;
          elit[i] = 0;
        }
        out.radiance[i] = base[i] + (shadows_ ? 0.0f : lit[i]);
        const float sa = su.structure_albedo < 0 ? su.albedo : su.structure_albedo;
        sbase[i] = sa * gain * ambient;
        slit[i] = sa * gain * sun;
        if (!shadows_) sbase[i] += slit[i];
        p = org[i] + su.t * dir[i];
        nrm = su.normal;
      } else {
        nrm = Vec3d(rh.hit.Ng_x[i], rh.hit.Ng_y[i], rh.hit.Ng_z[i]).normalized();
        if (nrm.dot(dir[i]) > 0) nrm = -nrm;
        cos_sun = nrm.dot(shader_.to_sun());
        p = org[i] + static_cast<double>(rh.ray.tfar[i]) * dir[i];
        lit[i] = base[i] = 0;
      }
      if (!shadows_ || cos_sun <= 0) continue;
      const Vec3d so = p + shadow_offset(rh.ray.tfar[i]) * nrm;
      svalid[i] = -1;
      set_lane(sr, i, so, shader_.to_sun());
      any = true;
      ++shadow;
    }
    if (any) {
      for (int i = 0; i < W; ++i) {
        if (!svalid[i]) clear_lane(sr, i);
      }
      P::occluded(svalid, world_.handle(), &ctx_, &sr);
      if (!shading) return;
      for (int i = 0; i < W; ++i) {
        if (svalid[i] && sr.tfar[i] >= 0) {  // occluded rays get tfar = -inf
          out.radiance[i] += lit[i];
          out.irradiance[i] += elit[i];
          sbase[i] += slit[i];
        }
      }
    }
    if (!shading) return;
    for (int i = 0; i < W; ++i) out.structure[i] = sbase[i];
  }

  const Shader& shader() const { return shader_; }

  // The pixel-centre rays of up to W pixels (x0 .. x0+n-1 of row y), as one coherent packet:
  // object ids and exact ranges. shading == false: the same rays, bare (no surface evaluation).
  void centres(int x0, int y, int n, float* depth, uint16_t* id, uint64_t& rays, bool shading) {
    alignas(64) int valid[W];
    alignas(64) typename P::RayHit rh;
    Vec3d org[W], dir[W];
    for (int i = 0; i < W; ++i) {
      valid[i] = 0;
      if (i < n) {
        depth[i] = kInf;
        id[i] = 0;
      }
      if (i < n && load(x0 + i, y, rh, i, org[i], dir[i])) {
        valid[i] = -1;
        ++rays;
      } else {
        clear(rh, i);
      }
    }
    P::intersect(valid, world_.handle(), &ctx_, &rh);
    if (!shading) return;
    for (int i = 0; i < n; ++i) {
      const unsigned g = rh.hit.geomID[i];
      if (!valid[i] || g == RTC_INVALID_GEOMETRY_ID) continue;
      const Surface su = shader_.surface(g, rh.hit.primID[i], rh.hit.u[i], rh.hit.v[i],
                                         Vec3d(rh.hit.Ng_x[i], rh.hit.Ng_y[i], rh.hit.Ng_z[i]), org[i], dir[i],
                                         rh.ray.tfar[i], false);
      depth[i] = static_cast<float>(su.t);
      id[i] = world_.object(g).id;
    }
  }

 private:
  // The exact ray of pixel (x, y) into lane i, camera-centred; false where the model has none.
  bool load(double x, double y, typename P::RayHit& rh, int i, Vec3d& org, Vec3d& dir) const {
    camera::Ray ray;
    if (!table_.lookup(x, y, ray)) return false;
    org = ray.origin - world_.origin();
    dir = ray.direction;
    set_lane(rh.ray, i, org, dir);
    rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
    return true;
  }

  static void clear(typename P::RayHit& rh, int i) {
    clear_lane(rh.ray, i);
    rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
  }

  const World& world_;
  const camera::RayTable& table_;
  Shader shader_;
  bool shadows_;
  RTCIntersectContext ctx_;
};

int grid_size(int spp) { return static_cast<int>(std::ceil(std::sqrt(static_cast<double>(spp)) - 1e-9)); }

void check_options(const camera::CameraModel& m, const RenderOptions& o) {
  if (!m.has_size()) throw std::invalid_argument("the camera model has no image size");
  if (o.spp < 1 || o.spp > 1024) throw std::invalid_argument("spp must be from 1 to 1024");
  if (o.threads < 0) throw std::invalid_argument("threads must be 0 (all cores) or more");
  if (o.packet_width != 0 && o.packet_width != 4 && o.packet_width != 8 && o.packet_width != 16) {
    throw std::invalid_argument("packet width must be 0 (the device's native width), 4, 8 or 16");
  }
  const AutoExposure& a = o.auto_exposure;
  if (a.enabled) {
    if (!(a.percentile > 0 && a.percentile <= 1)) throw std::invalid_argument("auto-exposure percentile must be in (0, 1]");
    if (!(a.target > 0 && a.target <= 1)) throw std::invalid_argument("auto-exposure target must be in (0, 1]");
    if (a.preview_samples < 1 || a.preview_samples > 1000000) {
      throw std::invalid_argument("auto-exposure preview_samples must be from 1 to 1000000");
    }
    if (a.frame && !a.frame->has_size()) throw std::invalid_argument("the auto-exposure frame has no image size");
  }
}

// A pixel's sample until its procedural albedo is resolved.
struct SampleRecord {
  float radiance, irradiance;
  int quadrant;  // of the pixel: 0..3 (x >= half | y >= half << 1)
  int group;
  AlbedoQuery query;
};

// Procedural albedo is evaluated once per quadrant of a pixel and object: at the centroid of the
// quadrant's samples on that object (their mean point, range, incidence and up), band-limited to
// the pixel's footprint there, and the quadrant's samples take it. The albedo is band-limited to the
// footprint, so it barely varies within a quarter of a pixel, and the pixel still integrates it
// over four points; geometry, shadows and every other material keep one evaluation per sample.
// It costs a quarter of the evaluations at 16 spp. The records are summed in sample order, so the
// pixel does not depend on the packet width.
double resolve_pixel(const Shader& shader, SampleRecord* rec, int n) {
  constexpr int kMaxGroups = 16;
  struct Group {
    int source, quadrant, count;
    double x, y, z, range, cos, up;
    float albedo;
  };
  Group groups[kMaxGroups];
  int ng = 0;
  for (int i = 0; i < n; ++i) {
    SampleRecord& r = rec[i];
    r.group = -1;
    if (r.query.source < 0) continue;
    int g = 0;
    while (g < ng && (groups[g].source != r.query.source || groups[g].quadrant != r.quadrant)) ++g;
    if (g == ng) {
      if (ng == kMaxGroups) continue;  // more objects than groups: evaluated alone below
      groups[ng++] = {r.query.source, r.quadrant, 0, 0, 0, 0, 0, 0, 0, 0.0f};
    }
    Group& gr = groups[g];
    ++gr.count;
    gr.x += r.query.x, gr.y += r.query.y, gr.z += r.query.z;
    gr.range += r.query.range, gr.cos += r.query.cos, gr.up += r.query.up;
    r.group = g;
  }
  for (int g = 0; g < ng; ++g) {
    Group& gr = groups[g];
    const double c = 1.0 / gr.count;
    gr.albedo = shader.evaluate({gr.source, gr.x * c, gr.y * c, gr.z * c, gr.range * c, gr.cos * c, gr.up * c});
  }
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    const SampleRecord& r = rec[i];
    if (r.query.source < 0) {
      sum += r.radiance;
    } else {
      const float albedo = r.group >= 0 ? groups[r.group].albedo : shader.evaluate(r.query);
      sum += albedo * r.irradiance;
    }
  }
  return sum;
}

template <class RowFn>
void for_rows(int height, int threads, RowFn&& fn) {
  tbb::task_arena arena(threads > 0 ? threads : tbb::task_arena::automatic);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, height, 2), [&](const tbb::blocked_range<int>& r) {
      for (int y = r.begin(); y < r.end(); ++y) fn(y);
    });
  });
}

// Renders rows with packets of W rays. The samples, their order and the sums over them do not
// depend on W: a pixel's samples are traced W at a time, in order.
template <int W>
void render_rows(const World& world, const camera::RayTable& table, const RenderOptions& o, Frame& f,
                 std::atomic<uint64_t>& primary, std::atomic<uint64_t>& shadow, std::atomic<uint64_t>& refined) {
  const int w = f.width, h = f.height;
  const CounterRng rng(stream_key(o.seed, o.item, "render/samples"));
  const int k = grid_size(o.spp);
  // Edge pixels: a grid twice as fine, at most 32 × 32 (the stratifier's limit).
  const int k2 = std::min(2 * k, kMaxGrid);
  std::atomic<int> rows_done{0};
  std::mutex progress_mutex;

  for_rows(h, o.threads, [&](int y) {
    Tracer<W> tracer(world, table, o.shadows);
    std::vector<Sample> samples(static_cast<size_t>(std::max(o.spp, k2 * k2)));
    std::vector<SampleRecord> records(static_cast<size_t>(o.spp + k2 * k2));
    uint64_t np = 0, ns = 0, nr = 0;
    PacketResult res;
    for (int x = 0; x < w; ++x) {
      const size_t pix = static_cast<size_t>(y) * w + x;
      int total = 0;
      // Lane i of the packet just traced, samples[b + i], into the next record.
      auto record = [&](int b, int i) {
        const Sample& sa = samples[static_cast<size_t>(b + i)];
        SampleRecord& r = records[static_cast<size_t>(total++)];
        r.radiance = res.radiance[i];
        r.irradiance = res.irradiance[i];
        r.quadrant = (sa.x - (x - 0.5) >= 0.5 ? 1 : 0) | (sa.y - (y - 0.5) >= 0.5 ? 2 : 0);
        r.query = res.query[i];
      };
      const int n = stratified(rng, pix, 0, k, o.spp, x, y, samples.data());
      float lo = kInf, hi = -kInf;
      unsigned first_geom = 0;
      bool mixed = false;
      for (int b = 0; b < n; b += W) {
        const int m = std::min(W, n - b);
        tracer.trace(&samples[static_cast<size_t>(b)], m, res, np, ns, true);
        for (int i = 0; i < m; ++i) {
          record(b, i);
          lo = std::min(lo, res.structure[i]);
          hi = std::max(hi, res.structure[i]);
          if (b + i == 0) first_geom = res.geom[i];
          mixed = mixed || res.geom[i] != first_geom;
        }
      }
      // An edge: different objects, or a spread beyond texture-level variation (procedural
      // texture divided out: shadows, creases and board patterns refine, ground texture does not).
      if (o.adaptive && (mixed || hi - lo > 0.02f + 0.15f * hi)) {
        const int extra = stratified(rng, pix, 1, k2, k2 * k2, x, y, samples.data());
        for (int b = 0; b < extra; b += W) {
          const int m = std::min(W, extra - b);
          tracer.trace(&samples[static_cast<size_t>(b)], m, res, np, ns, true);
          for (int i = 0; i < m; ++i) record(b, i);
        }
        ++nr;
      }
      f.radiance[pix] = static_cast<float>(resolve_pixel(tracer.shader(), records.data(), total) / total);
    }
    const size_t row = static_cast<size_t>(y) * w;
    for (int x = 0; x < w; x += W) {
      tracer.centres(x, y, std::min(W, w - x), &f.depth[row + static_cast<size_t>(x)], &f.ids[row + static_cast<size_t>(x)], np, true);
    }
    primary += np;
    shadow += ns;
    refined += nr;
    const int done = ++rows_done;
    if (o.progress && (done % 16 == 0 || done == h)) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      o.progress(static_cast<double>(done) / h);
    }
  });
}

template <int W>
uint64_t bare_rows(const World& world, const camera::RayTable& table, const RenderOptions& o, int w, int h) {
  const CounterRng rng(stream_key(o.seed, o.item, "render/samples"));
  const int k = grid_size(o.spp);
  std::atomic<uint64_t> rays{0};
  for_rows(h, o.threads, [&](int y) {
    Tracer<W> tracer(world, table, o.shadows);
    std::vector<Sample> samples(static_cast<size_t>(o.spp));
    uint64_t np = 0, ns = 0;
    PacketResult res;
    for (int x = 0; x < w; ++x) {
      const size_t pix = static_cast<size_t>(y) * w + x;
      const int n = stratified(rng, pix, 0, k, o.spp, x, y, samples.data());
      for (int b = 0; b < n; b += W) tracer.trace(&samples[static_cast<size_t>(b)], std::min(W, n - b), res, np, ns, false);
    }
    float depth[W];
    uint16_t id[W];
    for (int x = 0; x < w; x += W) tracer.centres(x, y, std::min(W, w - x), depth, id, np, false);
    rays += np + ns;
  });
  return rays;
}

// Calls fn.template operator()<W>() with the packet width of the options (0: the device's native one).
template <class Fn>
decltype(auto) with_packet_width(const World& world, const RenderOptions& o, Fn&& fn) {
  switch (o.packet_width == 0 ? world.packet_width() : o.packet_width) {
    case 4:
      return fn.template operator()<4>();
    case 8:
      return fn.template operator()<8>();
    default:
      return fn.template operator()<16>();
  }
}

// The preview of metered_exposure: the frame split into nx × ny equal blocks (nx / ny close to the
// frame's aspect, nx · ny close to preview_samples), one ray through each block's centre, shaded
// as the render shades (shadows as the options say); the radiance of the rays that exist.
template <int W>
std::vector<float> preview(const World& world, const camera::RayTable& table, const RenderOptions& o) {
  const camera::CameraModel& m = table.model();
  const double n = o.auto_exposure.preview_samples;
  const int nx = std::clamp(static_cast<int>(std::lround(std::sqrt(n * m.width / m.height))), 1, m.width);
  const int ny = std::clamp(static_cast<int>(std::lround(n / nx)), 1, m.height);
  Tracer<W> tracer(world, table, o.shadows);
  std::vector<float> values;
  values.reserve(static_cast<size_t>(nx) * ny);
  Sample batch[W];
  int k = 0;
  PacketResult res;
  uint64_t np = 0, ns = 0;
  auto flush = [&] {
    tracer.trace(batch, k, res, np, ns, true);
    for (int i = 0; i < k; ++i) {
      if (!res.valid[i]) continue;
      // One ray per block: a quadrant of one sample, its albedo at its own point.
      SampleRecord r{res.radiance[i], res.irradiance[i], 0, -1, res.query[i]};
      values.push_back(static_cast<float>(resolve_pixel(tracer.shader(), &r, 1)));
    }
    k = 0;
  };
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      batch[k++] = {(i + 0.5) * m.width / nx - 0.5, (j + 0.5) * m.height / ny - 0.5};
      if (k == W) flush();
    }
  }
  if (k > 0) flush();
  return values;
}

}  // namespace

double metered_exposure(const World& world, const camera::CameraModel& frame, const RenderOptions& o) {
  check_options(frame, o);
  const camera::RayTable table(frame);
  std::vector<float> v = with_packet_width(world, o, [&]<int W>() { return preview<W>(world, table, o); });
  if (v.empty()) return o.sensor.exposure;  // a model without a single ray: nothing to meter
  // The nearest-rank quantile: the smallest value with at least `percentile` of them at or below.
  const size_t rank = static_cast<size_t>(std::ceil(o.auto_exposure.percentile * static_cast<double>(v.size())));
  const size_t idx = std::clamp<size_t>(rank, 1, v.size()) - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(idx), v.end());
  const double level = v[idx];
  if (!(level > 0)) return o.sensor.exposure;  // a black preview: nothing to meter
  const double steps = std::round(kExposureStepsPerStop * std::log2(o.auto_exposure.target / level));
  return std::exp2(std::clamp(steps, -40.0 * kExposureStepsPerStop, 40.0 * kExposureStepsPerStop) / kExposureStepsPerStop);
}

SurfaceProbe probe_surface(const World& world, const Vec3d& origin_in_site, const Vec3d& direction, double footprint_m) {
  if (!(footprint_m >= 0) || !std::isfinite(footprint_m)) throw std::invalid_argument("probe_surface: footprint must be >= 0");
  const Vec3d dir = direction.normalized();
  if (!dir.allFinite() || !origin_in_site.allFinite()) throw std::invalid_argument("probe_surface: bad ray");
  const Vec3d org = origin_in_site - world.origin();
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  rh.ray.org_x = static_cast<float>(org.x());
  rh.ray.org_y = static_cast<float>(org.y());
  rh.ray.org_z = static_cast<float>(org.z());
  rh.ray.dir_x = static_cast<float>(dir.x());
  rh.ray.dir_y = static_cast<float>(dir.y());
  rh.ray.dir_z = static_cast<float>(dir.z());
  rh.ray.tnear = 0;
  rh.ray.tfar = kInf;
  rh.ray.time = 0;
  rh.ray.mask = 0xffffffffu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(world.handle(), &ctx, &rh);
  SurfaceProbe p;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return p;
  const Shader shader(world, 0.0, footprint_m);
  const Surface su = shader.surface(rh.hit.geomID, rh.hit.primID, rh.hit.u, rh.hit.v,
                                    Vec3d(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z), org, dir, rh.ray.tfar);
  p.hit = true;
  p.id = world.object(rh.hit.geomID).id;
  p.range = su.t;
  p.point = origin_in_site + su.t * dir;
  p.albedo = su.query.source >= 0 ? shader.evaluate(su.query) : su.albedo;
  return p;
}

Frame render_frame(const World& world, const camera::CameraModel& model, const RenderOptions& o) {
  check_options(model, o);
  const camera::RayTable table(model);
  const int w = model.width, h = model.height;
  Frame f;
  f.width = w;
  f.height = h;
  f.radiance.assign(static_cast<size_t>(w) * h, 0);
  f.depth.assign(static_cast<size_t>(w) * h, kInf);
  f.ids.assign(static_cast<size_t>(w) * h, 0);
  std::atomic<uint64_t> primary{0}, shadow{0}, refined{0};
  with_packet_width(world, o, [&]<int W>() { render_rows<W>(world, table, o, f, primary, shadow, refined); });
  f.primary_rays = primary;
  f.shadow_rays = shadow;
  f.refined_pixels = refined;
  SensorSpec sensor = o.sensor;
  if (o.auto_exposure.enabled) {
    sensor.exposure = metered_exposure(world, o.auto_exposure.frame ? *o.auto_exposure.frame : model, o);
    f.auto_exposed = true;
  }
  f.exposure = sensor.exposure;
  f.image = expose(f.radiance, w, h, sensor, stream_key(o.seed, o.item, "sensor"));
  return f;
}

uint64_t trace_bare(const World& world, const camera::CameraModel& model, const RenderOptions& o) {
  check_options(model, o);
  const camera::RayTable table(model);
  return with_packet_width(world, o, [&]<int W>() { return bare_rows<W>(world, table, o, model.width, model.height); });
}

}  // namespace mastsim::render
