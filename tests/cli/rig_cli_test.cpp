// `mastsim rig model`: the site-frame model is byte for byte the camera file `mastsim render`
// writes; the rover- and masthead-frame models are consistent with the mast kinematics; bad
// flags and cameras exit 2 with one line.
#include <string>
#include <vector>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "geometry/rigid.hpp"
#include "tests/cli/cli_util.hpp"

namespace {

using namespace clitest;
using mastsim::geometry::Rigid3;
using mastsim::geometry::rot_x;
using mastsim::geometry::rot_y;
using mastsim::geometry::rot_z;
using Vec3d = Eigen::Vector3d;

// A tiny scene: a rover away from the site origin and turned, a non-default mast with a tilt
// offset, one CAHVOR camera on the masthead and one CAHVORE fish-eye on the body, 64 × 48 each.
const char* kRigScene = R"({"mastsim_scene": 1, "name": "rig",
  "terrain": {"seed": 3, "size_m": 8, "resolution_m": 0.25, "relief_m": 0.02},
  "rover": {"position_m": [0.5, -0.3, 0], "yaw_deg": 20, "body": false,
    "mast": {"translation_m": [0.30, 0.01, -1.40], "rotation_rad": [0.01, -0.02, 0.03], "tilt_offset_rad": 0.02},
    "cameras": [
      {"name": "mastcam", "mount": "masthead", "kind": "CAHVOR", "width": 64, "height": 48,
       "focal_mm": 6, "pixel_um": 40, "position_m": [0.06, 0.10, 0.05], "seed": 4},
      {"name": "bodycam", "mount": "body", "kind": "CAHVORE", "width": 64, "height": 48,
       "focal_mm": 2.3, "pixel_um": 70, "position_m": [0.45, 0.05, -0.50], "pitch_deg": -35, "seed": 5}]},
  "boards": [{"name": "b", "position_m": [3, 0, -0.8], "rows": 3, "cols": 3, "spacing_m": 0.15,
    "dot_diameter_m": 0.08, "margin_m": 0.15}]
})";

// The scene's mast, written out: rover_from_masthead = Trans·Rx·Ry·Rz · Rz(pan)·Ry(tilt + 0.02).
Rigid3 rover_from_masthead(double pan, double tilt) {
  const Rigid3 rover_from_mast{rot_x(0.01) * rot_y(-0.02) * rot_z(0.03), Vec3d(0.30, 0.01, -1.40)};
  return rover_from_mast * Rigid3::from_rotation(rot_z(pan) * rot_y(tilt + 0.02));
}
// site_from_rover = Trans · Rz(yaw).
Rigid3 site_from_rover() { return {rot_z(20 * M_PI / 180), Vec3d(0.5, -0.3, 0)}; }

class RigCli : public CliTest {
 protected:
  std::string scene() {
    const fs::path p = dir_ / "rig.json";
    if (!fs::exists(p)) write_text(p, kRigScene);
    return p.string();
  }
  // `mastsim rig model` output.
  std::string model(const std::string& camera, double pan, double tilt, const std::string& frame = "") {
    std::vector<std::string> args = {"rig", "model", scene(), "--camera", camera, "--pan", fmt(pan), "--tilt", fmt(tilt)};
    if (!frame.empty()) args.insert(args.end(), {"--frame", frame});
    return ok(args);
  }
  // The camera file `mastsim render` writes for the same view.
  std::string rendered(const std::string& camera, double pan, double tilt, const std::string& file) {
    const fs::path out = dir_ / ("render_" + camera);
    const Result r = run({"render", scene(), "--camera", camera, "--pan", fmt(pan), "--tilt", fmt(tilt), "--spp", "1",
                          "--no-adaptive", "--out", out.string()});
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_TRUE(fs::exists(out / file)) << file;
    return read_text(out / file);
  }
};

// Points in front of a model (in its frame): along rays of a pixel grid, 2-25 m out.
std::vector<Vec3d> points_in_view(const mastsim::camera::CameraModel& m) {
  std::vector<Vec3d> out;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      const Eigen::Vector2d px(m.width * (0.1 + 0.26 * i), m.height * (0.1 + 0.26 * j));
      const auto ray = mastsim::camera::unproject(m, px);
      if (ray) out.push_back(ray->origin + (2.0 + 1.5 * (i * 4 + j)) * ray->direction);
    }
  }
  return out;
}

void expect_same_projections(const mastsim::camera::CameraModel& a, const mastsim::camera::CameraModel& b,
                             const std::vector<Vec3d>& pts, double tol_px) {
  ASSERT_GE(pts.size(), 12u);
  for (const Vec3d& p : pts) {
    const auto qa = mastsim::camera::project(a, p), qb = mastsim::camera::project(b, p);
    ASSERT_TRUE(qa && qb) << p.transpose();
    EXPECT_LT((*qa - *qb).norm(), tol_px) << p.transpose();
  }
}

TEST_F(RigCli, SiteFrameIsTheRenderedCameraFileByteForByte) {
  const double pan = 0.41, tilt = -0.37;
  const std::string mast = model("mastcam", pan, tilt);
  EXPECT_EQ(mast, rendered("mastcam", pan, tilt, "camera.cahvor"));
  EXPECT_EQ(mast, model("mastcam", pan, tilt, "site"));  // site is the default
  const std::string body = model("bodycam", pan, tilt);
  EXPECT_EQ(body, rendered("bodycam", pan, tilt, "camera.cahvore"));
  // Pan/tilt move the mast camera, not the body camera.
  EXPECT_NE(mast, model("mastcam", 0, 0));
  EXPECT_EQ(body, model("bodycam", 0, 0));
  EXPECT_EQ(mastsim::camera::parse_model(mast, "mast").kind(), mastsim::camera::ModelKind::cahvor);
  EXPECT_EQ(mastsim::camera::parse_model(body, "body").kind(), mastsim::camera::ModelKind::cahvore);
}

TEST_F(RigCli, RoverAndMastheadFramesAreConsistent) {
  namespace cam = mastsim::camera;
  const double pan = -0.8, tilt = 0.3;
  const cam::CameraModel masthead = cam::parse_model(model("mastcam", pan, tilt, "masthead"), "masthead");
  const cam::CameraModel rover = cam::parse_model(model("mastcam", pan, tilt, "rover"), "rover");
  const cam::CameraModel site = cam::parse_model(model("mastcam", pan, tilt, "site"), "site");
  // The masthead model does not depend on pan/tilt.
  EXPECT_EQ(model("mastcam", pan, tilt, "masthead"), model("mastcam", 1.5, -1.0, "masthead"));
  // Moving the masthead model by rover_from_masthead gives the rover model's projections ...
  const Rigid3 t = rover_from_masthead(pan, tilt);
  const cam::CameraModel moved = cam::move_model(masthead, t);
  std::vector<Vec3d> in_rover;
  for (const Vec3d& p : points_in_view(masthead)) in_rover.push_back(t * p);
  expect_same_projections(moved, rover, in_rover, 1e-9);
  // ... and the masthead model sees the rover points mapped back exactly where the rover model does.
  for (const Vec3d& p : in_rover) {
    const auto qr = cam::project(rover, p), qm = cam::project(masthead, t.inverse() * p);
    ASSERT_TRUE(qr && qm);
    EXPECT_LT((*qr - *qm).norm(), 1e-9);
  }
  // The site model is the rover model moved by site_from_rover.
  std::vector<Vec3d> in_site;
  for (const Vec3d& p : in_rover) in_site.push_back(site_from_rover() * p);
  expect_same_projections(cam::move_model(rover, site_from_rover()), site, in_site, 1e-9);

  // A body camera: the rover model is the same at every pose, and is the site model moved back.
  const cam::CameraModel body_rover = cam::parse_model(model("bodycam", pan, tilt, "rover"), "body rover");
  EXPECT_EQ(model("bodycam", pan, tilt, "rover"), model("bodycam", 0, 0, "rover"));
  const cam::CameraModel body_site = cam::parse_model(model("bodycam", pan, tilt), "body site");
  std::vector<Vec3d> body_pts;
  for (const Vec3d& p : points_in_view(body_rover)) body_pts.push_back(site_from_rover() * p);
  expect_same_projections(cam::move_model(body_rover, site_from_rover()), body_site, body_pts, 1e-9);
}

TEST_F(RigCli, DefaultSceneWorksWithoutAScene) {
  const std::string text = ok({"rig", "model", "--camera", "navcam_left", "--pan", "0.3", "--tilt", "-0.4"});
  const auto m = mastsim::camera::parse_model(text, "navcam_left");
  EXPECT_EQ(m.width, 1024);
  EXPECT_EQ(m.height, 768);
  EXPECT_EQ(text.rfind("# mastsim true camera model, site frame", 0), 0u) << text;
}

TEST_F(RigCli, HelpStartsWithAnExample) {
  const Result r = run({"rig", "model", "--help"});
  EXPECT_EQ(r.status, 0);
  const size_t example = r.out.find("Example:\n  mastsim rig model");
  EXPECT_NE(example, std::string::npos) << r.out;
  EXPECT_LT(example, r.out.find("Usage")) << r.out;  // before the option list
}

TEST_F(RigCli, BadInputExitsTwoWithOneLine) {
  auto one_line = [](const Result& r) {
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_EQ(r.out, "");
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_EQ(r.err.rfind("mastsim: ", 0), 0u) << r.err;
  };
  {
    const Result r = run({"rig", "model", scene(), "--camera", "mastcam", "--frame", "camera"});
    one_line(r);
    EXPECT_NE(r.err.find("--frame"), std::string::npos) << r.err;
  }
  {
    const Result r = run({"rig", "model", scene(), "--camera", "nope"});
    one_line(r);
    for (const char* name : {"nope", "mastcam", "bodycam"}) EXPECT_NE(r.err.find(name), std::string::npos) << r.err;
  }
  {
    const Result r = run({"rig", "model", scene(), "--camera", "bodycam", "--frame", "masthead"});
    one_line(r);
    EXPECT_NE(r.err.find("body"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--frame"), std::string::npos) << r.err;
  }
  one_line(run({"rig", "model", scene()}));  // --camera is required
  one_line(run({"rig", "model", (dir_ / "missing.json").string(), "--camera", "mastcam"}));
  one_line(run({"rig", "model", scene(), "--camera", "mastcam", "--pan", "nan"}));
}

}  // namespace
