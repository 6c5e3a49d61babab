#include "io/dataset_reader.hpp"
#include "io/csv.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <sstream>

#include "core/error.hpp"
#include "io/json.hpp"
#include "rover/error_profile.hpp"

namespace mastsim::io {
namespace fs = std::filesystem;

namespace {

// CSV with a fixed header; calls row(line_number, fields) for each data line.
BoardDrawing parse_board(const JsonNode& o) {
  o.require_object();
  BoardDrawing b;
  b.name = o.at("name").string();
  b.tag_id = o.at("tag_id").integer(0, 586);
  b.rows = o.at("rows").integer(2, 1000);
  b.cols = o.at("cols").integer(2, 1000);
  b.spacing = o.at("spacing_m").positive();
  b.dot_diameter = o.at("dot_diameter_m").positive();
  b.margin = o.at("margin_m").positive();
  b.tag_size = o.at("tag_size_m").positive();
  const JsonNode tapes = o.at("tapes_in_board_m");
  tapes.require_object();
  if (tapes.size() < 3) tapes.fail("must name at least three tapes");
  for (auto it = tapes.raw().begin(); it != tapes.raw().end(); ++it) b.tapes_in_board[it.key()] = tapes.at(it.key().c_str()).vec3();
  return b;
}

}  // namespace

bool DatasetItem::is_repointed(const std::string& camera) const {
  return std::find(repointed.begin(), repointed.end(), camera) != repointed.end();
}

const BoardDrawing& DatasetItem::board(const std::string& name) const {
  for (const auto& b : boards) {
    if (b.name == name) return b;
  }
  throw std::out_of_range("item '" + id + "' has no board '" + name + "'");
}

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
  const std::string ident_path = (dir / "dataset.json").string();
  const json ident = read_json_file(ident_path);
  const JsonNode id(ident, "", ident_path);
  id.require_object();
  if (id.at("mastsim_dataset").integer(0, 1000) != 1) id.at("mastsim_dataset").fail("unsupported dataset format version");
  ds.plan = id.at("plan").at("name").string();
  if (!id.has("seed")) id.at("seed").fail("missing");
  ds.seed = id.seed("seed", 0);
  const std::string noise = id.at("noise").string();
  if (!rover::is_error_profile(noise)) id.at("noise").fail("must be 'default', 'off', 'rocky8' or rocky8 with some of its sources");
  ds.noise = noise != "off";
  ds.profile = noise;

  // rig.json: cameras, prisms, instruments.
  const std::string rig_path = (dir / "rig.json").string();
  const json rig = read_json_file(rig_path);
  const JsonNode r(rig, "", rig_path);
  r.require_object();
  const JsonNode cams = r.at("cameras");
  cams.require_array();
  if (cams.size() == 0) cams.fail("must name at least one camera");
  std::set<std::string> names;
  for (size_t i = 0; i < cams.size(); ++i) {
    const JsonNode c = cams.at(i);
    c.require_object();
    DatasetCamera dc;
    dc.name = c.at("name").string();
    if (!plain_name(dc.name))
      c.at("name").fail("must be a name of letters, digits, '_' and '-'");
    if (!names.insert(dc.name).second) c.at("name").fail("duplicate camera '" + dc.name + "'");
    const std::string mount = c.at("mount").string();
    if (mount != "masthead" && mount != "body") c.at("mount").fail("must be 'masthead' or 'body'");
    dc.mount = mount == "masthead" ? rover::Mount::masthead : rover::Mount::body;
    const std::string kind = c.at("kind").string();
    if (kind == "CAHV") dc.kind = camera::ModelKind::cahv;
    else if (kind == "CAHVOR") dc.kind = camera::ModelKind::cahvor;
    else if (kind == "CAHVORE") dc.kind = camera::ModelKind::cahvore;
    else c.at("kind").fail("must be CAHV, CAHVOR or CAHVORE");
    dc.width = c.at("width").integer(16, 100000);
    dc.height = c.at("height").integer(16, 100000);
    if (dc.kind == camera::ModelKind::cahvore) {
      dc.cahvore_type = c.at("cahvore_type").integer(1, 3);
      dc.cahvore_parameter = c.at("cahvore_parameter").number();
    }
    ds.cameras.push_back(dc);
  }
  const JsonNode prisms = r.at("prisms_cad_m");
  prisms.require_array();
  if (prisms.size() < 3) prisms.fail("needs at least three prisms");
  for (size_t i = 0; i < prisms.size(); ++i) ds.prisms_cad.push_back(prisms.at(i).vec3());
  ds.station_noise_m = r.at("total_station").at("noise_m").number();
  if (ds.station_noise_m < 0) r.at("total_station").at("noise_m").fail("must be >= 0");
  const JsonNode enc = r.at("encoders");
  ds.pan_resolution = enc.at("pan_resolution_rad").number();
  ds.tilt_resolution = enc.at("tilt_resolution_rad").number();
  // The readings' noise before quantisation (datasets written before it was recorded: 0).
  ds.pan_noise = enc.number("pan_noise_rad", 0, 0);
  ds.tilt_noise = enc.number("tilt_noise_rad", 0, 0);
  for (const char* key : {"pan_limits_rad", "tilt_limits_rad"}) {
    const JsonNode l = enc.at(key);
    l.require_array();
    if (l.size() != 2 || !(l.at(size_t{0}).number() < l.at(size_t{1}).number())) l.fail("must be [min, max] with min < max");
    (key[0] == 'p' ? ds.pan_min : ds.tilt_min) = l.at(size_t{0}).number();
    (key[0] == 'p' ? ds.pan_max : ds.tilt_max) = l.at(size_t{1}).number();
  }

  // Items: cameras and boards from the records, in the dataset's order.
  const JsonNode items = id.at("items");
  items.require_array();
  if (items.size() == 0) items.fail("must name at least one item");
  std::map<std::string, size_t> index;
  for (size_t n = 0; n < items.size(); ++n) {
    DatasetItem it;
    it.id = items.at(n).string();
    // Item ids name files (items/<id>.json, images/<id>/): a plan's ids, nothing that leaves the folder.
    if (!plain_name(it.id))
      items.at(n).fail("must be a name of letters, digits, '_' and '-'");
    const std::string rec_path = (dir / "items" / (it.id + ".json")).string();
    const json rec = read_json_file(rec_path);
    const JsonNode o(rec, "", rec_path);
    o.require_object();
    const JsonNode rc = o.at("cameras");
    rc.require_array();
    if (rc.size() == 0) rc.fail("must name at least one camera");
    for (size_t k = 0; k < rc.size(); ++k) {
      const std::string cam = rc.at(k).string();
      if (!names.count(cam)) rc.at(k).fail("'" + cam + "' is not a camera of rig.json");
      it.cameras.push_back(cam);
      if (!fs::is_regular_file(ds.image_path(it, cam), ec)) {
        throw InputError(ds.image_path(it, cam).string(), 0, "image", "missing (item '" + it.id + "', camera '" + cam + "')");
      }
    }
    if (o.has("boards")) {
      const JsonNode b = o.at("boards");
      b.require_array();
      for (size_t k = 0; k < b.size(); ++k) {
        it.boards.push_back(parse_board(b.at(k)));
        for (size_t e = 0; e + 1 < it.boards.size(); ++e)
          if (it.boards[e].name == it.boards.back().name) b.at(k).at("name").fail("board '" + it.boards.back().name + "' appears twice");
      }
    }
    if (o.has("survey")) {
      it.survey = o.at("survey").string();
      if (!plain_name(it.survey)) o.at("survey").fail("must be a name of letters, digits, '_' and '-'");
    }
    if (o.has("repoint")) {
      const JsonNode rp = o.at("repoint").at("cameras");
      rp.require_array();
      for (size_t k = 0; k < rp.size(); ++k) {
        const std::string cam = rp.at(k).string();
        if (std::find(it.cameras.begin(), it.cameras.end(), cam) == it.cameras.end()) rp.at(k).fail("'" + cam + "' is not one of the item's cameras");
        it.repointed.push_back(cam);
      }
    }
    it.pan = it.tilt = it.repoint_pan = it.repoint_tilt = std::nan("");
    if (index.count(it.id)) items.at(n).fail("duplicate item '" + it.id + "'");
    index[it.id] = ds.items.size();
    ds.items.push_back(std::move(it));
  }

  // The joint log: one line per (item, camera), the encoder readings of the mast pose the camera
  // was exposed at. The cameras of one pose share their readings.
  const fs::path joints_path = dir / "joints.csv";
  std::set<std::pair<std::string, std::string>> seen;
  read_csv(joints_path, {"item", "camera", "pan_rad", "tilt_rad"}, [&](int line, const std::vector<std::string>& f) {
    const auto k = index.find(f[0]);
    if (k == index.end()) throw InputError(joints_path.string(), line, "item", "unknown item '" + f[0] + "'");
    DatasetItem& it = ds.items[k->second];
    if (std::find(it.cameras.begin(), it.cameras.end(), f[1]) == it.cameras.end())
      throw InputError(joints_path.string(), line, "camera", "'" + f[1] + "' is not a camera of item '" + it.id + "'");
    if (!seen.emplace(f[0], f[1]).second)
      throw InputError(joints_path.string(), line, "camera", "a second line for camera '" + f[1] + "' of item '" + it.id + "'");
    const double pan = csv_double(joints_path, line, "pan_rad", f[2]);
    const double tilt = csv_double(joints_path, line, "tilt_rad", f[3]);
    const bool second = it.is_repointed(f[1]);
    double& p = second ? it.repoint_pan : it.pan;
    double& t = second ? it.repoint_tilt : it.tilt;
    if (std::isfinite(p) && (pan != p || tilt != t)) {
      throw InputError(joints_path.string(), line, "pan_rad",
                       "item '" + it.id + "' has two different joint readings" + (second ? " at its repoint" : ""));
    }
    p = pan;
    t = tilt;
  });
  for (const auto& it : ds.items) {
      for (const std::string& cam : it.cameras)
      if (!seen.count({it.id, cam}))
        throw InputError(joints_path.string(), 0, "item", "no joint reading for camera '" + cam + "' of item '" + it.id + "'");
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
