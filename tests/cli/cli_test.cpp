// Contract tests for the `mastsim` executable: the bad-input table (every malformed model file
// gives exit 2, nothing on stdout and one stderr line `mastsim: SOURCE:LINE: FIELD: message`) and
// the behaviour of each `cmod` subcommand. Every command runs through /bin/sh with stdin, stdout
// and stderr redirected to files in a per-test temporary directory.
#include "tests/cli/cli_util.hpp"


namespace {

using namespace clitest;

// ---------------------------------------------------------------------------------------------
// The bad-input table.

std::vector<std::string> example_lines() { return split_lines(read_text(kExample)); }
std::string join_lines(const std::vector<std::string>& lines) {
  std::string out;
  for (const auto& l : lines) out += l + "\n";
  return out;
}

// Generated files (kept out of the repository): each writes one defective file into `dir`.
fs::path gen_binary_garbage(const fs::path& dir) {
  auto lines = example_lines();
  // Line 7: C with a few non-text bytes (NUL, control, invalid UTF-8, DEL) for its first number.
  lines[6] = "C = " + std::string("\x00\x01\x02\xff\xfe\x7f", 6) + " 0.448264134476 -1.993681634521";
  const fs::path p = dir / "binary_garbage.cahvor";
  write_text(p, join_lines(lines));
  return p;
}
fs::path gen_long_line(const fs::path& dir) {
  auto lines = example_lines();
  // Line 7 stays a valid C vector, padded with zeros to 10000 characters.
  std::string c = "C = 0.660199541893";
  c += std::string(10000 - c.size() - std::string(" 0.448264134476 -1.993681634521").size(), '0');
  c += " 0.448264134476 -1.993681634521";
  EXPECT_EQ(c.size(), 10000u);
  lines[6] = c;
  const fs::path p = dir / "line_of_10000_characters.cahvor";
  write_text(p, join_lines(lines));
  return p;
}
fs::path gen_too_large(const fs::path& dir) {
  std::string text = read_text(kExample);
  const std::string comment = "# " + std::string(98, 'x') + "\n";
  while (text.size() <= (1u << 20)) text += comment;
  const fs::path p = dir / "larger_than_1_mib.cahvor";
  write_text(p, text);
  return p;
}
fs::path gen_nonexistent(const fs::path& dir) { return dir / "does_not_exist.cahvor"; }
fs::path gen_directory(const fs::path& dir) {
  const fs::path p = dir / "a_directory.cahvor";
  fs::create_directories(p);
  return p;
}

struct BadCase {
  const char* file;     // in tests/data/bad_models (or a generated file's label)
  int line;             // expected line; 0 = file-level error (no ":N:")
  const char* field;    // expected field name
  const char* message;  // a substring of the message, or nullptr
  fs::path (*generate)(const fs::path& dir) = nullptr;
};

// Line numbers refer to the example model (cahvor.md 7.2): 3 Model, 5 Dimensions, 7 C, 8 A, 9 H,
// 10 V, 11 O, 12 R, 14-18 Hs Hc Vs Vc Theta. The CAHVORE files add E on line 13.
const BadCase kBadCases[] = {
    {"missing_v.cahvor", 0, "V", "missing"},
    {"missing_r.cahvor", 11, "R", "missing"},  // reported on O's line
    {"nan_in_h.cahvor", 9, "H", "not finite"},
    {"inf_in_c.cahvor", 7, "C", "not finite"},
    {"vector_with_2_numbers.cahvor", 8, "A", "expected 3 numbers, found 2"},
    {"vector_with_4_numbers.cahvor", 9, "H", "expected 3 numbers, found 4"},
    {"a_norm_2.cahvor", 8, "A", "not a unit vector"},
    {"o_norm_half.cahvor", 11, "O", "not a unit vector"},
    {"duplicated_c.cahvor", 8, "C", "appears twice (first on line 7)"},
    {"truncated_after_h.cahvor", 9, "H", "no value"},
    {"s_block_too_few_numbers.cahvor", 14, "S", "found 306"},
    {"s_block_non_number.cahvor", 19, "S", "'abc' is not a number"},
    {"s_with_value_on_line.cahvor", 13, "S", nullptr},
    {"empty.cahvor", 0, "file", "empty"},
    {"model_cahvor_without_o_r.cahvor", 3, "Model", "CAHV"},
    {"model_cahvor_with_e.cahvor", 3, "Model", "CAHVORE"},
    {"cahvore_without_model_or_t.cahvore", 12, "Model", nullptr},  // no Model line: on E's line
    {"cahvore3_without_parameter.cahvore", 3, "Model", "parameter"},
    {"cahvore_bad_parameter.cahvore", 3, "Model", "'x'"},
    {"cahvore_t_7.cahvore", 14, "T", "1, 2 or 3"},
    {"cahvore_t_disagrees.cahvore", 14, "T", "disagrees"},
    {"t_on_cahvor.cahvor", 13, "T", nullptr},
    {"unknown_field_foo.cahvor", 6, "Foo", "unknown field"},
    {"non_number_in_c.cahvor", 7, "C", "'x' is not a number"},
    {"dimensions_non_integer.cahvor", 5, "Dimensions", "integer"},
    {"dimensions_zero.cahvor", 5, "Dimensions", "positive"},
    {"dimensions_one_number.cahvor", 5, "Dimensions", "expected 2 numbers"},
    {"h_parallel_to_a.cahvor", 9, "H", "parallel to A"},
    {"v_parallel_to_h.cahvor", 10, "V", "parallel to H"},
    {"mrcal_opencv4_lensmodel.cahvor", 13, "LENSMODEL_OPENCV4", "not supported"},
    {"unknown_model_name.cahvor", 3, "Model", "'CAHVOX'"},
    {"line_without_equals.cahvor", 7, "line", "key = value"},
    {"number_out_of_range.cahvor", 7, "C", "out of range"},
    {"hs_not_a_number.cahvor", 14, "Hs", "'twenty' is not a number"},
    {"non_ascii_minus.cahvor", 7, "C", "non-ASCII byte at column"},
    // Generated into the test's temporary directory.
    {"binary_garbage", 7, "line", "binary data", gen_binary_garbage},
    {"line_of_10000_characters", 7, "line", "longer than 4096", gen_long_line},
    {"larger_than_1_mib", 0, "file", "1 MiB", gen_too_large},
    {"nonexistent_file", 0, "file", "cannot be opened", gen_nonexistent},
    {"directory", 0, "file", "is a directory", gen_directory},
};

void PrintTo(const BadCase& c, std::ostream* os) { *os << c.file; }

class BadModelTest : public CliTest, public ::testing::WithParamInterface<BadCase> {
 protected:
  fs::path model_path() { return GetParam().generate ? GetParam().generate(dir_) : kBadDir / GetParam().file; }
  void check(const Result& r, const std::string& path) {
    const BadCase& c = GetParam();
    expect_input_error(r, path, c.line, c.field);
    if (c.message) {
      EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
    }
  }
};

TEST_P(BadModelTest, InfoRejectsWithOneLine) {
  const fs::path p = model_path();
  if (!GetParam().generate) {
    ASSERT_TRUE(fs::exists(p)) << p;
  }
  check(run({"cmod", "info", p.string()}), p.string());
}

TEST_P(BadModelTest, ProjectRejectsBeforeReadingStdin) {
  const fs::path p = model_path();
  check(run({"cmod", "project", p.string()}, "-2.300946861 6.727531403 -2.889457582\n0 0 5\n"), p.string());
}

TEST_P(BadModelTest, UnprojectRejects) {
  const fs::path p = model_path();
  check(run({"cmod", "unproject", p.string()}, "511.5 511.5\n"), p.string());
}

TEST_P(BadModelTest, MoveRejectsAndWritesNothing) {
  const fs::path p = model_path();
  const auto before = work_entries();
  const fs::path out = dir_ / "moved.cahvor";
  check(run({"cmod", "move", p.string(), "--translation", "1", "2", "3", "--out", out.string()}), p.string());
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(work_entries(), before);
}

std::string case_name(const ::testing::TestParamInfo<BadCase>& info) {
  std::string s = info.param.file;
  s = s.substr(0, s.find('.'));
  for (char& ch : s) {
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  }
  return s;
}

INSTANTIATE_TEST_SUITE_P(Table, BadModelTest, ::testing::ValuesIn(kBadCases), case_name);

TEST(BadModelTable, EveryCommittedFileIsInTheTable) {
  std::set<std::string> listed;
  for (const auto& c : kBadCases) {
    if (!c.generate) listed.insert(c.file);
  }
  std::set<std::string> on_disk;
  for (const auto& e : fs::directory_iterator(kBadDir)) on_disk.insert(e.path().filename().string());
  EXPECT_EQ(listed, on_disk);
  EXPECT_GE(std::size(kBadCases), 18u);
}

// The base the bad files are derived from must itself be accepted.
TEST_F(CliTest, GoodBaseModelsAreAccepted) {
  for (const auto& p : {kExample, kExampleCahvore}) {
    const std::string info = ok({"cmod", "info", p.string()});
    EXPECT_EQ(json_string(info, "kind"), p.extension() == ".cahvore" ? "CAHVORE" : "CAHVOR");
  }
  // CRLF line ends are accepted too.
  std::string crlf;
  for (const auto& l : example_lines()) crlf += l + "\r\n";
  write_text(dir_ / "crlf.cahvor", crlf);
  EXPECT_EQ(json_string(ok({"cmod", "info", (dir_ / "crlf.cahvor").string()}), "kind"), "CAHVOR");
}

// ---------------------------------------------------------------------------------------------
// cmod project / unproject.

// Test vectors of cahvor.md 7.2.
const double kPoints[3][3] = {{-0.804530209, 6.916837276, -4.232459932},
                              {-2.300946861, 6.727531403, -2.889457582},
                              {-3.557519879, 6.010212743, -1.468733484}};
const double kPixels[3][2] = {{0.0000001369, -0.0000001140},
                              {511.4999999850, 511.5000000122},
                              {1023.0000001051, 1022.9999999769}};
const double kRays[3][3] = {{-0.209247107233604, 0.924081877427885, -0.319825471036509},
                            {-0.423020914717231, 0.897038181241890, -0.127967992506095},
                            {-0.602531345821252, 0.794564086972512, 0.074992592943366}};
const double kC[3] = {0.660199541893, 0.448264134476, -1.993681634521};
const double kA[3] = {-0.428796634862, 0.893277374499, -0.134866519713};

std::string points_text(const std::vector<std::array<double, 3>>& pts) {
  std::string s;
  for (const auto& p : pts) s += fmt(p[0]) + " " + fmt(p[1]) + " " + fmt(p[2]) + "\n";
  return s;
}

TEST_F(CliTest, ProjectPrintsSeventeenDigitsAndNanBehindCamera) {
  std::string input = "# points of cahvor.md 7.2\n\n";
  for (const auto& p : kPoints) input += fmt(p[0]) + " " + fmt(p[1]) + " " + fmt(p[2]) + "\n";
  // 5 m behind the camera centre, along -A.
  input += fmt(kC[0] - 5 * kA[0]) + " " + fmt(kC[1] - 5 * kA[1]) + "\t" + fmt(kC[2] - 5 * kA[2]) + "\n";
  const std::string out = ok({"cmod", "project", kExample.string()}, input);
  const auto lines = split_lines(out);
  ASSERT_EQ(lines.size(), 4u) << out;
  for (int i = 0; i < 3; ++i) {
    const auto t = tokens(lines[static_cast<size_t>(i)]);
    ASSERT_EQ(t.size(), 2u) << lines[static_cast<size_t>(i)];
    for (int k = 0; k < 2; ++k) {
      const std::string& tok = t[static_cast<size_t>(k)];
      EXPECT_TRUE(is_g17(tok)) << tok;
      EXPECT_EQ(significant_digits(tok), 17) << tok;
      EXPECT_NEAR(to_double(tok), kPixels[i][k], 1e-6) << "point " << i;
    }
  }
  EXPECT_EQ(lines[3], "nan nan");
}

TEST_F(CliTest, ProjectStereoPairAndCahvore) {
  // Points ahead of the K10 mast (x forward) and of the Mars 2020 Navcam: finite pixels.
  const std::string k10 = points_text({{5, 0.2, 0.5}, {3, -0.5, 0.8}, {10, 1, 0}});
  for (const char* f : {"k10_black_left.cahvor", "k10_black_right.cahvor"}) {
    const auto rows = numbers(ok({"cmod", "project", (kFlightDir / f).string()}, k10));
    ASSERT_EQ(rows.size(), 3u) << f;
    for (const auto& r : rows) {
      ASSERT_EQ(r.size(), 2u);
      EXPECT_TRUE(std::isfinite(r[0]) && std::isfinite(r[1]));
      EXPECT_GT(r[0], -0.5);
      EXPECT_LT(r[0], 1023.5);
      EXPECT_GT(r[1], -0.5);
      EXPECT_LT(r[1], 767.5);
    }
  }
}

struct BadStdin {
  const char* command;
  const char* line;
};

// How gtest (and so ctest's test list) shows a case.
void PrintTo(const BadStdin& c, std::ostream* os) { *os << c.command << " '" << c.line << "'"; }

class BadStdinTest : public CliTest, public ::testing::WithParamInterface<BadStdin> {};

TEST_P(BadStdinTest, NamesStdinLine) {
  const bool project = std::string(GetParam().command) == "project";
  const std::string good = project ? "-2.300946861 6.727531403 -2.889457582\n" : "511.5 511.5\n";
  // Line 4 is the bad one; lines 2 and 3 are a blank and a comment.
  const std::string input = good + "\n# comment\n" + GetParam().line + "\n" + good;
  const Result r = run({"cmod", GetParam().command, kExample.string()}, input);
  expect_input_error(r, "stdin", 4, project ? "x y z" : "u v", /*stdout_empty=*/false);
  // Nothing is written for the lines at or after the bad one.
  EXPECT_LE(split_lines(r.out).size(), 1u) << r.out;
}

const BadStdin kBadStdin[] = {
    {"project", "1 2"},       {"project", "1 2 abc"}, {"project", "1 2 3 4"}, {"project", "1 nan 3"},
    {"project", "1 2 3x"},    {"project", "x"},       {"unproject", "1"},     {"unproject", "1 2 3"},
    {"unproject", "1 inf"},   {"unproject", "u v"},
};

INSTANTIATE_TEST_SUITE_P(Lines, BadStdinTest, ::testing::ValuesIn(kBadStdin),
                         [](const ::testing::TestParamInfo<BadStdin>& param_info) {
                           return std::string(param_info.param.command) + "_" +
                                  std::to_string(param_info.index);
                         });

TEST_F(CliTest, UnprojectGivesOriginAndUnitDirection) {
  const std::string out = ok({"cmod", "unproject", kExample.string()}, "0 0\n511.5 511.5\n1023 1023\n");
  const auto rows = numbers(out);
  ASSERT_EQ(rows.size(), 3u) << out;
  for (size_t i = 0; i < 3; ++i) {
    ASSERT_EQ(rows[i].size(), 6u);
    const double n = std::hypot(rows[i][3], rows[i][4], rows[i][5]);
    EXPECT_NEAR(n, 1.0, 1e-12);
    for (size_t k = 0; k < 3; ++k) {
      EXPECT_NEAR(rows[i][k], kC[k], 1e-12);  // a CAHVOR ray starts at C
      EXPECT_NEAR(rows[i][3 + k], kRays[i][k], 1e-9) << "pixel " << i;
    }
  }
  for (const auto& t : tokens(out)) EXPECT_TRUE(is_g17(t)) << t;
}


TEST_F(CliTest, UnprojectThenProjectRoundTrips) {
  round_trip(kExample.string(), {{0, 0}, {100, 900}, {511.5, 511.5}, {1023, 1023}}, 1e-6);
  round_trip(kExampleCahvore.string(), {{0, 0}, {100, 900}, {511.5, 511.5}, {1023, 1023}}, 1e-6);
  round_trip((kFlightDir / "k10_black_left.cahvor").string(), {{0, 0}, {512, 384}, {1023, 767}}, 1e-6);
}

// ---------------------------------------------------------------------------------------------
// cmod info.

TEST_F(CliTest, InfoPrintsJsonWithInternalParameters) {
  const std::string info = ok({"cmod", "info", kExample.string()});
  ASSERT_FALSE(info.empty());
  EXPECT_EQ(info.front(), '{');
  EXPECT_EQ(info[info.find_last_not_of(" \n")], '}');
  for (const char* key : {"kind", "width", "height", "hs", "hc", "vs", "vc", "theta", "hfov", "vfov"}) {
    EXPECT_TRUE(json_has(info, key)) << key << " missing in\n" << info;
  }
  EXPECT_EQ(json_string(info, "kind"), "CAHVOR");
  EXPECT_EQ(json_number(info, "width"), 1024);
  EXPECT_EQ(json_number(info, "height"), 1024);
  EXPECT_NEAR(json_number(info, "hs"), 2375.286399814, 1e-6);
  EXPECT_NEAR(json_number(info, "hc"), 528.041141414712, 1e-6);
  EXPECT_NEAR(json_number(info, "vs"), 2394.156330599230, 1e-6);
  EXPECT_NEAR(json_number(info, "vc"), 495.012431399435, 1e-6);
  EXPECT_NEAR(json_number(info, "theta"), -1.570796326795, 1e-6);
  // About 2 atan(512 / 2380) ~ 0.42 rad each way, a little changed by the distortion.
  EXPECT_NEAR(json_number(info, "hfov"), 2 * std::atan(512 / 2375.286399814), 0.02);
  EXPECT_NEAR(json_number(info, "vfov"), 2 * std::atan(512 / 2394.156330599230), 0.02);
}

TEST_F(CliTest, InfoOnFlightModels) {
  const std::string l = ok({"cmod", "info", (kFlightDir / "k10_black_left.cahvor").string()});
  EXPECT_EQ(json_string(l, "kind"), "CAHVOR");
  EXPECT_EQ(json_number(l, "width"), 1024);
  EXPECT_EQ(json_number(l, "height"), 768);
  EXPECT_NEAR(json_number(l, "hs"), 620.857971, 1e-5);  // the file's "derived:" comment
  EXPECT_NEAR(json_number(l, "vc"), 374.273743, 1e-5);
  const std::string e = ok({"cmod", "info", (kFlightDir / "m2020_navcam_left_sol670.cahvore").string()});
  EXPECT_EQ(json_string(e, "kind"), "CAHVORE");
  EXPECT_EQ(json_number(e, "width"), 5120);
  EXPECT_EQ(json_number(e, "height"), 3840);
  EXPECT_NEAR(json_number(e, "hs"), 2958.504421, 1e-5);
  EXPECT_NEAR(json_number(e, "hc"), 2594.829263, 1e-5);
}

// ---------------------------------------------------------------------------------------------
// cmod move.

std::vector<std::array<double, 3>> example_points() {
  std::vector<std::array<double, 3>> pts;
  for (const auto& p : kPoints) pts.push_back({p[0], p[1], p[2]});
  pts.push_back({-1.5, 4.0, -2.5});
  pts.push_back({-0.3, 9.0, -3.0});
  return pts;
}

void expect_same_pixels(const std::string& a, const std::string& b, double tol) {
  const auto ra = numbers(a), rb = numbers(b);
  ASSERT_EQ(ra.size(), rb.size());
  for (size_t i = 0; i < ra.size(); ++i) {
    ASSERT_EQ(ra[i].size(), 2u);
    ASSERT_EQ(rb[i].size(), 2u);
    EXPECT_TRUE(std::isfinite(ra[i][0]) && std::isfinite(ra[i][1])) << "point " << i;
    EXPECT_NEAR(ra[i][0], rb[i][0], tol) << "point " << i;
    EXPECT_NEAR(ra[i][1], rb[i][1], tol) << "point " << i;
  }
}

TEST_F(CliTest, MovePureTranslationKeepsProjections) {
  const double t[3] = {0.5, -1.25, 2.0};
  const fs::path moved = dir_ / "moved.cahvor";
  ok({"cmod", "move", kExample.string(), "--translation", fmt(t[0]), fmt(t[1]), fmt(t[2]), "--out",
      moved.string()});
  ASSERT_TRUE(fs::exists(moved));
  EXPECT_EQ(json_string(ok({"cmod", "info", moved.string()}), "kind"), "CAHVOR");
  auto pts = example_points();
  const std::string before = ok({"cmod", "project", kExample.string()}, points_text(pts));
  for (auto& p : pts) {
    for (int k = 0; k < 3; ++k) p[static_cast<size_t>(k)] += t[k];
  }
  const std::string after = ok({"cmod", "project", moved.string()}, points_text(pts));
  expect_same_pixels(before, after, 1e-8);
}

TEST_F(CliTest, MoveRotationAndTranslationKeepsProjections) {
  // 90 degrees about z: (x, y, z) -> (-y, x, z); then + t. Stdout when --out is not given.
  const double t[3] = {-1, 0.25, 3};
  const std::string h = fmt(std::sqrt(0.5));
  for (const char* file : {"m2020_navcam_left_sol670.cahvore", "k10_black_right.cahvor"}) {
    const std::string model = (kFlightDir / file).string();
    const std::string text =
        ok({"cmod", "move", model, "--rotation", h, "0", "0", h, "--translation", fmt(t[0]), fmt(t[1]), fmt(t[2])});
    const fs::path moved = dir_ / (std::string("moved_") + file);
    write_text(moved, text);
    std::vector<std::array<double, 3>> pts = {{5, 0.2, 0.5}, {3, -0.5, 0.8}, {10, 1, 0}, {2, 0.1, 1.5}};
    if (std::string(file).find("m2020") != std::string::npos) {
      pts.clear();
      for (const auto& r : numbers(ok({"cmod", "unproject", model}, "500 500\n2560 1920\n4500 3500\n"))) {
        pts.push_back({r[0] + 8 * r[3], r[1] + 8 * r[4], r[2] + 8 * r[5]});
      }
    }
    const std::string before = ok({"cmod", "project", model}, points_text(pts));
    for (auto& p : pts) p = {-p[1] + t[0], p[0] + t[1], p[2] + t[2]};
    const std::string after = ok({"cmod", "project", moved.string()}, points_text(pts));
    expect_same_pixels(before, after, 1e-7);
  }
}

// ---------------------------------------------------------------------------------------------
// cmod linearize / rectify.

TEST_F(CliTest, LinearizeWritesCahvThatInfoAccepts) {
  for (const fs::path& in : {kExample, kExampleCahvore, kFlightDir / "m2020_navcam_left_sol670.cahvore",
                             kFlightDir / "k10_black_left.cahvor"}) {
    const fs::path out = dir_ / (in.filename().string() + "_linear.cahv");
    ok({"cmod", "linearize", in.string(), "--out", out.string()});
    ASSERT_TRUE(fs::exists(out)) << in;
    const std::string src = ok({"cmod", "info", in.string()});
    const std::string lin = ok({"cmod", "info", out.string()});
    EXPECT_EQ(json_string(lin, "kind"), "CAHV") << in;
    EXPECT_EQ(json_number(lin, "width"), json_number(src, "width")) << in;
    EXPECT_EQ(json_number(lin, "height"), json_number(src, "height")) << in;
    EXPECT_TRUE(std::isfinite(json_number(lin, "hfov")));
  }
  EXPECT_EQ(work_entries().size(), 4u);  // no temporary files left behind
}

TEST_F(CliTest, RectifyWritesTwoCahvModelsWithSharedRows) {
  const fs::path l = dir_ / "rect_left.cahv", r = dir_ / "rect_right.cahv";
  ok({"cmod", "rectify", (kFlightDir / "k10_black_left.cahvor").string(),
      (kFlightDir / "k10_black_right.cahvor").string(), "--out-left", l.string(), "--out-right", r.string()});
  ASSERT_TRUE(fs::exists(l));
  ASSERT_TRUE(fs::exists(r));
  const std::string jl = ok({"cmod", "info", l.string()}), jr = ok({"cmod", "info", r.string()});
  EXPECT_EQ(json_string(jl, "kind"), "CAHV");
  EXPECT_EQ(json_string(jr, "kind"), "CAHV");
  // Shared A, H, V: the same internal parameters.
  for (const char* k : {"hs", "hc", "vs", "vc", "theta"}) {
    EXPECT_NEAR(json_number(jl, k), json_number(jr, k), 1e-9 * std::max(1.0, std::abs(json_number(jl, k)))) << k;
  }
  // Epipolar lines along rows: a point projects to the same row in both.
  const std::string pts = points_text({{5, 0.2, 0.5}, {3, -0.5, 0.8}, {10, 1, 0}, {2, 0.4, -0.2}});
  const auto pl = numbers(ok({"cmod", "project", l.string()}, pts));
  const auto pr = numbers(ok({"cmod", "project", r.string()}, pts));
  ASSERT_EQ(pl.size(), pr.size());
  for (size_t i = 0; i < pl.size(); ++i) {
    ASSERT_EQ(pl[i].size(), 2u);
    ASSERT_EQ(pr[i].size(), 2u);
    EXPECT_NEAR(pl[i][1], pr[i][1], 1e-6) << "point " << i;
  }
  EXPECT_EQ(work_entries(), (std::set<std::string>{"rect_left.cahv", "rect_right.cahv"}));
}

// ---------------------------------------------------------------------------------------------
// Bad inputs to the writing commands leave no output file behind.

TEST_F(CliTest, MoveWithBadRotationWritesNothing) {
  const fs::path out = dir_ / "moved.cahvor";
  const std::vector<std::vector<std::string>> bad = {
      {"--rotation", "1", "0", "x", "0"},
      {"--rotation", "1", "0", "0"},
      {"--rotation", "0", "0", "0", "0"},
      {"--rotation", "nan", "0", "0", "1"},
      {"--translation", "1", "inf", "0"},
      {"--translation", "1", "two", "0"},
  };
  for (const auto& extra : bad) {
    std::vector<std::string> args = {"cmod", "move", kExample.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    args.insert(args.end(), {"--out", out.string()});
    const Result r = run(args);
    std::string what;
    for (const auto& e : extra) what += " " + e;
    EXPECT_EQ(r.status, 2) << what << "\n" << r.err;
    EXPECT_EQ(r.out, "") << what;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << what << "\n" << r.err;
    EXPECT_EQ(r.err.rfind("mastsim: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(extra[0]), std::string::npos) << "message should name the flag: " << r.err;
    EXPECT_FALSE(fs::exists(out)) << what;
    EXPECT_TRUE(work_entries().empty()) << what;
  }
}

TEST_F(CliTest, FailedWriteKeepsExistingOutput) {
  const fs::path out = dir_ / "keep.cahvor";
  write_text(out, "previous contents\n");
  const std::string bad = (kBadDir / "a_norm_2.cahvor").string();
  expect_input_error(run({"cmod", "move", bad, "--out", out.string()}), bad, 8, "A");
  expect_input_error(run({"cmod", "linearize", bad, "--out", out.string()}), bad, 8, "A");
  EXPECT_EQ(read_text(out), "previous contents\n");
  EXPECT_EQ(work_entries(), (std::set<std::string>{"keep.cahvor"}));
}

TEST_F(CliTest, LinearizeWithBadModelWritesNothing) {
  const fs::path out = dir_ / "linear.cahv";
  for (const char* f : {"nan_in_h.cahvor", "missing_v.cahvor", "empty.cahvor"}) {
    const std::string bad = (kBadDir / f).string();
    const Result r = run({"cmod", "linearize", bad, "--out", out.string()});
    EXPECT_EQ(r.status, 2) << f << "\n" << r.err;
    EXPECT_EQ(r.out, "");
    EXPECT_EQ(r.err.rfind("mastsim: " + bad, 0), 0u) << r.err;
    EXPECT_FALSE(fs::exists(out)) << f;
  }
  EXPECT_TRUE(work_entries().empty());
}

TEST_F(CliTest, RectifyWithOneBadModelWritesNeither) {
  const std::string good = (kFlightDir / "k10_black_left.cahvor").string();
  const std::string bad = (kBadDir / "o_norm_half.cahvor").string();
  const fs::path l = dir_ / "l.cahv", r = dir_ / "r.cahv";
  expect_input_error(run({"cmod", "rectify", good, bad, "--out-left", l.string(), "--out-right", r.string()}),
                     bad, 11, "O");
  EXPECT_FALSE(fs::exists(l));
  EXPECT_FALSE(fs::exists(r));
  expect_input_error(run({"cmod", "rectify", bad, good, "--out-left", l.string(), "--out-right", r.string()}),
                     bad, 11, "O");
  EXPECT_FALSE(fs::exists(l));
  EXPECT_FALSE(fs::exists(r));
  // A missing required option is a usage error: exit 2, nothing written.
  const Result u = run({"cmod", "rectify", good, good, "--out-left", l.string()});
  EXPECT_EQ(u.status, 2);
  EXPECT_EQ(std::count(u.err.begin(), u.err.end(), '\n'), 1) << u.err;
  EXPECT_FALSE(fs::exists(l));
  EXPECT_TRUE(work_entries().empty());
}

// ---------------------------------------------------------------------------------------------
// --version, --help and usage errors.

TEST_F(CliTest, VersionPrintsVersion) {
  const Result r = run({"--version"});
  EXPECT_EQ(r.status, 0);
  EXPECT_TRUE(std::regex_search(r.out, std::regex("^mastsim [0-9]+\\.[0-9]+(\\.[0-9]+)?\\s*$"))) << r.out;
}

TEST_F(CliTest, HelpEverywhereHasAnExample) {
  const std::vector<std::vector<std::string>> commands = {
      {},
      {"cmod"},
      {"cmod", "project"},
      {"cmod", "unproject"},
      {"cmod", "info"},
      {"cmod", "move"},
      {"cmod", "linearize"},
      {"cmod", "rectify"},
  };
  for (auto args : commands) {
    std::string what = "mastsim";
    for (const auto& a : args) what += " " + a;
    for (const char* flag : {"--help", "-h"}) {
      auto with_flag = args;
      with_flag.push_back(flag);
      const Result r = run(with_flag);
      EXPECT_EQ(r.status, 0) << what << " " << flag << "\n" << r.err;
      EXPECT_NE(r.out.find("Example"), std::string::npos) << what << " " << flag << "\n" << r.out;
      // The help is the subcommand's own.
      EXPECT_NE(r.out.find("Usage: " + what), std::string::npos) << what << " " << flag << "\n" << r.out;
    }
  }
}

TEST_F(CliTest, UsageErrorsExitTwoWithOneLine) {
  const std::vector<std::vector<std::string>> bad = {
      {},
      {"cmod"},
      {"cmod", "frobnicate"},
      {"cmod", "info"},
      {"cmod", "info", kExample.string(), "extra"},
      {"--no-such-flag"},
  };
  for (const auto& args : bad) {
    std::string what = "mastsim";
    for (const auto& a : args) what += " " + a;
    const Result r = run(args);
    EXPECT_EQ(r.status, 2) << what << "\n" << r.err;
    EXPECT_EQ(r.out, "") << what;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << what << "\n" << r.err;
    EXPECT_EQ(r.err.rfind("mastsim: ", 0), 0u) << what << "\n" << r.err;
  }
}

}  // namespace

// Unprojects `px`, projects the points 20 m along the rays, and expects `px` back within `tol`.
void clitest::CliTest::round_trip(const std::string& model, const std::vector<std::array<double, 2>>& px,
                         double tol) {
  std::string input;
  for (const auto& p : px) input += clitest::fmt(p[0]) + " " + clitest::fmt(p[1]) + "\n";
  const auto rays = clitest::numbers(ok({"cmod", "unproject", model}, input));
  ASSERT_EQ(rays.size(), px.size());
  std::vector<std::array<double, 3>> pts;
  for (const auto& r : rays) {
    ASSERT_EQ(r.size(), 6u);
    EXPECT_NEAR(std::hypot(r[3], r[4], r[5]), 1.0, 1e-12);
    pts.push_back({r[0] + 20 * r[3], r[1] + 20 * r[4], r[2] + 20 * r[5]});
  }
  const auto back = clitest::numbers(ok({"cmod", "project", model}, points_text(pts)));
  ASSERT_EQ(back.size(), px.size());
  for (size_t i = 0; i < back.size(); ++i) {
    ASSERT_EQ(back[i].size(), 2u);
    EXPECT_NEAR(back[i][0], px[i][0], tol) << model << " pixel " << i;
    EXPECT_NEAR(back[i][1], px[i][1], tol) << model << " pixel " << i;
  }
}
