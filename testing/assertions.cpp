#include "testing/assertions.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <sstream>
#include <string_view>

#include "io/image_io.hpp"

namespace mastsim::testing {
namespace assertions_detail {

// Numbers in messages: enough digits to see a sub-pixel or sub-millimetre error.
std::string num(double v, int digits = 4) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}
std::string xy(const camera::Vec2d& p) { return "(" + num(p.x(), 6) + ", " + num(p.y(), 6) + ")"; }
std::string xyz(const geometry::Vec3d& p) {
  return "(" + num(p.x(), 6) + ", " + num(p.y(), 6) + ", " + num(p.z(), 6) + ")";
}

// At most this many items of a list are named in a message; the rest are counted.
constexpr size_t kListed = 5;

// Rotation angle of a rotation matrix, accurate near 0 and π (atan2 of |sin| and cos parts).
double rotation_angle(const geometry::Mat3d& r) {
  const geometry::Vec3d axis_sin(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
  return std::atan2(0.5 * axis_sin.norm(), 0.5 * (r.trace() - 1.0));
}

}  // namespace assertions_detail

using assertions_detail::num;
using assertions_detail::xy;
using assertions_detail::xyz;

::testing::AssertionResult PixelNearFeature(const View& view, const std::string& feature_id, const camera::Vec2d& uv,
                                            double tolerance_px) {
  const render::FeatureTruth* t = view.feature(feature_id);
  if (!t) return ::testing::AssertionFailure() << "the scene has no feature \"" << feature_id << "\"";
  if (!t->projects) {
    return ::testing::AssertionFailure() << "feature " << feature_id << " does not project into the view (behind the camera)";
  }
  const camera::Vec2d d = uv - t->uv;
  const double e = d.norm();
  if (e <= tolerance_px) {
    return ::testing::AssertionSuccess() << "pixel " << xy(uv) << " is " << num(e) << " px from " << feature_id;
  }
  auto r = ::testing::AssertionFailure();
  r << "pixel " << xy(uv) << " is " << num(e) << " px from the projection " << xy(t->uv) << " of " << feature_id
    << " (tolerance " << num(tolerance_px) << " px): off by (" << num(d.x()) << ", " << num(d.y()) << ") px";
  if (!t->visible) r << "; note: the feature is " << (t->in_frame ? "occluded or facing away" : "outside the frame");
  return r;
}

DetectionReport match_detections(const std::vector<camera::Vec2d>& detections,
                                 const std::vector<render::FeatureTruth>& truth, double match_radius_px) {
  struct Candidate {
    double d;
    size_t det, tru;
  };
  std::vector<Candidate> candidates;
  for (size_t i = 0; i < detections.size(); ++i) {
    for (size_t j = 0; j < truth.size(); ++j) {
      if (!truth[j].projects) continue;
      const double d = (detections[i] - truth[j].uv).norm();
      if (d <= match_radius_px) candidates.push_back({d, i, j});
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.d != b.d) return a.d < b.d;
    return a.tru != b.tru ? a.tru < b.tru : a.det < b.det;
  });
  std::vector<bool> det_used(detections.size()), tru_used(truth.size());
  DetectionReport r;
  for (const Candidate& c : candidates) {
    if (det_used[c.det] || tru_used[c.tru]) continue;
    det_used[c.det] = tru_used[c.tru] = true;
    r.matched.push_back({c.det, c.tru, c.d});
  }
  std::sort(r.matched.begin(), r.matched.end(),
            [](const DetectionReport::Pair& a, const DetectionReport::Pair& b) { return a.truth < b.truth; });
  double sum2 = 0;
  for (const auto& p : r.matched) {
    sum2 += p.error_px * p.error_px;
    r.max_px = std::max(r.max_px, p.error_px);
  }
  if (!r.matched.empty()) r.rms_px = std::sqrt(sum2 / static_cast<double>(r.matched.size()));
  for (size_t j = 0; j < truth.size(); ++j) {
    if (!tru_used[j]) r.missed.push_back(j);
  }
  for (size_t i = 0; i < detections.size(); ++i) {
    if (!det_used[i]) r.spurious.push_back(i);
  }
  return r;
}

::testing::AssertionResult DetectionsMatchTruth(const std::vector<camera::Vec2d>& detections,
                                                const std::vector<render::FeatureTruth>& truth,
                                                const DetectionTolerance& tol) {
  const DetectionReport r = match_detections(detections, truth, tol.match_radius_px);
  const bool ok = static_cast<int>(r.missed.size()) <= tol.max_missed &&
                  static_cast<int>(r.spurious.size()) <= tol.max_spurious && r.rms_px <= tol.max_rms_px;
  std::ostringstream m;
  m << r.matched.size() << " of " << truth.size() << " truth features matched within " << num(tol.match_radius_px)
    << " px by " << detections.size() << " detections; rms " << num(r.rms_px) << " px (allowed " << num(tol.max_rms_px)
    << "), max " << num(r.max_px) << " px; missed " << r.missed.size() << " (allowed " << tol.max_missed
    << "), spurious " << r.spurious.size() << " (allowed " << tol.max_spurious << ")";
  if (ok) return ::testing::AssertionSuccess() << m.str();
  // Where: the worst matches, the missed features and the spurious detections, by name and pixel.
  std::vector<DetectionReport::Pair> worst = r.matched;
  std::stable_sort(worst.begin(), worst.end(), [](const auto& a, const auto& b) { return a.error_px > b.error_px; });
  if (r.rms_px > tol.max_rms_px) {
    m << "\n  worst matches:";
    for (size_t k = 0; k < std::min(worst.size(), assertions_detail::kListed); ++k) {
      const auto& p = worst[k];
      const camera::Vec2d d = detections[p.detection] - truth[p.truth].uv;
      m << "\n    " << truth[p.truth].feature.id << " at " << xy(truth[p.truth].uv) << ": detection "
        << xy(detections[p.detection]) << " off by " << num(p.error_px) << " px (" << num(d.x()) << ", " << num(d.y()) << ")";
    }
  }
  const auto list = [&m](const char* what, const std::vector<size_t>& idx, auto describe) {
    if (idx.empty()) return;
    m << "\n  " << what << ":";
    for (size_t k = 0; k < std::min(idx.size(), assertions_detail::kListed); ++k) m << "\n    " << describe(idx[k]);
    if (idx.size() > assertions_detail::kListed) m << "\n    ... and " << idx.size() - assertions_detail::kListed << " more";
  };
  if (static_cast<int>(r.missed.size()) > tol.max_missed) {
    list("missed", r.missed, [&](size_t j) {
      return truth[j].feature.id + (truth[j].projects ? " at " + xy(truth[j].uv) : std::string(" (does not project)"));
    });
  }
  if (static_cast<int>(r.spurious.size()) > tol.max_spurious) {
    list("spurious", r.spurious, [&](size_t i) { return "detection " + std::to_string(i) + " at " + xy(detections[i]); });
  }
  return ::testing::AssertionFailure() << m.str();
}

::testing::AssertionResult PoseNear(const geometry::Rigid3& estimate, const geometry::Rigid3& truth,
                                    double max_translation_m, double max_rotation_rad) {
  const geometry::Vec3d dt = estimate.translation - truth.translation;
  const geometry::Mat3d dr = truth.rotation.transpose() * estimate.rotation;
  const double angle = assertions_detail::rotation_angle(dr);
  const bool ok = dt.norm() <= max_translation_m && angle <= max_rotation_rad;
  std::ostringstream m;
  m << "translation off by " << num(dt.norm()) << " m " << xyz(dt) << " (allowed " << num(max_translation_m)
    << " m); rotation off by " << num(angle) << " rad = " << num(angle * 180 / std::numbers::pi) << " deg (allowed "
    << num(max_rotation_rad) << " rad)";
  if (!ok && angle > 0) {
    const geometry::Vec3d axis(dr(2, 1) - dr(1, 2), dr(0, 2) - dr(2, 0), dr(1, 0) - dr(0, 1));
    // Three digits of a unit axis, rounding-level components shown as 0.
    if (axis.norm() > 0) {
      const geometry::Vec3d u = axis.normalized().unaryExpr([](double c) { return std::abs(c) < 5e-4 ? 0.0 : c; });
      m << " about the axis (" << num(u.x(), 3) << ", " << num(u.y(), 3) << ", " << num(u.z(), 3) << ") of the true frame";
    }
  }
  if (!ok) m << "; estimate at " << xyz(estimate.translation) << ", truth at " << xyz(truth.translation);
  return ok ? ::testing::AssertionSuccess() << m.str() : ::testing::AssertionFailure() << m.str();
}

::testing::AssertionResult PointNear(const geometry::Vec3d& estimate, const geometry::Vec3d& truth, double tolerance_m) {
  const geometry::Vec3d d = estimate - truth;
  std::ostringstream m;
  m << "point " << xyz(estimate) << " is " << num(d.norm()) << " m from the truth " << xyz(truth) << " (allowed "
    << num(tolerance_m) << " m): off by " << xyz(d);
  return d.norm() <= tolerance_m ? ::testing::AssertionSuccess() << m.str() : ::testing::AssertionFailure() << m.str();
}

::testing::AssertionResult ImageMatchesGolden(int width, int height, const std::vector<uint16_t>& dn, int bits,
                                              const std::filesystem::path& golden, const GoldenTolerance& tol) {
  if (dn.size() != static_cast<size_t>(width) * static_cast<size_t>(height)) {
    return ::testing::AssertionFailure() << "image of " << dn.size() << " values is not " << width << " x " << height;
  }
  const char* update = std::getenv("MASTSIM_UPDATE_GOLDEN");
  if (update && std::string_view(update) == "1") {
    if (golden.has_parent_path()) std::filesystem::create_directories(golden.parent_path());
    io::write_png(golden, width, height, dn.data(), bits);
    return ::testing::AssertionSuccess() << "golden " << golden << " rewritten (MASTSIM_UPDATE_GOLDEN=1)";
  }
  if (!std::filesystem::exists(golden)) {
    return ::testing::AssertionFailure() << "golden image " << golden
                                         << " does not exist (run with MASTSIM_UPDATE_GOLDEN=1 to write it)";
  }
  const io::ImageU16 g = io::read_image_u16(golden);
  if (g.width != width || g.height != height) {
    return ::testing::AssertionFailure() << "image is " << width << " x " << height << ", golden " << golden << " is "
                                         << g.width << " x " << g.height;
  }
  size_t changed = 0;
  int max_diff = 0;
  size_t max_at = 0;
  for (size_t i = 0; i < dn.size(); ++i) {
    const int d = std::abs(static_cast<int>(dn[i]) - static_cast<int>(g.data[i]));
    if (d > tol.changed_dn) ++changed;
    if (d > max_diff) {
      max_diff = d;
      max_at = i;
    }
  }
  const double share = static_cast<double>(changed) / static_cast<double>(dn.size());
  const bool ok = share <= tol.max_changed_share && max_diff <= tol.max_dn;
  std::ostringstream m;
  m << num(100 * share) << " % of " << dn.size() << " pixels changed by more than " << tol.changed_dn
    << " DN (allowed " << num(100 * tol.max_changed_share) << " %); max |difference| " << max_diff << " DN";
  if (max_diff > 0) {
    m << " at (" << max_at % static_cast<size_t>(width) << ", " << max_at / static_cast<size_t>(width) << "): image "
      << dn[max_at] << ", golden " << g.data[max_at];
  }
  m << " (allowed " << tol.max_dn << " DN); golden " << golden;
  if (ok) return ::testing::AssertionSuccess() << m.str();
  const std::filesystem::path diff_path =
      tol.diff_path.empty() ? std::filesystem::path(::testing::TempDir()) / (golden.stem().string() + ".diff.png")
                            : tol.diff_path;
  std::vector<uint16_t> diff(dn.size(), 0);
  for (size_t i = 0; i < dn.size(); ++i) {
    const int d = std::abs(static_cast<int>(dn[i]) - static_cast<int>(g.data[i]));
    if (d > tol.changed_dn) diff[i] = static_cast<uint16_t>(128 + (127 * d) / max_diff);
  }
  if (diff_path.has_parent_path()) std::filesystem::create_directories(diff_path.parent_path());
  io::write_png(diff_path, width, height, diff.data(), 8);
  m << "; diff image written to " << diff_path.string();
  return ::testing::AssertionFailure() << m.str();
}

::testing::AssertionResult ImageMatchesGolden(const View& view, const std::filesystem::path& golden,
                                              const GoldenTolerance& tolerance) {
  return ImageMatchesGolden(view.width(), view.height(), view.dn(), view.bits(), golden, tolerance);
}

void write_golden(const View& view, const std::filesystem::path& golden) {
  if (golden.has_parent_path()) std::filesystem::create_directories(golden.parent_path());
  io::write_png(golden, view.width(), view.height(), view.dn().data(), view.bits());
}

}  // namespace mastsim::testing
