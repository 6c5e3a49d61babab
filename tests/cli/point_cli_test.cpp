// `mastsim point solve` and `mastsim point experiment`: the solved joints put the target on the
// aim pixel through the model `mastsim rig model` prints for them (an independent path through
// the CLI); unreachable targets and bad input exit 2 with one line and no output.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "camera/model_file.hpp"
#include "tests/cli/cli_util.hpp"

namespace {

using namespace clitest;
using Vec2d = Eigen::Vector2d;
using Vec3d = Eigen::Vector3d;

// A tiny scene: a turned rover, a mast with a tilt offset, one CAHVOR masthead camera and a body
// fish-eye, 64 × 48.
const char* kScene = R"({"mastsim_scene": 1, "name": "point",
  "rover": {"position_m": [0.5, -0.3, 0], "yaw_deg": 20, "body": false,
    "mast": {"translation_m": [0.30, 0.01, -1.40], "rotation_rad": [0.01, -0.02, 0.03], "tilt_offset_rad": 0.02},
    "cameras": [
      {"name": "mastcam", "mount": "masthead", "kind": "CAHVOR", "width": 64, "height": 48,
       "focal_mm": 6, "pixel_um": 40, "position_m": [0.06, 0.10, 0.05], "yaw_deg": 5, "seed": 4},
      {"name": "bodycam", "mount": "body", "kind": "CAHVORE", "width": 64, "height": 48,
       "focal_mm": 2.3, "pixel_um": 70, "position_m": [0.45, 0.05, -0.50], "pitch_deg": -35, "seed": 5}]}
})";

// The acceptance bound of the solver (1e-6 px), here through the CLI's printed numbers: JSON
// prints doubles that read back exactly, and `rig model` prints models that read back exactly.
constexpr double kLandingTolPx = 1e-6;

// Exit 2, nothing on stdout, one line on stderr: "mastsim: FLAG: ..." containing `fragment`.
void expect_flag_error(const Result& r, const std::string& flag, const std::string& fragment) {
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(r.err.rfind("mastsim: " + flag + ": ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find(fragment), std::string::npos) << "expected '" << fragment << "' in " << r.err;
}

class PointCli : public CliTest {
 protected:
  std::string scene() {
    const fs::path p = dir_ / "point.json";
    if (!fs::exists(p)) write_text(p, kScene);
    return p.string();
  }
  // The target's image at (pan, tilt) through the rover-frame model the CLI prints.
  Vec2d image(const std::string& scene_file, const std::string& camera, double pan, double tilt, const Vec3d& target) {
    std::vector<std::string> args = {"rig", "model"};
    if (!scene_file.empty()) args.push_back(scene_file);
    args.insert(args.end(), {"--camera", camera, "--pan", fmt(pan), "--tilt", fmt(tilt), "--frame", "rover"});
    const auto m = mastsim::camera::parse_model(ok(args), "rig model");
    const auto q = mastsim::camera::project(m, target);
    EXPECT_TRUE(q.has_value());
    return q ? *q : Vec2d(NAN, NAN);
  }
};

TEST_F(PointCli, SolveLandsOnTheImageCentre) {
  const Vec3d target(10, -2, 0);
  const std::string out = ok({"point", "solve", "--camera", "navcam_left", "--target", "10", "-2", "0"});
  const nlohmann::json j = nlohmann::json::parse(out);
  const double pan = j["pan_rad"], tilt = j["tilt_rad"];
  EXPECT_EQ(j["rig"], "true");
  ASSERT_TRUE(j["solutions"].is_array());
  EXPECT_GE(j["solutions"].size(), 1u);
  const nlohmann::json& chosen = j["solutions"][j["chosen"].get<size_t>()];
  EXPECT_TRUE(chosen["exact"].get<bool>());
  EXPECT_TRUE(chosen["in_limits"].get<bool>());
  EXPECT_EQ(chosen["pan_rad"].get<double>(), pan);
  // navcam_left is 1024 × 768: the image centre is (511.5, 383.5).
  EXPECT_EQ(j["aim_px"][0].get<double>(), 511.5);
  EXPECT_EQ(j["aim_px"][1].get<double>(), 383.5);
  const Vec2d q = image("", "navcam_left", pan, tilt, target);
  EXPECT_LE((q - Vec2d(511.5, 383.5)).norm(), kLandingTolPx) << q.transpose();
}

// A scene file, a tilt offset, an aim pixel away from the centre.
TEST_F(PointCli, SolveWithSceneAndAimPixel) {
  const Vec3d target(4, 1.5, 0.2);
  const nlohmann::json j = nlohmann::json::parse(
      ok({"point", "solve", scene(), "--camera", "mastcam", "--target", "4", "1.5", "0.2", "--aim", "10.25", "40"}));
  const Vec2d q = image(scene(), "mastcam", j["pan_rad"], j["tilt_rad"], target);
  EXPECT_LE((q - Vec2d(10.25, 40)).norm(), kLandingTolPx) << q.transpose();
  // --from picks the solution nearest the given joints; the default (0, 0) already is.
  const nlohmann::json k = nlohmann::json::parse(ok({"point", "solve", scene(), "--camera", "mastcam", "--target", "4",
                                                     "1.5", "0.2", "--aim", "10.25", "40", "--from", "0.1", "-0.1"}));
  EXPECT_EQ(k["pan_rad"].get<double>(), j["pan_rad"].get<double>());
}

TEST_F(PointCli, UnreachableAndBadInputExitTwo) {
  // High above the mast: the tilt needed exceeds the 0.7 rad limit.
  Result r = run({"point", "solve", "--camera", "navcam_left", "--target", "2", "0", "-9"});
  expect_flag_error(r, "--target", "cannot be reached");
  EXPECT_NE(r.err.find("outside the joint limits"), std::string::npos) << r.err;
  // On the pan axis.
  r = run({"point", "solve", "--camera", "navcam_left", "--target", "0.3443", "-0.0043", "3"});
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(r.out, "");
  EXPECT_NE(r.err.find("cannot be reached"), std::string::npos) << r.err;
  expect_flag_error(run({"point", "solve", scene(), "--camera", "bodycam", "--target", "3", "0", "0"}), "--camera", "camera 'bodycam' is on the body");
  expect_flag_error(run({"point", "solve", "--camera", "nocam", "--target", "3", "0", "0"}), "--camera", "no camera named 'nocam'");
  expect_flag_error(run({"point", "solve", "--camera", "navcam_left", "--target", "3", "0", "0", "--aim", "2000", "5"}),
                     "--aim", "(2000, 5) is outside");
  expect_flag_error(run({"point", "solve", "--camera", "navcam_left", "--target", "nan", "0", "0"}), "--target", "not a finite point");
  r = run({"point", "solve", "--camera", "navcam_left", "--target", "3", "0"});
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(r.out, "");
  r = run({"point", "solve", "--camera", "navcam_left", "--target", "3", "0", "0", "--cal", (dir_ / "nocal").string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

TEST_F(PointCli, HelpStartsWithAnExample) {
  for (const char* sub : {"solve", "experiment"}) {
    const std::string h = ok({"point", sub, "--help"});
    EXPECT_NE(h.find("Example:\n  mastsim point"), std::string::npos) << h;
  }
}

// One trial at one range, 1 spp: the report holds Table VI's fields and the exact landing is on
// the aim pixel (truth correspondences: 0.01 px, the issue's bound).
TEST_F(PointCli, ExperimentWritesTheReport) {
  const fs::path out = dir_ / "exp";
  const Result r = run({"point", "experiment", "--trials", "1", "--ranges", "6", "--spp", "1", "--out", out.string()});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("Table VI"), std::string::npos) << r.out;
  const nlohmann::json j = nlohmann::json::parse(read_text(out / "report.json"));
  for (const char* stage : {"first", "second"}) {
    const nlohmann::json& s = j[stage]["6"];
    ASSERT_EQ(s["n"].get<int>(), 1) << j["failures"].dump();
    EXPECT_LT(s["rms_dx_px"].get<double>(), 0.01);
    EXPECT_LT(s["rms_dy_px"].get<double>(), 0.01);
    EXPECT_TRUE(s.contains("detected"));
  }
  EXPECT_TRUE(fs::is_regular_file(out / "landing_errors.png"));
  std::set<std::string> files;
  for (const auto& e : fs::directory_iterator(out)) files.insert(e.path().filename().string());
  // The campaign's identity and its one trial's record (docs/scale-out.md) beside the report.
  EXPECT_EQ(files, (std::set<std::string>{"campaign.json", "landing_errors.png", "report.json", "trials"}));
}

TEST_F(PointCli, ExperimentBadFlagsWriteNothing) {
  const fs::path out = dir_ / "exp";
  expect_flag_error(run({"point", "experiment", "--ranges", "6,x", "--out", out.string()}), "--ranges", "'x'");
  expect_flag_error(run({"point", "experiment", "--correspondence", "guess", "--out", out.string()}),
                     "--correspondence", "'guess'");
  expect_flag_error(run({"point", "experiment", "--camera", "hazcam", "--out", out.string()}), "--camera", "camera 'hazcam_left' is on the body");
  expect_flag_error(run({"point", "experiment", "--trials", "0", "--out", out.string()}), "--trials", "must be");
  expect_flag_error(run({"point", "experiment", "--noise", "mars", "--out", out.string()}), "--noise", "rocky8");
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
