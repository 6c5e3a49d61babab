// The pointing experiment's pieces against ground truth: subframes are exact, the image matcher
// recovers known sub-pixel shifts (analytic images and rendered terrain), and the rendered
// Table VI experiment (few trials, low spp) meets the bounds.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>

#include "calib/calibration_files.hpp"
#include "camera/move.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "harness/pointing_experiment.hpp"
#include "harness/render_job.hpp"
#include "io/image_io.hpp"
#include "render/renderer.hpp"

namespace mastsim::harness {
namespace {

namespace fs = std::filesystem;
using camera::Vec2d;
using geometry::Vec3d;

// Renders the subframe of `full` at (x0, y0) (possibly fractional) and labels it as the window
// at (lx, ly) of the image.
GreyWindow render_window(const render::World& world, const camera::CameraModel& full, double x0, double y0, int w,
                         int h, int lx, int ly, uint64_t item, int spp, bool noise) {
  render::RenderOptions o;
  o.spp = spp;
  o.item = item;
  o.sensor.noise = noise;
  const render::Frame f = render::render_frame(world, subframe(full, x0, y0, w, h), o);
  GreyWindow g;
  g.x0 = lx;
  g.y0 = ly;
  g.width = w;
  g.height = h;
  g.v.assign(f.image.dn.begin(), f.image.dn.end());
  return g;
}

// A subframe is the same camera: its pixel (x, y) is the model's pixel (x0 + x, y0 + y), exactly.
// Tolerance 1e-9 px: projection through two parameter sets that differ by x0·A, y0·A (rounding of
// H and V at ~1e-16 relative, times |H| ~ 1e4).
TEST(Subframe, PixelsAreShiftedExactly) {
  const scenes::Scene scene = scenes::default_scene();
  const camera::CameraModel cam = scene.camera_in_site("navcam_left", 0.3, -0.4);
  const camera::CameraModel sub = subframe(cam, 317, 205.25, 64, 48);
  EXPECT_EQ(sub.width, 64);
  EXPECT_EQ(sub.height, 48);
  for (const Vec3d& d : {Vec3d(1, 0.2, 0.3), Vec3d(1, -0.1, 0.5), Vec3d(1, 0.3, 0.1)}) {
    const Vec3d p = cam.c() + 10 * (scene.rover.site_from_rover.rotation * d);
    const auto a = camera::project(cam, p), b = camera::project(sub, p);
    ASSERT_TRUE(a && b);
    EXPECT_NEAR(b->x(), a->x() - 317, 1e-9);
    EXPECT_NEAR(b->y(), a->y() - 205.25, 1e-9);
  }
  const auto r0 = camera::unproject(cam, Vec2d(400.5, 300)), r1 = camera::unproject(sub, Vec2d(83.5, 94.75));
  ASSERT_TRUE(r0 && r1);
  EXPECT_LT((r0->direction - r1->direction).norm(), 1e-12);
}

// An analytic band-limited image (wavelengths 17-42 px) sampled on the pixel grid and on the grid
// shifted by δ: the match lands at q - δ. Tolerance 0.005 px: the cubic-convolution
// interpolation error at these frequencies is ~1e-3 of a wavelength's phase (measured 0.002 px).
TEST(Match, RecoversShiftsOfAnAnalyticImage) {
  auto f = [](double x, double y) {
    const double k[][4] = {{0.3, 0.1, 20, 0.1}, {-0.15, 0.35, 15, 1.3}, {0.25, 0.2, 10, 2.0}};
    double v = 100;
    for (const auto& c : k) v += c[2] * std::sin(c[0] * x + c[1] * y + c[3]);
    return v;
  };
  auto window = [&](const Vec2d& d) {
    GreyWindow g;
    g.x0 = 100;
    g.y0 = 100;
    g.width = g.height = 101;
    for (int y = 0; y < g.height; ++y)
      for (int x = 0; x < g.width; ++x) g.v.push_back(static_cast<float>(f(g.x0 + x + d.x(), g.y0 + y + d.y())));
    return g;
  };
  const GreyWindow a = window({0, 0});
  for (const Vec2d& d : {Vec2d(0.37, -0.21), Vec2d(-0.45, 0.12), Vec2d(0.05, 0.48), Vec2d(1.6, -2.3)}) {
    const Vec2d q(150, 150);
    const MatchResult m = match_patch(a, q, window(d), Eigen::Matrix2d::Identity(), {q - d}, 4, MatchOptions{});
    ASSERT_TRUE(m.ok) << m.reason;
    EXPECT_LT((m.pixel - (q - d)).norm(), 0.005) << d.transpose();
    EXPECT_GT(m.refined_ncc, 0.999);
  }
  // A predicted warp is honoured: the same image scaled by 1.1 about q.
  GreyWindow scaled = a;
  const Vec2d q(150, 150);
  for (int y = 0; y < scaled.height; ++y)
    for (int x = 0; x < scaled.width; ++x) {
      const Vec2d p = q + (Vec2d(scaled.x0 + x, scaled.y0 + y) - q) / 1.1;
      scaled.v[static_cast<size_t>(y) * scaled.width + x] = static_cast<float>(f(p.x(), p.y()));
    }
  const MatchResult m = match_patch(a, q, scaled, 1.1 * Eigen::Matrix2d::Identity(), {q}, 4, MatchOptions{});
  ASSERT_TRUE(m.ok) << m.reason;
  EXPECT_LT((m.pixel - q).norm(), 0.005);
}

// Rendered terrain: a render and a render of the subframe shifted by a fraction of a pixel show
// the same ground moved by that fraction. Without sensor noise (16 spp) the 41 × 41 matcher
// recovers the shift to 0.03 px rms (measured); the bound, 0.06 px, is twice that. The floor is
// the foreshortened texture's aliasing (texels smaller than a pixel vertically, which a
// sub-pixel shift samples differently); with sensor noise the shot noise on the low-contrast
// ground dominates (~0.1 px: the experiment's detection figures).
TEST(Match, RecoversSubPixelShiftsOfRenderedTerrain) {
  const scenes::Scene scene = scenes::default_scene();
  const camera::CameraModel cam = scene.camera_in_site("navcam_left", 0.0, -0.22);
  const render::World world(scene, cam.c());
  double s2 = 0;
  int n = 0;
  for (int k = 0; k < 12; ++k) {
    const Vec2d q(420 + (k * 137) % 500, 420 + (k * 71) % 280);  // right of the board: ground only
    const Vec2d d(-0.5 + std::fmod(k * 0.618, 1.0), -0.5 + std::fmod(k * 0.382 + 0.2, 1.0));
    const int x0 = static_cast<int>(q.x()) - 40, y0 = static_cast<int>(q.y()) - 40;
    const GreyWindow a = render_window(world, cam, x0, y0, 81, 81, x0, y0, 100 + k, 16, false);
    // b's pixel (i, j) shows the image at (x0 + d.x + i, y0 + d.y + j); labelled as the window at
    // (x0, y0), the content of image point p sits at p - d.
    const GreyWindow b = render_window(world, cam, x0 + d.x(), y0 + d.y(), 81, 81, x0, y0, 200 + k, 16, false);
    const MatchResult m = match_patch(a, q, b, Eigen::Matrix2d::Identity(), {q - d}, 4, MatchOptions{});
    ASSERT_TRUE(m.ok) << m.reason;
    s2 += (m.pixel - (q - d)).squaredNorm();
    ++n;
  }
  const double rms = std::sqrt(s2 / n);
  std::printf("[ match ] rendered terrain, sub-pixel shifts: rms %.4f px over %d\n", rms, n);
  EXPECT_LT(rms, 0.06);
}

class ExperimentRun : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "mastsim_point_exp_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  PointingExperimentRequest small(const std::string& name) {
    PointingExperimentRequest r;
    r.trials = 3;
    r.ranges = {10, 2};
    r.spp = 4;
    r.out = dir_ / name;
    return r;
  }
  fs::path dir_;
};

// The Table VI experiment with the true rig and exact correspondences: the target lands within
// 0.01 px of the aim pixel (the bound; the closed form gives ~1e-11 px), first and
// second pointing; the report has the Table VI fields and the plot is written.
TEST_F(ExperimentRun, TruthCorrespondencesLandExactly) {
  const nlohmann::json rep = run_pointing_experiment(small("truth"));
  for (const char* stage : {"first", "second"})
    for (const char* range : {"10", "2"}) {
      const nlohmann::json& s = rep[stage][range];
      ASSERT_EQ(s["n"].get<int>(), 3) << stage << " " << range << "\n" << rep["failures"].dump();
      EXPECT_LT(s["rms_dx_px"].get<double>(), 0.01);
      EXPECT_LT(s["rms_dy_px"].get<double>(), 0.01);
      EXPECT_LT(s["max_px"].get<double>(), 0.01);
      // Detection in the rendered image agrees with the exact landing to a fraction of a pixel.
      EXPECT_LT(s["detected"]["max_px"].get<double>(), 0.5);
    }
  EXPECT_EQ(rep["trials"].size(), 6u);
  EXPECT_TRUE(fs::is_regular_file(dir_ / "truth" / "report.json"));
  const io::ImageU16 png = io::read_image_u16(dir_ / "truth" / "landing_errors.png", 1);
  EXPECT_GT(png.width, 500);
  const std::string text = table_vi_text(rep);
  EXPECT_NE(text.find("0.591"), std::string::npos);  // the paper's 10 m first Δx, beside ours
}

// With image matching for the right correspondence, first pointing stays below 0.1 px (the
// issue's bound: the stereo match error enters the landing only through the range error, which
// the camera's offset from the pan/tilt axes turns into a small parallax).
TEST_F(ExperimentRun, MatchedCorrespondencesLandWithinATenth) {
  PointingExperimentRequest r = small("match");
  r.correspondence = Correspondence::match;
  const nlohmann::json rep = run_pointing_experiment(r);
  for (const char* range : {"10", "2"}) {
    const nlohmann::json& s = rep["first"][range];
    ASSERT_GE(s["n"].get<int>(), 2) << range << "\n" << rep["failures"].dump();
    EXPECT_LT(s["rms_dx_px"].get<double>(), 0.1) << range;
    EXPECT_LT(s["rms_dy_px"].get<double>(), 0.1) << range;
  }
}

// Writes a calibration folder as `mastsim calibrate` does (through calib's own writers) for the
// given mast and masthead models.
void write_calibration(const fs::path& cal, const rover::MastParams& mast_params,
                       const std::map<std::string, camera::CameraModel>& masthead_models) {
  calib::CalibratedMast mast;
  mast.mast = mast_params;
  mast.model_in_masthead = masthead_models;
  std::vector<calib::CameraCalibration> cams;
  for (const auto& [name, model] : masthead_models) {
    calib::CameraCalibration cc;
    cc.name = name;
    cc.spec.name = name;
    cc.spec.mount = rover::Mount::masthead;
    cc.fit.model = camera::move_model(model, mast_params.rover_from_masthead(0, 0));
    cams.push_back(cc);
  }
  calib::RoverFrames frames;
  frames.frames.push_back({});
  fs::create_directories(cal / "masthead");
  for (const auto& files : {calib::camera_calibration_files(cams, frames), calib::mast_calibration_files(mast)})
    for (const auto& [rel, text] : files) write_file_atomic(cal / rel, text);
}

// --cal. (1) A folder whose mast (rover_from_mast) is 1 cm and 3 mrad off: `point solve` equals the
// solver on that rig; and in the experiment the error cancels exactly, because the target is
// triangulated by cameras on the same mast: the believed target moves with the believed mast
// (landing within 1e-6 px, the solver's bound). (2) A folder whose Navcam masthead models are
// rolled by 3 mrad about the masthead's x axis: the landing is off (above 1e-3 px) by what that
// error makes, within a few pixels (3 mrad is 3.8 px at the Navcam's 1280 px focal length).
TEST_F(ExperimentRun, CalibratedRigFromACalibrationFolder) {
  const scenes::Scene scene = scenes::default_scene();
  const rover::Rig& truth = scene.rover.rig;
  std::map<std::string, camera::CameraModel> true_models, rolled_models;
  for (const rover::RigCamera& c : truth.cameras) {
    if (c.mount != rover::Mount::masthead) continue;
    true_models[c.name] = c.model;
    rolled_models[c.name] = c.name.rfind("navcam", 0) == 0
                                ? camera::move_model(c.model, geometry::Rigid3::from_rotation(geometry::rot_x(0.003)))
                                : c.model;
  }
  rover::MastParams off_mast = truth.mast;
  off_mast.translation += Vec3d(0.01, -0.005, 0.008);
  off_mast.rotation += Vec3d(0.003, -0.002, 0.001);
  write_calibration(dir_ / "cal_mast", off_mast, true_models);
  write_calibration(dir_ / "cal_roll", truth.mast, rolled_models);

  PointSolveRequest req;
  req.camera = "navcam_left";
  req.target_in_rover = Vec3d(10, -2, 0);
  req.cal = dir_ / "cal_mast";
  const nlohmann::json j = point_solve(req);
  EXPECT_EQ(j["rig"], "calibrated");
  rover::Rig believed = truth;
  believed.mast = off_mast;
  const pointing::Result r = pointing::solve(believed, "navcam_left", req.target_in_rover, std::nullopt, scene.rover.joints);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(j["pan_rad"].get<double>(), r.best().pan);
  EXPECT_EQ(j["tilt_rad"].get<double>(), r.best().tilt);

  PointingExperimentRequest e = small("exp_mast");
  e.ranges = {6};
  e.cal = dir_ / "cal_mast";
  nlohmann::json rep = run_pointing_experiment(e);
  EXPECT_EQ(rep["rig"], "calibrated");
  ASSERT_EQ(rep["first"]["6"]["n"].get<int>(), 3) << rep["failures"].dump();
  EXPECT_LT(rep["first"]["6"]["max_px"].get<double>(), 1e-6);

  e = small("exp_roll");
  e.ranges = {6};
  e.cal = dir_ / "cal_roll";
  rep = run_pointing_experiment(e);
  const nlohmann::json& f = rep["first"]["6"];
  ASSERT_EQ(f["n"].get<int>(), 3) << rep["failures"].dump();
  EXPECT_GT(f["rms_px"].get<double>(), 1e-3);
  EXPECT_LT(f["max_px"].get<double>(), 5);
}

TEST_F(ExperimentRun, BadRequestsWriteNothing) {
  PointingExperimentRequest r = small("bad");
  r.camera = "hazcam";
  EXPECT_THROW(run_pointing_experiment(r), InputError);
  r = small("bad");
  r.patch = 40;
  EXPECT_THROW(run_pointing_experiment(r), InputError);
  r = small("bad");
  r.cal = dir_ / "no_such_calibration";
  EXPECT_THROW(run_pointing_experiment(r), InputError);
  EXPECT_FALSE(fs::exists(dir_ / "bad"));
  EXPECT_THROW(parse_ranges("10,,2"), InputError);
  EXPECT_THROW(parse_ranges("10,-6"), InputError);
  EXPECT_THROW(parse_ranges("6,6"), InputError);
  EXPECT_EQ(parse_ranges("10,6,2.5"), (std::vector<double>{10, 6, 2.5}));
  EXPECT_EQ(range_key(10), "10");
  EXPECT_EQ(range_key(2.5), "2.5");
  EXPECT_THROW(parse_correspondence("guess"), InputError);
}

}  // namespace
}  // namespace mastsim::harness
