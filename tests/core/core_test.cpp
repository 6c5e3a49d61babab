#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "core/atomic_file.hpp"
#include "core/error.hpp"

namespace mastsim {
namespace {

TEST(InputError, OneLineWithSourceLineAndField) {
  const InputError e("scene.json", 12, "boards[0].size", "must be positive");
  EXPECT_STREQ(e.what(), "scene.json:12: boards[0].size: must be positive");
  EXPECT_STREQ(InputError("--shard", 0, "", "expected K/N").what(), "--shard: expected K/N");
}

TEST(AtomicFile, ReplacesWholeAndLeavesNoTemporary) {
  const auto dir = std::filesystem::temp_directory_path() / "mastsim_atomic_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto path = dir / "x.txt";
  write_file_atomic(path, "first");
  write_file_atomic(path, "second, longer");
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_EQ(ss.str(), "second, longer");
  int entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++entries;
  EXPECT_EQ(entries, 1);
  // A folder that does not exist: an error, and nothing created.
  EXPECT_THROW(write_file_atomic(dir / "missing" / "y.txt", "z"), std::runtime_error);
  EXPECT_FALSE(std::filesystem::exists(dir / "missing"));
  std::filesystem::remove_all(dir);
}

TEST(AtomicFile, StaleTemporariesAreRecognisedAndRemoved) {
  // The names write_file_atomic and the image writers use, and near misses that must stay.
  EXPECT_TRUE(is_atomic_temporary(".joints.csv.tmp.a1B2c3"));
  EXPECT_TRUE(is_atomic_temporary("images/x/.navcam_left.png.tmp.Zz9Yy8.png"));
  EXPECT_FALSE(is_atomic_temporary("joints.csv"));
  EXPECT_FALSE(is_atomic_temporary(".hidden"));
  EXPECT_FALSE(is_atomic_temporary("a.tmp.abcdef"));         // not hidden: not ours
  EXPECT_FALSE(is_atomic_temporary(".a.csv.tmp.abc"));       // too short for mkstemp's six
  EXPECT_FALSE(is_atomic_temporary(".a.csv.tmp.abcdefgh"));  // seven or more without an extension dot
  const auto dir = std::filesystem::temp_directory_path() / "mastsim_atomic_stale_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir / "sub");
  write_file_atomic(dir / "keep.txt", "kept");
  write_file_atomic(dir / "sub" / ".keep", "kept");
  write_file_atomic(dir / "sub" / ".x.png.tmp.AbCdEf.png", "stale");
  write_file_atomic(dir / ".y.json.tmp.123456", "stale");
  EXPECT_EQ(remove_atomic_temporaries(dir), 2);
  EXPECT_TRUE(std::filesystem::exists(dir / "keep.txt"));
  EXPECT_TRUE(std::filesystem::exists(dir / "sub" / ".keep"));
  EXPECT_FALSE(std::filesystem::exists(dir / ".y.json.tmp.123456"));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace mastsim

#include "core/random.hpp"

namespace mastsim {
namespace {

TEST(CounterRng, StreamsAreOrderedAndIndependent) {
  // Swapping seed and item, or counters, must give different streams.
  EXPECT_NE(stream_key(1, 2, "sensor"), stream_key(2, 1, "sensor"));
  EXPECT_NE(stream_key(1, 2, "sensor"), stream_key(1, 2, "render"));
  const CounterRng r(stream_key(7, 0, "x"));
  EXPECT_NE(r.bits(1, 2), r.bits(2, 1));
  EXPECT_EQ(r.bits(3, 4, 5), CounterRng(stream_key(7, 0, "x")).bits(3, 4, 5));
  // Uniforms: mean 1/2 and variance 1/12 over many counters (4σ of the estimators).
  const int n = 200000;
  double s = 0, s2 = 0, z = 0, z2 = 0;
  for (int i = 0; i < n; ++i) {
    const double u = r.uniform(static_cast<uint64_t>(i));
    s += u;
    s2 += u * u;
    const double g = r.normal(static_cast<uint64_t>(i), 1);
    z += g;
    z2 += g * g;
  }
  EXPECT_NEAR(s / n, 0.5, 4 * std::sqrt(1.0 / 12 / n));
  EXPECT_NEAR(s2 / n - (s / n) * (s / n), 1.0 / 12, 4 * 0.0745 / std::sqrt(n));
  EXPECT_NEAR(z / n, 0.0, 4 / std::sqrt(n));
  EXPECT_NEAR(z2 / n, 1.0, 4 * std::sqrt(2.0 / n));
}

}  // namespace
}  // namespace mastsim
