// The fuzz targets' findings, replayed through the normal build (docs/fuzzing.md): every input in
// tests/data/fuzz-regressions/<target>/ goes through the same target body that libFuzzer ran
// (fuzz/fuzz_targets.cpp), which aborts on anything but a clean acceptance or a one-line
// InputError naming the file, and must be refused (accepted when its name starts with
// "accepted_"): an over-read that the normal build does not see is still a regression when the
// check that refuses the input goes. Each target is its own test, so a crash names its target.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <ostream>
#include <iterator>
#include <set>
#include <string>

#include "fuzz/fuzz_files.hpp"
#include "fuzz/fuzz_targets.hpp"

namespace mastsim::fuzz {
namespace fs = std::filesystem;

// Test names and messages show a target by its name (found by argument-dependent lookup).
void PrintTo(const Target& t, std::ostream* os) { *os << t.name; }

namespace {

const fs::path kRegressions = fs::path(MASTSIM_SOURCE_DIR) / "tests" / "data" / "fuzz-regressions";

std::string bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

class FuzzRegressions : public ::testing::TestWithParam<Target> {};

TEST_P(FuzzRegressions, AreAcceptedOrRefusedCleanly) {
  const fs::path dir = kRegressions / GetParam().name;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) GTEST_SKIP() << "no findings recorded for " << GetParam().name;
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().filename() == "README.md") continue;
    const std::string data = bytes_of(e.path());
    SCOPED_TRACE(e.path().string());
    // A finding is an input the fixed reader refuses, unless its name says it is to be accepted.
    const bool accept = e.path().filename().string().rfind("accepted_", 0) == 0;
    const Outcome r = GetParam().run(reinterpret_cast<const uint8_t*>(data.data()), data.size());
    EXPECT_EQ(r, accept ? Outcome::accepted : Outcome::refused) << static_cast<int>(r);
    ++n;
  }
  EXPECT_GT(n, 0u) << dir << " is empty";
}

INSTANTIATE_TEST_SUITE_P(Targets, FuzzRegressions, ::testing::ValuesIn(targets()),
                         [](const ::testing::TestParamInfo<Target>& i) { return std::string(i.param.name); });

TEST(FuzzRegressions, EveryFolderNamesATarget) {
  std::set<std::string> names;
  for (const Target& t : targets()) names.insert(t.name);
  for (const auto& e : fs::directory_iterator(kRegressions)) {
    if (e.is_directory()) {
      EXPECT_TRUE(names.count(e.path().filename().string())) << e.path();
    }
  }
}

// The several-files form: the main file first, paths that leave the folder dropped.
TEST(FuzzFiles, SplitsKeepsMainFileAndDropsUnsafePaths) {
  const auto f = split_files("main\n@@@ a/b.csv\nx,y\n@@@ a/../up\nno\n@@@ c\n", "m.json");
  ASSERT_EQ(f.size(), 3u);
  EXPECT_EQ(f[0], (std::pair<std::string, std::string>{"m.json", "main\n"}));
  EXPECT_EQ(f[1], (std::pair<std::string, std::string>{"a/b.csv", "x,y\n"}));
  EXPECT_EQ(f[2], (std::pair<std::string, std::string>{"c", ""}));
  EXPECT_EQ(split_files("@@@ x\n1", "m").size(), 1u);
  EXPECT_TRUE(split_files("", "m").empty());
}

}  // namespace
}  // namespace mastsim::fuzz
