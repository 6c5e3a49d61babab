#include "io/dataset_reader.hpp"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "core/error.hpp"

namespace mastsim::io {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string read_text(const fs::path& p, const std::string& field) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw InputError(p.string(), 0, field, "cannot be read (missing?)");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json read_json(const fs::path& p) {
  try {
    return json::parse(read_text(p, p.filename().string()));
  } catch (const json::exception& e) {
    throw InputError(p.string(), 0, "json", std::string("not valid JSON: ") + e.what());
  }
}

// Typed access to a JSON object's member, with errors naming file and JSON path.
class Obj {
 public:
  Obj(const json& j, std::string file, std::string path) : j_(j), file_(std::move(file)), path_(std::move(path)) {
    if (!j_.is_object()) fail("", "must be an object");
  }
  [[noreturn]] void fail(const std::string& key, const std::string& msg) const {
    throw InputError(file_, 0, key.empty() ? path_ : (path_.empty() ? key : path_ + "." + key), msg);
  }
  const json& at(const std::string& key) const {
    if (!j_.contains(key)) fail(key, "missing");
    return j_.at(key);
  }
  double number(const std::string& key) const {
    const json& v = at(key);
    if (!v.is_number() || !std::isfinite(v.get<double>())) fail(key, "must be a finite number");
    return v.get<double>();
  }
  double positive(const std::string& key) const {
    const double v = number(key);
    if (!(v > 0)) fail(key, "must be greater than 0");
    return v;
  }
  int integer(const std::string& key, int lo, int hi) const {
    const json& v = at(key);
    if (!v.is_number_integer() || v.get<long long>() < lo || v.get<long long>() > hi) {
      fail(key, "must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    }
    return v.get<int>();
  }
  std::string string(const std::string& key) const {
    const json& v = at(key);
    if (!v.is_string() || v.get<std::string>().empty()) fail(key, "must be a non-empty string");
    return v.get<std::string>();
  }
  Vec3d vec3(const json& v, const std::string& key) const {
    if (!v.is_array() || v.size() != 3) fail(key, "must be [x, y, z]");
    Vec3d out;
    for (int i = 0; i < 3; ++i) {
      if (!v[static_cast<size_t>(i)].is_number() || !std::isfinite(v[static_cast<size_t>(i)].get<double>())) {
        fail(key, "must hold three finite numbers");
      }
      out[i] = v[static_cast<size_t>(i)].get<double>();
    }
    return out;
  }
  const std::string& file() const { return file_; }
  const std::string& path() const { return path_; }

 private:
  const json& j_;
  std::string file_, path_;
};

// CSV with a fixed header; calls row(line_number, fields) for each data line.
template <class F>
void read_csv(const fs::path& p, const std::vector<std::string>& header, F row) {
  std::istringstream in(read_text(p, p.filename().string()));
  std::string line;
  int n = 0;
  auto split = [](const std::string& s) {
    std::vector<std::string> out;
    std::string cur;
    for (char c : s) {
      if (c == ',') {
        out.push_back(cur);
        cur.clear();
      } else if (c != '\r') {
        cur += c;
      }
    }
    out.push_back(cur);
    return out;
  };
  while (std::getline(in, line)) {
    ++n;
    const auto f = split(line);
    if (n == 1) {
      if (f != header) {
        std::string h;
        for (const auto& x : header) h += (h.empty() ? "" : ",") + x;
        throw InputError(p.string(), 1, "header", "expected '" + h + "'");
      }
      continue;
    }
    if (line.empty()) continue;
    if (f.size() != header.size()) {
      throw InputError(p.string(), n, "columns", "expected " + std::to_string(header.size()) + " fields, found " +
                                                     std::to_string(f.size()));
    }
    row(n, f);
  }
  if (n == 0) throw InputError(p.string(), 1, "header", "file is empty");
}

double csv_double(const fs::path& p, int line, const std::string& field, const std::string& s) {
  size_t used = 0;
  double v = 0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != s.size() || !std::isfinite(v)) throw InputError(p.string(), line, field, "'" + s + "' is not a finite number");
  return v;
}

BoardDrawing parse_board(const Obj& o) {
  BoardDrawing b;
  b.name = o.string("name");
  b.tag_id = o.integer("tag_id", 0, 586);
  b.rows = o.integer("rows", 2, 1000);
  b.cols = o.integer("cols", 2, 1000);
  b.spacing = o.positive("spacing_m");
  b.dot_diameter = o.positive("dot_diameter_m");
  b.margin = o.positive("margin_m");
  b.tag_size = o.positive("tag_size_m");
  const json& tapes = o.at("tapes_in_board_m");
  if (!tapes.is_object() || tapes.size() < 3) o.fail("tapes_in_board_m", "must name at least three tapes");
  for (auto it = tapes.begin(); it != tapes.end(); ++it) b.tapes_in_board[it.key()] = o.vec3(it.value(), "tapes_in_board_m." + it.key());
  return b;
}

}  // namespace

const DatasetCamera& Dataset::camera(const std::string& name) const {
  std::string known;
  for (const auto& c : cameras) {
    if (c.name == name) return c;
    known += (known.empty() ? "" : ", ") + c.name;
  }
  throw InputError((dir / "rig.json").string(), 0, "cameras", "no camera named '" + name + "' (known: " + known + ")");
}

bool Dataset::has_truth() const {
  std::error_code ec;
  return fs::is_regular_file(dir / "truth" / "rig.json", ec);
}

Dataset read_dataset(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(dir.string(), 0, "DATASET", "is not a folder");
  if (!fs::is_regular_file(dir / "dataset.json", ec)) throw InputError(dir.string(), 0, "dataset.json", "missing: not a mastsim dataset");
  if (!fs::is_regular_file(dir / "manifest.json", ec)) {
    throw InputError((dir / "manifest.json").string(), 0, "manifest.json",
                     "missing: the dataset is unfinished (run the missing shards, then `mastsim dataset merge`)");
  }
  Dataset ds;
  ds.dir = dir;
  const fs::path ident_path = dir / "dataset.json";
  const json ident = read_json(ident_path);
  const Obj id(ident, ident_path.string(), "");
  if (id.integer("mastsim_dataset", 0, 1000) != 1) id.fail("mastsim_dataset", "unsupported dataset format version");
  ds.plan = Obj(id.at("plan"), ident_path.string(), "plan").string("name");
  if (!id.at("seed").is_number_unsigned()) id.fail("seed", "must be a non-negative integer");
  ds.seed = id.at("seed").get<uint64_t>();
  const std::string noise = id.string("noise");
  if (noise != "default" && noise != "off") id.fail("noise", "must be 'default' or 'off'");
  ds.noise = noise == "default";

  // rig.json: cameras, prisms, instruments.
  const fs::path rig_path = dir / "rig.json";
  const json rig = read_json(rig_path);
  const Obj r(rig, rig_path.string(), "");
  const json& cams = r.at("cameras");
  if (!cams.is_array() || cams.empty()) r.fail("cameras", "must be a non-empty array");
  std::set<std::string> names;
  for (size_t i = 0; i < cams.size(); ++i) {
    const Obj c(cams[i], rig_path.string(), "cameras[" + std::to_string(i) + "]");
    DatasetCamera dc;
    dc.name = c.string("name");
    if (!names.insert(dc.name).second) c.fail("name", "duplicate camera '" + dc.name + "'");
    const std::string mount = c.string("mount");
    if (mount != "masthead" && mount != "body") c.fail("mount", "must be 'masthead' or 'body'");
    dc.mount = mount == "masthead" ? rover::Mount::masthead : rover::Mount::body;
    const std::string kind = c.string("kind");
    if (kind == "CAHV") dc.kind = camera::ModelKind::cahv;
    else if (kind == "CAHVOR") dc.kind = camera::ModelKind::cahvor;
    else if (kind == "CAHVORE") dc.kind = camera::ModelKind::cahvore;
    else c.fail("kind", "must be CAHV, CAHVOR or CAHVORE");
    dc.width = c.integer("width", 16, 100000);
    dc.height = c.integer("height", 16, 100000);
    if (dc.kind == camera::ModelKind::cahvore) {
      dc.cahvore_type = c.integer("cahvore_type", 1, 3);
      dc.cahvore_parameter = c.number("cahvore_parameter");
    }
    ds.cameras.push_back(dc);
  }
  const json& prisms = r.at("prisms_cad_m");
  if (!prisms.is_array() || prisms.size() < 3) r.fail("prisms_cad_m", "needs at least three prisms");
  for (size_t i = 0; i < prisms.size(); ++i) ds.prisms_cad.push_back(r.vec3(prisms[i], "prisms_cad_m[" + std::to_string(i) + "]"));
  const Obj station(r.at("total_station"), rig_path.string(), "total_station");
  ds.station_noise_m = station.number("noise_m");
  if (ds.station_noise_m < 0) station.fail("noise_m", "must be >= 0");
  const Obj enc(r.at("encoders"), rig_path.string(), "encoders");
  ds.pan_resolution = enc.number("pan_resolution_rad");
  ds.tilt_resolution = enc.number("tilt_resolution_rad");
  for (const char* key : {"pan_limits_rad", "tilt_limits_rad"}) {
    const json& l = enc.at(key);
    if (!l.is_array() || l.size() != 2 || !l[0].is_number() || !l[1].is_number() || !(l[0].get<double>() < l[1].get<double>())) {
      enc.fail(key, "must be [min, max] with min < max");
    }
    (key[0] == 'p' ? ds.pan_min : ds.tilt_min) = l[0].get<double>();
    (key[0] == 'p' ? ds.pan_max : ds.tilt_max) = l[1].get<double>();
  }

  // Items: cameras and boards from the records, in the dataset's order.
  if (!ident.at("items").is_array() || ident.at("items").empty()) id.fail("items", "must be a non-empty array");
  std::map<std::string, size_t> index;
  for (const auto& item_id : ident.at("items")) {
    if (!item_id.is_string()) id.fail("items", "must hold item ids");
    DatasetItem it;
    it.id = item_id.get<std::string>();
    const fs::path rec_path = dir / "items" / (it.id + ".json");
    const json rec = read_json(rec_path);
    const Obj o(rec, rec_path.string(), "");
    const json& rc = o.at("cameras");
    if (!rc.is_array() || rc.empty()) o.fail("cameras", "must be a non-empty array");
    for (size_t k = 0; k < rc.size(); ++k) {
      if (!rc[k].is_string()) o.fail("cameras[" + std::to_string(k) + "]", "must be a camera name");
      const std::string cam = rc[k].get<std::string>();
      if (!names.count(cam)) o.fail("cameras[" + std::to_string(k) + "]", "'" + cam + "' is not a camera of rig.json");
      it.cameras.push_back(cam);
      if (!fs::is_regular_file(ds.image_path(it, cam), ec)) {
        throw InputError(ds.image_path(it, cam).string(), 0, "image", "missing (item '" + it.id + "', camera '" + cam + "')");
      }
    }
    if (rec.contains("boards")) {
      const json& b = o.at("boards");
      if (!b.is_array()) o.fail("boards", "must be an array");
      for (size_t k = 0; k < b.size(); ++k) it.boards.push_back(parse_board(Obj(b[k], rec_path.string(), "boards[" + std::to_string(k) + "]")));
    }
    it.pan = it.tilt = std::nan("");
    if (index.count(it.id)) id.fail("items", "duplicate item '" + it.id + "'");
    index[it.id] = ds.items.size();
    ds.items.push_back(std::move(it));
  }

  // The joint log: one line per (item, camera), the item's encoder readings.
  const fs::path joints_path = dir / "joints.csv";
  read_csv(joints_path, {"item", "camera", "pan_rad", "tilt_rad"}, [&](int line, const std::vector<std::string>& f) {
    const auto k = index.find(f[0]);
    if (k == index.end()) throw InputError(joints_path.string(), line, "item", "unknown item '" + f[0] + "'");
    DatasetItem& it = ds.items[k->second];
    const double pan = csv_double(joints_path, line, "pan_rad", f[2]);
    const double tilt = csv_double(joints_path, line, "tilt_rad", f[3]);
    if (std::isfinite(it.pan) && (pan != it.pan || tilt != it.tilt)) {
      throw InputError(joints_path.string(), line, "pan_rad", "item '" + it.id + "' has two different joint readings");
    }
    it.pan = pan;
    it.tilt = tilt;
  });
  for (const auto& it : ds.items) {
    if (!std::isfinite(it.pan)) throw InputError(joints_path.string(), 0, "item", "no joint reading for item '" + it.id + "'");
  }

  // Total-station shots.
  const fs::path ts_path = dir / "total_station.csv";
  read_csv(ts_path, {"item", "target", "kind", "x_m", "y_m", "z_m"}, [&](int line, const std::vector<std::string>& f) {
    const auto k = index.find(f[0]);
    if (k == index.end()) throw InputError(ts_path.string(), line, "item", "unknown item '" + f[0] + "'");
    if (f[1].empty()) throw InputError(ts_path.string(), line, "target", "empty");
    if (f[2] != "tape" && f[2] != "prism") throw InputError(ts_path.string(), line, "kind", "must be 'tape' or 'prism'");
    StationShot s{f[1], f[2], Vec3d(csv_double(ts_path, line, "x_m", f[3]), csv_double(ts_path, line, "y_m", f[4]),
                                    csv_double(ts_path, line, "z_m", f[5]))};
    ds.items[k->second].shots.push_back(std::move(s));
  });
  return ds;
}

}  // namespace mastsim::io
