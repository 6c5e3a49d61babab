#pragma once
// Tests of readers of folders (io/dataset_reader, calib/calibration_files): a folder written
// from a map of files, one defect at a time, and the InputError expected of it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>

#include "core/error.hpp"

namespace mastsim::folder_test {

namespace fs = std::filesystem;
using Files = std::map<std::string, std::string>;

// The first `from` in `file` becomes `to` (a test failure when there is none).
inline void replace(Files& f, const std::string& file, const std::string& from, const std::string& to) {
  const size_t at = f[file].find(from);
  ASSERT_NE(at, std::string::npos) << file << ": " << from;
  f[file].replace(at, from.size(), to);
}

// One defect of a valid folder and the error it must give.
struct Defect {
  const char* name;
  std::function<void(Files&)> damage;
  const char* file;     // the file the error names, relative to the folder ("" for the folder)
  int line;             // 0: not line-oriented
  const char* field;
  const char* message;  // a part of the message
};

// A fresh folder per process.
class FolderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("mastsim_folder_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  void write(const Files& files) {
    fs::remove_all(dir_);
    for (const auto& [rel, text] : files) {
      fs::create_directories((dir_ / rel).parent_path());
      std::ofstream(dir_ / rel, std::ios::binary) << text;
    }
  }
  // Each defect of `valid` written, then `read` refusing it as the defect says: file, line,
  // field, a part of the message, one line.
  template <size_t N>
  void expect_refused(const Files& valid, const Defect (&defects)[N], const std::function<void(const fs::path&)>& read) {
    for (const Defect& c : defects) {
      SCOPED_TRACE(c.name);
      Files files = valid;
      c.damage(files);
      write(files);
      try {
        read(dir_);
        ADD_FAILURE() << "accepted";
      } catch (const InputError& e) {
        EXPECT_EQ(e.source(), *c.file ? (dir_ / c.file).string() : dir_.string()) << e.what();
        EXPECT_EQ(e.line(), c.line) << e.what();
        EXPECT_EQ(e.field(), c.field) << e.what();
        EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos) << e.what();
        EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
      }
    }
  }
  fs::path dir_;
};

}  // namespace mastsim::folder_test
