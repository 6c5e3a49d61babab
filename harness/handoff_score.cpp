#include "harness/handoff_score.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>

#include <Eigen/Core>

#include "camera/camera_model.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/version.hpp"
#include "harness/plot.hpp"
#include "io/json.hpp"

namespace mastsim::harness {

// Named, not anonymous: the harness library is a unity build, and these helpers must not meet
// another file's helpers of the same name.
namespace handoff_score_detail {

namespace fs = std::filesystem;
using nlohmann::json;
using Vec2 = Eigen::Vector2d;

// ---------------------------------------------------------------------------------------------
// CSV: a header whose first columns are named (more may follow), rows of at least the named
// columns and at most the header's.

struct CsvRow {
  int line = 0;  // 1-based
  std::vector<std::string> fields;
};

struct Csv {
  std::string file;
  std::vector<std::string> header;
  std::vector<CsvRow> rows;

  [[noreturn]] void fail(int line, size_t column, const std::string& message) const {
    throw InputError(file, line, column < header.size() ? header[column] : "column " + std::to_string(column + 1), message);
  }
};

std::string trim(const std::string& s) {
  size_t a = 0, b = s.size();
  while (a < b && (s[a] == ' ' || s[a] == '\t' || s[a] == '\r')) ++a;
  while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t' || s[b - 1] == '\r')) --b;
  return s.substr(a, b - a);
}

std::vector<std::string> split_fields(const std::string& line) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    out.push_back(trim(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ",") + x;
  return s;
}

Csv read_csv(const fs::path& path, const std::vector<std::string>& named) {
  Csv c;
  c.file = path.string();
  std::string text = io::read_text_file(path, "file");
  if (text.rfind("\xEF\xBB\xBF", 0) == 0) text.erase(0, 3);  // a UTF-8 byte-order mark
  size_t pos = 0;
  int line = 0;
  bool have_header = false;
  while (pos < text.size()) {
    const size_t nl = text.find('\n', pos);
    const std::string raw = text.substr(pos, nl == std::string::npos ? std::string::npos : nl - pos);
    pos = nl == std::string::npos ? text.size() : nl + 1;
    ++line;
    if (!have_header) {
      c.header = split_fields(raw);
      if (c.header.size() < named.size() || !std::equal(named.begin(), named.end(), c.header.begin())) {
        throw InputError(c.file, line, "header", "expected '" + joined(named) + "' (more columns may follow), found '" + trim(raw) + "'");
      }
      have_header = true;
      continue;
    }
    if (trim(raw).empty()) continue;
    CsvRow r{line, split_fields(raw)};
    if (r.fields.size() < named.size() || r.fields.size() > c.header.size()) {
      throw InputError(c.file, line, "columns",
                       "expected " + std::to_string(named.size()) +
                           (c.header.size() > named.size() ? " to " + std::to_string(c.header.size()) : std::string()) +
                           " fields, found " + std::to_string(r.fields.size()));
    }
    c.rows.push_back(std::move(r));
  }
  if (!have_header) throw InputError(c.file, 1, "header", "file is empty; expected '" + joined(named) + "'");
  return c;
}

// A finite number; InputError naming the column otherwise.
double csv_number(const Csv& c, const CsvRow& r, size_t col) {
  const std::string& s = r.fields[col];
  if (s.empty()) c.fail(r.line, col, "missing (a number is required)");
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;
  double v = 0;
  const auto res = std::from_chars(b, e, v);
  if (res.ec != std::errc() || res.ptr != e || !std::isfinite(v)) c.fail(r.line, col, "'" + s + "' is not a finite number");
  return v;
}

std::optional<double> csv_optional_number(const Csv& c, const CsvRow& r, size_t col) {
  if (r.fields[col].empty()) return std::nullopt;
  return csv_number(c, r, col);
}

// u, v: both numbers, or (when allowed) both empty.
std::optional<Vec2> csv_uv(const Csv& c, const CsvRow& r, size_t col_u, bool required, const std::string& why) {
  const bool eu = r.fields[col_u].empty(), ev = r.fields[col_u + 1].empty();
  if (eu && ev) {
    if (required) c.fail(r.line, col_u, "missing (" + why + ")");
    return std::nullopt;
  }
  if (eu != ev) c.fail(r.line, eu ? col_u : col_u + 1, "missing (both " + c.header[col_u] + " and " + c.header[col_u + 1] + " or neither)");
  return Vec2(csv_number(c, r, col_u), csv_number(c, r, col_u + 1));
}

std::string csv_word(const Csv& c, const CsvRow& r, size_t col) {
  const std::string& s = r.fields[col];
  if (s.empty()) c.fail(r.line, col, "missing");
  for (const char ch : s)
    if (ch == ' ' || ch == '\t') c.fail(r.line, col, "'" + s + "' must be one word");
  return s;
}

// ---------------------------------------------------------------------------------------------
// The dataset and the predictions.

struct Target {
  std::string id, kind, item;
  size_t index = 0;  // row order of targets.csv
  int line = 0;
};

struct TruthRow {
  std::string target, camera;
  size_t target_index = 0;
  bool visible = false;
  std::optional<Vec2> uv;
  double range_m = 0, texture = 0, edge_px = 0, view_change_deg = 0;
};

struct Prediction {
  std::string status;
  std::optional<Vec2> uv;
  std::optional<double> time_us;
};

struct Method {
  std::string name;
  fs::path file;
  std::map<std::pair<std::string, std::string>, Prediction> rows;  // (target, camera)
};

struct Truth {
  std::vector<Target> targets;
  std::map<std::string, size_t> target_by_id;
  std::vector<TruthRow> rows;
  std::map<std::pair<std::string, std::string>, size_t> row_by_key;  // (target, camera) -> rows
  std::set<std::string> cameras;
  std::map<std::string, std::vector<size_t>> rows_of_camera;  // in targets.csv order
  // truth/person_clicks.csv, when the dataset has it: (target, camera) -> the person's click.
  bool has_person_clicks = false;
  std::map<std::pair<std::string, std::string>, Vec2> person_clicks;
};

bool camera_name_ok(const std::string& s) {
  if (s.empty()) return false;
  for (const char ch : s) {
    const bool ok = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '_' || ch == '-' || ch == '.';
    if (!ok) return false;
  }
  return s != "." && s != "..";
}

Truth read_dataset(const fs::path& dataset) {
  Truth t;
  const Csv tc = read_csv(dataset / "targets.csv", {"target", "kind", "left_u", "left_v", "right_u", "right_v"});
  for (const CsvRow& r : tc.rows) {
    Target g;
    g.id = csv_word(tc, r, 0);
    g.kind = csv_word(tc, r, 1);
    g.item = g.id.substr(0, g.id.find('/'));
    g.index = t.targets.size();
    g.line = r.line;
    csv_uv(tc, r, 2, true, "the target in the current left camera");
    csv_uv(tc, r, 4, false, "");
    if (!t.target_by_id.emplace(g.id, g.index).second) {
      tc.fail(r.line, 0, "duplicate target '" + g.id + "' (also on line " + std::to_string(t.targets[t.target_by_id[g.id]].line) + ")");
    }
    t.targets.push_back(g);
  }

  const Csv truth = read_csv(dataset / "truth" / "targets.csv", {"target", "camera", "u", "v", "x", "y", "z", "range_m", "texture",
                                                                 "edge_px", "view_change_deg", "visible"});
  std::map<std::pair<std::string, std::string>, int> line_of;
  for (const CsvRow& r : truth.rows) {
    TruthRow row;
    row.target = csv_word(truth, r, 0);
    const auto ti = t.target_by_id.find(row.target);
    if (ti == t.target_by_id.end()) truth.fail(r.line, 0, "unknown target '" + row.target + "' (not in " + tc.file + ")");
    row.target_index = ti->second;
    row.camera = csv_word(truth, r, 1);
    if (!camera_name_ok(row.camera)) truth.fail(r.line, 1, "'" + row.camera + "' is not a camera name (letters, digits, '_', '-', '.')");
    const std::string& vis = r.fields[11];
    if (vis != "1" && vis != "0") truth.fail(r.line, 11, "'" + vis + "' must be 1 or 0");
    row.visible = vis == "1";
    row.uv = csv_uv(truth, r, 2, row.visible, "the row is visible");
    for (size_t col = 4; col <= 6; ++col) csv_number(truth, r, col);
    auto non_negative = [&](size_t col, double hi) {
      const double x = csv_number(truth, r, col);
      if (x < 0 || x > hi) truth.fail(r.line, col, "'" + r.fields[col] + "' must be at least 0" + (std::isfinite(hi) ? " and at most 180" : ""));
      return x;
    };
    const double inf = std::numeric_limits<double>::infinity();
    row.range_m = non_negative(7, inf);
    row.texture = non_negative(8, inf);
    row.edge_px = non_negative(9, inf);
    row.view_change_deg = non_negative(10, 180);
    const auto key = std::make_pair(row.target, row.camera);
    if (const auto it = line_of.find(key); it != line_of.end()) {
      truth.fail(r.line, 1, "duplicate row for target '" + row.target + "' and camera '" + row.camera + "' (also on line " +
                                std::to_string(it->second) + ")");
    }
    line_of[key] = r.line;
    t.row_by_key[key] = t.rows.size();
    t.cameras.insert(row.camera);
    t.rows.push_back(row);
  }
  std::vector<bool> covered(t.targets.size(), false);
  for (const TruthRow& r : t.rows) covered[r.target_index] = true;
  for (const Target& g : t.targets)
    if (!covered[g.index]) throw InputError(tc.file, g.line, "target", "'" + g.id + "' has no row in " + truth.file);
  for (size_t i = 0; i < t.rows.size(); ++i) t.rows_of_camera[t.rows[i].camera].push_back(i);

  // The person's clicks in the next cameras (optional): the paper's reference.
  if (fs::exists(dataset / "truth" / "person_clicks.csv")) {
    t.has_person_clicks = true;
    const Csv pc = read_csv(dataset / "truth" / "person_clicks.csv", {"target", "camera", "u", "v"});
    std::map<std::pair<std::string, std::string>, int> click_line;
    for (const CsvRow& r : pc.rows) {
      const std::string target = csv_word(pc, r, 0), camera = csv_word(pc, r, 1);
      if (!t.target_by_id.count(target)) pc.fail(r.line, 0, "unknown target '" + target + "' (not in " + tc.file + ")");
      const auto key = std::make_pair(target, camera);
      if (!t.row_by_key.count(key)) pc.fail(r.line, 1, "no truth row for target '" + target + "' in camera '" + camera + "'");
      if (const auto it = click_line.find(key); it != click_line.end())
        pc.fail(r.line, 1, "duplicate click for target '" + target + "' in camera '" + camera + "' (also on line " +
                               std::to_string(it->second) + ")");
      click_line[key] = r.line;
      t.person_clicks[key] = *csv_uv(pc, r, 2, true, "a click is a pixel");
    }
  }
  for (auto& [cam, idx] : t.rows_of_camera) {
    std::stable_sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return t.rows[a].target_index < t.rows[b].target_index; });
  }
  return t;
}

Method read_method(const fs::path& file, const Truth& t) {
  Method m;
  m.name = file.stem().string();
  m.file = file;
  const Csv c = read_csv(file, {"target", "camera", "u", "v", "status", "score", "time_us"});
  if (m.name.empty()) throw InputError(c.file, 0, "method", "the file name has no stem to name the method");
  std::map<std::pair<std::string, std::string>, int> line_of;
  for (const CsvRow& r : c.rows) {
    const std::string target = csv_word(c, r, 0);
    if (!t.target_by_id.count(target)) c.fail(r.line, 0, "unknown target '" + target + "' (not in the truth)");
    const std::string camera = csv_word(c, r, 1);
    if (!t.cameras.count(camera)) c.fail(r.line, 1, "unknown camera '" + camera + "' (not in the truth)");
    const auto key = std::make_pair(target, camera);
    if (!t.row_by_key.count(key)) c.fail(r.line, 1, "no truth row for target '" + target + "' in camera '" + camera + "'");
    Prediction p;
    p.status = csv_word(c, r, 4);
    p.uv = csv_uv(c, r, 2, p.status == "ok", "status is ok");
    csv_optional_number(c, r, 5);
    p.time_us = csv_optional_number(c, r, 6);
    if (const auto it = line_of.find(key); it != line_of.end()) {
      c.fail(r.line, 1, "duplicate row for target '" + target + "' and camera '" + camera + "' (also on line " +
                            std::to_string(it->second) + ")");
    }
    line_of[key] = r.line;
    m.rows[key] = p;
  }
  return m;
}

// ---------------------------------------------------------------------------------------------
// Statistics.

// Linear interpolation between order statistics at p·(n−1) (numpy's default); `s` sorted.
double quantile_sorted(const std::vector<double>& s, double p) {
  const double pos = p * static_cast<double>(s.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  if (i + 1 >= s.size()) return s.back();
  return s[i] + (pos - static_cast<double>(i)) * (s[i + 1] - s[i]);
}

json num(double x) { return std::isfinite(x) ? json(x) : json(); }
json share(size_t part, size_t whole) { return whole > 0 ? json(static_cast<double>(part) / static_cast<double>(whole)) : json(); }

// The outcome of one visible truth row for one method.
struct Outcome {
  size_t row = 0;        // index into Truth::rows
  std::string status;    // "missing" when the method wrote no row
  bool ok = false;       // status ok
  bool missing = false;  // no row in the method's file
  bool failure = true;
  Vec2 e{0, 0};          // error (ok rows)
  double norm = 0;
  std::optional<Vec2> uv;
};

// A breakdown bin's figures, added to `j` (which names the bin).
json bin_figures(const std::vector<const Outcome*>& rows, json j) {
  std::vector<double> norms;
  size_t failures = 0;
  for (const Outcome* o : rows) {
    if (o->failure) {
      ++failures;
    } else {
      norms.push_back(o->norm);
    }
  }
  std::sort(norms.begin(), norms.end());
  j["n"] = rows.size();
  j["n_scored"] = norms.size();
  j["n_failures"] = failures;
  j["failure_rate"] = share(failures, rows.size());
  j["median_px"] = norms.empty() ? json() : num(quantile_sorted(norms, 0.5));
  j["p95_px"] = norms.empty() ? json() : num(quantile_sorted(norms, 0.95));
  return j;
}

// Quartile edges of values (linear interpolation), equal edges merged; [v, v] for one value.
std::vector<double> quantile_edges(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  std::vector<double> e;
  for (int k = 0; k <= kHandoffAttributeBins; ++k) {
    const double q = quantile_sorted(v, static_cast<double>(k) / kHandoffAttributeBins);
    if (e.empty() || q > e.back()) e.push_back(q);
  }
  if (e.size() == 1) e.push_back(e[0]);
  return e;
}

// The bin of x: the last i < edges.size() - 1 with edges[i] <= x (bins [lo, hi), the last closed).
size_t bin_of(const std::vector<double>& edges, double x) {
  size_t i = 0;
  while (i + 2 < edges.size() && edges[i + 1] <= x) ++i;
  return i;
}

struct Attribute {
  const char* name;
  double (*value)(const TruthRow&);
};
const Attribute kNumeric[] = {
    {"texture", [](const TruthRow& r) { return r.texture; }},
    {"edge_px", [](const TruthRow& r) { return r.edge_px; }},
    {"view_change_deg", [](const TruthRow& r) { return r.view_change_deg; }},
    {"range_m", [](const TruthRow& r) { return r.range_m; }},
};

std::vector<int> frac_hist(const std::vector<double>& xs) {
  std::vector<int> h(kHandoffFracBins, 0);
  for (const double x : xs) {
    const double f = x - std::floor(x);
    const int b = std::clamp(static_cast<int>(std::floor(f * kHandoffFracBins)), 0, kHandoffFracBins - 1);
    ++h[static_cast<size_t>(b)];
  }
  return h;
}

double precision_threshold(int k) { return static_cast<double>(k) / kHandoffPrecisionPerPx; }

struct CameraScore {
  json j;
  std::vector<Outcome> outcomes;  // visible rows, targets.csv order
};

// The error statistics of a set of errors (predicted minus reference), into j: median_px,
// p95_px, max_px and rms_px of their norms, bias_px and sigma_px (population, about the bias);
// nulls when there are none.
void put_error_statistics(const std::vector<Vec2>& e, json& j) {
  if (e.empty()) {
    for (const char* key : {"median_px", "p95_px", "max_px", "rms_px", "bias_px", "sigma_px"}) j[key] = nullptr;
    return;
  }
  std::vector<double> norms;
  Vec2 sum(0, 0);
  double sum2 = 0;
  for (const Vec2& d : e) {
    norms.push_back(std::sqrt(d.x() * d.x() + d.y() * d.y()));
    sum += d;
    sum2 += d.squaredNorm();
  }
  std::sort(norms.begin(), norms.end());
  const double k = static_cast<double>(e.size());
  const Vec2 bias = sum / k;
  Vec2 var(0, 0);
  for (const Vec2& d : e) var += (d - bias).cwiseProduct(d - bias);
  var /= k;
  j["median_px"] = num(quantile_sorted(norms, 0.5));
  j["p95_px"] = num(quantile_sorted(norms, 0.95));
  j["max_px"] = num(norms.back());
  j["rms_px"] = num(std::sqrt(sum2 / k));
  j["bias_px"] = {num(bias.x()), num(bias.y())};
  j["sigma_px"] = {num(std::sqrt(var.x())), num(std::sqrt(var.y()))};
}

CameraScore score_camera(const Truth& t, const Method& m, const std::string& camera,
                         const std::map<std::string, std::vector<double>>& edges, bool clean_only = false) {
  CameraScore cs;
  json& j = cs.j;
  size_t n_not_visible = 0, ok_on_not_visible = 0;
  std::vector<double> times;
  for (const size_t ri : t.rows_of_camera.at(camera)) {
    const TruthRow& tr = t.rows[ri];
    if (clean_only && !(tr.edge_px >= kHandoffCleanEdgePx && tr.texture >= kHandoffCleanTexture)) continue;
    const auto it = m.rows.find({tr.target, tr.camera});
    const Prediction* p = it == m.rows.end() ? nullptr : &it->second;
    if (p && p->time_us) times.push_back(*p->time_us);
    if (!tr.visible) {
      ++n_not_visible;
      if (p && p->status == "ok") ++ok_on_not_visible;
      continue;
    }
    Outcome o;
    o.row = ri;
    o.status = p ? p->status : "missing";
    o.missing = p == nullptr;
    o.ok = o.status == "ok";
    if (o.ok) {
      o.uv = p->uv;
      o.e = *p->uv - *tr.uv;
      o.norm = std::sqrt(o.e.x() * o.e.x() + o.e.y() * o.e.y());
      o.failure = !(o.norm <= kHandoffFailurePx);
    }
    cs.outcomes.push_back(o);
  }

  const size_t n = cs.outcomes.size();
  size_t n_ok = 0, n_missing = 0, unflagged = 0;
  std::map<std::string, int> by_status;
  std::vector<double> us, vs;
  std::vector<Vec2> scored;  // the errors of the rows that are not failures
  for (const Outcome& o : cs.outcomes) {
    if (o.ok) {
      ++n_ok;
      us.push_back(o.uv->x());
      vs.push_back(o.uv->y());
    }
    if (o.missing) ++n_missing;
    if (o.failure) {
      ++by_status[o.status];
      if (o.ok) ++unflagged;
      continue;
    }
    scored.push_back(o.e);
  }
  const size_t n_scored = scored.size(), n_failures = n - n_scored;
  j["n"] = n;
  j["n_ok"] = n_ok;
  j["n_scored"] = n_scored;
  j["n_failures"] = n_failures;
  j["n_missing"] = n_missing;
  j["unflagged_failures"] = unflagged;
  j["failures_by_status"] = by_status.empty() ? json::object() : json(by_status);
  j["failure_rate"] = share(n_failures, n);
  j["flagged_share"] = share(n_failures - unflagged, n_failures);
  j["n_not_visible"] = n_not_visible;
  j["ok_on_not_visible"] = ok_on_not_visible;
  put_error_statistics(scored, j);

  // Precision: ok rows within t, over all visible rows.
  auto within = [&](double thr) {
    size_t c = 0;
    for (const Outcome& o : cs.outcomes)
      if (o.ok && o.norm <= thr) ++c;
    return c;
  };
  json prec = json::array();
  for (int k = 0; k <= kHandoffPrecisionSteps; ++k) prec.push_back(share(within(precision_threshold(k)), n));
  j["precision"] = prec;
  j["precision_at"] = {{"1", share(within(1.0), n)}, {"2.5", share(within(2.5), n)}, {"4", share(within(4.0), n)}};
  j["frac_hist"] = {{"u", frac_hist(us)}, {"v", frac_hist(vs)}};

  if (times.empty()) {
    j["time_us"] = {{"n", 0}, {"median", nullptr}, {"p95", nullptr}};
  } else {
    std::sort(times.begin(), times.end());
    j["time_us"] = {{"n", times.size()}, {"median", num(quantile_sorted(times, 0.5))}, {"p95", num(quantile_sorted(times, 0.95))}};
  }

  // Breakdowns.
  json by = json::object();
  for (const char* cat : {"item", "kind"}) {
    std::map<std::string, std::vector<const Outcome*>> groups;
    for (const Outcome& o : cs.outcomes) {
      const Target& g = t.targets[t.rows[o.row].target_index];
      groups[std::string(cat) == "item" ? g.item : g.kind].push_back(&o);
    }
    json bins = json::array();
    for (const auto& [word, rows] : groups) {
      bins.push_back(bin_figures(rows, {{cat, word}}));
    }
    by[cat] = bins;
  }
  for (const Attribute& a : kNumeric) {
    const std::vector<double>& e = edges.at(a.name);
    json bins = json::array();
    if (!e.empty()) {
      std::vector<std::vector<const Outcome*>> groups(e.size() - 1);
      for (const Outcome& o : cs.outcomes) groups[bin_of(e, a.value(t.rows[o.row]))].push_back(&o);
      for (size_t i = 0; i < groups.size(); ++i) {
        bins.push_back(bin_figures(groups[i], {{"lo", e[i]}, {"hi", e[i + 1]}}));
      }
    }
    by[a.name] = bins;
  }
  j["by"] = by;
  return cs;
}

// ---------------------------------------------------------------------------------------------
// Markdown.

std::string fixed3(const json& x) {
  if (!x.is_number()) return "—";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.3f", x.get<double>());
  return buf;
}
std::string percent(const json& x) {
  if (!x.is_number()) return "—";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.1f %%", 100 * x.get<double>());
  return buf;
}
std::string pair3(const json& x) { return x.is_array() ? fixed3(x[0]) + ", " + fixed3(x[1]) : "—"; }
std::string g4(double x) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

std::string summary_md(const json& report, const std::vector<std::string>& order, const std::vector<std::string>& cameras) {
  std::string md = "# Camera handoff: " + report["dataset"].get<std::string>() + "\n\n";
  md += "Pixels: " + report["pixel_convention"].get<std::string>() + ". Error: predicted − true (dx, dy), its norm in px. ";
  md += "A failure: status not ok (a missing row is status missing), or an error above " + g4(kHandoffFailurePx) +
        " px; median, p95, max, bias and sigma are over the rows that are not failures, sigma about the bias. ";
  md += "Failure rate and precision (P@t: status ok and error ≤ t) are shares of the visible truth rows; flagged share: the "
        "failures whose status is not ok.\n";
  for (const std::string& cam : cameras) {
    const json& tc = report["truth"][cam];
    md += "\n## " + cam + "\n\n";
    md += std::to_string(tc["n_visible"].get<int>()) + " visible truth rows, " + std::to_string(tc["n_not_visible"].get<int>()) +
          " not visible.\n\n";
    md += "| method | n | median (px) | p95 (px) | max (px) | bias dx, dy (px) | sigma dx, dy (px) | failure rate | flagged share | "
          "P@1 px | P@2.5 px | P@4 px |\n";
    md += "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
    for (const std::string& m : order) {
      const json& s = report["methods"][m][cam];
      md += "| " + m + " | " + std::to_string(s["n"].get<int>()) + " | " + fixed3(s["median_px"]) + " | " + fixed3(s["p95_px"]) +
            " | " + fixed3(s["max_px"]) + " | " + pair3(s["bias_px"]) + " | " + pair3(s["sigma_px"]) + " | " +
            percent(s["failure_rate"]) + " | " + percent(s["flagged_share"]) + " | " + percent(s["precision_at"]["1"]) + " | " +
            percent(s["precision_at"]["2.5"]) + " | " + percent(s["precision_at"]["4"]) + " |\n";
    }
    std::string notes;
    for (const std::string& m : order) {
      const json& s = report["methods"][m][cam];
      if (s["ok_on_not_visible"].get<int>() > 0)
        notes += (notes.empty() ? "" : ", ") + m + " " + std::to_string(s["ok_on_not_visible"].get<int>());
    }
    if (!notes.empty()) md += "\nSaid ok on rows that are not visible: " + notes + ".\n";
    if (order.empty()) continue;
    // Per attribute: median (px) / failure rate per method.
    for (const char* attr : {"kind", "texture", "edge_px", "view_change_deg", "range_m", "item"}) {
      const json& first = report["methods"][order[0]][cam]["by"][attr];
      if (first.empty()) continue;
      md += "\n" + cam + " by " + attr + ": n, then median (px) / failure rate per method\n\n| " + attr + " | n |";
      for (const std::string& m : order) md += " " + m + " |";
      md += "\n| --- | --- |";
      for (size_t k = 0; k < order.size(); ++k) md += " --- |";
      md += "\n";
      for (size_t b = 0; b < first.size(); ++b) {
        const json& bin = first[b];
        const std::string label = bin.contains("lo") ? "[" + g4(bin["lo"].get<double>()) + ", " + g4(bin["hi"].get<double>()) +
                                                           (b + 1 == first.size() ? "]" : ")")
                                                     : bin[attr].get<std::string>();
        md += "| " + label + " | " + std::to_string(bin["n"].get<int>()) + " |";
        for (const std::string& m : order) {
          const json& mb = report["methods"][m][cam]["by"][attr][b];
          md += " " + fixed3(mb["median_px"]) + " / " + percent(mb["failure_rate"]) + " |";
        }
        md += "\n";
      }
    }
  }
  return md;
}

// ---------------------------------------------------------------------------------------------
// Plots.

// The camera's pair and side: "navcam_left" -> ("navcam", 0), "_right" -> 1; others their own.
std::pair<std::string, int> pair_of(const std::string& cam) {
  for (const auto& [suffix, side] : {std::pair<std::string, int>{"_left", 0}, {"_right", 1}}) {
    if (cam.size() > suffix.size() && cam.compare(cam.size() - suffix.size(), suffix.size(), suffix) == 0)
      return {cam.substr(0, cam.size() - suffix.size()), side};
  }
  return {cam, -1};
}

plot::Range span_of(double lo, double hi) {
  if (!(lo < hi)) return {lo - 0.5, hi + 0.5};
  const double pad = 0.08 * (hi - lo);
  return {lo - pad, hi + pad};
}

std::string g3(double x) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.3g", x);
  return buf;
}

plot::Image errors_panel(const Truth& t, const std::string& method, const std::string& cam, const CameraScore& cs) {
  plot::ScatterPlot p;
  p.width = 640;
  p.height = 320;
  p.equal_aspect = false;
  p.x_label = "target (0-based row of targets.csv)";
  p.y_label = "error [px]";
  plot::Line dx{"dx", {}, plot::line_style(0), plot::marker(0)}, dy{"dy", {}, plot::line_style(1), plot::marker(1)};
  dx.vertices->radius = 3;
  dy.vertices->radius = 3;
  std::vector<double> fail_x;
  double lo = 0, hi = 0, xlo = 0, xhi = 0;
  bool any = false;
  for (const Outcome& o : cs.outcomes) {
    const double x = static_cast<double>(t.rows[o.row].target_index);
    xlo = any ? std::min(xlo, x) : x;
    xhi = any ? std::max(xhi, x) : x;
    any = true;
    if (o.failure) {
      dx.points.emplace_back(NAN, NAN);
      dy.points.emplace_back(NAN, NAN);
      fail_x.push_back(x);
      continue;
    }
    dx.points.emplace_back(x, o.e.x());
    dy.points.emplace_back(x, o.e.y());
    lo = std::min({lo, o.e.x(), o.e.y()});
    hi = std::max({hi, o.e.x(), o.e.y()});
  }
  if (!(hi - lo > 1e-3)) {
    lo -= 0.5;
    hi += 0.5;
  }
  p.x_range = any ? span_of(xlo, xhi) : plot::Range{-0.5, 0.5};
  // Room above the data for the legend (three rows), and below it for the failure marks.
  p.y_range = plot::Range{lo - 0.14 * (hi - lo), hi + 0.4 * (hi - lo)};
  const int n_fail = static_cast<int>(fail_x.size());
  p.title = method + ": " + cam + " (" + std::to_string(cs.outcomes.size()) + " visible, " + std::to_string(n_fail) + " failures)";
  p.lines = {dx, dy};
  if (n_fail > 0) {
    plot::Marker m;
    m.shape = plot::Shape::cross;
    m.filled = true;
    m.radius = 4;
    plot::Series f{"failure", {}, m};
    const double y = p.y_range->lo + 0.05 * (p.y_range->hi - p.y_range->lo);
    for (const double x : fail_x) f.points.emplace_back(x, y);
    p.series.push_back(f);
  }
  return plot::render_scatter(p);
}

plot::Image errors_plot(const Truth& t, const std::string& method, const std::vector<std::string>& cameras,
                        const std::map<std::string, CameraScore>& scores) {
  // Rows: a pair's left and right side by side; other cameras alone.
  std::map<std::string, std::map<int, std::string>> pairs;
  std::vector<std::string> row_order;
  for (const std::string& cam : cameras) {
    const auto [pair_name, side] = pair_of(cam);
    const std::string key = side < 0 ? cam + "\x01" : pair_name;  // a lone camera never joins a pair
    if (!pairs.count(key)) row_order.push_back(key);
    pairs[key][side < 0 ? 0 : side] = cam;
  }
  std::vector<plot::Image> rows;
  for (const std::string& key : row_order) {
    std::vector<plot::Image> panels;
    for (const auto& [side, cam] : pairs[key]) panels.push_back(errors_panel(t, method, cam, scores.at(cam)));
    rows.push_back(plot::hconcat(panels));
  }
  return plot::vconcat(rows);
}

plot::Image precision_plot(const std::string& cam, const json& report, const std::vector<std::string>& order) {
  plot::ScatterPlot p;
  p.width = 640;
  p.height = 480;
  p.equal_aspect = false;
  p.x_range = plot::Range{0, kHandoffPrecisionSteps / kHandoffPrecisionPerPx};
  p.y_range = plot::Range{0, 1.02};
  p.title = "precision: " + cam + " (" + std::to_string(report["truth"][cam]["n_visible"].get<int>()) + " visible)";
  p.x_label = "error threshold [px]";
  p.y_label = "share ok and within the threshold";
  p.legend_corner = plot::Corner::bottom_right;
  for (const double x : {1.0, 2.5, 4.0}) p.ref_lines.push_back({plot::Axis::x, x, g3(x) + " px"});
  for (size_t i = 0; i < order.size(); ++i) {
    const json& prec = report["methods"][order[i]][cam]["precision"];
    plot::Line l{order[i], {}, plot::line_style(static_cast<int>(i)), std::nullopt};
    for (int k = 0; k <= kHandoffPrecisionSteps; ++k) {
      const json& v = prec[static_cast<size_t>(k)];
      l.points.emplace_back(precision_threshold(k), v.is_number() ? v.get<double>() : NAN);
    }
    p.lines.push_back(l);
  }
  return plot::render_scatter(p);
}

plot::Image scatter_plot(const std::string& method, const std::string& cam, const CameraScore& cs) {
  plot::ScatterPlot p;
  p.width = 520;
  p.height = 520;
  p.y_up = false;  // image rows: +dy is down
  p.x_label = "dx [px]";
  p.y_label = "dy [px]";
  plot::Marker m = plot::marker(0);
  m.filled = true;
  m.radius = 3;
  plot::Series s{"scored", {}, m};
  for (const Outcome& o : cs.outcomes)
    if (!o.failure) s.points.push_back(o.e);
  const json& j = cs.j;
  p.title = method + ": " + cam + " (" + std::to_string(s.points.size()) + " scored";
  if (j["rms_px"].is_number()) p.title += ", rms " + g3(j["rms_px"].get<double>()) + " px";
  p.title += ")";
  p.series.push_back(s);
  if (j["bias_px"].is_array()) {
    plot::Marker b;
    b.shape = plot::Shape::plus;
    b.filled = true;
    b.radius = 8;
    p.series.push_back({"bias", {Vec2(j["bias_px"][0].get<double>(), j["bias_px"][1].get<double>())}, b});
  }
  p.circles.push_back({{0, 0}, 1.0, ""});
  p.circles.push_back({{0, 0}, kHandoffFailurePx, ""});
  return plot::render_scatter(p);
}

// The paper's handoff error (its Figs. 6 and 8): the prediction minus the person's click in the
// next camera, over the targets with a click whose prediction is ok. No failure threshold: the
// paper's maximum is over every target (n_beyond_failure_px counts those beyond the threshold).
json score_against_person_clicks(const Truth& t, const Method& m, const std::string& camera) {
  std::vector<Vec2> e;
  size_t n = 0;
  for (const size_t ri : t.rows_of_camera.at(camera)) {
    const TruthRow& tr = t.rows[ri];
    const auto c = t.person_clicks.find({tr.target, tr.camera});
    if (c == t.person_clicks.end()) continue;
    ++n;
    const auto it = m.rows.find({tr.target, tr.camera});
    if (it == m.rows.end() || it->second.status != "ok") continue;
    e.push_back(*it->second.uv - c->second);
  }
  size_t beyond = 0;
  for (const Vec2& d : e) beyond += d.norm() > kHandoffFailurePx ? 1 : 0;
  json j = {{"n", n}, {"n_scored", e.size()}, {"n_beyond_failure_px", beyond}};
  put_error_statistics(e, j);
  return j;
}

// Everything score_handoff reads, read and checked before anything is written.
std::vector<Method> read_methods(const std::vector<fs::path>& predictions, const Truth& t) {
  std::vector<Method> methods;
  std::map<std::string, std::string> file_of;  // method -> file
  for (const auto& f : predictions) {
    const std::string stem = f.stem().string();
    if (const auto it = file_of.find(stem); it != file_of.end())
      throw InputError(f.string(), 0, "method", "'" + stem + "' is also the method name of " + it->second);
    methods.push_back(read_method(f, t));
    file_of[stem] = f.string();
  }
  const std::vector<std::string> cameras(t.cameras.begin(), t.cameras.end());
  // Output names must not clash (e.g. scatter_a_b_c.png from a_b + c and from a + b_c).
  {
    std::map<std::string, std::string> owner;
    auto claim = [&](const std::string& name, const Method* m) {
      const std::string who = m ? m->name : std::string("camera");
      const auto [it, fresh] = owner.emplace(name, who);
      if (!fresh && m) throw InputError(m->file.string(), 0, "method", "its output " + name + " clashes with " + it->second + "'s");
    };
    claim("report.json", nullptr);
    claim("summary.md", nullptr);
    for (const std::string& cam : cameras) claim("precision_" + cam + ".png", nullptr);
    for (const Method& m : methods) {
      claim("errors_" + m.name + ".png", &m);
      for (const std::string& cam : cameras) claim("scatter_" + m.name + "_" + cam + ".png", &m);
    }
  }
  return methods;
}

}  // namespace handoff_score_detail

nlohmann::json score_handoff(const std::filesystem::path& dataset, const std::vector<std::filesystem::path>& predictions,
                             const std::filesystem::path& out) {
  namespace d = handoff_score_detail;
  using d::json;

  // Read and check everything first.
  const d::Truth t = d::read_dataset(dataset);
  const std::vector<d::Method> methods = d::read_methods(predictions, t);
  const std::vector<std::string> cameras(t.cameras.begin(), t.cameras.end());

  // Attribute bins per camera, from the visible truth rows.
  std::map<std::string, std::map<std::string, std::vector<double>>> edges;
  json attribute_bins = json::object(), truth_j = json::object();
  for (const std::string& cam : cameras) {
    std::set<std::string> kinds, items;
    std::vector<double> us, vs;
    size_t n_visible = 0;
    for (const d::Attribute& a : d::kNumeric) {
      std::vector<double> v;
      for (const size_t ri : t.rows_of_camera.at(cam))
        if (t.rows[ri].visible) v.push_back(a.value(t.rows[ri]));
      edges[cam][a.name] = d::quantile_edges(v);
      attribute_bins[cam][a.name] = edges[cam][a.name];
    }
    for (const size_t ri : t.rows_of_camera.at(cam)) {
      const d::TruthRow& r = t.rows[ri];
      if (!r.visible) continue;
      ++n_visible;
      kinds.insert(t.targets[r.target_index].kind);
      items.insert(t.targets[r.target_index].item);
      us.push_back(r.uv->x());
      vs.push_back(r.uv->y());
    }
    attribute_bins[cam]["kind"] = kinds;
    attribute_bins[cam]["item"] = items;
    const size_t n_rows = t.rows_of_camera.at(cam).size();
    truth_j[cam] = {{"n_rows", n_rows},
                    {"n_visible", n_visible},
                    {"n_not_visible", n_rows - n_visible},
                    {"frac_hist", {{"u", d::frac_hist(us)}, {"v", d::frac_hist(vs)}}}};
  }

  json report;
  report["benchmark"] = "camera handoff";
  report["software"] = std::string("mastsim ") + kVersion;
  report["pixel_convention"] = camera::kPixelConvention;
  report["dataset"] = dataset.lexically_normal().string();
  report["n_targets"] = t.targets.size();
  report["cameras"] = cameras;
  report["failure_threshold_px"] = kHandoffFailurePx;
  report["clean_subset"] = {{"min_edge_px", kHandoffCleanEdgePx}, {"min_texture_dn", kHandoffCleanTexture},
                            {"meaning", "methods.<m>.<camera>.clean: the same figures over the visible truth rows at least "
                                        "min_edge_px from an occluding edge and with at least min_texture_dn of texture"}};
  report["precision_thresholds_px"] = {
      {"first", 0.0}, {"step", 1.0 / kHandoffPrecisionPerPx}, {"count", kHandoffPrecisionSteps + 1}};
  report["frac_hist_bins"] = kHandoffFracBins;
  report["attribute_bins"] = attribute_bins;
  report["attribute_binning"] =
      "item, kind: one bin per word; numeric attributes: the quartiles of the camera's visible truth rows (linear "
      "interpolation), equal edges merged; a bin is [lo, hi), the last [lo, hi]";
  report["statistics"] = {
      {"error", "predicted minus true (u, v), px; its norm sqrt(dx^2 + dy^2)"},
      {"failure", "status not ok (no row: status missing), or error norm above failure_threshold_px"},
      {"scored", "median, p95, max, rms, bias and sigma are over the rows that are not failures"},
      {"percentiles", "linear interpolation between order statistics at p*(n-1)"},
      {"sigma", "population standard deviation (divide by n_scored) about the bias"},
      {"shares", "failure_rate and precision over the visible truth rows; flagged_share over the failures"},
      {"not_visible", "truth rows with visible 0 are left out of every figure; counted in n_not_visible, ok_on_not_visible"},
      {"against_person_clicks",
       "methods.<m>.<camera>.against_person_clicks (datasets with truth/person_clicks.csv): the paper's handoff error, "
       "predicted minus a person's integer click on the target (the tapes) in the next camera; n: targets with a click, "
       "n_scored: of these, the ok predictions (no failure threshold: the paper's maximum is over every target), "
       "n_beyond_failure_px: of these, farther than failure_threshold_px from the click"}};
  report["truth"] = truth_j;
  json order = json::array(), files = json::object(), mj = json::object();
  std::map<std::string, std::map<std::string, d::CameraScore>> scores;
  for (const d::Method& m : methods) {
    order.push_back(m.name);
    files[m.name] = m.file.string();
    for (const std::string& cam : cameras) {
      d::CameraScore cs = d::score_camera(t, m, cam, edges[cam]);
      mj[m.name][cam] = cs.j;
      // The benchmark's clean subset: textured targets away from occluding edges.
      json clean = d::score_camera(t, m, cam, edges[cam], true).j;
      clean.erase("by");
      mj[m.name][cam]["clean"] = clean;
      if (t.has_person_clicks) mj[m.name][cam]["against_person_clicks"] = d::score_against_person_clicks(t, m, cam);
      scores[m.name][cam] = std::move(cs);
    }
    if (cameras.empty()) mj[m.name] = json::object();
  }
  report["methods_order"] = order;
  report["method_files"] = files;
  report["methods"] = mj;

  std::vector<std::string> names;
  for (const d::Method& m : methods) names.push_back(m.name);
  const std::string md = d::summary_md(report, names, cameras);
  std::vector<std::pair<std::string, plot::Image>> images;
  for (const std::string& cam : cameras) images.emplace_back("precision_" + cam + ".png", d::precision_plot(cam, report, names));
  for (const d::Method& m : methods) {
    if (!cameras.empty()) images.emplace_back("errors_" + m.name + ".png", d::errors_plot(t, m.name, cameras, scores[m.name]));
    for (const std::string& cam : cameras)
      images.emplace_back("scatter_" + m.name + "_" + cam + ".png", d::scatter_plot(m.name, cam, scores[m.name][cam]));
  }

  // Everything is computed: write.
  std::filesystem::create_directories(out);
  for (const auto& [name, img] : images) plot::write_png(out / name, img);
  write_file_atomic(out / "summary.md", md);
  write_file_atomic(out / "report.json", report.dump(1) + "\n");
  return report;
}

size_t check_handoff_inputs(const std::filesystem::path& dataset, const std::vector<std::filesystem::path>& predictions) {
  namespace d = handoff_score_detail;
  const d::Truth t = d::read_dataset(dataset);
  size_t rows = 0;
  for (const d::Method& m : d::read_methods(predictions, t)) rows += m.rows.size();
  return rows;
}

}  // namespace mastsim::harness
