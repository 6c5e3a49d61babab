// `mastsim scene export`: the .glb it writes loads in the project's glTF reader with every
// triangle the summary counts, the summary names the cameras and textures, and bad flags exit 2
// with one line and leave no file.
#include <nlohmann/json.hpp>

#include "scenes/gltf.hpp"
#include "tests/cli/cli_util.hpp"

namespace {

using namespace clitest;

class SceneCli : public CliTest {};

TEST_F(SceneCli, ExportWritesAGlbAndSaysWhatIsInIt) {
  const fs::path out = dir_ / "sub" / "scene.glb";
  const auto j = nlohmann::json::parse(ok({"scene", "export", "--out", out.string(), "--texel", "0.004", "--terrain-texel", "0.1"}));
  ASSERT_TRUE(fs::exists(out));
  EXPECT_EQ(j.at("bytes").get<size_t>(), fs::file_size(out));
  EXPECT_EQ(j.at("cameras").size(), 6u);
  EXPECT_EQ(j.at("cameras").at(0).get<std::string>(), "pancam_left (pinhole approximation)");
  // The project's own reader merges every primitive: the summary's triangles, all of them.
  const mastsim::scenes::Mesh merged = mastsim::scenes::load_gltf(out);
  EXPECT_EQ(merged.triangles(), j.at("triangles").get<size_t>());
  bool terrain = false;
  for (const auto& t : j.at("textures")) {
    if (t.at("object") == "terrain") {
      terrain = true;
      EXPECT_NEAR(t.at("texel_x_m").get<double>(), 0.1, 0.001);  // 32 m in 320 texels
    }
  }
  EXPECT_TRUE(terrain);
  // Same inputs, same bytes.
  const fs::path again = dir_ / "again.glb";
  ok({"scene", "export", "--out", again.string(), "--texel", "0.004", "--terrain-texel", "0.1"});
  EXPECT_EQ(read_text(out), read_text(again));
}

TEST_F(SceneCli, BadFlagsExitTwoWithOneLineAndWriteNothing) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--out", (dir_ / "scene.gltf").string()}, "--out"},
      {{"--out", (dir_ / "scene.glb").string(), "--texel", "0"}, "--texel"},
      {{"--out", (dir_ / "scene.glb").string(), "--texel", "0.00001"}, "--texel"},
      {{"--out", (dir_ / "scene.glb").string(), "--terrain-texel", "-1"}, "--terrain-texel"},
      {{"--out", (dir_ / "scene.glb").string(), "--supersample", "17"}, "--supersample"},
      {{(dir_ / "missing.json").string(), "--out", (dir_ / "scene.glb").string()}, "missing.json"},
  };
  for (const auto& [flags, named] : cases) {
    std::vector<std::string> args = {"scene", "export"};
    args.insert(args.end(), flags.begin(), flags.end());
    const Result r = run(args);
    EXPECT_EQ(r.status, 2) << named << ": " << r.err;
    EXPECT_EQ(r.out, "");
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_EQ(r.err.rfind("mastsim: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(named), std::string::npos) << r.err;
    EXPECT_TRUE(work_entries().empty()) << named;
  }
}

}  // namespace
