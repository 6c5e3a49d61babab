// Camera handoff against ground truth: triangulation (exact, its covariance against Monte Carlo,
// degenerate rays refused), and the benchmark end to end on a small rendered dataset: the
// geometric handoff with the true rig is exact, the warped-template refinement lands within its
// measured floor, runs are byte-identical, and bad input is refused with file, line and field.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "core/error.hpp"
#include "camera/move.hpp"
#include "handoff/handoff.hpp"
#include "harness/calibration.hpp"
#include "harness/dataset.hpp"
#include "harness/handoff_run.hpp"
#include "harness/handoff_score.hpp"
#include "io/csv.hpp"
#include "io/dataset_reader.hpp"
#include "io/json.hpp"
#include "rover/rig.hpp"
#include "scenes/plan.hpp"
#include "tests/analytic_image.hpp"

namespace mastsim::handoff {
namespace {

namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Exact image points of a point at 6 m give the point back, by both triangulations. Tolerance
// 1e-9 m: the models' projection and unprojection agree to ~1e-9 px, ~1e-11 m at 6 m; the
// optimal point's reprojection rms is rounding (below 1e-8 px).
TEST(Triangulation, ExactPointsGiveThePointBack) {
  const rover::Rig rig = rover::default_rig();
  const CameraModel l = rig.model_in_rover(rig.camera("navcam_left"), 0.1, -0.25);
  const CameraModel r = rig.model_in_rover(rig.camera("navcam_right"), 0.1, -0.25);
  const Vec3d p(6.0, 0.7, 0.1);
  const auto pl = camera::project(l, p), pr = camera::project(r, p);
  ASSERT_TRUE(pl && pr);
  const Triangulation m = triangulate_midpoint(l, r, *pl, *pr), o = triangulate_optimal(l, r, *pl, *pr);
  ASSERT_TRUE(m.ok && o.ok) << m.reason << o.reason;
  EXPECT_LT((m.point - p).norm(), 1e-9);
  EXPECT_LT((o.point - p).norm(), 1e-9);
  EXPECT_LT(o.rms_px, 1e-8);
}

// The optimal triangulation's covariance σ²(JᵀJ)⁻¹ against the scatter of 4000 triangulations of
// points with Gaussian noise σ = 0.5 px: the range variance agrees within 10 % (the Monte Carlo's
// own standard error is 2.2 %; the linearisation's error at 0.5 px on a 20 cm baseline at 6 m
// is below 1 %).
TEST(Triangulation, CovarianceMatchesMonteCarlo) {
  const rover::Rig rig = rover::default_rig();
  const CameraModel l = rig.model_in_rover(rig.camera("navcam_left"), 0.0, -0.25);
  const CameraModel r = rig.model_in_rover(rig.camera("navcam_right"), 0.0, -0.25);
  const Vec3d p(6.0, 0.2, 0.0);
  const Vec2d pl = *camera::project(l, p), pr = *camera::project(r, p);
  const Triangulation o = triangulate_optimal(l, r, pl, pr, 0.5);
  ASSERT_TRUE(o.ok);
  std::mt19937_64 gen(7);
  std::normal_distribution<double> n(0, 0.5);
  Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
  const int N = 4000;
  for (int k = 0; k < N; ++k) {
    const Triangulation t = triangulate_optimal(l, r, pl + Vec2d(n(gen), n(gen)), pr + Vec2d(n(gen), n(gen)), 0.5);
    ASSERT_TRUE(t.ok);
    c += (t.point - p) * (t.point - p).transpose();
  }
  c /= N;
  EXPECT_NEAR(c(0, 0) / o.covariance(0, 0), 1.0, 0.10);
  EXPECT_GT(o.covariance(0, 0), 10 * o.covariance(1, 1));  // range is the weak direction
}

// Rays from one camera centre (a "pair" with no baseline) are parallel: refused with a reason,
// never a NaN point.
TEST(Triangulation, ParallelRaysAreRefused) {
  const rover::Rig rig = rover::default_rig();
  const CameraModel l = rig.model_in_rover(rig.camera("navcam_left"), 0.0, -0.25);
  const Vec2d q = l.image_centre();
  const Triangulation m = triangulate_midpoint(l, l, q, q), o = triangulate_optimal(l, l, q, q);
  EXPECT_FALSE(m.ok);
  EXPECT_FALSE(o.ok);
  EXPECT_FALSE(m.reason.empty());
  EXPECT_TRUE(o.point.allFinite());
}

// The warp's surface: a plane plus a quadratic height, fitted robustly. Points on such a surface
// (tilted 70° to the rays, as terrain seen from a Hazcam, with curvature) and 15 % gross outliers:
// the rays meet the fitted surface where they meet the true one, to 1e-6 m (the fitted plane's
// normal is the points' principal axis, pulled off the true one by the curvature, and a
// quadratic height over a tilted plane matches the true quadric to second order: 17 nm measured;
// SGBM's depth noise is millimetres). A plane alone is exact to 1e-9 m (rounding). Two points or
// a line are refused, and a ray parallel to the plane meets nothing.
TEST(Surface, RobustFitIsExactOnAQuadraticPatch) {
  const Vec3d c(0.3, -0.2, 2.0);
  const Vec3d n = Vec3d(0, std::sin(1.2), -std::cos(1.2)).normalized();
  const Vec3d e1 = Vec3d::UnitX(), e2 = n.cross(e1).normalized();
  auto height = [](double u, double v) { return 0.004 + 0.05 * u * u - 0.03 * u * v + 0.08 * v * v; };
  auto on = [&](double u, double v) { return c + u * e1 + v * e2 + height(u, v) * n; };
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> uni(-0.15, 0.15);
  std::vector<Vec3d> pts;
  for (int k = 0; k < 300; ++k) {
    const Vec3d x = on(uni(rng), uni(rng));
    pts.push_back(k % 7 == 0 ? Vec3d(x + 0.05 * n * (1 + k % 3)) : x);  // 15 % lifted 5-15 cm off it
  }
  const auto s = fit_surface(pts);
  ASSERT_TRUE(s);
  EXPECT_LE(s->inliers, 300 - 300 / 7);
  double worst = 0;
  for (int k = 0; k < 50; ++k) {
    const Vec3d target = on(0.8 * uni(rng), 0.8 * uni(rng));
    const camera::Ray ray{Vec3d::Zero(), target.normalized()};
    const auto t = s->intersect(ray);
    ASSERT_TRUE(t);
    worst = std::max(worst, std::abs(*t - target.norm()));
  }
  EXPECT_LT(worst, 1e-6);
  std::vector<Vec3d> flat;
  for (int k = 0; k < 100; ++k) flat.push_back(c + uni(rng) * e1 + uni(rng) * e2);
  const auto p = fit_surface(flat);
  ASSERT_TRUE(p);
  const Vec3d target = c + 0.1 * e1 - 0.07 * e2;
  const auto tp = p->intersect(camera::Ray{Vec3d::Zero(), target.normalized()});
  ASSERT_TRUE(tp);
  EXPECT_NEAR(*tp, target.norm(), 1e-9);
  EXPECT_FALSE(fit_surface({c, c + e1}));
  std::vector<Vec3d> line;
  for (int k = 0; k < 20; ++k) line.push_back(c + 0.01 * k * e1);
  EXPECT_FALSE(fit_surface(line));
  // A ray along the plane does not meet it.
  EXPECT_FALSE(p->intersect(camera::Ray{p->centre + p->normal, p->e1}));
}

// The analytic Navcam-to-Hazcam scene of the tests below: the default rig's models (the Hazcam a
// CAHVORE fish-eye), a textured plane 1.8 m ahead of the Hazcam at 50° incidence, both images
// computed pixel by pixel from the plane (no renderer).
struct AnalyticHandoff {
  rover::Rig rig = rover::default_rig();
  CameraModel nav = rig.model_in_rover(rig.camera("navcam_left"), 0.0, -0.75);
  CameraModel haz = rig.model_in_rover(rig.camera("hazcam_left"), 0.0, 0.0);
  Vec3d x0, normal, e1, e2;
  std::optional<Vec2d> pn, ph;
  bool broadband = false;  // the texture (below)
  GreyWindow cur, next;

  explicit AnalyticHandoff(bool broadband_texture = false) : broadband(broadband_texture) {
    const auto hc = camera::unproject(haz, Vec2d((haz.width - 1) / 2.0, (haz.height - 1) / 2.0 + 40));
    if (!hc) throw std::runtime_error("the Hazcam's centre has no ray");
    x0 = hc->origin + 1.8 * hc->direction;
    const Vec3d d = hc->direction, u = d.cross(Vec3d::UnitX()).normalized();
    normal = (-d + std::tan(50 * M_PI / 180) * u).normalized();
    e1 = normal.cross(u).normalized();
    e2 = normal.cross(e1);
    pn = camera::project(nav, x0);
    ph = camera::project(haz, x0);
    if (pn && ph) {
      cur = image(nav, *pn, 140);
      next = image(haz, *ph, 60);
    }
  }
  std::optional<Vec3d> hit(const camera::Ray& r) const {
    const double dn = r.direction.dot(normal);
    if (std::abs(dn) < 1e-9) return std::nullopt;
    const double t = (x0 - r.origin).dot(normal) / dn;
    if (!(t > 0)) return std::nullopt;
    return r.origin + t * r.direction;
  }
  // Texture: three sinusoids in the plane, periods 2.5 to 4.5 cm (4 to 8 Hazcam pixels here); or
  // broadband.
  double texture(const Vec3d& x) const {
    const double a = (x - x0).dot(e1), b = (x - x0).dot(e2);
    if (broadband) {
      // 48 sinusoids in as many directions, periods 2.5 to 20 cm in geometric steps (4 to 30
      // Hazcam pixels here, and above 2.7 pixels in a camera 1.5 times as far): no period, no
      // aliasing, a spectrum as flat as a rock's over the template's band.
      double v = 0.5;
      for (int k = 0; k < 48; ++k) {
        const double th = 2.399963 * k, period = 0.025 * std::pow(1.045, k), phase = 1.7 * k * k;
        v += 0.03 * std::sin(2 * M_PI * (a * std::cos(th) + b * std::sin(th)) / period + phase);
      }
      return v;
    }
    return 0.5 + 0.2 * std::sin(2 * M_PI * (a / 0.031 + b / 0.083)) + 0.15 * std::sin(2 * M_PI * (b / 0.025 - a / 0.061)) +
           0.1 * std::sin(2 * M_PI * (a + b) / 0.045 + 1);
  }
  GreyWindow image(const CameraModel& m, const Vec2d& at, int half) const {
    return testing_util::point_sampled(m, at, half, [&](const camera::Ray& r) -> std::optional<double> {
      const auto p = hit(r);
      return p ? std::optional<double>(texture(*p)) : std::nullopt;
    });
  }
};

// The plane itself as the point source: the refinement, started 2.6 px off, lands on the target's
// true projection; the warp interpolated between every other template pixel gives the same pixel
// as the warp computed at every pixel. Tolerances: 0.05 px to truth (the matcher's floor with
// exact depth is ~0.02 px: the source's resampling; measured 0.017 px); 1e-4 px between the two
// warps (the templates differ by the cubic's error on c(v), and the refinement follows the same
// path from the same start; measured 8e-8 px).
TEST(WarpedTemplate, InterpolatedWarpMatchesTheExactOne) {
  const AnalyticHandoff s;
  ASSERT_TRUE(s.pn && s.ph);
  const Vec2d& pn = *s.pn;
  ASSERT_TRUE(pn.x() > 150 && pn.y() > 150 && pn.x() < s.nav.width - 150 && pn.y() < s.nav.height - 150) << pn.transpose();
  const Source src{&s.cur, s.nav, pn};
  const PointSource plane = [&](const Vec2d&, const camera::Ray& r) { return s.hit(r); };
  const Vec2d start = *s.ph + Vec2d(2.1, -1.5);
  RefineOptions interpolated, exact;
  exact.interpolate_warp = false;
  const Refined a = refine_warped(src, s.haz, s.next, start, plane, interpolated);
  const Refined b = refine_warped(src, s.haz, s.next, start, plane, exact);
  ASSERT_TRUE(a.ok()) << a.status << " " << a.detail;
  ASSERT_TRUE(b.ok()) << b.status << " " << b.detail;
  std::printf("[ warped ] interpolated %.4f px, exact %.4f px from truth, %.2e px apart\n", (a.pixel - *s.ph).norm(),
              (b.pixel - *s.ph).norm(), (a.pixel - b.pixel).norm());
  EXPECT_LT((a.pixel - *s.ph).norm(), 0.05);
  EXPECT_LT((b.pixel - *s.ph).norm(), 0.05);
  EXPECT_LT((a.pixel - b.pixel).norm(), 1e-4);
}

// The point source as a short-baseline stereo sees it: the plane's points moved along their rays
// by a bowl of 2.5 mm at the template's edge (the curvature a surface fit to noisy stereo can get
// wrong) and by ±2 mm of point-to-point noise. The surface fitted to them is off by the bowl, so
// the template is warped with a curvature error along the Navcam-Hazcam parallax. The affine
// refinement takes that curvature's mean over the template; the curvature terms (RefineOptions::
// curvature, with the prior from the fit's residual) take most of it out. Bounds: the affine
// result more than 0.1 px off (measured 0.122 px), the curved one within 0.05 px (the floor with
// exact depth is 0.02 px, above; measured 0.036 px) and at least twice as close. The curvature
// is along one direction and the prior holds it back, so a part of the error stays.
TEST(WarpedTemplate, CurvatureTermsTakeOutASurfaceCurvatureError) {
  const AnalyticHandoff s;
  ASSERT_TRUE(s.pn && s.ph);
  const Source src{&s.cur, s.nav, *s.pn};
  const PointSource bowl = [&](const Vec2d& px, const camera::Ray& r) -> std::optional<Vec3d> {
    const auto x = s.hit(r);
    if (!x) return std::nullopt;
    const double a = (*x - s.x0).dot(s.e1), b = (*x - s.x0).dot(s.e2);
    // Deterministic noise from the pixel: a hash of its coordinates, uniform on ±2 mm.
    const uint64_t key = static_cast<uint64_t>(std::lround(px.x() * 8) * 1000003 + std::lround(px.y() * 8));
    const double u = static_cast<double>((key * 0x9E3779B97F4A7C15ULL) >> 11) * 0x1.0p-53;
    const double along = 0.0025 * (a * a + b * b) / (0.09 * 0.09) + 0.004 * (u - 0.5);
    return *x + along * r.direction;
  };
  const Vec2d start = *s.ph + Vec2d(1.2, -0.8);
  RefineOptions affine, curved;
  affine.curvature = false;
  const Refined ra = refine_warped(src, s.haz, s.next, start, bowl, affine);
  const Refined rc = refine_warped(src, s.haz, s.next, start, bowl, curved);
  ASSERT_TRUE(ra.ok()) << ra.status << " " << ra.detail;
  ASSERT_TRUE(rc.ok()) << rc.status << " " << rc.detail;
  const double ea = (ra.pixel - *s.ph).norm(), ec = (rc.pixel - *s.ph).norm();
  std::printf("[ warped ] surface with a curvature error: affine %.4f px, curved %.4f px from truth\n", ea, ec);
  EXPECT_GT(ea, 0.1);
  EXPECT_LT(ec, 0.05);
  EXPECT_LT(ec, 0.5 * ea);
  // The stage's rule (RefineOptions::next_disparity_per_m): the Hazcam pair's own disparity per
  // metre at the target is well below the Navcam-Hazcam parallax, so the stage runs; a stereo
  // said to be finer than the parallax turns it off, and the result is the affine one exactly.
  RefineOptions ruled = curved, finer = curved;
  ruled.next_disparity_per_m = disparity_per_metre(s.haz, s.rig.model_in_rover(s.rig.camera("hazcam_right"), 0, 0), s.x0);
  finer.next_disparity_per_m = 1e6;
  const Refined rr = refine_warped(src, s.haz, s.next, start, bowl, ruled);
  const Refined rf = refine_warped(src, s.haz, s.next, start, bowl, finer);
  ASSERT_TRUE(rr.ok() && rf.ok());
  EXPECT_EQ(rr.pixel, rc.pixel);
  EXPECT_EQ(rf.pixel, ra.pixel);
}

// An approach: the Hazcam of the analytic scene (broadband texture) 0.9 m further back is the
// source, so the next view sees the plane 1.45 times finer (the warp's scale, 0.69 source pixel per
// next pixel). The source is blurred by blur_sigma of its own pixels, 1.45 blur_sigma of the next
// camera's. With RefineOptions::equalise_blur the next image is blurred as much, and the template
// matches it: refined NCC 0.9973, 0.003 px from truth. Without, the template is the blurrier one,
// by a factor that varies over it with the fish-eye's scale: NCC 0.981 and 0.023 px (over
// destination blurs of 0.8 to 2.0 px, both the NCC's maximum and the error's minimum are at 1.45).
// Bounds: with, NCC above 0.995 and within 0.01 px (the two resamplings' floor); without, NCC
// below 0.99 and at least twice as far.
TEST(WarpedTemplate, AnApproachComparesBothSidesAtOneBandwidth) {
  const AnalyticHandoff s(true);
  ASSERT_TRUE(s.ph);
  const CameraModel back = camera::move_model(s.haz, geometry::Rigid3::from_translation(Vec3d(-0.9, 0, 0)));
  const auto pb = camera::project(back, s.x0);
  ASSERT_TRUE(pb);
  const GreyWindow cur = s.image(back, *pb, 60);
  const Source src{&cur, back, *pb};
  const PointSource plane = [&](const Vec2d&, const camera::Ray& r) { return s.hit(r); };
  RefineOptions same, sharper;
  same.curvature = sharper.curvature = false;
  sharper.equalise_blur = false;
  const Vec2d start = *s.ph + Vec2d(0.6, -0.4);
  const Refined a = refine_warped(src, s.haz, s.next, start, plane, same);
  const Refined b = refine_warped(src, s.haz, s.next, start, plane, sharper);
  ASSERT_TRUE(a.ok()) << a.status << " " << a.detail;
  ASSERT_TRUE(b.ok()) << b.status << " " << b.detail;
  const double ea = (a.pixel - *s.ph).norm(), eb = (b.pixel - *s.ph).norm();
  std::printf("[ warped ] approach x1.45: one bandwidth NCC %.5f, %.4f px; the next image sharper NCC %.5f, %.4f px\n",
              a.evidence.score, ea, b.evidence.score, eb);
  EXPECT_GT(a.evidence.score, 0.995);
  EXPECT_LT(ea, 0.01);
  EXPECT_LT(b.evidence.score, 0.99);
  EXPECT_GT(eb, 2 * ea);
}


// disparity_per_metre against its closed form: a pair whose baseline b is along the left
// camera's H axis direction, a point straight ahead at range R: f·b/R² with f = |A × H|, to
// rounding; a point along the baseline has none across the ray.
TEST(Stereo, DisparityPerMetreIsFocalTimesBaselineOverRangeSquared) {
  const rover::Rig rig = rover::default_rig();
  const CameraModel l = rig.model_in_rover(rig.camera("navcam_left"), 0.0, 0.0);
  const CameraModel r = rig.model_in_rover(rig.camera("navcam_right"), 0.0, 0.0);
  const Vec3d b = r.c() - l.c();
  const double f = l.a().cross(l.h()).norm();
  for (const double range : {2.0, 6.0, 10.0}) {
    // Straight ahead along A, corrected to be normal to the baseline.
    const Vec3d ahead = (l.a() - l.a().dot(b.normalized()) * b.normalized()).normalized();
    const Vec3d x = l.c() + range * ahead;
    EXPECT_NEAR(disparity_per_metre(l, r, x), f * b.norm() / (range * range), 1e-9 * f / (range * range)) << range;
  }
  EXPECT_NEAR(disparity_per_metre(l, r, l.c() + 3 * b.normalized()), 0.0, 1e-9);
  EXPECT_EQ(disparity_per_metre(l, r, l.c()), 0.0);
}

// A new temporary folder holding, as D/, the noise-free dataset of a test plan with exact current
// points.
fs::path exact_dataset(const std::string& plan, const std::string& stem) {
  std::string tmpl = (fs::temp_directory_path() / (stem + "_XXXXXX")).string();
  if (!::mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp " + tmpl + " failed");
  harness::DatasetRequest r;
  r.plan = MASTSIM_SOURCE_DIR "/tests/data/plans/" + plan;
  r.out = fs::path(tmpl) / "D";
  r.noise = false;
  r.clicks = "exact";
  harness::generate_dataset(r);
  return tmpl;
}

class HandoffBench : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { dir_ = exact_dataset("handoff-small.json", "mastsim_handoff"); }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  static nlohmann::json run_and_score(const std::vector<std::string>& methods, const std::string& name) {
    harness::HandoffRunRequest q;
    q.dataset = dir_ / "D";
    q.methods = methods;
    q.timing = false;
    q.out = dir_ / ("P-" + name);
    harness::run_handoff(q);
    std::vector<fs::path> preds;
    for (const std::string& m : methods) preds.push_back(q.out / (m + ".csv"));
    return harness::score_handoff(dir_ / "D", preds, dir_ / ("R-" + name));
  }
  static fs::path dir_;
};
fs::path HandoffBench::dir_;

// Noise-free data, true rig, exact current points: the geometric handoff lands on the truth
// within 1e-6 px (the issue's bound; measured ~5e-13 px: double rounding through the models).
TEST_F(HandoffBench, GeometricWithTheTrueRigIsExact) {
  const auto rep = run_and_score({"geometric"}, "geo");
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    const auto& c = rep["methods"]["geometric"][cam];
    ASSERT_GT(c["n"].get<int>(), 10) << cam;
    EXPECT_EQ(c["failure_rate"].get<double>(), 0.0) << cam;
    EXPECT_LT(c["max_px"].get<double>(), 1e-6) << cam;
    // Exact clicks: the person's click in the next camera is the tape's exact image too.
    const auto& p = c["against_person_clicks"];
    ASSERT_GT(p["n"].get<int>(), 3) << cam;
    EXPECT_EQ(p["n_scored"], p["n"]) << cam;
    EXPECT_LT(p["max_px"].get<double>(), 1e-6) << cam;
  }
}

// The warped-template refinement from exact predictions, on noise-free images: its floor. Over
// the results it calls ok, the median stays under 0.3 px and the maximum under 1 px (measured on
// this 4-spp set: median 0.067 / 0.073 px, max 0.23 / 0.21 px, left / right. The floor is the
// template's resampling from the 2.7x finer Pancam and SGBM's disparity noise); and no result off
// by more than 5 px is called ok.
TEST_F(HandoffBench, WarpedRefinementLandsWithinItsFloor) {
  const auto rep = run_and_score({"ncc-warped"}, "warped");
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    const auto& c = rep["methods"]["ncc-warped"][cam];
    ASSERT_FALSE(c["median_px"].is_null()) << cam;
    EXPECT_LT(c["median_px"].get<double>(), 0.3) << cam;
    EXPECT_LT(c["max_px"].get<double>(), 1.0) << cam;
    EXPECT_EQ(c["unflagged_failures"].get<int>(), 0) << cam;
  }
}

// The fused variant (the current Pancam pair's stereo for the warp's surface, 2.7 times finer than
// the Navcam's) on the same trials: the same floor, and no worse than the Navcam-only warp by
// more than 0.05 px in median (measured here: see docs/handoff.md; on the demo's Navcam->Hazcam
// set it halves the error).
TEST_F(HandoffBench, FusedRefinementLandsWithinTheSameFloor) {
  const auto rep = run_and_score({"ncc-warped", "ncc-warped-fused"}, "fused");
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    const auto& f = rep["methods"]["ncc-warped-fused"][cam];
    const auto& w = rep["methods"]["ncc-warped"][cam];
    ASSERT_FALSE(f["median_px"].is_null()) << cam;
    std::printf("[ handoff ] %s: ncc-warped median %.3f px, fused %.3f px\n", cam, w["median_px"].get<double>(),
                f["median_px"].get<double>());
    EXPECT_LT(f["median_px"].get<double>(), 0.3) << cam;
    EXPECT_LT(f["max_px"].get<double>(), 1.0) << cam;
    EXPECT_LT(f["median_px"].get<double>(), w["median_px"].get<double>() + 0.05) << cam;
    EXPECT_EQ(f["unflagged_failures"].get<int>(), 0) << cam;
  }
}

// Same inputs, same bytes: predictions (timing off) and the dataset's target files; a sharded
// dataset merged gives the same target files as the unsharded one.
TEST_F(HandoffBench, RunsAndShardsAreByteIdentical) {
  harness::HandoffRunRequest q;
  q.dataset = dir_ / "D";
  q.methods = {"geometric", "ncc-warped", "ncc-warped-fused"};
  q.timing = false;
  q.out = dir_ / "P1";
  harness::run_handoff(q);
  q.out = dir_ / "P2";
  harness::run_handoff(q);
  for (const char* f : {"geometric.csv", "ncc-warped.csv", "ncc-warped-fused.csv"})
    EXPECT_EQ(slurp(dir_ / "P1" / f), slurp(dir_ / "P2" / f)) << f;
  harness::DatasetRequest r;
  r.plan = MASTSIM_SOURCE_DIR "/tests/data/plans/handoff-small.json";
  r.out = dir_ / "S";
  r.noise = false;
  r.clicks = "exact";
  r.threads = 1;
  for (int k = 1; k <= 2; ++k) {
    r.shard = {k, 2};
    harness::generate_dataset(r);
  }
  harness::merge_dataset(dir_ / "S");
  for (const char* f : {"targets.csv", "truth/targets.csv", "truth/person_clicks.csv"})
    EXPECT_EQ(slurp(dir_ / "D" / f), slurp(dir_ / "S" / f)) << f;
}

// A person clicks the bricks' tapes: in the current pair (targets.csv) and, as the paper's
// reference, in the next (truth/person_clicks.csv). Without an aim each click is the exact image
// of the tape's centre (the truth's feature) rounded, within 0.5 px per axis; with rocky8's aim
// (σ = 1 px per axis) the rms about the exact image is √(1 + 1/12) = 1.04 px per axis. The
// bound 0.68–1.4 px is about ±3.4 standard errors of an rms over 48 coordinates (1/√96 = 10 %
// relative), and the aim-free rms (0.29 px) is far below it.
TEST(HandoffDataset, APersonClicksTheTapesInEveryCamera) {
  std::string tmpl = (fs::temp_directory_path() / "mastsim_person_clicks_XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  const fs::path dir = tmpl;
  std::map<std::string, double> rms;
  for (const std::string profile : {"default", "rocky8:only=aim"}) {
    harness::DatasetRequest r;
    r.plan = MASTSIM_SOURCE_DIR "/tests/data/plans/handoff-small.json";
    r.out = dir / profile.substr(0, 6);
    r.profile = profile;
    harness::generate_dataset(r);
    // The exact image of every tape in every camera, from the truth's features.
    std::map<std::pair<std::string, std::string>, Vec2d> exact;
    for (const auto& item : fs::directory_iterator(r.out / "truth")) {
      if (!item.is_directory() || item.path().filename() == "models") continue;
      for (const char* cam : {"pancam_left", "pancam_right", "navcam_left", "navcam_right"}) {
        if (!fs::exists(item.path() / (std::string(cam) + ".json"))) continue;
        const nlohmann::json truth = io::read_json_file(item.path() / (std::string(cam) + ".json"));
        for (const auto& f : truth["features"])
          if (f["kind"] == "tape" && f["uv"].is_array())
            exact[{item.path().filename().string() + "/" + f["id"].get<std::string>(), cam}] = Vec2d(f["uv"][0], f["uv"][1]);
      }
    }
    std::vector<double> d;  // click − exact, per coordinate
    auto add = [&](const std::string& target, const std::string& cam, double u, double v) {
      const auto it = exact.find({target, cam});
      ASSERT_NE(it, exact.end()) << target << " " << cam;
      EXPECT_EQ(u, std::round(u));
      EXPECT_EQ(v, std::round(v));
      d.push_back(u - it->second.x());
      d.push_back(v - it->second.y());
    };
    io::read_csv(r.out / "targets.csv", {"target", "kind", "left_u", "left_v", "right_u", "right_v"},
                 [&](int, const std::vector<std::string>& f) {
                   if (f[1] != "tape") return;
                   add(f[0], "pancam_left", std::stod(f[2]), std::stod(f[3]));
                   add(f[0], "pancam_right", std::stod(f[4]), std::stod(f[5]));
                 });
    io::read_csv(r.out / "truth" / "person_clicks.csv", {"target", "camera", "u", "v"},
                 [&](int, const std::vector<std::string>& f) { add(f[0], f[1], std::stod(f[2]), std::stod(f[3])); });
    ASSERT_GE(d.size(), 40u) << profile;
    double s2 = 0, worst = 0;
    for (const double x : d) {
      s2 += x * x;
      worst = std::max(worst, std::abs(x));
    }
    rms[profile] = std::sqrt(s2 / static_cast<double>(d.size()));
    if (profile == "default") {
      EXPECT_LE(worst, 0.5);
    }
  }
  EXPECT_GT(rms["rocky8:only=aim"], 0.68);
  EXPECT_LT(rms["rocky8:only=aim"], 1.4);
  EXPECT_LT(rms["default"], 0.5);
  std::error_code ec;
  fs::remove_all(dir, ec);
}

// The handoff into a Navcam re-pointed between the exposures (plan field "repoint"). Noise-free,
// true rig, exact current points: the geometric handoff through the Navcam at its own joint
// readings lands on the truth within 1e-6 px (the issue's bound). The same prediction at the
// Pancam's joints would be tens of pixels off, so the bound also shows the run uses the
// re-pointed joints.
TEST(HandoffRepointed, GeometricIntoTheRepointedNavcamIsExact) {
  const fs::path dir = exact_dataset("handoff-small-repointed.json", "mastsim_repoint");
  const io::Dataset ds = io::read_dataset(dir / "D");
  ASSERT_EQ(ds.items.size(), 1u);
  const io::DatasetItem& it = ds.items[0];
  // The readings: the Pancam at the item's joints, the Navcam at the repoint's, each within one
  // encoder step (noise off: the readings are the quantised true joints).
  EXPECT_NEAR(it.joints("pancam_right").first, -0.047, ds.pan_resolution);
  EXPECT_NEAR(it.joints("navcam_left").first, -0.0357, ds.pan_resolution);
  EXPECT_NEAR(it.joints("navcam_right").second, -0.2138, ds.tilt_resolution);
  EXPECT_TRUE(it.is_repointed("navcam_right"));
  EXPECT_FALSE(it.is_repointed("pancam_left"));

  harness::HandoffRunRequest q;
  q.dataset = dir / "D";
  q.methods = {"geometric"};
  q.timing = false;
  q.out = dir / "P";
  harness::run_handoff(q);
  const nlohmann::json rep = harness::score_handoff(dir / "D", {dir / "P" / "geometric.csv"}, dir / "R");
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    const auto& c = rep["methods"]["geometric"][cam];
    ASSERT_GT(c["n"].get<int>(), 5) << cam;
    EXPECT_EQ(c["failure_rate"].get<double>(), 0.0) << cam;
    EXPECT_LT(c["max_px"].get<double>(), 1e-6) << cam;
    std::printf("[ repointed ] %s: %d targets, max %.2e px\n", cam, c["n"].get<int>(), c["max_px"].get<double>());
  }
  // How far the mast moved, in Navcam pixels at a target: the control for the bound above.
  const rover::Rig rig = rover::default_rig();
  const CameraModel at_pancam = rig.model_in_rover(rig.camera("navcam_left"), it.pan, it.tilt);
  const CameraModel repointed = rig.model_in_rover(rig.camera("navcam_left"), it.repoint_pan, it.repoint_tilt);
  const Vec3d x = at_pancam.c() + 6.0 * at_pancam.a();
  EXPECT_GT((*camera::project(at_pancam, x) - *camera::project(repointed, x)).norm(), 20.0);

  // The repoint's two cameras must agree on their readings; calibration takes one pose per item.
  const fs::path bad = dir / "Dbad";
  fs::copy(dir / "D", bad, fs::copy_options::recursive);
  std::string j = slurp(bad / "joints.csv");
  const size_t at = j.find("brick6_left,navcam_right,");
  ASSERT_NE(at, std::string::npos) << j;
  const size_t pan_at = at + std::string("brick6_left,navcam_right,").size();
  j.replace(pan_at, j.find(',', pan_at) - pan_at, "0.5");
  { std::ofstream(bad / "joints.csv", std::ios::binary) << j; }
  try {
    io::read_dataset(bad);
    FAIL() << "accepted a repoint whose cameras disagree";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("at its repoint"), std::string::npos) << e.what();
    EXPECT_EQ(e.field(), "pan_rad");
    EXPECT_EQ(e.line(), 5);
  }
  harness::CalibrateCamerasRequest cq;
  cq.dataset = dir / "D";
  cq.out = dir / "C";
  try {
    harness::calibrate_cameras(cq);
    FAIL() << "calibrated from a re-pointing dataset";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "repoint") << e.what();
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
}

// The backlash's approach sign follows every move of the mast, the repoint's included: an item
// at pan 0.1 re-pointed to 0.05, then an item at 0.08, is reached from below (+1), where without
// the repoint it would be reached from above (-1).
TEST(HandoffRepointed, PanApproachFollowsTheRepoint) {
  const scenes::Scene scene = scenes::default_scene();
  auto plan = [&](const std::string& repoint) {
    return scenes::parse_plan(R"({"mastsim_plan": 1, "items": [
      {"id": "a", "cameras": ["pancam_left", "navcam_left"], "pan_rad": 0.1, "tilt_rad": -0.2)" + repoint + R"(},
      {"id": "b", "cameras": ["pancam_left"], "pan_rad": 0.08, "tilt_rad": -0.2}]})",
                              "<test>", scene);
  };
  const scenes::Plan with = plan(R"(, "repoint": {"cameras": ["navcam_left"], "pan_rad": 0.05, "tilt_rad": -0.25})");
  const scenes::Plan without = plan("");
  EXPECT_EQ(harness::pan_approach(with, 0), 1);
  EXPECT_EQ(harness::pan_approach(with, 0, "pancam_left"), 1);
  EXPECT_EQ(harness::pan_approach(with, 0, "navcam_left"), -1);
  EXPECT_EQ(harness::pan_approach(with, 1), 1);
  EXPECT_EQ(harness::pan_approach(without, 1), -1);
  EXPECT_EQ(with.items[0].joints("navcam_left"), std::make_pair(0.05, -0.25));
  EXPECT_EQ(with.items[0].joints("pancam_left"), std::make_pair(0.1, -0.2));
  // A repoint of a body camera, of a camera the item lacks, or of every camera is refused, naming
  // the field.
  for (const auto& [bad, field] : {std::pair<std::string, std::string>{R"(, "repoint": {"cameras": ["hazcam_left"], "pan_rad": 0, "tilt_rad": 0})", "items[0].repoint.cameras[0]"},
                                   {R"(, "repoint": {"cameras": ["navcam_right"], "pan_rad": 0, "tilt_rad": 0})", "items[0].repoint.cameras[0]"},
                                   {R"(, "repoint": {"cameras": ["pancam_left", "navcam_left"], "pan_rad": 0, "tilt_rad": 0})", "items[0].repoint.cameras"},
                                   {R"(, "repoint": {"cameras": ["navcam_left"], "pan_rad": 0})", "items[0].repoint.tilt_rad"}}) {
    try {
      plan(bad);
      ADD_FAILURE() << "accepted " << bad;
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), field) << e.what();
    }
  }
}

// Bad input: a malformed targets.csv names its file, line and field; an unknown item, a dataset
// that is not a handoff dataset and an unknown method are refused; nothing is written.
TEST_F(HandoffBench, BadInputIsRefusedNamingTheField) {
  const fs::path bad = dir_ / "Dbad";
  fs::copy(dir_ / "D", bad, fs::copy_options::recursive);
  std::string t = slurp(bad / "targets.csv");
  const size_t line2 = t.find('\n') + 1;
  const size_t comma = t.find(',', t.find(',', line2) + 1);
  t.replace(comma + 1, t.find(',', comma + 1) - comma - 1, "12x");
  { std::ofstream(bad / "targets.csv", std::ios::binary) << t; }
  harness::HandoffRunRequest q;
  q.dataset = bad;
  q.out = dir_ / "Pbad";
  try {
    harness::run_handoff(q);
    FAIL() << "accepted a malformed targets.csv";
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 2);
    EXPECT_EQ(e.field(), "left_u");
    EXPECT_NE(e.source().find("targets.csv"), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(dir_ / "Pbad"));
  EXPECT_THROW(harness::parse_handoff_methods("sift"), InputError);
  EXPECT_THROW(harness::perturb_rig(rover::default_rig(), "navcam", "lots"), InputError);
}

}  // namespace
}  // namespace mastsim::handoff
