// `mastsim render`: the output files, byte-identical reruns (also across thread counts), truth
// that matches the written model, and bad scenes that leave nothing behind.
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "camera/model_file.hpp"
#include "io/image_io.hpp"
#include "tests/cli/cli_util.hpp"

namespace {

using namespace clitest;

// A small scene that renders in a fraction of a second: one ideal camera, one board, a patch of
// terrain, no rover body.
const char* kSmallScene = R"({"mastsim_scene": 1, "name": "small",
  "terrain": {"seed": 3, "size_m": 8, "resolution_m": 0.2, "relief_m": 0.02},
  "rover": {"body": false, "cameras": [{"name": "cam", "mount": "body", "kind": "CAHVOR", "width": 96, "height": 72,
    "focal_mm": 6, "pixel_um": 30, "position_m": [0, 0, -1], "pitch_deg": -10, "seed": 4}]},
  "boards": [{"name": "b", "position_m": [3, 0, -0.8], "rows": 3, "cols": 3, "spacing_m": 0.15,
    "dot_diameter_m": 0.08, "margin_m": 0.15}],
  "bricks": [{"name": "k", "position_m": [2.2, 0.6, 0], "on_ground": true}]
})";

class RenderCli : public CliTest {
 protected:
  fs::path scene() {
    const fs::path p = dir_ / "small.json";
    if (!fs::exists(p)) write_text(p, kSmallScene);
    return p;
  }
  Result render(const fs::path& out, std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"render", scene().string(), "--camera", "cam", "--spp", "4", "--out", out.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return run(args);
  }
};

TEST_F(RenderCli, WritesTheContractFiles) {
  const fs::path out = dir_ / "view";
  const Result r = render(out);
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* f : {"image.png", "depth.exr", "ids.png", "camera.cahvor", "truth.json"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f;
  }
  const auto truth = nlohmann::json::parse(read_text(out / "truth.json"));
  for (const char* k : {"pixel_convention", "camera", "model", "frame", "width", "height", "pan_rad", "tilt_rad", "seed",
                        "spp", "exposure", "exposure_mode", "features"}) {
    EXPECT_TRUE(truth.contains(k)) << k;
  }
  EXPECT_EQ(truth["exposure_mode"], "auto");  // the default: metered per shot
  EXPECT_GT(truth["exposure"].get<double>(), 0.0);
  EXPECT_EQ(truth["model"], "camera.cahvor");
  EXPECT_EQ(truth["frame"], "site");
  EXPECT_EQ(truth["width"], 96);
  std::set<std::string> kinds;
  for (const auto& f : truth["features"]) kinds.insert(f["kind"].get<std::string>());
  EXPECT_EQ(kinds, (std::set<std::string>{"dot", "tape", "tag_corner", "brick_corner", "prism"}));
}

// The exposure used is recorded in truth.json and in the image's metadata; --exposure N fixes it,
// and the same scene metered automatically reads the same exposure back from both.
TEST_F(RenderCli, TheExposureUsedIsRecorded) {
  const fs::path fixed = dir_ / "fixed", metered = dir_ / "metered";
  ASSERT_EQ(render(fixed, {"--exposure", "0.6"}).status, 0);
  ASSERT_EQ(render(metered).status, 0);
  const auto tf = nlohmann::json::parse(read_text(fixed / "truth.json"));
  const auto tm = nlohmann::json::parse(read_text(metered / "truth.json"));
  EXPECT_EQ(tf["exposure_mode"], "fixed");
  EXPECT_EQ(tf["exposure"].get<double>(), 0.6);
  EXPECT_EQ(tm["exposure_mode"], "auto");
  auto meta = [](const mastsim::io::ImageU16& img, const std::string& key) {
    for (const auto& [k, v] : img.metadata) {
      if (k == key) return v;
    }
    return std::string();
  };
  const auto imf = mastsim::io::read_image_u16(fixed / "image.png");
  const auto imm = mastsim::io::read_image_u16(metered / "image.png");
  EXPECT_EQ(meta(imf, "mastsim:exposure"), "0.6");
  EXPECT_EQ(meta(imf, "mastsim:exposure_mode"), "fixed");
  EXPECT_EQ(std::strtod(meta(imm, "mastsim:exposure").c_str(), nullptr), tm["exposure"].get<double>());
  EXPECT_EQ(meta(imm, "mastsim:exposure_mode"), "auto");
}

TEST_F(RenderCli, TiffHoldsTheSameDigitalNumbers) {
  const fs::path out = dir_ / "tiff";
  ASSERT_EQ(render(out, {"--tiff", "--bits", "12"}).status, 0);
  const auto png = mastsim::io::read_image_u16(out / "image.png");
  const auto tif = mastsim::io::read_image_u16(out / "image.tif");
  EXPECT_EQ(png.bits, 12);
  EXPECT_EQ(tif.bits, 12);
  EXPECT_EQ(png.data, tif.data);
}

TEST_F(RenderCli, TruthUvIsTheProjectionThroughTheWrittenModel) {
  const fs::path out = dir_ / "view";
  ASSERT_EQ(render(out).status, 0);
  const auto model = mastsim::camera::read_model_file(out / "camera.cahvor");
  const auto truth = nlohmann::json::parse(read_text(out / "truth.json"));
  int checked = 0, visible = 0;
  for (const auto& f : truth["features"]) {
    if (f["uv"].is_null()) continue;
    const Eigen::Vector3d xyz(f["xyz"][0], f["xyz"][1], f["xyz"][2]);
    const auto q = mastsim::camera::project(model, xyz);
    ASSERT_TRUE(q) << f["id"];
    EXPECT_LT((*q - Eigen::Vector2d(f["uv"][0], f["uv"][1])).norm(), 1e-9) << f["id"];
    ++checked;
    visible += f["visible"].get<bool>();
  }
  EXPECT_GT(checked, 10);
  EXPECT_GT(visible, 5);
}

TEST_F(RenderCli, SameBytesTwiceAndForOneOrTwoThreads) {
  const fs::path a = dir_ / "a", b = dir_ / "b", c = dir_ / "c";
  for (const auto& [out, threads] : {std::pair{a, "1"}, std::pair{b, "1"}, std::pair{c, "2"}}) {
    const Result r = render(out, {"--threads", threads});
    ASSERT_EQ(r.status, 0) << r.err;
  }
  for (const char* f : {"image.png", "depth.exr", "ids.png", "camera.cahvor", "truth.json"}) {
    EXPECT_EQ(read_text(a / f), read_text(b / f)) << f << " differs between two runs";
    EXPECT_EQ(read_text(a / f), read_text(c / f)) << f << " differs between 1 and 2 threads";
  }
  // A different seed changes the noise.
  const fs::path d = dir_ / "d";
  ASSERT_EQ(render(d, {"--seed", "2"}).status, 0);
  EXPECT_NE(read_text(a / "image.png"), read_text(d / "image.png"));
}

struct BadScene {
  const char* name;
  std::string text;  // the whole scene file
  const char* field; // the JSON path named in the error
};

std::string with(const std::string& from, const std::string& to, std::string s = kSmallScene) {
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return s.replace(at, from.size(), to);
}

// 588 boards before the scene's own, none with a tag_id: tag36h11 has 587 tags.
std::string too_many_untagged_boards() {
  std::string boards;
  for (int i = 0; i < 588; ++i) {
    boards += "{\"position_m\": [" + std::to_string(3 + i % 20) + ", " + std::to_string(i / 20) + ", -0.8]}, ";
  }
  return with("\"boards\": [", "\"boards\": [" + boards);
}

std::vector<BadScene> bad_scenes() {
  return {
      {"not_json", "{\"mastsim_scene\": 1,", "json"},
      {"no_version", with("\"mastsim_scene\": 1,", ""), "mastsim_scene"},
      {"future_version", with("\"mastsim_scene\": 1", "\"mastsim_scene\": 7"), "mastsim_scene"},
      {"unknown_top_field", with("\"name\": \"small\"", "\"nmae\": \"small\""), "nmae"},
      {"negative_spacing", with("\"spacing_m\": 0.15", "\"spacing_m\": -0.15"), "boards[0].spacing_m"},
      {"dots_overlap", with("\"dot_diameter_m\": 0.08", "\"dot_diameter_m\": 0.2"), "boards[0].dot_diameter_m"},
      {"position_not_vector", with("\"position_m\": [3, 0, -0.8]", "\"position_m\": [3, 0]"), "boards[0].position_m"},
      {"rows_not_integer", with("\"rows\": 3", "\"rows\": 3.5"), "boards[0].rows"},
      {"string_for_number", with("\"relief_m\": 0.02", "\"relief_m\": \"high\""), "terrain.relief_m"},
      {"bad_camera_kind", with("\"kind\": \"CAHVOR\"", "\"kind\": \"PINHOLE\""), "rover.cameras[0].kind"},
      {"bad_mount", with("\"mount\": \"body\"", "\"mount\": \"wheel\""), "rover.cameras[0].mount"},
      {"missing_camera_position", with("\"position_m\": [0, 0, -1], ", ""), "rover.cameras[0].position_m"},
      {"brick_tapes_do_not_fit", with("\"on_ground\": true", "\"on_ground\": true, \"tape_inset_m\": 0.2"), "bricks[0]"},
      {"rock_without_source", with("\"bricks\"", "\"rocks\": [{\"position_m\": [1, 1]}], \"bricks\""), "rocks[0]"},
      {"rock_missing_gltf", with("\"bricks\"", "\"rocks\": [{\"position_m\": [1, 1], \"gltf\": \"nope.glb\"}], \"bricks\""), "rocks[0].gltf"},
      {"terrain_too_fine", with("\"resolution_m\": 0.2", "\"resolution_m\": 0.0001"), "terrain"},
      {"albedo_unknown_field", with("\"relief_m\": 0.02", "\"relief_m\": 0.02, \"albedo\": {\"meen\": 0.2}"), "terrain.albedo.meen"},
      {"albedo_range_reversed", with("\"relief_m\": 0.02", "\"relief_m\": 0.02, \"albedo\": {\"range\": [0.4, 0.1]}"),
       "terrain.albedo.range"},
      {"albedo_too_many_pebbles", with("\"relief_m\": 0.02", "\"relief_m\": 0.02, \"albedo\": {\"pebble_cover\": 0.9}"),
       "terrain.albedo.pebble_cover"},
      {"terrain_dust", with("\"relief_m\": 0.02", "\"relief_m\": 0.02, \"albedo\": {\"dust\": 0.1}"), "terrain.albedo.dust"},
      // Object names prefix truth's feature ids: one name, one object, of any kind.
      {"duplicate_board_names", with("\"boards\": [{", "\"boards\": [{\"name\": \"b\", \"position_m\": [3, 1, -0.8]}, {"),
       "boards[1].name"},
      {"brick_named_as_a_board", with("\"name\": \"k\"", "\"name\": \"b\""), "bricks[0].name"},
      {"default_name_taken", with("\"name\": \"k\", ", "", with("\"name\": \"b\"", "\"name\": \"brick0\"")), "bricks[0]"},
      {"rock_named_as_a_brick",
       with("\"bricks\"", "\"rocks\": [{\"name\": \"k\", \"position_m\": [1, 1], \"generate\": {}}], \"bricks\""),
       "rocks[0].name"},
      {"name_with_slash", with("\"name\": \"b\"", "\"name\": \"b/dot\""), "boards[0].name"},
      {"empty_name", with("\"name\": \"k\"", "\"name\": \"\""), "bricks[0].name"},
      {"duplicate_tag_ids", with("\"boards\": [{", "\"boards\": [{\"name\": \"a\", \"position_m\": [3, 1, -0.8], \"tag_id\": 1}, {"),
       "boards[1]"},
      {"board_588_without_a_tag", too_many_untagged_boards(), "boards[587]"},
      {"camera_name_not_a_file_name", with("\"name\": \"cam\"", "\"name\": \"up/../cam\""), "rover.cameras[0].name"},
      {"rock_albedo_not_texture",
       with("\"bricks\"", "\"rocks\": [{\"position_m\": [1, 1], \"generate\": {}, \"albedo\": \"paint\"}], \"bricks\""),
       "rocks[0].albedo"},
  };
}

TEST_F(RenderCli, BadScenesExitTwoAndLeaveNothing) {
  const auto cases = bad_scenes();
  ASSERT_GE(cases.size(), 10u);
  for (const BadScene& c : cases) {
    const fs::path file = dir_ / (std::string(c.name) + ".json");
    write_text(file, c.text);
    const fs::path out = dir_ / (std::string("out_") + c.name);
    const Result r = run({"render", file.string(), "--camera", "cam", "--out", out.string()});
    EXPECT_EQ(r.status, 2) << c.name << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(file.filename().string()), std::string::npos) << c.name << ": " << r.err;
    if (*c.field) {
      EXPECT_NE(r.err.find(std::string(": ") + c.field + ": "), std::string::npos) << c.name << ": " << r.err;
    }
    EXPECT_FALSE(fs::exists(out)) << c.name << " left " << out;
  }
}

TEST_F(RenderCli, BadFlagsExitTwo) {
  const fs::path out = dir_ / "x";
  EXPECT_EQ(run({"render", scene().string(), "--camera", "nope", "--out", out.string()}).status, 2);
  EXPECT_EQ(run({"render", scene().string(), "--camera", "cam", "--spp", "0", "--out", out.string()}).status, 2);
  EXPECT_EQ(run({"render", scene().string(), "--camera", "cam", "--bits", "10", "--out", out.string()}).status, 2);
  EXPECT_EQ(run({"render", scene().string(), "--camera", "cam", "--exposure", "-1", "--out", out.string()}).status, 2);
  EXPECT_EQ(run({"render", scene().string(), "--camera", "cam", "--exposure", "bright", "--out", out.string()}).status, 2);
  EXPECT_EQ(run({"render", (dir_ / "missing.json").string(), "--camera", "cam", "--out", out.string()}).status, 2);
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
