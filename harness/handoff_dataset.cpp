#include "harness/handoff_dataset.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <tuple>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "camera/move.hpp"
#include "core/error.hpp"
#include "core/random.hpp"
#include "render/truth.hpp"

namespace mastsim::harness {

using camera::CameraModel;
using camera::Vec2d;
using geometry::Vec3d;
using nlohmann::json;

Clicks parse_clicks(const std::string& name) {
  if (name == "integer") return Clicks::integer;
  if (name == "detected") return Clicks::detected;
  if (name == "exact") return Clicks::exact;
  throw InputError("--clicks", 0, "", "'" + name + "' is not integer, detected or exact");
}

std::string clicks_name(Clicks c) {
  switch (c) {
    case Clicks::integer: return "integer";
    case Clicks::detected: return "detected";
    case Clicks::exact: return "exact";
  }
  return "integer";
}

render::RenderOptions depth_probe_options() {
  render::RenderOptions o;
  o.spp = 1;
  o.adaptive = false;
  o.shadows = false;
  o.threads = 1;
  o.sensor.noise = false;
  return o;
}

namespace handoff_dataset_detail {

struct Point {
  Vec3d xyz = Vec3d::Zero();  // site frame
  uint16_t id = 0;            // object id at the ray (0: sky)
};

// What the exact ray of an image point sees: a one-pixel subframe whose pixel centre is the
// point, rendered for its pixel-centre depth and id.
std::optional<Point> seen_along(const render::World& world, const CameraModel& model, const Vec2d& px) {
  const auto ray = camera::unproject(model, px);
  if (!ray) return std::nullopt;
  const render::Frame f = render::render_frame(world, camera::subframe(model, px.x(), px.y(), 1, 1), depth_probe_options());
  if (!std::isfinite(f.depth[0])) return std::nullopt;
  return Point{ray->origin + static_cast<double>(f.depth[0]) * ray->direction, f.ids[0]};
}

// The same for an integer pixel, read from the rendered frame (the same pixel-centre ray).
std::optional<Point> seen_at_pixel(const CameraModel& model, const render::Frame& f, int x, int y) {
  const size_t k = static_cast<size_t>(y) * f.width + x;
  if (!std::isfinite(f.depth[k])) return std::nullopt;
  const auto ray = camera::unproject(model, Vec2d(x, y));
  if (!ray) return std::nullopt;
  return Point{ray->origin + static_cast<double>(f.depth[k]) * ray->direction, f.ids[k]};
}

bool inside(const Vec2d& q, int w, int h, double margin) {
  return q.x() >= margin - 0.5 && q.y() >= margin - 0.5 && q.x() <= w - 0.5 - margin && q.y() <= h - 0.5 - margin;
}

// Occluding edges: neighbours whose pixel-centre ranges jump by more than 3 % (or sky beside a
// surface). A smooth surface, even foreshortened, changes range by well under 1 % per pixel
// (the terrain at 10 m seen by the Navcam: 0.4 %).
std::vector<uint8_t> occluding_edges(const render::Frame& f) {
  std::vector<uint8_t> e(static_cast<size_t>(f.width) * f.height, 0);
  auto jump = [](float a, float b) {
    const bool fa = std::isfinite(a), fb = std::isfinite(b);
    if (fa != fb) return true;
    if (!fa) return false;
    return std::abs(a - b) > 0.03f * std::min(a, b);
  };
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      const size_t k = static_cast<size_t>(y) * f.width + x;
      if (x + 1 < f.width && jump(f.depth[k], f.depth[k + 1])) e[k] = e[k + 1] = 1;
      if (y + 1 < f.height && jump(f.depth[k], f.depth[k + f.width])) e[k] = e[k + f.width] = 1;
    }
  return e;
}

double edge_distance(const std::vector<uint8_t>& edges, int w, int h, const Vec2d& q) {
  const int r = static_cast<int>(kEdgeSearchPx);
  const int cx = static_cast<int>(std::lround(q.x())), cy = static_cast<int>(std::lround(q.y()));
  double best = kEdgeSearchPx;
  for (int y = std::max(0, cy - r); y <= std::min(h - 1, cy + r); ++y)
    for (int x = std::max(0, cx - r); x <= std::min(w - 1, cx + r); ++x)
      if (edges[static_cast<size_t>(y) * w + x]) best = std::min(best, (Vec2d(x, y) - q).norm());
  return best;
}

// Standard deviation of the DN over the kTextureWindow² window at the nearest pixel (clipped).
double texture_measure(const render::Frame& f, const Vec2d& q) {
  const int r = kTextureWindow / 2;
  const int cx = static_cast<int>(std::lround(q.x())), cy = static_cast<int>(std::lround(q.y()));
  double s = 0, s2 = 0;
  int n = 0;
  for (int y = std::max(0, cy - r); y <= std::min(f.height - 1, cy + r); ++y)
    for (int x = std::max(0, cx - r); x <= std::min(f.width - 1, cx + r); ++x) {
      const double v = f.image.dn[static_cast<size_t>(y) * f.width + x];
      s += v;
      s2 += v * v;
      ++n;
    }
  if (n < 2) return 0;
  const double m = s / n;
  return std::sqrt(std::max(0.0, s2 / n - m * m));
}

// A bright tape's centroid near `guess`: Otsu's threshold in a window of `radius` px, the
// connected blob nearest the guess, its background-subtracted intensity centroid (OpenCV).
std::optional<Vec2d> tape_centroid(const render::Frame& f, const Vec2d& guess, double radius) {
  const int r = static_cast<int>(std::ceil(radius));
  const int cx = static_cast<int>(std::lround(guess.x())), cy = static_cast<int>(std::lround(guess.y()));
  const int x0 = cx - r, y0 = cy - r, n = 2 * r + 1;
  if (x0 < 0 || y0 < 0 || x0 + n > f.width || y0 + n > f.height) return std::nullopt;
  cv::Mat win(n, n, CV_32F);
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) win.at<float>(y, x) = f.image.dn[static_cast<size_t>(y0 + y) * f.width + x0 + x];
  double lo, hi;
  cv::minMaxLoc(win, &lo, &hi);
  if (!(hi > lo)) return std::nullopt;
  cv::Mat u8;
  win.convertTo(u8, CV_8U, 255.0 / (hi - lo), -lo * 255.0 / (hi - lo));
  cv::Mat bin;
  cv::threshold(u8, bin, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  cv::Mat labels, stats, centroids;
  const int count = cv::connectedComponentsWithStats(bin, labels, stats, centroids, 8, CV_32S);
  int best = -1;
  double best_d = 1e300;
  for (int c = 1; c < count; ++c) {
    const double d = std::hypot(centroids.at<double>(c, 0) - r, centroids.at<double>(c, 1) - r);
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  if (best < 0) return std::nullopt;
  double bg = 0;
  int nb = 0;
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x)
      if (labels.at<int>(y, x) == 0) {
        bg += win.at<float>(y, x);
        ++nb;
      }
  bg = nb > 0 ? bg / nb : lo;
  cv::Mat weights(n, n, CV_64F, cv::Scalar(0));
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x)
      if (labels.at<int>(y, x) == best) weights.at<double>(y, x) = std::max(0.0, win.at<float>(y, x) - bg);
  const cv::Moments m = cv::moments(weights, false);
  if (!(m.m00 > 0)) return std::nullopt;
  return Vec2d(x0 + m.m10 / m.m00, y0 + m.m01 / m.m00);
}

json point_json(const Vec2d& p) { return json::array({p.x(), p.y()}); }

}  // namespace handoff_dataset_detail

HandoffTargets choose_handoff_targets(const render::World& world, const scenes::Scene& s,
                                      const scenes::HandoffSpec& spec, const scenes::PlanItem& item,
                                      size_t index, uint64_t seed, Clicks clicks,
                                      const std::map<std::string, HandoffView>& views, double aim_px) {
  namespace d = handoff_dataset_detail;
  const HandoffView& L = views.at(spec.from + "_left");
  const HandoffView& R = views.at(spec.from + "_right");
  const std::vector<std::string> next = {spec.to + "_left", spec.to + "_right"};
  const int W = L.frame->width, H = L.frame->height;
  const geometry::Rigid3 rover_from_site = s.rover.site_from_rover.inverse();
  HandoffTargets out;
  std::map<std::string, std::vector<uint8_t>> edges;
  for (const std::string& c : next) edges[c] = d::occluding_edges(*views.at(c).frame);

  // One target: its current points, then its truth rows.
  auto add = [&](const std::string& id, const std::string& kind, const Vec2d& left, const Vec2d& right, const Vec3d& p) {
    out.targets.push_back({{"target", id}, {"kind", kind}, {"left", d::point_json(left)}, {"right", d::point_json(right)}});
    const Vec3d cl = L.model.c();
    for (const std::string& c : next) {
      const HandoffView& v = views.at(c);
      const auto q = camera::project(v.model, p);
      const bool in_frame = q && d::inside(*q, v.frame->width, v.frame->height, 0);
      const bool visible = in_frame && !render::occluded(world, v.model.c(), p, 0.005);
      const Vec3d a = (p - cl).normalized(), b = (p - v.model.c()).normalized();
      json row = {{"target", id},
                  {"camera", c},
                  {"uv", q ? d::point_json(*q) : json()},
                  {"xyz", json::array({0, 0, 0})},
                  {"range_m", (p - v.model.c()).norm()},
                  {"texture", in_frame ? d::texture_measure(*v.frame, *q) : 0.0},
                  {"edge_px", in_frame ? d::edge_distance(edges[c], v.frame->width, v.frame->height, *q) : 0.0},
                  {"view_change_deg", std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * 180 / camera::kPi},
                  {"visible", visible}};
      const Vec3d pr = rover_from_site * p;
      row["xyz"] = json::array({pr.x(), pr.y(), pr.z()});
      out.truth.push_back(std::move(row));
    }
  };

  // The bricks' tapes seen by both current cameras.
  const std::vector<scenes::Feature> features = scenes::scene_features(s);
  std::vector<scenes::Feature> tapes;
  for (const scenes::Feature& f : features) {
    if (f.kind != "tape") continue;
    for (const scenes::Brick& b : s.bricks)
      if (f.id.rfind(b.name + "/tape/", 0) == 0) tapes.push_back(f);
  }
  const auto tl = render::feature_truth(world, L.model, tapes);
  const auto tr = render::feature_truth(world, R.model, tapes);
  // A person clicks a tape's centre in each camera: the aim's error, then the integer pixel. The
  // draws of tape k in camera j (0, 1: the current left and right; 2, 3: the next) are normals
  // 2·(4k + j) and 2·(4k + j) + 1 of the item's stream.
  const CounterRng aim_rng(stream_key(seed, index, "handoff/aim"));
  const auto person_click = [&](const Vec2d& uv, size_t k, int j) {
    const uint64_t n = 2 * (4 * k + static_cast<uint64_t>(j));
    return Vec2d((uv + aim_px * Vec2d(aim_rng.normal(n), aim_rng.normal(n + 1))).array().round());
  };
  std::vector<std::vector<render::FeatureTruth>> tn;
  for (const std::string& c : next) tn.push_back(render::feature_truth(world, views.at(c).model, tapes));
  for (size_t k = 0; k < tapes.size(); ++k) {
    const double margin = 30;
    if (!tl[k].visible || !tr[k].visible || !d::inside(tl[k].uv, W, H, margin) || !d::inside(tr[k].uv, W, H, margin)) continue;
    const scenes::Brick* brick = nullptr;
    for (const scenes::Brick& b : s.bricks)
      if (tapes[k].id.rfind(b.name + "/", 0) == 0) brick = &b;
    Vec2d left = tl[k].uv, right = tr[k].uv;
    Vec3d p = tapes[k].xyz;
    if (clicks == Clicks::integer) {
      left = person_click(left, k, 0);
      right = person_click(right, k, 1);
      if (!d::inside(left, W, H, 0) || !d::inside(right, W, H, 0)) continue;
      const auto seen = d::seen_at_pixel(L.model, *L.frame, static_cast<int>(left.x()), static_cast<int>(left.y()));
      if (!seen) continue;
      p = seen->xyz;
    } else if (clicks == Clicks::detected) {
      // The blob's size in pixels: the tape's diameter at its range.
      const auto px_per_m = [&](const CameraModel& m, const Vec3d& x) {
        const auto a = camera::project(m, x), b = camera::project(m, x + 0.01 * (x - m.c()).cross(Vec3d::UnitZ()).normalized());
        return a && b ? (*b - *a).norm() / 0.01 : 0.0;
      };
      const double rl = 1.5 * brick->tape_diameter * px_per_m(L.model, tapes[k].xyz) + 4;
      const double rr = 1.5 * brick->tape_diameter * px_per_m(R.model, tapes[k].xyz) + 4;
      const auto dl = d::tape_centroid(*L.frame, left, rl), dr = d::tape_centroid(*R.frame, right, rr);
      if (!dl || !dr) continue;
      left = *dl;
      right = *dr;
      const auto seen = d::seen_along(world, L.model, left);
      if (!seen) continue;
      p = seen->xyz;
    }
    add(item.id + "/" + tapes[k].id, "tape", left, right, p);
    // The paper's reference: the person's click on the tape in each next camera that sees it.
    for (size_t j = 0; j < next.size(); ++j) {
      const HandoffView& v = views.at(next[j]);
      if (!tn[j][k].visible || !d::inside(tn[j][k].uv, v.frame->width, v.frame->height, 0)) continue;
      const Vec2d c = clicks == Clicks::exact ? tn[j][k].uv : person_click(tn[j][k].uv, k, static_cast<int>(2 + j));
      out.person_clicks.push_back({{"target", item.id + "/" + tapes[k].id}, {"camera", next[j]}, {"uv", d::point_json(c)}});
    }
  }

  // Points on rocks and on the terrain, sampled in the current-left image.
  const CounterRng rng(stream_key(seed, index, "handoff/targets"));
  const double margin = 40;
  for (const auto& [kind, wanted, material, stream] :
       {std::tuple<std::string, int, render::Material, uint64_t>{"rock", spec.rock_points, render::Material::rock, 1},
        std::tuple<std::string, int, render::Material, uint64_t>{"terrain", spec.terrain_points, render::Material::terrain, 2}}) {
    int found = 0;
    for (int attempt = 0; attempt < 4000 && found < wanted; ++attempt) {
      const double ux = margin + (W - 1 - 2 * margin) * rng.uniform(stream, static_cast<uint64_t>(attempt), 0);
      const double uy = margin + (H - 1 - 2 * margin) * rng.uniform(stream, static_cast<uint64_t>(attempt), 1);
      Vec2d left(std::round(ux), std::round(uy));
      std::optional<d::Point> seen;
      if (clicks == Clicks::exact) {
        left = Vec2d(ux, uy);
        seen = d::seen_along(world, L.model, left);
      } else {
        seen = d::seen_at_pixel(L.model, *L.frame, static_cast<int>(left.x()), static_cast<int>(left.y()));
      }
      if (!seen || seen->id == 0 || world.object(seen->id - 1u).material != material) continue;
      const auto qr = camera::project(R.model, seen->xyz);
      if (!qr || !d::inside(*qr, W, H, margin) || render::occluded(world, R.model.c(), seen->xyz, 0.005)) continue;
      const Vec2d right = clicks == Clicks::exact ? *qr : Vec2d(qr->array().round());
      add(item.id + "/" + kind + "/" + std::to_string(found), kind, left, right, seen->xyz);
      ++found;
    }
  }
  return out;
}

}  // namespace mastsim::harness
