// Sessions and the error profile's mount shift and settling: a plan's session (its field, or
// camera-cal by name), and the true rover of a session: unchanged in the camera calibration's,
// each camera turned about its own centre and the rover settled after it (rocky8), unchanged
// under the default profile.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "calib/frames.hpp"
#include "core/error.hpp"
#include "camera/model_file.hpp"
#include "harness/calib_scoring.hpp"
#include "harness/dataset.hpp"
#include "io/dataset_reader.hpp"
#include "rover/error_profile.hpp"
#include "scenes/plan.hpp"
#include "scenes/scene.hpp"

namespace mastsim::harness {
namespace {

TEST(Session, FromThePlanOrItsName) {
  const scenes::Scene scene = scenes::default_scene();
  const std::string items = R"("items": [{"id": "a", "cameras": ["navcam_left"]}])";
  EXPECT_EQ(scenes::parse_plan(R"({"mastsim_plan": 1, "name": "x", )" + items + "}", "p.json", scene).session, "later");
  EXPECT_EQ(scenes::parse_plan(R"({"mastsim_plan": 1, "name": "camera-cal", )" + items + "}", "p.json", scene).session, "camera-cal");
  EXPECT_EQ(scenes::parse_plan(R"({"mastsim_plan": 1, "name": "x", "session": "camera-cal", )" + items + "}", "p.json", scene).session,
            "camera-cal");
  EXPECT_EQ(scenes::load_plan("camera-cal", scene).session, "camera-cal");
  EXPECT_EQ(scenes::load_plan("mast-cal", scene).session, "later");
  try {
    scenes::parse_plan(R"({"mastsim_plan": 1, "session": "", )" + items + "}", "p.json", scene);
    FAIL() << "accepted an empty session";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("session"), std::string::npos) << e.what();
  }
}

// An item's prism survey ("survey"): a plain name, recorded in its record and read back.
TEST(Session, ItemSurveysAreNamedAndChecked) {
  const scenes::Scene scene = scenes::default_scene();
  const auto plan = [&](const std::string& survey) {
    return scenes::parse_plan(R"({"mastsim_plan": 1, "items": [{"id": "a", "cameras": ["navcam_left"]},
                                 {"id": "b", "cameras": ["navcam_left"], "survey": )" + survey + "}]}",
                              "p.json", scene);
  };
  const scenes::Plan p = plan(R"("navcam")");
  EXPECT_EQ(p.items[0].survey, "");
  EXPECT_EQ(p.items[1].survey, "navcam");
  for (const std::string bad : {R"("")", R"("a b")", "3"}) {
    try {
      plan(bad);
      FAIL() << "accepted survey " << bad;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("items[1].survey"), std::string::npos) << e.what();
    }
  }
  // The built-in plan of the paper's separate camera calibrations: every item shows one stereo
  // pair (no board ties two pairs), the mast pairs share the "mast" survey, the Hazcams have theirs.
  const scenes::Plan sep = scenes::load_plan("camera-cal-separate", scene);
  EXPECT_EQ(sep.session, "camera-cal");
  for (const scenes::PlanItem& it : sep.items) {
    ASSERT_EQ(it.cameras.size(), 2u) << it.id;
    const std::string pair = it.cameras[0].substr(0, it.cameras[0].find('_'));
    EXPECT_EQ(it.cameras[0], pair + "_left") << it.id;
    EXPECT_EQ(it.cameras[1], pair + "_right") << it.id;
    EXPECT_EQ(it.survey, pair == "hazcam" ? "hazcam" : "mast") << it.id;
  }
}

// A dataset whose items name surveys: every survey draws its own prism centring (recorded per
// survey in truth/errors.json, apart from the plan's own), the records carry the survey, and the
// calibration's rover frames follow the surveys, not the shots' agreement (the shots of one rover
// pose differ by the station's 2 mm and the centring's 1 mm, well within the 14 mm that pools them).
TEST(Session, EachSurveyDrawsItsOwnCentringAndFrame) {
  namespace fs = std::filesystem;
  std::string tmpl = (fs::temp_directory_path() / "mastsim_surveys_XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  const fs::path plan = fs::path(tmpl) / "plan.json";
  std::ofstream(plan) << R"({"mastsim_plan": 1, "name": "surveys", "spp": 1, "items": [
    {"id": "a", "cameras": ["hazcam_left"]}, {"id": "b", "cameras": ["hazcam_left"], "survey": "s1"},
    {"id": "c", "cameras": ["hazcam_left"], "survey": "s2"}, {"id": "d", "cameras": ["hazcam_left"], "survey": "s1"}]})";
  DatasetRequest r;
  r.plan = plan.string();
  r.out = fs::path(tmpl) / "D";
  r.profile = "rocky8:only=centring";
  generate_dataset(r);
  const auto json_of = [&](const std::string& rel) { return nlohmann::json::parse(std::ifstream(r.out / rel)); };
  EXPECT_FALSE(json_of("items/a.json").contains("survey"));
  EXPECT_EQ(json_of("items/b.json")["survey"], "s1");
  const nlohmann::json survey = json_of("truth/errors.json")["survey"];
  const nlohmann::json& by = survey["prism_centring_offsets_by_survey_site_m"];
  ASSERT_EQ(by.size(), 2u);
  const auto offsets = [](const nlohmann::json& list) {
    std::vector<geometry::Vec3d> out;
    for (const auto& v : list) out.emplace_back(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
    return out;
  };
  const auto o0 = offsets(survey["prism_centring_offsets_site_m"]), o1 = offsets(by["s1"]), o2 = offsets(by["s2"]);
  ASSERT_EQ(o1.size(), o0.size());
  for (size_t k = 0; k < o0.size(); ++k) {
    // Independent draws of σ = 1 mm per axis: apart by more than a micrometre (a chance of ~1e-9).
    EXPECT_GT((o1[k] - o0[k]).norm(), 1e-6) << k;
    EXPECT_GT((o2[k] - o1[k]).norm(), 1e-6) << k;
    EXPECT_LT(o1[k].norm(), 6e-3) << k;
  }
  const io::Dataset ds = io::read_dataset(r.out);
  EXPECT_EQ(ds.items[3].survey, "s1");
  const calib::RoverFrames frames = calib::rover_frames(ds);
  EXPECT_EQ(frames.item_frame, (std::vector<int>{0, 1, 2, 1}));
  fs::remove_all(tmpl);
}

// After the camera calibration every camera has turned about its own optical centre: the centre
// stays (1e-12 m), the axis A is the drawn rotation applied to it (1e-12), a turn of a few
// tenths of a milliradian (under 5 σ·√3). In the calibration's own session, and under the
// default profile, nothing moves.
TEST(Session, MountShiftTurnsEachCameraAboutItsCentre) {
  const scenes::Scene scene = scenes::default_scene();
  const rover::ErrorProfile r8 = rover::make_error_profile("rocky8", 3);
  const scenes::Scene cal = session_scene(scene, "camera-cal", r8, 3), later = session_scene(scene, "later", r8, 3);
  const scenes::Scene plain = session_scene(scene, "later", rover::make_error_profile("default", 3), 3);
  EXPECT_TRUE(later.rover.rig.mechanics.active());
  for (size_t k = 0; k < scene.rover.rig.cameras.size(); ++k) {
    const auto& c0 = scene.rover.rig.cameras[k];
    const auto& c1 = later.rover.rig.cameras[k];
    EXPECT_EQ(cal.rover.rig.cameras[k].model.a(), c0.model.a()) << c0.name;
    EXPECT_EQ(plain.rover.rig.cameras[k].model.a(), c0.model.a()) << c0.name;
    EXPECT_LT((c1.model.c() - c0.model.c()).norm(), 1e-12) << c0.name;
    const bool body = c0.mount == rover::Mount::body;
    const geometry::Mat3d r = rover::mount_shift(r8, 3, c0.name, body);
    EXPECT_LT((c1.model.a() - r * c0.model.a()).norm(), 1e-12) << c0.name;
    const double turn = Eigen::AngleAxisd(r).angle();
    EXPECT_GT(turn, 0) << c0.name;
    EXPECT_LT(turn, 5 * std::sqrt(3.0) * (body ? r8.mount_shift_body_rad : r8.mount_shift_mast_rad)) << c0.name;
  }
}

// A one-item plan written to a temporary folder and its dataset generated there (seed 3, the
// given profile); the folder goes with the object.
struct OneItemDataset {
  OneItemDataset(const std::string& plan_json, const std::string& profile) {
    std::string tmpl = (std::filesystem::temp_directory_path() / "mastsim_session_XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
    dir = tmpl;
    std::ofstream(dir / "plan.json") << plan_json;
    DatasetRequest req;
    req.plan = (dir / "plan.json").string();
    req.out = out = dir / "D";
    req.seed = 3;
    req.profile = profile;
    generate_dataset(req);
  }
  ~OneItemDataset() { std::filesystem::remove_all(dir); }
  nlohmann::json json_of(const std::string& rel) const { return nlohmann::json::parse(std::ifstream(out / rel)); }
  std::filesystem::path dir, out;
};

// After the camera calibration the rover has settled: a turn about its origin, the same in every
// later session (one draw per seed), of a few tenths of a milliradian in roll and pitch and less in
// yaw (each component under 5 σ). The camera calibration's session and the approach (which
// drives) keep the scene's pose, as do the default profile and rocky8 without it. A dataset's
// truth carries it: truth/errors.json the drawn turn, and a later session's items stand at the
// settled pose (1e-15), which places its prisms for the survey.
TEST(Session, TheRoverSettlesAfterTheCameraCalibration) {
  const scenes::Scene scene = scenes::default_scene();
  const rover::ErrorProfile r8 = rover::make_error_profile("rocky8", 3);
  const geometry::Mat3d r = rover::settling(r8, 3);
  const Eigen::AngleAxisd aa(r);
  const geometry::Vec3d w = aa.angle() * aa.axis();
  EXPECT_GT(aa.angle(), 0);
  EXPECT_LT(std::abs(w.x()), 5 * r8.settle_tilt_rad);
  EXPECT_LT(std::abs(w.y()), 5 * r8.settle_tilt_rad);
  EXPECT_LT(std::abs(w.z()), 5 * r8.settle_yaw_rad);
  EXPECT_NE(rover::settling(r8, 4), r);  // another seed, another draw
  const auto pose = [&](const std::string& session, const rover::ErrorProfile& p) {
    return session_scene(scene, session, p, 3).rover.site_from_rover;
  };
  const geometry::Rigid3 settled = scene.rover.site_from_rover * geometry::Rigid3::from_rotation(r);
  for (const std::string session : {"later", "pointing", "handoff"}) {
    EXPECT_LT((pose(session, r8).rotation - settled.rotation).norm(), 1e-15) << session;
    EXPECT_LT((pose(session, r8).translation - settled.translation).norm(), 1e-15) << session;
  }
  for (const std::string session : {"camera-cal", "approach"}) EXPECT_EQ(pose(session, r8).rotation, scene.rover.site_from_rover.rotation);
  EXPECT_EQ(pose("later", rover::make_error_profile("default", 3)).rotation, scene.rover.site_from_rover.rotation);
  EXPECT_EQ(pose("later", rover::make_error_profile("rocky8:without=settling", 3)).rotation, scene.rover.site_from_rover.rotation);

  const OneItemDataset ds(R"({"mastsim_plan": 1, "name": "settled", "spp": 1, "items": [{"id": "a", "cameras": ["hazcam_left"]}]})",
                          "rocky8:only=settling");
  const auto json_of = [&](const std::string& rel) { return ds.json_of(rel); };
  const nlohmann::json e = json_of("truth/errors.json")["settling"];
  EXPECT_TRUE(e["applied"].get<bool>());
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(e["rotation_vector_rad"][i].get<double>(), w[i], 1e-15) << i;
  const nlohmann::json item = json_of("truth/a/item.json")["site_from_rover"];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(item["rotation"][i][j].get<double>(), settled.rotation(i, j), 1e-15) << i << j;
  }
}

// rocky8's lenses: every camera's true model carries its decentering in every session (the glass
// does not change), the dataset's truth says so (truth/errors.json, and a comment in each model
// file, which cannot hold it), its feature truth is the projection through the lens, and the
// calibration's scorer reads the lens back.
TEST(Session, EveryLensKeepsItsDecenteringAndTheTruthSaysSo) {
  const scenes::Scene scene = scenes::default_scene();
  const rover::ErrorProfile r8 = rover::make_error_profile("rocky8:only=lens", 3);
  for (const std::string session : {"camera-cal", "later", "approach"}) {
    for (const rover::RigCamera& c : session_scene(scene, session, r8, 3).rover.rig.cameras) {
      const camera::Decentering d = rover::lens_decentering(r8, 3, c.name);
      EXPECT_TRUE(d.active()) << c.name;
      EXPECT_EQ(c.model.decentering.p1, d.p1) << session << " " << c.name;
      EXPECT_EQ(c.model.decentering.p2, d.p2) << session << " " << c.name;
    }
  }
  for (const rover::RigCamera& c : session_scene(scene, "later", rover::make_error_profile("default", 3), 3).rover.rig.cameras)
    EXPECT_FALSE(c.model.decentering.active()) << c.name;

  const OneItemDataset ds(R"({"mastsim_plan": 1, "name": "lens", "spp": 1, "items": [{"id": "a", "cameras": ["navcam_left"], "tilt_rad": -0.35}]})",
                          "rocky8:only=lens");
  const auto json_of = [&](const std::string& rel) { return ds.json_of(rel); };
  const camera::Decentering d = rover::lens_decentering(r8, 3, "navcam_left");
  const nlohmann::json lens = json_of("truth/errors.json")["lens"]["cameras"]["navcam_left"];
  EXPECT_EQ(lens["p1"].get<double>(), d.p1);
  EXPECT_EQ(lens["p2"].get<double>(), d.p2);
  camera::CameraModel site = camera::read_model_file(ds.out / "truth" / "a" / "navcam_left.cahvor");
  EXPECT_FALSE(site.decentering.active());
  const camera::CameraModel plain = site;
  site.decentering = d;
  double largest = 0;
  int features = 0;
  const nlohmann::json feature_truth = json_of("truth/a/navcam_left.json");
  for (const auto& f : feature_truth["features"]) {
    if (f["uv"].is_null()) continue;
    const Vec3d p(f["xyz"][0].get<double>(), f["xyz"][1].get<double>(), f["xyz"][2].get<double>());
    const camera::Vec2d uv(f["uv"][0].get<double>(), f["uv"][1].get<double>());
    // The truth is the projection through the lens; the file's model, written to 17 digits,
    // reproduces it to rounding.
    EXPECT_LT((*camera::project(site, p) - uv).norm(), 1e-8) << f["id"];
    largest = std::max(largest, (*camera::project(plain, p) - uv).norm());
    ++features;
  }
  EXPECT_GT(features, 20);
  // The lens is in the truth: a few hundredths to tenths of a pixel across this Navcam image.
  EXPECT_GT(largest, 0.01);
  const DatasetTruth truth = read_truth(io::read_dataset(ds.out));
  EXPECT_EQ(truth.model_in_mount.at("navcam_left").decentering.p1, d.p1);
  EXPECT_EQ(truth.model_in_mount.at("navcam_left").decentering.p2, d.p2);
}

}  // namespace
}  // namespace mastsim::harness
