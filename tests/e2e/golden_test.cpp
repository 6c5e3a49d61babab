// Image-in-the-loop: re-render the golden views through the CLI and compare with golden/
// (regenerate with `bash scripts/regenerate-golden.sh`), once through each of Embree's ISAs that
// this CPU runs (MASTSIM_EMBREE_ISA): so an AVX-512 machine also runs the AVX2 and SSE kernels
// that most users' CPUs run, and the thresholds must hold across all of them.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "io/image_io.hpp"
#include "render/embree_device.hpp"

namespace {

namespace fs = std::filesystem;

// The renderer is deterministic, so on this platform and ISA the bytes are identical. The
// thresholds leave room for another libm, or another ISA's kernels, deciding a few edge samples
// differently: a flipped edge sample moves a pixel by at most 1/9 of the contrast (9 spp), about
// 30 DN.
constexpr double kMaxChangedFraction = 0.005;  // pixels whose DN differs at all
constexpr int kMaxDnChange = 40;
constexpr double kMaxMeanDnChange = 0.1;
constexpr double kMaxDepthRelative = 1e-5;     // where both hit something
constexpr double kMaxTruthUvPx = 1e-9;

struct View {
  const char* name;
  const char* camera;
  const char* pan;
  const char* tilt;
};
// Must match scripts/regenerate-golden.sh.
const View kViews[] = {{"cahv", "mast_cahv", "0.0", "-0.35"},
                       {"cahvor", "mast_cahvor", "0.25", "-0.45"},
                       {"cahvore", "body_cahvore", "0", "0"}};

void PrintTo(const View& v, std::ostream* os) { *os << v.name; }

class Golden : public ::testing::TestWithParam<std::tuple<View, std::string>> {};

TEST_P(Golden, MatchesTheReferenceRender) {
  const auto& [v, isa] = GetParam();
  const fs::path golden = fs::path(MASTSIM_SOURCE_DIR) / "golden";
  const fs::path out = fs::temp_directory_path() /
                       (std::string("mastsim_golden_") + v.name + "_" + isa + "_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const fs::path err = out.string() + ".stderr";
  const std::string cmd = "MASTSIM_EMBREE_ISA=" + isa + " " + MASTSIM_BINARY + " render " + (golden / "scene.json").string() + " --camera " +
                          v.camera + " --pan " + v.pan + " --tilt " + v.tilt + " --spp 9 --seed 3 --out " +
                          out.string() + " 2>" + err.string();
  const int status = std::system(cmd.c_str());
  std::ifstream err_in(err);
  const std::string err_text((std::istreambuf_iterator<char>(err_in)), std::istreambuf_iterator<char>());
  fs::remove(err);
  ASSERT_EQ(status, 0) << cmd << "\n" << err_text;  // a sanitizer's report, for one

  const auto ref = mastsim::io::read_image_u16(golden / v.name / "image.png");
  const auto img = mastsim::io::read_image_u16(out / "image.png");
  ASSERT_EQ(ref.width, img.width);
  ASSERT_EQ(ref.height, img.height);
  size_t changed = 0;
  int max_change = 0;
  double sum = 0;
  for (size_t i = 0; i < ref.data.size(); ++i) {
    const int d = std::abs(static_cast<int>(ref.data[i]) - static_cast<int>(img.data[i]));
    changed += d != 0;
    max_change = std::max(max_change, d);
    sum += d;
  }
  const double n = static_cast<double>(ref.data.size());
  EXPECT_LE(changed / n, kMaxChangedFraction) << v.name;
  EXPECT_LE(max_change, kMaxDnChange) << v.name;
  EXPECT_LE(sum / n, kMaxMeanDnChange) << v.name;
  RecordProperty("changed_fraction", std::to_string(changed / n));
  RecordProperty("max_dn_change", max_change);
  std::printf("%s through %s: %.5f of pixels changed, at most %d DN, mean %.4f DN\n", v.name, isa.c_str(), changed / n,
              max_change, sum / n);

  const auto dref = mastsim::io::read_exr_float(golden / v.name / "depth.exr");
  const auto dimg = mastsim::io::read_exr_float(out / "depth.exr");
  ASSERT_EQ(dref.data.size(), dimg.data.size());
  size_t hit_mismatch = 0;
  double worst = 0;
  for (size_t i = 0; i < dref.data.size(); ++i) {
    const bool a = std::isfinite(dref.data[i]), b = std::isfinite(dimg.data[i]);
    if (a != b) {
      ++hit_mismatch;
    } else if (a) {
      worst = std::max(worst, std::abs(static_cast<double>(dref.data[i]) - dimg.data[i]) / dref.data[i]);
    }
  }
  EXPECT_LE(hit_mismatch / n, kMaxChangedFraction) << v.name;
  EXPECT_LE(worst, kMaxDepthRelative) << v.name;

  std::ifstream fa(golden / v.name / "truth.json"), fb(out / "truth.json");
  const auto ta = nlohmann::json::parse(fa), tb = nlohmann::json::parse(fb);
  ASSERT_EQ(ta["features"].size(), tb["features"].size());
  for (size_t i = 0; i < ta["features"].size(); ++i) {
    const auto &a = ta["features"][i], &b = tb["features"][i];
    ASSERT_EQ(a["id"], b["id"]);
    EXPECT_EQ(a["visible"], b["visible"]) << a["id"];
    if (a["uv"].is_null()) continue;
    EXPECT_LT(std::hypot(a["uv"][0].get<double>() - b["uv"][0].get<double>(),
                         a["uv"][1].get<double>() - b["uv"][1].get<double>()),
              kMaxTruthUvPx)
        << a["id"];
  }
  fs::remove_all(out);
}

// Test names may hold only letters, digits and underscores: sse4.2 -> sse4_2.
std::string test_name(const ::testing::TestParamInfo<std::tuple<View, std::string>>& p) {
  std::string isa = std::get<1>(p.param);
  std::replace(isa.begin(), isa.end(), '.', '_');
  return std::string(std::get<0>(p.param).name) + "_" + isa;
}

INSTANTIATE_TEST_SUITE_P(Views, Golden,
                         ::testing::Combine(::testing::ValuesIn(kViews),
                                            ::testing::ValuesIn(mastsim::render::cpu_embree_isas())),
                         test_name);

}  // namespace
