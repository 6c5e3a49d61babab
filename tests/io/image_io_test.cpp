#include "io/image_io.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <ctime>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/random.hpp"

namespace mastsim::io {
namespace {

namespace fs = std::filesystem;

// A fresh folder per test (pid + test name), so parallel runs do not collide.
class ImageIo : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("mastsim_image_io_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  int entries() const {
    int n = 0;
    for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir_)) ++n;
    return n;
  }
  fs::path dir_;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::vector<uint16_t> random_dn(int w, int h, int bits, uint64_t key) {
  const CounterRng rng(key);
  std::vector<uint16_t> v(static_cast<size_t>(w) * h);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<uint16_t>(rng.bits(i) >> (64 - bits));
  v[0] = 0;
  v[1] = static_cast<uint16_t>((1u << bits) - 1u);  // both ends of the range
  return v;
}

std::string meta(const Metadata& m, const std::string& name) {
  for (const auto& [k, v] : m)
    if (k == name) return v;
  return "<absent>";
}

TEST_F(ImageIo, PngRoundTripsExactlyAt8_12_16Bits) {
  const int w = 37, h = 23;  // odd sizes: no row padding assumptions
  for (const int bits : {8, 12, 16}) {
    const auto dn = random_dn(w, h, bits, 100 + static_cast<uint64_t>(bits));
    const auto path = dir_ / ("img" + std::to_string(bits) + ".png");
    write_png(path, w, h, dn.data(), bits,
              {{"pixel_convention", "(0,0) is the centre of the top-left pixel"},
               {"Software", "mastsim test"}});
    const ImageU16 img = read_image_u16(path);
    EXPECT_EQ(img.width, w);
    EXPECT_EQ(img.height, h);
    EXPECT_EQ(img.channels, 1);
    EXPECT_EQ(img.bits, bits);
    EXPECT_EQ(img.data, dn) << bits;
    EXPECT_EQ(meta(img.metadata, "mastsim:bits"), std::to_string(bits));
    EXPECT_EQ(meta(img.metadata, "pixel_convention"), "(0,0) is the centre of the top-left pixel");
    EXPECT_EQ(meta(img.metadata, "Software"), "mastsim test");
  }
}

TEST_F(ImageIo, PngContainerDepth) {
  const std::vector<uint16_t> dn = {0, 255, 17, 200};
  write_png(dir_ / "a.png", 2, 2, dn.data(), 8);
  write_png(dir_ / "b.png", 2, 2, dn.data(), 12);
  // 8 bits: one byte per sample (PNG IHDR bit depth at byte 24); 12 bits: a 16-bit PNG.
  EXPECT_EQ(static_cast<int>(slurp(dir_ / "a.png").at(24)), 8);
  EXPECT_EQ(static_cast<int>(slurp(dir_ / "b.png").at(24)), 16);
  EXPECT_THROW(write_png(dir_ / "c.png", 2, 2, dn.data(), 10), std::invalid_argument);
  const std::vector<uint16_t> big = {0, 4096, 0, 0};
  EXPECT_THROW(write_png(dir_ / "c.png", 2, 2, big.data(), 12), std::invalid_argument);
  EXPECT_THROW(write_png(dir_ / "c.png", 0, 2, big.data(), 12), std::invalid_argument);
  EXPECT_EQ(entries(), 2);
}

TEST_F(ImageIo, TiffRoundTripsExactly) {
  const int w = 41, h = 19;
  for (const int bits : {8, 12, 16}) {
    const auto dn = random_dn(w, h, bits, 200 + static_cast<uint64_t>(bits));
    const auto path = dir_ / ("img" + std::to_string(bits) + ".tif");
    write_tiff(path, w, h, dn.data(), bits, {{"ImageDescription", "flat field"}});
    const ImageU16 img = read_image_u16(path);
    EXPECT_EQ(img.width, w);
    EXPECT_EQ(img.height, h);
    EXPECT_EQ(img.bits, bits);
    EXPECT_EQ(img.data, dn) << bits;
    EXPECT_EQ(meta(img.metadata, "ImageDescription"),
              "flat field\nmastsim:bits=" + std::to_string(bits));
  }
}

TEST_F(ImageIo, ExrRoundTripsExactlyIncludingNoHitAndNaN) {
  const int w = 33, h = 17;
  const CounterRng rng(7);
  std::vector<float> depth(static_cast<size_t>(w) * h);
  for (size_t i = 0; i < depth.size(); ++i)
    depth[i] = static_cast<float>(0.1 + 1000 * rng.uniform(i));
  depth[3] = kNoHitDepth;
  depth[4] = std::numeric_limits<float>::quiet_NaN();
  depth[5] = std::numeric_limits<float>::denorm_min();
  depth[6] = -0.0f;
  const auto path = dir_ / "depth.exr";
  write_exr_float(path, w, h, depth.data(), {{"pixel_convention", "centre of top-left = (0,0)"}});
  const ImageF32 img = read_exr_float(path);
  ASSERT_EQ(img.width, w);
  ASSERT_EQ(img.height, h);
  ASSERT_EQ(img.data.size(), depth.size());
  EXPECT_EQ(std::memcmp(img.data.data(), depth.data(), depth.size() * sizeof(float)), 0);
  EXPECT_TRUE(std::isinf(img.data[3]) && img.data[3] > 0);
  EXPECT_TRUE(std::isnan(img.data[4]));
  EXPECT_EQ(meta(img.metadata, "pixel_convention"), "centre of top-left = (0,0)");
}

TEST_F(ImageIo, IdsPngRoundTripsExactly) {
  const int w = 29, h = 31;
  const auto ids = random_dn(w, h, 16, 300);
  write_ids_png(dir_ / "ids.png", w, h, ids.data());
  const ImageU16 img = read_image_u16(dir_ / "ids.png");
  EXPECT_EQ(img.bits, 16);
  EXPECT_EQ(img.data, ids);
}

TEST_F(ImageIo, WritingTwiceGivesIdenticalBytes) {
  const int w = 64, h = 48;
  const auto dn8 = random_dn(w, h, 8, 1);
  const auto dn12 = random_dn(w, h, 12, 2);
  std::vector<float> depth(static_cast<size_t>(w) * h, 3.5f);
  depth[10] = kNoHitDepth;
  const Metadata md = {{"pixel_convention", "x"}, {"Software", "mastsim"}};
  for (int round = 0; round < 2; ++round) {
    const std::string s = std::to_string(round);
    write_png(dir_ / ("a" + s + ".png"), w, h, dn8.data(), 8, md);
    write_png(dir_ / ("b" + s + ".png"), w, h, dn12.data(), 12, md);
    write_tiff(dir_ / ("c" + s + ".tif"), w, h, dn12.data(), 12, md);
    write_exr_float(dir_ / ("d" + s + ".exr"), w, h, depth.data(), md);
    write_ids_png(dir_ / ("e" + s + ".png"), w, h, dn12.data(), md);
    if (round == 0) sleep(1);  // a timestamp, if any were written, would now differ
  }
  // EXPECT_TRUE, not EXPECT_EQ: on failure gtest would print whole binary files.
  for (const std::string name : {"a", "b", "c", "d", "e"}) {
    const std::string ext = name == "c" ? ".tif" : name == "d" ? ".exr" : ".png";
    const std::string first = slurp(dir_ / (name + "0" + ext));
    EXPECT_FALSE(first.empty());
    EXPECT_TRUE(first == slurp(dir_ / (name + "1" + ext))) << name << ext << " differs";
    // Nothing that looks like a "YYYY:MM:DD" timestamp.
    const auto year = std::to_string(1900 + [] {
      const std::time_t t = std::time(nullptr);
      std::tm tm{};
      gmtime_r(&t, &tm);
      return tm.tm_year;
    }());
    EXPECT_EQ(first.find(year + ":"), std::string::npos) << name << ext << " holds a date";
  }
  // And no temporaries are left behind.
  EXPECT_EQ(entries(), 10);
}

TEST_F(ImageIo, OverwriteReplacesWholeFile) {
  const auto a = random_dn(100, 100, 16, 5);
  const auto b = random_dn(3, 2, 16, 6);
  write_png(dir_ / "x.png", 100, 100, a.data(), 16);
  write_png(dir_ / "x.png", 3, 2, b.data(), 16);
  EXPECT_EQ(read_image_u16(dir_ / "x.png").data, b);
  EXPECT_EQ(fs::status(dir_ / "x.png").permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read |
                fs::perms::others_read);
  EXPECT_EQ(entries(), 1);
}

TEST_F(ImageIo, FailedWriteLeavesNothingBehind) {
  const auto dn = random_dn(8, 8, 8, 9);
  const std::vector<float> depth(64, 1.0f);
  const auto missing = dir_ / "no_such_dir";
  auto expect_fail = [&](auto&& fn, const fs::path& path) {
    try {
      fn();
      ADD_FAILURE() << "no exception for " << path;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos) << e.what();
    }
  };
  expect_fail([&] { write_png(missing / "a.png", 8, 8, dn.data(), 8); }, missing / "a.png");
  expect_fail([&] { write_tiff(missing / "a.tif", 8, 8, dn.data(), 8); }, missing / "a.tif");
  expect_fail([&] { write_exr_float(missing / "a.exr", 8, 8, depth.data()); },
              missing / "a.exr");
  expect_fail([&] { write_ids_png(missing / "i.png", 8, 8, dn.data()); }, missing / "i.png");
  // Target is an existing directory: the temporary is written, the rename fails, the temporary
  // is removed.
  fs::create_directories(dir_ / "taken.png");
  expect_fail([&] { write_png(dir_ / "taken.png", 8, 8, dn.data(), 8); }, dir_ / "taken.png");
  EXPECT_EQ(entries(), 1);  // only the directory "taken.png"
  EXPECT_FALSE(fs::exists(missing));
}

TEST_F(ImageIo, MissingOrCorruptFilesRaiseInputError) {
  auto expect_input_error = [](auto&& fn, const fs::path& path, const std::string& field) {
    try {
      fn();
      ADD_FAILURE() << "no InputError for " << path;
    } catch (const InputError& e) {
      EXPECT_EQ(e.source(), path.string());
      EXPECT_EQ(e.field(), field) << e.what();
      EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos);
    }
  };
  expect_input_error([&] { read_image_u16(dir_ / "none.png"); }, dir_ / "none.png", "");
  expect_input_error([&] { read_exr_float(dir_ / "none.exr"); }, dir_ / "none.exr", "");

  {
    std::ofstream(dir_ / "garbage.png", std::ios::binary) << "this is not a png at all";
    std::ofstream(dir_ / "garbage.exr", std::ios::binary) << "nor an exr";
  }
  expect_input_error([&] { read_image_u16(dir_ / "garbage.png"); }, dir_ / "garbage.png", "");
  expect_input_error([&] { read_exr_float(dir_ / "garbage.exr"); }, dir_ / "garbage.exr", "");

  // Truncated files: a valid header, missing pixel data.
  const auto dn = random_dn(200, 200, 16, 11);
  std::vector<float> depth(200 * 200);
  for (size_t i = 0; i < depth.size(); ++i) depth[i] = static_cast<float>(i % 977) * 0.37f;
  write_png(dir_ / "full.png", 200, 200, dn.data(), 16);
  write_exr_float(dir_ / "full.exr", 200, 200, depth.data());
  for (const char* ext : {".png", ".exr"}) {
    const std::string bytes = slurp(dir_ / (std::string("full") + ext));
    std::ofstream(dir_ / (std::string("cut") + ext), std::ios::binary)
        << bytes.substr(0, bytes.size() / 2);
  }
  expect_input_error([&] { read_image_u16(dir_ / "cut.png"); }, dir_ / "cut.png", "");
  expect_input_error([&] { read_exr_float(dir_ / "cut.exr"); }, dir_ / "cut.exr", "");

  // Wrong type or channel count.
  expect_input_error([&] { read_exr_float(dir_ / "full.png"); }, dir_ / "full.png", "format");
  expect_input_error([&] { read_image_u16(dir_ / "full.exr"); }, dir_ / "full.exr", "format");
  expect_input_error([&] { read_image_u16(dir_ / "full.png", 3); }, dir_ / "full.png",
                     "channels");
  EXPECT_EQ(read_image_u16(dir_ / "full.png", 0).channels, 1);
}

}  // namespace
}  // namespace mastsim::io
