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

}  // namespace
}  // namespace mastsim
