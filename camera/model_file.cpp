#include "camera/model_file.hpp"

#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include "camera/internal.hpp"
#include "core/error.hpp"

namespace mastsim::camera {
namespace {

constexpr size_t kMaxLineLength = 4096;
constexpr size_t kMaxFileSize = 1 << 20;

std::string_view trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::vector<std::string_view> split_ws(std::string_view s) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    size_t j = i;
    while (j < s.size() && s[j] != ' ' && s[j] != '\t' && s[j] != '\r') ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

enum class NumberStatus { ok, not_a_number, out_of_range };

NumberStatus parse_number(std::string_view tok, double& out) {
  if (!tok.empty() && tok.front() == '+') tok.remove_prefix(1);
  const auto [ptr, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), out);
  if (ptr != tok.data() + tok.size() || tok.empty()) return NumberStatus::not_a_number;
  if (ec == std::errc::result_out_of_range) return NumberStatus::out_of_range;
  return ec == std::errc() ? NumberStatus::ok : NumberStatus::not_a_number;
}

bool parse_double(std::string_view tok, double& out) { return parse_number(tok, out) == NumberStatus::ok; }

// The message for a token that is not a usable number.
std::string bad_number(std::string_view tok) {
  double x;
  const NumberStatus st = parse_number(tok, x);
  if (st == NumberStatus::out_of_range) return "'" + std::string(tok) + "' is out of range for a double";
  if (st == NumberStatus::ok) return "value is not finite";
  return "'" + std::string(tok) + "' is not a number";
}

struct Field {
  std::string value;
  int line = 0;
};

class Parser {
 public:
  Parser(std::string_view text, std::string source) : text_(text), source_(std::move(source)) {}

  CameraModel run();

 private:
  [[noreturn]] void fail(int line, const std::string& field, const std::string& msg) const {
    throw InputError(source_, line, field, msg);
  }
  std::vector<double> numbers(const std::string& key, const Field& f, size_t count) const;
  Vec3d vec(const std::string& key) const;
  const Field* find(const std::string& key) const {
    const auto it = fields_.find(key);
    return it == fields_.end() ? nullptr : &it->second;
  }

  std::string_view text_;
  std::string source_;
  std::map<std::string, Field> fields_;
  // Numeric rows following "S =" and "S internal =".
  std::vector<double> s_values_, s_internal_values_;
  int s_line_ = 0, s_internal_line_ = 0;
  int last_line_ = 0;
};

std::vector<double> Parser::numbers(const std::string& key, const Field& f, size_t count) const {
  const auto toks = split_ws(f.value);
  if (toks.size() != count) {
    fail(f.line, key,
         "expected " + std::to_string(count) + (count == 1 ? " number" : " numbers") + ", found " +
             std::to_string(toks.size()));
  }
  std::vector<double> out(count);
  for (size_t i = 0; i < count; ++i) {
    if (!parse_double(toks[i], out[i]) || !std::isfinite(out[i])) fail(f.line, key, bad_number(toks[i]));
  }
  return out;
}

Vec3d Parser::vec(const std::string& key) const {
  const Field* f = find(key);
  const auto v = numbers(key, *f, 3);
  return {v[0], v[1], v[2]};
}

CameraModel Parser::run() {
  if (text_.size() > kMaxFileSize) fail(0, "file", "larger than 1 MiB: not a model file");
  if (text_.empty()) fail(0, "file", "empty file");
  std::vector<double>* matrix = nullptr;  // collecting rows of S or S internal
  int line_no = 0;
  size_t pos = 0;
  while (pos < text_.size()) {
    size_t end = text_.find('\n', pos);
    if (end == std::string_view::npos) end = text_.size();
    std::string_view line = text_.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (line.size() > kMaxLineLength) fail(line_no, "line", "longer than 4096 characters");
    for (const char ch : line) {
      const auto u = static_cast<unsigned char>(ch);
      if ((u < 0x20 && ch != '\t' && ch != '\r') || u == 0x7f) {
        fail(line_no, "line", "binary data (byte 0x" +
                                  std::string(1, "0123456789abcdef"[u >> 4]) +
                                  std::string(1, "0123456789abcdef"[u & 15]) + ")");
      }
    }
    const std::string_view t = trim(line);
    if (t.empty()) continue;
    if (t.front() == '#') {
      matrix = nullptr;
      continue;
    }
    for (size_t i = 0; i < t.size(); ++i) {
      if (static_cast<unsigned char>(t[i]) < 0x80) continue;
      // Name the field when the byte comes after a plain key, as in a Unicode minus sign.
      const auto eq_pos = t.find('=');
      std::string field = "line";
      if (eq_pos != std::string_view::npos && eq_pos < i) field = std::string(trim(t.substr(0, eq_pos)));
      fail(line_no, field, "non-ASCII byte at column " + std::to_string(line.find(t) + i + 1) +
                               " (numbers must use ASCII digits, '-' and '.')");
    }
    last_line_ = line_no;
    const auto eq = t.find('=');
    if (eq == std::string_view::npos) {
      if (!matrix) fail(line_no, "line", "expected 'key = value'");
      for (const auto tok : split_ws(t)) {
        double x;
        if (!parse_double(tok, x) || !std::isfinite(x)) {
          fail(line_no, matrix == &s_values_ ? "S" : "S internal", bad_number(tok));
        }
        matrix->push_back(x);
      }
      continue;
    }
    matrix = nullptr;
    // Keys are single words, except "S internal"; spacing before '=' varies between writers.
    std::string key;
    for (const auto tok : split_ws(t.substr(0, eq))) key += (key.empty() ? "" : " ") + std::string(tok);
    const std::string value(trim(t.substr(eq + 1)));
    static const char* const kKnown[] = {"Model", "Dimensions", "C",  "A",  "H",     "V",
                                         "O",     "R",          "E",  "T",  "P",     "S",
                                         "Hs",    "Hc",         "Vs", "Vc", "Theta", "S internal",
                                         "VALID_INTRINSICS_REGION"};
    bool known = false;
    for (const char* k : kKnown) known = known || key == k;
    if (!known) {
      if (key.rfind("LENSMODEL_", 0) == 0 || key.rfind("DISTORTION_", 0) == 0) {
        fail(line_no, key, "mrcal OpenCV lens models are not JPL models and are not supported");
      }
      fail(line_no, key.empty() ? std::string("line") : key, "unknown field");
    }
    if (const Field* prev = find(key)) {
      fail(line_no, key, "appears twice (first on line " + std::to_string(prev->line) + ")");
    }
    if (key == "S" || key == "S internal") {
      if (!value.empty()) fail(line_no, key, "expected the matrix rows on the following lines");
      matrix = key == "S" ? &s_values_ : &s_internal_values_;
      (key == "S" ? s_line_ : s_internal_line_) = line_no;
    } else if (value.empty()) {
      fail(line_no, key, "no value");
    }
    fields_[key] = Field{value, line_no};
  }

  for (const char* k : {"C", "A", "H", "V"}) {
    if (!find(k)) fail(0, k, "missing (the file is truncated or not a camera model)");
  }
  const bool has_o = find("O"), has_r = find("R"), has_e = find("E");
  if (has_o != has_r) fail(find(has_o ? "O" : "R")->line, has_o ? "R" : "O", "missing (O and R come together)");
  if (has_e && !has_o) fail(find("E")->line, "O", "missing (a CAHVORE model needs O and R)");
  const ModelKind kind = has_e ? ModelKind::cahvore : has_o ? ModelKind::cahvor : ModelKind::cahv;

  // Model line: names the class, and for CAHVORE the type and parameter.
  int type = 0;
  double parameter = 0;
  if (const Field* f = find("Model")) {
    const std::string& v = f->value;
    const size_t name_end = v.find_first_of(" \t=,");
    const std::string name = v.substr(0, name_end);
    ModelKind named;
    if (name == "CAHV") {
      named = ModelKind::cahv;
    } else if (name == "CAHVOR") {
      named = ModelKind::cahvor;
    } else if (name == "CAHVORE1" || name == "CAHVORE2" || name == "CAHVORE3") {
      named = ModelKind::cahvore;
      type = name.back() - '0';
      if (name_end != std::string::npos && v[name_end] == ',') {
        const size_t p_end = v.find_first_of(" \t=", name_end + 1);
        const std::string ptxt = v.substr(name_end + 1, p_end - name_end - 1);
        if (!parse_double(ptxt, parameter) || !std::isfinite(parameter)) {
          fail(f->line, "Model", "'" + ptxt + "' is not a CAHVORE parameter");
        }
      } else if (type == 3) {
        fail(f->line, "Model", "CAHVORE3 needs its parameter, as in 'CAHVORE3,0.25 = general'");
      }
    } else {
      fail(f->line, "Model", "'" + name + "' is not CAHV, CAHVOR or CAHVORE1/2/3");
    }
    if (named != kind) {
      fail(f->line, "Model",
           "says " + kind_name(named) + " but the vectors given make a " + kind_name(kind));
    }
  }
  if (const Field* f = find("T")) {
    if (kind != ModelKind::cahvore) fail(f->line, "T", "only CAHVORE models have a type");
    const auto t = numbers("T", *f, 1)[0];
    if (t != 1 && t != 2 && t != 3) fail(f->line, "T", "CAHVORE type must be 1, 2 or 3");
    if (type != 0 && type != static_cast<int>(t)) fail(f->line, "T", "disagrees with the Model line");
    type = static_cast<int>(t);
  }
  if (const Field* f = find("P")) {
    if (kind != ModelKind::cahvore) fail(f->line, "P", "only CAHVORE models have a parameter");
    const double p = numbers("P", *f, 1)[0];
    if (find("Model") && type == 3 && std::abs(p - parameter) > 1e-12 * std::max(1.0, std::abs(p))) {
      fail(f->line, "P", "disagrees with the Model line");
    }
    parameter = p;
  }
  if (kind == ModelKind::cahvore && type == 0) {
    fail(find("E")->line, "Model", "a CAHVORE model needs 'Model = CAHVORE<type>' or 'T ='");
  }

  CameraModel m;
  if (const Field* f = find("Dimensions")) {
    const auto d = numbers("Dimensions", *f, 2);
    for (const double x : d) {
      if (x != std::floor(x) || x < 1 || x > 1e6) {
        fail(f->line, "Dimensions", "width and height must be positive integers");
      }
    }
    m.width = static_cast<int>(d[0]);
    m.height = static_cast<int>(d[1]);
  }
  const Vec3d c = vec("C"), a = vec("A"), h = vec("H"), v = vec("V");
  auto check_unit = [&](const char* key, const Vec3d& x) {
    const double n = x.norm();
    if (!(n >= 0.9 && n <= 1.1)) {
      fail(find(key)->line, key, "|" + std::string(key) + "| = " + std::to_string(n) +
                                     " is not a unit vector (cmod accepts 0.9 to 1.1)");
    }
  };
  check_unit("A", a);
  if (!(a.cross(h).norm() > 1e-9 * h.norm()) || !(h.norm() > 0)) {
    fail(find("H")->line, "H", "parallel to A: not a camera model");
  }
  if (!(a.cross(v).norm() > 1e-9 * v.norm()) || !(v.norm() > 0)) {
    fail(find("V")->line, "V", "parallel to A: not a camera model");
  }
  if (!(std::abs(v.cross(h).dot(a)) > 1e-9 * h.norm() * v.norm())) {
    fail(find("V")->line, "V", "parallel to H: not a camera model");
  }
  switch (kind) {
    case ModelKind::cahv:
      m.params = Cahv<double>{c, a, h, v};
      break;
    case ModelKind::cahvor: {
      const Vec3d o = vec("O");
      check_unit("O", o);
      m.params = Cahvor<double>{c, a, h, v, o, vec("R")};
      break;
    }
    case ModelKind::cahvore: {
      const Vec3d o = vec("O");
      check_unit("O", o);
      m.params = Cahvore<double>{c, a, h, v, o, vec("R"), vec("E"), type, parameter};
      break;
    }
  }

  for (const char* k : {"Hs", "Hc", "Vs", "Vc"}) {
    if (const Field* f = find(k)) numbers(k, *f, 1);
  }
  if (const Field* f = find("Theta")) {
    // "Theta = -1.570796327 (-90.000000 deg)": the first number counts.
    Field first = *f;
    first.value = first.value.substr(0, first.value.find('('));
    numbers("Theta", first, 1);
  }

  const int n = m.num_params();
  if (s_line_ > 0) {
    if (s_values_.size() != static_cast<size_t>(n * n)) {
      fail(s_line_, "S",
           "expected " + std::to_string(n) + "x" + std::to_string(n) + " = " +
               std::to_string(n * n) + " numbers for a " + kind_name(kind) + " model, found " +
               std::to_string(s_values_.size()));
    }
    m.covariance = Eigen::Map<const Eigen::MatrixXd>(s_values_.data(), n, n).transpose();
  }
  if (s_internal_line_ > 0) {
    if (s_internal_values_.size() != 25) {
      fail(s_internal_line_, "S internal",
           "expected 5x5 = 25 numbers, found " + std::to_string(s_internal_values_.size()));
    }
    m.internal_covariance =
        Eigen::Map<const Eigen::Matrix<double, 5, 5, Eigen::RowMajor>>(s_internal_values_.data());
  }
  return m;
}

std::string num(double x) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, r.ptr);
}

std::string vec_line(const char* key, const Vec3d& x) {
  std::string out = std::string(key) + " =";
  for (int i = 0; i < 3; ++i) {
    const std::string s = num(x[i]);
    out += std::string(s.size() < 23 ? 24 - s.size() : 1, ' ') + s;
  }
  return out + "\n";
}

}  // namespace

CameraModel parse_model(std::string_view text, const std::string& source) {
  return Parser(text, source).run();
}

CameraModel read_model_file(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    throw InputError(path.string(), 0, "file", "is a directory, not a model file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), 0, "file", "cannot be opened");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_model(ss.str(), path.string());
}

std::string model_extension(const CameraModel& m) {
  switch (m.kind()) {
    case ModelKind::cahv:
      return ".cahv";
    case ModelKind::cahvor:
      return ".cahvor";
    case ModelKind::cahvore:
      return ".cahvore";
  }
  return ".cahvor";
}

std::string format_model(const CameraModel& m, const FormatOptions& options) {
  std::string out;
  if (!options.comment.empty()) {
    std::istringstream lines(options.comment);
    std::string l;
    while (std::getline(lines, l)) {
      // cmod scans for literal "X =" strings anywhere, comments included: keep them out.
      std::string safe;
      for (size_t i = 0; i < l.size(); ++i) safe += (l[i] == '=') ? ':' : l[i];
      out += "# " + safe + "\n";
    }
    out += "\n";
  }
  if (m.decentering.active()) {
    // The true lens's decentering cannot be written as a JPL parameter: said, not lost silently.
    out += "# the lens also has Brown-Conrady decentering, which this model does not represent: P1 " + num(m.decentering.p1) +
           ", P2 " + num(m.decentering.p2) + " in the CAHV part's normalised coordinates (docs/errors.md)\n\n";
  }
  switch (m.kind()) {
    case ModelKind::cahv:
      out += "Model = CAHV = perspective, linear\n";
      break;
    case ModelKind::cahvor:
      out += "Model = CAHVOR = perspective, distortion\n";
      break;
    case ModelKind::cahvore: {
      const auto& e = std::get<Cahvore<double>>(m.params);
      if (e.type == 3 || options.cahvore_as_general) {
        out += "Model = CAHVORE3," + num(e.linearity()) + " = general\n";
      } else if (e.type == 1) {
        out += "Model = CAHVORE1 = perspective, distortion, pupil\n";
      } else {
        out += "Model = CAHVORE2 = fish-eye\n";
      }
      break;
    }
  }
  out += "\n";
  if (m.has_size()) out += "Dimensions = " + std::to_string(m.width) + " " + std::to_string(m.height) + "\n\n";
  std::visit(
      [&](const auto& p) {
        out += vec_line("C", p.c);
        out += vec_line("A", p.a);
        out += vec_line("H", p.h);
        out += vec_line("V", p.v);
        if constexpr (requires { p.o; }) {
          out += vec_line("O", p.o);
          out += vec_line("R", p.r);
        }
        if constexpr (requires { p.e; }) out += vec_line("E", p.e);
      },
      m.params);
  auto write_matrix = [&](const Eigen::MatrixXd& s) {
    for (int i = 0; i < s.rows(); ++i) {
      for (int j = 0; j < s.cols(); ++j) out += (j ? " " : "") + num(s(i, j));
      out += "\n";
    }
  };
  if (m.covariance) {
    out += "\nS =\n";
    write_matrix(*m.covariance);
  }
  const InternalParams ip = internal_params(m.a(), m.h(), m.v());
  char buf[160];
  std::snprintf(buf, sizeof buf,
                "\nHs    = %s\nHc    = %s\nVs    = %s\nVc    = %s\nTheta = %s (%.6f deg)\n",
                num(ip.hs).c_str(), num(ip.hc).c_str(), num(ip.vs).c_str(), num(ip.vc).c_str(),
                num(ip.theta).c_str(), ip.theta * 180 / kPi);
  out += buf;
  if (m.internal_covariance) {
    out += "\nS internal =\n";
    write_matrix(*m.internal_covariance);
  }
  return out;
}

}  // namespace mastsim::camera
