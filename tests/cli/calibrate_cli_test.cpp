// `mastsim calibrate cameras|mast` on small generated datasets (the Navcam pair: 8 camera-cal
// items, 10 mast-cal items at two mast poses each, 8 spp), scored against their truth, and bad
// datasets refused with exit 2.
#include <cstdio>

#include <nlohmann/json.hpp>

#include "tests/cli/cli_util.hpp"

namespace {

using clitest::CliTest;
using clitest::Result;
namespace fs = clitest::fs;
using clitest::fs::path;
using nlohmann::json;

const path kPlans = path(MASTSIM_SOURCE_DIR) / "tests" / "data" / "plans";

json read_json(const path& p) { return json::parse(clitest::read_text(p)); }

class CalibrateCli : public CliTest {
 protected:
  // A command that must succeed (the dataset command reports on stderr).
  void must(const std::vector<std::string>& args) {
    const Result r = run(args);
    ASSERT_EQ(r.status, 0) << r.err;
  }
  // Generates the two small datasets with the given noise and calibrates cameras, then the mast
  // with 6 and with 4 parameters. Noise-free, the error budget and the OpenCV peer are skipped
  // (there is no error to split, and they cost time).
  void calibrate(const std::string& noise) {
    const path cal_ds = dir_ / "cal", mast_ds = dir_ / "mast";
    must({"dataset", "--plan", (kPlans / "mast-cameras-cal-small.json").string(), "--noise", noise, "--out", cal_ds.string()});
    must({"dataset", "--plan", (kPlans / "navcam-mast-small.json").string(), "--noise", noise, "--out", mast_ds.string()});
    std::vector<std::string> cameras = {"calibrate", "cameras", cal_ds.string(), "--out", (dir_ / "CAL").string()};
    if (noise == "off") cameras.insert(cameras.end(), {"--no-budget", "--no-opencv"});
    const Result c = run(cameras);
    ASSERT_EQ(c.status, 0) << c.err;
    const Result m = run({"calibrate", "mast", mast_ds.string(), "--cameras", (dir_ / "CAL").string(), "--out", (dir_ / "CAL").string()});
    ASSERT_EQ(m.status, 0) << m.err;
    const Result m4 = run({"calibrate", "mast", mast_ds.string(), "--cameras", (dir_ / "CAL").string(), "--out",
                           (dir_ / "CAL4").string(), "--params", "4"});
    ASSERT_EQ(m4.status, 0) << m4.err;
    cameras_ = read_json(dir_ / "CAL" / "cameras_report.json");
    mast_ = read_json(dir_ / "CAL" / "mast_report.json");
    mast4_ = read_json(dir_ / "CAL4" / "mast_report.json");
    for (const char* f : {"cameras.json", "navcam_left.cahvor", "navcam_right.cahvor", "cameras_summary.md",
                          "residuals_navcam_left.png", "mast.json", "masthead/navcam_left.cahvor", "mast_summary.md",
                          "mast_residuals_navcam_right.png"}) {
      EXPECT_TRUE(fs::is_regular_file(dir_ / "CAL" / f)) << f;
    }
  }
  // The mast calibration again on the mast dataset and CAL, into dir_/out with the extra flags;
  // its report.
  json mast_again(const std::string& out, const std::vector<std::string>& flags) {
    std::vector<std::string> args = {"calibrate", "mast", (dir_ / "mast").string(), "--cameras", (dir_ / "CAL").string(),
                                     "--out", (dir_ / out).string()};
    args.insert(args.end(), flags.begin(), flags.end());
    const Result r = run(args);
    EXPECT_EQ(r.status, 0) << r.err;
    return read_json(dir_ / out / "mast_report.json");
  }
  json cameras_, mast_, mast4_;
};

TEST_F(CalibrateCli, NoiseFreeRecoversTheMastAndTheModels) {
  ASSERT_NO_FATAL_FAILURE(calibrate("off"));
  for (const char* cam : {"pancam_left", "pancam_right", "navcam_left", "navcam_right"}) {
    const json& t = cameras_["cameras"][cam]["truth"];
    // Noise-free images: detection errors of ~0.01 px (tests/calib) are all that is left, so the
    // model projects like the truth to a few hundredths of a pixel over 1-20 m.
    EXPECT_LT(t["projection_rms_px"].get<double>(), 0.05) << cam;
  }
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    // The mast projection over the whole pan/tilt range (issue 5: below 0.05 px).
    EXPECT_LT(mast_["truth"]["projection_rms_px"][cam].get<double>(), 0.05) << cam;
  }
  // Noise-free readings are exact (the plan's joints sit on encoder steps): they are held.
  EXPECT_FALSE(mast_["joints"]["refined"].get<bool>());
  // Issue 5: mast parameters within 0.2 mm and 0.05 mrad of truth.
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(mast_["truth"]["translation_error_mm"][i].get<double>()), 0.2) << i;
    EXPECT_LT(std::abs(mast_["truth"]["rotation_error_mrad"][i].get<double>()), 0.05) << i;
  }
  // The models are refined by default (the camera calibration wrote every S and the pair's
  // cross-covariance). Held as calibrated (--models fixed), they keep the camera calibration's
  // error from the noise-free images' sampling, 0.008-0.020 px here, which the mast images take
  // down (measured, left / right, refined against held: 0.0077 / 0.0078 against 0.0163 / 0.0155 px
  // at this seed; 0.0097 / 0.0103 against 0.0176 / 0.0201 at seed 2; 0.0073 / 0.0077 against
  // 0.0077 / 0.0158 at seed 3). Each camera gains, and the pair by at least a fifth.
  EXPECT_TRUE(mast_["models"]["refined"].get<bool>());
  EXPECT_TRUE(mast_["models"]["cross_covariance"].get<bool>());
  const json mast_held = mast_again("CAL-models-fixed", {"--models", "fixed"});
  EXPECT_FALSE(mast_held["models"]["refined"].get<bool>());
  double sum_refined = 0, sum_fixed = 0;
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    const double refined = mast_["truth"]["projection_rms_px"][cam].get<double>();
    const double fixed = mast_held["truth"]["projection_rms_px"][cam].get<double>();
    std::printf("%s: mast projection rms %.4f px with the models refined, %.4f px held\n", cam, refined, fixed);
    EXPECT_LT(refined, fixed) << cam;
    sum_refined += refined;
    sum_fixed += fixed;
    EXPECT_GT(mast_["models"]["change_rms_px"][cam].get<double>(), 0.0) << cam;
  }
  EXPECT_LT(sum_refined, 0.8 * sum_fixed);

  // A malformed cameras_covariance.json names the file and the field, and nothing is written.
  const path cov = dir_ / "CAL" / "cameras_covariance.json";
  json bad = read_json(cov);
  bad["pairs"][0]["covariance"][3].erase(0);
  clitest::write_text(cov, bad.dump(1));
  const path out = dir_ / "CAL-bad";
  const Result r = run({"calibrate", "mast", (dir_ / "mast").string(), "--cameras", (dir_ / "CAL").string(), "--out", out.string()});
  clitest::expect_input_error(r, cov.string(), 0, "pairs[0].covariance[3]", false);
  EXPECT_FALSE(fs::exists(out / "mast_report.json"));
}

TEST_F(CalibrateCli, DefaultNoiseGivesTableVInForm) {
  ASSERT_NO_FATAL_FAILURE(calibrate("default"));
  for (const char* cam : {"pancam_left", "pancam_right", "navcam_left", "navcam_right"}) {
    const json& c = cameras_["cameras"][cam];
    // Issue 5: frame-aligned projection rms below 0.3 px once the rover frame's error is removed
    // (the four cameras are fitted together, so the survey moves them as one body).
    EXPECT_LT(c["truth"]["projection_rms_px_aligned"].get<double>(), 0.3) << cam;
    // Without the alignment the frame's error (2 mm over 0.5 m: milliradians) dominates.
    EXPECT_GT(c["truth"]["projection_rms_px"].get<double>(), c["truth"]["projection_rms_px_aligned"].get<double>()) << cam;
    // The peer ran on the same detections and was scored the same way.
    EXPECT_TRUE(c["opencv"]["truth"].contains("projection_rms_px_aligned")) << cam;
  }
  EXPECT_TRUE(mast_["rig_pose"]["refined"].get<bool>());
  // The models are refined too, with the camera calibration's cross-covariances; not with 4 parameters.
  EXPECT_TRUE(mast_["models"]["refined"].get<bool>());
  EXPECT_TRUE(mast_["models"]["cross_covariance"].get<bool>());
  EXPECT_FALSE(mast4_["models"]["refined"].get<bool>());
  // The items' joints are fitted (rig.json gives the encoders a reading noise), and come out
  // closer to their truth than the encoders read them (measured: 0.07 -> 0.03-0.04 mrad rms).
  EXPECT_TRUE(mast_["joints"]["refined"].get<bool>());
  EXPECT_FALSE(mast4_["joints"]["refined"].get<bool>());
  for (size_t axis = 0; axis < 2; ++axis) {
    EXPECT_LT(mast_["truth"]["joint_error_rms_mrad"]["fitted"][axis].get<double>(),
              0.8 * mast_["truth"]["joint_error_rms_mrad"]["readings"][axis].get<double>()) << axis;
  }
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    // Issue 5: the mast stage's frame-aligned projection rms over the whole joint range below
    // 0.3 px (measured 0.086 / 0.086 px; with the readings held as exact, 1.34 px).
    EXPECT_LT(mast_["truth"]["projection_rms_px_aligned"][cam].get<double>(), 0.3) << cam;
    // Table V: six-parameter residuals about a pixel or less, four-parameter ones several times larger.
    const double r6 = std::hypot(mast_["residual_rms_px"][cam][0].get<double>(), mast_["residual_rms_px"][cam][1].get<double>());
    const double r4 = std::hypot(mast4_["residual_rms_px"][cam][0].get<double>(), mast4_["residual_rms_px"][cam][1].get<double>());
    EXPECT_LT(r6, 1.6) << cam;
    EXPECT_GT(r4, 3 * r6) << cam;
  }
  // The error budget names every source.
  for (const char* s : {"total_station", "prism_frame", "image", "all"}) {
    EXPECT_TRUE(cameras_["error_budget"]["sources"].contains(s)) << s;
  }
  EXPECT_TRUE(mast_["truth"].contains("rover_frame_error"));
  // The readings held as exact (--joints fixed, the paper's eq. 9-10): their 0.06 mrad errors pass
  // into ψ (and the models), and the aligned error is fifteen times larger (measured 1.34 against
  // 0.086 px).
  const json mast_held = mast_again("CAL-held", {"--joints", "fixed"});
  EXPECT_FALSE(mast_held["joints"]["refined"].get<bool>());
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    std::printf("%s: aligned mast error %.3f px, %.3f px with the joints held\n", cam,
                mast_["truth"]["projection_rms_px_aligned"][cam].get<double>(),
                mast_held["truth"]["projection_rms_px_aligned"][cam].get<double>());
    EXPECT_GT(mast_held["truth"]["projection_rms_px_aligned"][cam].get<double>(),
              2 * mast_["truth"]["projection_rms_px_aligned"][cam].get<double>()) << cam;
  }
  // The models held as calibrated (--models fixed): the Navcams' calibration errors pass into ψ,
  // and the aligned error is larger (measured 0.155 / 0.162 px against 0.086 / 0.086 px, a ratio
  // of 0.55; 0.39 on the datasets before the measurement streams were keyed by the plan).
  const json mast_models_held = mast_again("CAL-models-fixed", {"--models", "fixed"});
  for (const char* cam : {"navcam_left", "navcam_right"}) {
    const double refined = mast_["truth"]["projection_rms_px_aligned"][cam].get<double>();
    const double fixed = mast_models_held["truth"]["projection_rms_px_aligned"][cam].get<double>();
    std::printf("%s: aligned mast error %.3f px with the models refined, %.3f px held\n", cam, refined, fixed);
    EXPECT_LT(refined, 0.7 * fixed) << cam;
  }

  // Same inputs, same bytes out, whatever the thread count (the timing files aside): the whole
  // calibration again on one thread, every output file compared with the first run's.
  const path one = dir_ / "CAL1";
  must({"calibrate", "cameras", (dir_ / "cal").string(), "--out", one.string(), "--threads", "1"});
  must({"calibrate", "mast", (dir_ / "mast").string(), "--cameras", one.string(), "--out", one.string(), "--threads", "1"});
  int compared = 0;
  for (const auto& e : fs::recursive_directory_iterator(one)) {
    if (!e.is_regular_file() || e.path().filename().string().find("_timing.json") != std::string::npos) continue;
    const path rel = fs::relative(e.path(), one);
    ASSERT_TRUE(fs::is_regular_file(dir_ / "CAL" / rel)) << rel;
    if (rel == "mast_report.json") {  // it names its --cameras folder, which differs here
      json a = read_json(e.path()), b = read_json(dir_ / "CAL" / rel);
      EXPECT_EQ(a["cameras_calibration"], one.string());
      a.erase("cameras_calibration");
      b.erase("cameras_calibration");
      EXPECT_TRUE(a.dump(1) == b.dump(1)) << rel << " differs";
    } else {
      EXPECT_TRUE(clitest::read_text(e.path()) == clitest::read_text(dir_ / "CAL" / rel)) << rel << " differs";
    }
    ++compared;
  }
  EXPECT_GT(compared, 10);
}

// The Hazcams are calibrated with the rover pitched back, so in a prism survey of their own; the
// mast dataset's three low boards, which the Navcams see at three mast poses each and the Hazcams
// once, place them in the mast session's frame (calib/body_fit). Default noise: each session's
// rover frame is off by its survey's error, milliradians, which the Hazcams' 307 px focal length
// turns into tenths of a pixel.
TEST_F(CalibrateCli, TheMastSessionPlacesTheHazcamsInItsFrame) {
  const path cal_ds = dir_ / "cal", mast_ds = dir_ / "mast", cal = dir_ / "CAL";
  must({"dataset", "--plan", (kPlans / "body-cal-small.json").string(), "--out", cal_ds.string()});
  must({"dataset", "--plan", (kPlans / "body-mast-small.json").string(), "--out", mast_ds.string()});
  must({"calibrate", "cameras", cal_ds.string(), "--out", cal.string(), "--no-budget", "--no-opencv"});
  must({"calibrate", "mast", mast_ds.string(), "--cameras", cal.string(), "--out", cal.string()});
  const json cams = read_json(cal / "cameras_report.json"), mast = read_json(cal / "mast_report.json");
  ASSERT_EQ(cams["rover_frames"].size(), 2u);  // level (Navcam) and pitched (Hazcam)
  // The rover frame from every prism shot of the level setup, both datasets' (8 + 13 items).
  EXPECT_EQ(mast["rover_frame_prism_shots"].get<int>(), 4 * (18 + 13));
  const json& b = mast["body_cameras"];
  ASSERT_TRUE(b["placed"].get<bool>()) << b.dump();
  EXPECT_EQ(b["cameras"], json::array({"hazcam_left", "hazcam_right"}));
  for (const char* cam : {"hazcam_left", "hazcam_right"}) {
    EXPECT_TRUE(fs::is_regular_file(cal / "body" / (std::string(cam) + ".cahvore"))) << cam;
    // Image noise alone: the detector's few hundredths of a pixel.
    EXPECT_LT(b["residual_rms_px"][cam][0].get<double>(), 0.1) << cam;
    const json& t = mast["truth"]["body_cameras"][cam];
    const double placed = t["projection_rms_px_in_session_frame"].get<double>();
    const double own = t["projection_rms_px_own_frame_in_session_frame"].get<double>();
    const double aligned = cams["cameras"][cam]["truth"]["projection_rms_px_aligned"].get<double>();
    std::printf("%s against the truth in the mast session's frame: %.3f px placed, %.3f px in its own session's frame "
                "(its camera calibration, frame-aligned: %.3f px)\n", cam, placed, own, aligned);
    // Placed, the Hazcam differs from the truth in the mast cameras' frame by its own calibration
    // error and the placement's, from three boards seen once each at 4 spp here (measured, left /
    // right: 0.32 / 0.29 px at this seed, 0.42 / 0.40 at seed 2, 0.42 / 0.43 at seed 3; 0.09 / 0.10
    // px with the demo's full plans at 16 spp); in its own session's frame by the two surveys'
    // difference too (0.62 / 0.66, 0.64 / 0.62, 0.68 / 0.67 px): 1.5-2.3 times as much.
    EXPECT_LT(placed, 0.5) << cam;
    EXPECT_GT(own, 1.3 * placed) << cam;
  }
  // The paper's way keeps them in their own frame: no body/ models, and the rig loads cameras.json's.
  const path paper = dir_ / "CAL-own";
  fs::copy(cal, paper, fs::copy_options::recursive);
  fs::remove_all(paper / "body");
  fs::remove(paper / "mast.json");
  must({"calibrate", "mast", mast_ds.string(), "--cameras", paper.string(), "--out", paper.string(), "--body-cameras", "own-frame"});
  EXPECT_FALSE(fs::exists(paper / "body"));
  EXPECT_EQ(clitest::read_text(paper / "mast.json").find("body_cameras"), std::string::npos);
  EXPECT_FALSE(read_json(paper / "mast_report.json")["body_cameras"]["placed"].get<bool>());
  // With four parameters the boards stay where their survey put them, which would place the
  // Hazcams no better than their own frame: they are not placed, and the report says why.
  const path four = dir_ / "CAL4";
  must({"calibrate", "mast", mast_ds.string(), "--cameras", cal.string(), "--out", four.string(), "--params", "4"});
  const json m4 = read_json(four / "mast_report.json");
  EXPECT_FALSE(m4["body_cameras"]["placed"].get<bool>());
  EXPECT_NE(m4["body_cameras"]["why_not"].get<std::string>().find("not refined"), std::string::npos);
  EXPECT_FALSE(fs::exists(four / "body"));
}

// A fixed-point start on survey-placed boards can bend a CAHVOR camera's O and R to absorb the
// boards' pose errors, and the joint board solve then stayed in that basin: on the built-in
// camera-cal plan at seed 2 the left Pancam converged to 0.110 / 0.083 px residuals and 1.12 px
// against truth (frame-aligned), against a detector noise of 0.016 px. The joint solve now also
// starts once with the distortion reset and keeps the lower cost (calib/cahvor_fit.cpp). The plan
// is that plan's ten Pancam items, left camera only, under its name: the same images and shots.
TEST_F(CalibrateCli, ThePancamFitDoesNotStayInABentStartsBasin) {
  const path ds = dir_ / "pancam", cal = dir_ / "CAL";
  must({"dataset", "--plan", (kPlans / "pancam-cal-seed2.json").string(), "--seed", "2", "--out", ds.string()});
  must({"calibrate", "cameras", ds.string(), "--out", cal.string(), "--no-budget", "--no-opencv"});
  const json c = read_json(cal / "cameras_report.json")["cameras"]["pancam_left"];
  std::printf("pancam_left: residual rms %.4f / %.4f px, %.3f px against truth frame-aligned\n", c["residual_rms_px"][0].get<double>(),
              c["residual_rms_px"][1].get<double>(), c["truth"]["projection_rms_px_aligned"].get<double>());
  // The residuals are the detector's (0.016 px measured, 0.023 px against the true dots); the
  // model is then a few hundredths of a pixel from the truth over 1-20 m (measured 0.038 px).
  for (int axis = 0; axis < 2; ++axis) EXPECT_LT(c["residual_rms_px"][axis].get<double>(), 0.03) << axis;
  EXPECT_LT(c["truth"]["projection_rms_px_aligned"].get<double>(), 0.1);
}

TEST_F(CalibrateCli, BadDatasetsAreRefused) {
  const path ds = dir_ / "tiny";
  // Two Navcam items: a calibration needs more boards than that (coplanar, too few detections).
  clitest::write_text(dir_ / "tiny.json", R"({"mastsim_plan": 1, "name": "tiny", "spp": 4, "items": [
    {"id": "a", "cameras": ["navcam_left"], "pan_rad": 0, "tilt_rad": -0.1745, "boards": [{"position_m": [3.0, -0.1, -0.6]}]}]})");
  must({"dataset", "--plan", (dir_ / "tiny.json").string(), "--out", ds.string()});
  const path out = dir_ / "out";
  Result r = run({"calibrate", "cameras", ds.string(), "--out", out.string()});
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("navcam_left: calibration failed"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out / "cameras_report.json"));

  // A board placed behind the rover is never seen.
  clitest::write_text(dir_ / "unseen.json", R"({"mastsim_plan": 1, "name": "unseen", "spp": 1, "items": [
    {"id": "a", "cameras": ["navcam_left"], "pan_rad": 0, "tilt_rad": -0.1745, "boards": [{"position_m": [-4.0, 0, -0.6]}]}]})");
  must({"dataset", "--plan", (dir_ / "unseen.json").string(), "--out", (dir_ / "unseen").string()});
  r = run({"calibrate", "cameras", (dir_ / "unseen").string(), "--out", out.string()});
  clitest::expect_input_error(r, (dir_ / "unseen").string(), 0, "items/a.json", false);
  EXPECT_NE(r.err.find("never seen"), std::string::npos) << r.err;

  // A corrupted joint log names its line and field.
  const std::string joints = clitest::read_text(ds / "joints.csv");
  clitest::write_text(ds / "joints.csv", "item,camera,pan_rad,tilt_rad\na,navcam_left,zero,-0.17\n");
  r = run({"calibrate", "cameras", ds.string(), "--out", out.string()});
  clitest::expect_input_error(r, (ds / "joints.csv").string(), 2, "pan_rad", false);
  clitest::write_text(ds / "joints.csv", joints);

  // A negative encoder noise in rig.json names the file and field.
  const std::string rig = clitest::read_text(ds / "rig.json");
  json bad_rig = json::parse(rig);
  bad_rig["encoders"]["pan_noise_rad"] = -1e-5;
  clitest::write_text(ds / "rig.json", bad_rig.dump(1));
  r = run({"calibrate", "mast", ds.string(), "--cameras", out.string(), "--out", out.string()});
  clitest::expect_input_error(r, (ds / "rig.json").string(), 0, "encoders.pan_noise_rad", false);
  clitest::write_text(ds / "rig.json", rig);

  // A missing image.
  fs::remove(ds / "images" / "a" / "navcam_left.png");
  r = run({"calibrate", "cameras", ds.string(), "--out", out.string()});
  clitest::expect_input_error(r, (ds / "images" / "a" / "navcam_left.png").string(), 0, "image", false);

  // Not a dataset; a mast calibration without a camera calibration.
  r = run({"calibrate", "cameras", dir_.string(), "--out", out.string()});
  EXPECT_EQ(r.status, 2);
  r = run({"calibrate", "mast", ds.string(), "--cameras", (dir_ / "nowhere").string(), "--out", out.string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_FALSE(fs::exists(out / "mast_report.json"));
}

}  // namespace
