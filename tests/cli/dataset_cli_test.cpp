// `mastsim dataset`: shards merged and a killed-then-resumed run are byte-identical to one full
// run; bad plans, shard specs and folders are refused with exit 2 and nothing changed.
#include "tests/cli/cli_util.hpp"

#include <nlohmann/json.hpp>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "rover/error_profile.hpp"
#include "scenes/scene.hpp"

namespace {

using namespace clitest;

class DatasetCli : public CliTest {
 protected:
  // The test plan of mast-cal items (16 items, Navcam pairs), fast: one sample per pixel (noise
  // stays on).
  std::vector<std::string> args(const fs::path& out, std::vector<std::string> extra = {},
                                const std::string& plan_file = "navcam-mast-small.json") {
    const std::string plan = (fs::path(MASTSIM_SOURCE_DIR) / "tests" / "data" / "plans" / plan_file).string();
    std::vector<std::string> a = {"dataset", "--plan", plan, "--spp", "1", "--seed", "9", "--out", out.string()};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  }
};

TEST_F(DatasetCli, ShardsMergedAndResumedRunsEqualOneFullRun) {
  const fs::path full = dir_ / "full", sharded = dir_ / "sharded", resumed = dir_ / "resumed";
  ASSERT_EQ(run(args(full)).status, 0);
  const auto reference = snapshot(full);
  ASSERT_TRUE(reference.count("manifest.json"));
  ASSERT_TRUE(reference.count("joints.csv"));
  ASSERT_TRUE(reference.count("total_station.csv"));
  ASSERT_TRUE(reference.count("truth/rig.json"));
  EXPECT_EQ(reference.count("images/nav_board_1_0/navcam_left.png"), 1u);

  for (const char* s : {"2/3", "1/3", "3/3"}) ASSERT_EQ(run(args(sharded, {"--shard", s})).status, 0) << s;
  EXPECT_FALSE(fs::exists(sharded / "manifest.json"));  // shards leave the manifest to merge
  const Result m = run({"dataset", "merge", sharded.string()});
  ASSERT_EQ(m.status, 0) << m.err;
  expect_same(reference, snapshot(sharded), "3 shards merged");
  // Merging a finished dataset only checks it.
  EXPECT_EQ(run({"dataset", "merge", sharded.string()}).status, 0);
  expect_same(reference, snapshot(sharded), "merged twice");

  // Killed midway (SIGKILL after a few items), then resumed.
  std::string cmd = "timeout -s KILL 6 " + sh_quote(MASTSIM_BINARY);
  for (const auto& a : args(resumed)) cmd += " " + sh_quote(a);
  cmd += " >/dev/null 2>&1";
  (void)std::system(cmd.c_str());
  // A kill during a write leaves that write's temporary file; plant two, in case this kill did not
  // (and one for dataset.json, which a kill at start-up would leave alone in the folder).
  fs::create_directories(resumed / "images" / "nav_board_1_0");
  fs::create_directories(resumed / "items");
  write_text(resumed / ".dataset.json.tmp.Qq99Rr", "partial");
  write_text(resumed / "images" / "nav_board_1_0" / ".navcam_left.png.tmp.Ab12Cd.png", "partial");
  write_text(resumed / "items" / ".nav_board_1_0.json.tmp.Xy34Zw", "partial");
  ASSERT_EQ(run(args(resumed, {"--resume"})).status, 0);
  expect_same(reference, snapshot(resumed), "killed and resumed");
}

// --noise rocky8: the encoders read the same as with the default profile (they are on the motor
// side), the truth records the physical joints by the mechanics' laws for the plan's move order
// (written out here by hand from truth/errors.json), the true models are the rig's at those
// joints with each camera's mount shift (the plan comes after the camera calibration), the
// images change, and shards merge to the same bytes.
TEST_F(DatasetCli, Rocky8RendersThePhysicalJointsAndShardsAlike) {
  const fs::path r8 = dir_ / "r8", def = dir_ / "def", sharded = dir_ / "r8s";
  const std::string small = "rocky8-small.json";
  ASSERT_EQ(run(args(r8, {"--noise", "rocky8"}, small)).status, 0);
  ASSERT_EQ(run(args(def, {}, small)).status, 0);
  EXPECT_EQ(read_text(r8 / "joints.csv"), read_text(def / "joints.csv"));
  EXPECT_NE(read_text(r8 / "images" / "nav_board_1_0" / "navcam_left.png"), read_text(def / "images" / "nav_board_1_0" / "navcam_left.png"));
  const auto ident = nlohmann::json::parse(read_text(r8 / "dataset.json"));
  EXPECT_EQ(ident["noise"], "rocky8");
  const auto errors = nlohmann::json::parse(read_text(r8 / "truth" / "errors.json"));
  const auto& err = errors["mechanics"];
  // The session's prism offsets: one per prism, of the stated σ (all within 5 σ).
  EXPECT_EQ(errors["survey"]["prism_centring_sigma_m"].get<double>(), 1e-3);
  EXPECT_EQ(errors["survey"]["prism_centring_offsets_site_m"].size(), mastsim::scenes::default_scene().rover.rig.prisms_in_rover.size());
  for (const auto& o : errors["survey"]["prism_centring_offsets_site_m"])
    for (int k = 0; k < 3; ++k) EXPECT_LT(std::abs(o[k].get<double>()), 5e-3);
  auto te = [](const nlohmann::json& t, double a) {
    return t["once_per_rev_rad"].get<double>() * std::sin(a + t["once_phase_rad"].get<double>()) +
           t["mesh_rad"].get<double>() * std::sin(t["mesh_per_rev"].get<int>() * a + t["mesh_phase_rad"].get<double>());
  };
  const auto plan = nlohmann::json::parse(read_text(fs::path(MASTSIM_SOURCE_DIR) / "tests" / "data" / "plans" / small));
  const mastsim::scenes::Scene scene = mastsim::scenes::default_scene();
  mastsim::rover::Rig rig = scene.rover.rig;
  const mastsim::rover::ErrorProfile profile = mastsim::rover::make_error_profile("rocky8", 9);
  rig.mechanics = profile.mechanics;
  // A plan after the camera calibration: each camera turned about its centre by its mount shift.
  for (auto& c : rig.cameras) {
    const auto r = mastsim::rover::mount_shift(profile, 9, c.name, c.mount == mastsim::rover::Mount::body);
    c.model = mastsim::camera::move_model(c.model, mastsim::geometry::Rigid3{r, c.model.c() - r * c.model.c()});
  }
  double previous = 0;
  int approach = 1, checked = 0;
  for (const auto& item : plan["items"]) {
    const double pan = item.value("pan_rad", 0.0), tilt = item.value("tilt_rad", 0.0);
    if (pan != previous) approach = pan > previous ? 1 : -1;
    previous = pan;
    const auto t = nlohmann::json::parse(read_text(r8 / "truth" / item["id"].get<std::string>() / "item.json"));
    EXPECT_EQ(t["pan_approach"].get<int>(), approach);
    const double pp = pan + te(err["pan_transmission"], pan) - approach * err["pan_backlash_rad"].get<double>() / 2;
    const double tp = tilt + te(err["tilt_transmission"], tilt) + err["tilt_preload_rad"].get<double>() -
                      err["sag_rad"].get<double>() * std::cos(tilt);
    EXPECT_NEAR(t["physical_pan_rad"].get<double>(), pp, 1e-15);
    EXPECT_NEAR(t["physical_tilt_rad"].get<double>(), tp, 1e-15);
    // The true model in the rover frame: the rig's, with its mechanics, at the commanded joints.
    const std::string id = item["id"].get<std::string>();
    const auto truth = mastsim::camera::read_model_file(r8 / "truth" / id / "navcam_left_rover.cahvor");
    const auto expect = rig.model_in_rover(rig.camera("navcam_left"), pan, tilt, approach);
    EXPECT_LT((truth.c() - expect.c()).norm(), 1e-9) << id;
    EXPECT_LT((truth.a() - expect.a()).norm(), 1e-12) << id;
    ++checked;
  }
  EXPECT_EQ(checked, static_cast<int>(plan["items"].size()));
  for (const char* s : {"1/2", "2/2"}) ASSERT_EQ(run(args(sharded, {"--noise", "rocky8", "--shard", s}, small)).status, 0) << s;
  ASSERT_EQ(run({"dataset", "merge", sharded.string()}).status, 0);
  expect_same(snapshot(r8), snapshot(sharded), "rocky8, 2 shards merged");
  // An unknown profile: exit 2, naming the option, nothing written.
  const Result bad = run(args(dir_ / "mars", {"--noise", "mars"}, small));
  EXPECT_EQ(bad.status, 2);
  EXPECT_NE(bad.err.find("--noise"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(dir_ / "mars"));
}

// Two datasets of one seed measure anew: the same plan under another name gets its own sensor,
// encoder and survey noise (a real total station does not repeat its shots), while the hardware it
// measures (the rocky8 mechanics, the mount shifts, the true models) is the seed's, the same in
// both. The shots' differences are two independent draws of the 2 mm instrument noise.
TEST_F(DatasetCli, EachPlanMeasuresAnewButSeesTheSameHardware) {
  const std::string small = "rocky8-small.json";
  auto plan = nlohmann::json::parse(read_text(fs::path(MASTSIM_SOURCE_DIR) / "tests" / "data" / "plans" / small));
  plan["name"] = "rocky8-small-again";
  write_text(dir_ / "again.json", plan.dump(1));
  const fs::path a = dir_ / "a", b = dir_ / "b", da = dir_ / "da", db = dir_ / "db";
  auto both = [&](const fs::path& first, const fs::path& again, const std::string& noise) {
    ASSERT_EQ(run(args(first, {"--noise", noise}, small)).status, 0);
    std::vector<std::string> argb = args(again, {"--noise", noise});
    argb[2] = (dir_ / "again.json").string();
    ASSERT_EQ(run(argb).status, 0);
  };
  both(a, b, "rocky8");
  const auto ea = nlohmann::json::parse(read_text(a / "truth" / "errors.json"));
  const auto eb = nlohmann::json::parse(read_text(b / "truth" / "errors.json"));
  EXPECT_EQ(ea["mechanics"], eb["mechanics"]);
  EXPECT_EQ(ea["mount_shift"], eb["mount_shift"]);
  for (const auto& item : plan["items"]) {
    const std::string id = item["id"].get<std::string>();
    EXPECT_EQ(read_text(a / "truth" / id / "navcam_left_rover.cahvor"), read_text(b / "truth" / id / "navcam_left_rover.cahvor")) << id;
    EXPECT_NE(read_text(a / "images" / id / "navcam_left.png"), read_text(b / "images" / id / "navcam_left.png")) << id;
  }
  EXPECT_NE(read_text(a / "joints.csv"), read_text(b / "joints.csv"));
  // total_station.csv: item,target,kind,x,y,z. The same shots, measured twice with the default
  // noise (rocky8 would add each survey's own prism centring).
  both(da, db, "default");
  auto shots = [&](const fs::path& d) {
    std::map<std::string, std::array<double, 3>> m;
    std::istringstream in(read_text(d / "total_station.csv"));
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::vector<std::string> f;
      std::stringstream ls(line);
      for (std::string c; std::getline(ls, c, ',');) f.push_back(c);
      if (f.size() < 6) continue;
      m[f[0] + "/" + f[1]] = {std::stod(f[f.size() - 3]), std::stod(f[f.size() - 2]), std::stod(f[f.size() - 1])};
    }
    return m;
  };
  const auto sa = shots(da), sb = shots(db);
  ASSERT_EQ(sa.size(), sb.size());
  ASSERT_GE(sa.size(), 16u);
  double ss = 0;
  int n = 0, equal = 0;
  for (const auto& [k, xa] : sa) {
    ASSERT_TRUE(sb.count(k)) << k;
    for (int i = 0; i < 3; ++i, ++n) {
      const double d = xa[i] - sb.at(k)[i];
      ss += d * d;
      equal += d == 0;
    }
  }
  EXPECT_EQ(equal, 0);
  // Per axis, the difference of two draws of σ = 2 mm has rms 2√2 mm; over n ≥ 48 values its
  // sample rms is within ±35 % at about 3.4σ.
  const double rms = std::sqrt(ss / n), expect = 2e-3 * std::sqrt(2.0);
  EXPECT_NEAR(rms, expect, 0.35 * expect) << n << " coordinates";
}

TEST_F(DatasetCli, BadInputsChangeNothing) {
  const fs::path out = dir_ / "bad";
  // Bad plans: an unknown name, a plan file with an unknown camera, a malformed file.
  EXPECT_EQ(run({"dataset", "--plan", "no-such-plan", "--out", out.string()}).status, 2);
  write_text(dir_ / "plan.json", R"({"mastsim_plan": 1, "items": [{"id": "a", "cameras": ["nocam"]}]})");
  Result r = run({"dataset", "--plan", (dir_ / "plan.json").string(), "--out", out.string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("items[0].cameras[0]"), std::string::npos) << r.err;
  write_text(dir_ / "plan2.json", R"({"mastsim_plan": 1, "items": [{"id": "a", "cameras": ["navcam_left"], "tilt_rad": -3}]})");
  r = run({"dataset", "--plan", (dir_ / "plan2.json").string(), "--out", out.string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("items[0].tilt_rad"), std::string::npos) << r.err;
  // Two boards of one name in an item: truth's feature ids would be ambiguous.
  write_text(dir_ / "plan4.json", R"({"mastsim_plan": 1, "items": [{"id": "a", "cameras": ["navcam_left"],
    "boards": [{"name": "b", "position_m": [3, 0, -0.8]}, {"name": "b", "position_m": [3, 1, -0.8]}]}]})");
  r = run({"dataset", "--plan", (dir_ / "plan4.json").string(), "--out", out.string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("items[0].boards[1].name: name 'b' is also items[0].boards[0]'s"), std::string::npos) << r.err;
  // A prism survey that is not a plain name.
  write_text(dir_ / "plan5.json", R"({"mastsim_plan": 1, "items": [{"id": "a", "cameras": ["navcam_left"], "survey": "s/t"}]})");
  r = run({"dataset", "--plan", (dir_ / "plan5.json").string(), "--out", out.string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("items[0].survey: must be a non-empty name"), std::string::npos) << r.err;
  write_text(dir_ / "plan3.json", "{\"mastsim_plan\": 1, \"items\": [");
  EXPECT_EQ(run({"dataset", "--plan", (dir_ / "plan3.json").string(), "--out", out.string()}).status, 2);
  // Bad shard specs.
  for (const char* s : {"0/3", "4/3", "a/b", "3", "1/0", "-1/2"}) {
    r = run(args(out, {"--shard", s}));
    EXPECT_EQ(r.status, 2) << s << ": " << r.err;
    EXPECT_NE(r.err.find("--shard"), std::string::npos) << r.err;
  }
  EXPECT_FALSE(fs::exists(out));

  // A folder holding something else, or another dataset.
  const fs::path other = dir_ / "other";
  fs::create_directories(other);
  write_text(other / "notes.txt", "mine");
  EXPECT_EQ(run(args(other)).status, 2);
  EXPECT_EQ(snapshot(other).size(), 1u);

  const fs::path one = dir_ / "one";
  write_text(dir_ / "tiny.json", R"({"mastsim_plan": 1, "name": "tiny", "spp": 1,
    "items": [{"id": "a", "cameras": ["hazcam_left"]}, {"id": "b", "cameras": ["hazcam_right"]}]})");
  const std::vector<std::string> tiny = {"dataset", "--plan", (dir_ / "tiny.json").string(), "--out", one.string()};
  ASSERT_EQ(run(tiny).status, 0);
  const auto before = snapshot(one);
  std::vector<std::string> reseeded = tiny;
  reseeded.insert(reseeded.end(), {"--seed", "2"});
  r = run(reseeded);
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("another dataset"), std::string::npos) << r.err;
  std::vector<std::string> quiet = tiny;
  quiet.insert(quiet.end(), {"--noise", "off"});
  EXPECT_EQ(run(quiet).status, 2);
  EXPECT_EQ(run(tiny).status, 2);  // already written: --resume is needed
  expect_same(before, snapshot(one), "refused runs");
  // Incomplete datasets do not merge; a damaged file is found.
  const fs::path half = dir_ / "half";
  std::vector<std::string> shard = {"dataset", "--plan", (dir_ / "tiny.json").string(), "--out", half.string(), "--shard", "1/2"};
  ASSERT_EQ(run(shard).status, 0);
  r = run({"dataset", "merge", half.string()});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("missing"), std::string::npos) << r.err;
  write_text(one / "images" / "a" / "hazcam_left.png", "damaged");
  EXPECT_EQ(run({"dataset", "merge", one.string()}).status, 2);
  EXPECT_EQ(run({"dataset", "merge", (dir_ / "nothing").string()}).status, 2);
}

}  // namespace
