#pragma once
// Shared by the CLI test programs: running `mastsim` through /bin/sh with stdin, stdout and stderr
// in files of a per-test temporary directory, and small parsing helpers.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace clitest {

namespace fs = std::filesystem;

inline const fs::path kBadDir = fs::path(MASTSIM_SOURCE_DIR) / "tests" / "data" / "bad_models";
inline const fs::path kGoodDir = fs::path(MASTSIM_SOURCE_DIR) / "tests" / "data" / "good_models";
inline const fs::path kFlightDir = fs::path(MASTSIM_SOURCE_DIR) / "data" / "flight-models";
// The CAHVOR model of cahvor.md section 7.2; every committed bad file is this with one defect.
inline const fs::path kExample = kGoodDir / "example.cahvor";
inline const fs::path kExampleCahvore = kGoodDir / "example.cahvore";

inline std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline void write_text(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
  ASSERT_TRUE(out.good()) << p;
}

// Single-quotes a word for /bin/sh.
inline std::string sh_quote(const std::string& s) {
  std::string out = "'";
  for (const char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

inline std::vector<std::string> split_lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  std::string line;
  while (std::getline(in, line)) out.push_back(line);
  return out;
}

inline std::vector<std::string> tokens(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  std::string t;
  while (in >> t) out.push_back(t);
  return out;
}

inline double to_double(const std::string& s) {
  char* end = nullptr;
  const double x = std::strtod(s.c_str(), &end);
  EXPECT_TRUE(end != s.c_str() && *end == '\0') << "not a number: '" << s << "'";
  return x;
}

// Rows of numbers, one vector per output line.
inline std::vector<std::vector<double>> numbers(const std::string& out) {
  std::vector<std::vector<double>> rows;
  for (const auto& line : split_lines(out)) {
    std::vector<double> row;
    for (const auto& t : tokens(line)) row.push_back(to_double(t));
    rows.push_back(row);
  }
  return rows;
}

// True when `tok` is exactly what printf("%.17g") makes of the number it denotes.
inline bool is_g17(const std::string& tok) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", std::strtod(tok.c_str(), nullptr));
  return tok == buf;
}

// Significant digits in a decimal token such as "-1.3688244538442431e-07".
inline int significant_digits(const std::string& tok) {
  std::string m = tok.substr(0, tok.find_first_of("eE"));
  m.erase(std::remove_if(m.begin(), m.end(), [](char c) { return !std::isdigit(static_cast<unsigned char>(c)); }),
          m.end());
  const auto first = m.find_first_not_of('0');
  return first == std::string::npos ? 0 : static_cast<int>(m.size() - first);
}

// Minimal reads of `cmod info` output (flat JSON object, nlohmann dump(2)).
inline bool json_has(const std::string& json, const std::string& key) {
  return json.find("\"" + key + "\":") != std::string::npos;
}
inline double json_number(const std::string& json, const std::string& key) {
  std::smatch m;
  const std::regex re("\"" + key + "\":\\s*(-?[0-9][0-9.eE+-]*)");
  if (!std::regex_search(json, m, re)) {
    ADD_FAILURE() << "no number for key " << key << " in\n" << json;
    return std::nan("");
  }
  return to_double(m[1].str());
}
inline std::string json_string(const std::string& json, const std::string& key) {
  std::smatch m;
  const std::regex re("\"" + key + "\":\\s*\"([^\"]*)\"");
  if (!std::regex_search(json, m, re)) {
    ADD_FAILURE() << "no string for key " << key << " in\n" << json;
    return {};
  }
  return m[1].str();
}

inline std::string fmt(double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

// Every file under `dir` (relative path -> contents).
inline std::map<std::string, std::string> snapshot(const fs::path& dir) {
  std::map<std::string, std::string> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) out[fs::relative(e.path(), dir).string()] = read_text(e.path());
  }
  return out;
}

// The same files with the same bytes in both snapshots.
inline void expect_same(const std::map<std::string, std::string>& a, const std::map<std::string, std::string>& b,
                        const std::string& what) {
  EXPECT_EQ(a.size(), b.size()) << what;
  for (const auto& [name, bytes] : a) {
    const auto it = b.find(name);
    if (it == b.end()) {
      ADD_FAILURE() << what << ": " << name << " missing";
    } else if (it->second != bytes) {
      ADD_FAILURE() << what << ": " << name << " differs";
    }
  }
}

struct Result {
  int status = -1;  // exit status; -1 if the process did not exit normally
  std::string out, err;
};

// Checks the one-line error contract: exit 2, empty stdout, stderr exactly one line beginning
// "mastsim: SOURCE:LINE: FIELD: " (or "mastsim: SOURCE: FIELD: " when line is 0).
inline void expect_input_error(const Result& r, const std::string& source, int line, const std::string& field,
                        bool stdout_empty = true) {
  EXPECT_EQ(r.status, 2) << r.err;
  if (stdout_empty) {
    EXPECT_EQ(r.out, "");
  }
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_TRUE(!r.err.empty() && r.err.back() == '\n') << r.err;
  std::string prefix = "mastsim: " + source;
  if (line > 0) prefix += ":" + std::to_string(line);
  prefix += ": " + field + ": ";
  EXPECT_EQ(r.err.rfind(prefix, 0), 0u) << "expected prefix: " << prefix << "\ngot: " << r.err;
  // (For line 0, a file-level error, the prefix has no ":N:" after the source.)
}

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "mastsim_cli_test_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    dir_ = root_ / "work";
    io_ = root_ / "io";
    fs::create_directories(dir_);
    fs::create_directories(io_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }

  // Runs `mastsim ARGS...` with `input` on stdin. Arguments are quoted for the shell.
  Result run(const std::vector<std::string>& args, const std::string& input = "") { return run_in({}, {}, args, input); }

  // The same in folder `cwd` (when given), with the environment's batch-system variables
  // (SLURM_ARRAY_TASK_*, JOB_COMPLETION_INDEX: the tests may themselves run in a Slurm job)
  // replaced by the assignments `env` ("NAME=value") when either is given.
  Result run_in(const fs::path& cwd, const std::vector<std::string>& env, const std::vector<std::string>& args,
                const std::string& input = "") {
    const std::string n = std::to_string(++runs_);
    const fs::path in = io_ / ("in" + n), out = io_ / ("out" + n), err = io_ / ("err" + n);
    write_text(in, input);
    std::string cmd;
    if (!cwd.empty() || !env.empty()) {
      if (!cwd.empty()) cmd += "cd " + sh_quote(cwd.string()) + " && ";
      cmd += "env";
      for (const char* v : {"SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_MIN", "SLURM_ARRAY_TASK_MAX", "SLURM_ARRAY_TASK_COUNT",
                            "SLURM_ARRAY_TASK_STEP", "JOB_COMPLETION_INDEX"})
        cmd += std::string(" -u ") + v;
      for (const auto& e : env) cmd += " " + sh_quote(e);
      cmd += " ";
    }
    cmd += sh_quote(MASTSIM_BINARY);
    for (const auto& a : args) cmd += " " + sh_quote(a);
    cmd += " <" + sh_quote(in.string()) + " >" + sh_quote(out.string()) + " 2>" + sh_quote(err.string());
    const int st = std::system(cmd.c_str());
    Result r;
    r.status = (st != -1 && WIFEXITED(st)) ? WEXITSTATUS(st) : -1;
    r.out = read_text(out);
    r.err = read_text(err);
    return r;
  }

  // Runs a command that must succeed, and returns its stdout.
  std::string ok(const std::vector<std::string>& args, const std::string& input = "") {
    const Result r = run(args, input);
    std::string cmd;
    for (const auto& a : args) cmd += " " + a;
    EXPECT_EQ(r.status, 0) << "mastsim" << cmd << "\n" << r.err;
    EXPECT_EQ(r.err, "") << "mastsim" << cmd;
    return r.out;
  }

  // Names of the entries in the work directory (to check that nothing was left behind).
  std::set<std::string> work_entries() const {
    std::set<std::string> out;
    for (const auto& e : fs::directory_iterator(dir_)) out.insert(e.path().filename().string());
    return out;
  }

  // Unprojects `px`, projects the points 20 m along the rays, and expects `px` back within `tol`.
  void round_trip(const std::string& model, const std::vector<std::array<double, 2>>& px, double tol);

  fs::path root_, dir_, io_;
  int runs_ = 0;
};

}  // namespace clitest
