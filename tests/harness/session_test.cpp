// Sessions and the error profile's mount shift: a plan's session (its field, or camera-cal by
// name), and the true rover of a session: unchanged in the camera calibration's, each camera
// turned about its own centre after it (rocky8), unchanged under the default profile.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "calib/frames.hpp"
#include "core/error.hpp"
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

}  // namespace
}  // namespace mastsim::harness
