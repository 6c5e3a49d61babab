#include "harness/dataset.hpp"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <map>
#include <set>
#include <nlohmann/json.hpp>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/hash.hpp"
#include "core/version.hpp"
#include "harness/handoff_dataset.hpp"
#include "harness/render_job.hpp"
#include "harness/rig_tools.hpp"
#include "io/image_io.hpp"
#include "io/json.hpp"
#include "rover/error_profile.hpp"
#include "scenes/plan.hpp"

namespace mastsim::harness {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr int kDatasetVersion = 1;
using camera::kPixelConvention;

using io::rigid_json;
using io::vec_json;

std::string read_file(const fs::path& p) { return io::read_text_file(p, p.filename().string()); }

std::string dump(const json& j) { return j.dump(1) + "\n"; }

// Writes `text` to dir/rel and records its hash.
void put(const fs::path& dir, const std::string& rel, const std::string& text, json& files) {
  fs::create_directories((dir / rel).parent_path());
  write_file_atomic(dir / rel, text);
  files[rel] = hash_hex(hash_bytes(text));
}

// The folder's identity: what makes two runs the same dataset.
json identity(const scenes::Scene& scene, const scenes::Plan& plan, uint64_t seed, const rover::ErrorProfile& profile, Clicks clicks) {
  json items = json::array();
  for (const auto& it : plan.items) items.push_back(it.id);
  json ident = {{"mastsim_dataset", kDatasetVersion},
          {"software", std::string("mastsim ") + kVersion},
          {"scene", {{"name", scene.name}, {"hash", hash_hex(hash_bytes(scene.text))}}},
          {"plan", {{"name", plan.name}, {"hash", hash_hex(hash_bytes(plan.text))}}},
          {"seed", seed},
          {"noise", profile.name},
          {"spp", plan.spp},
          {"pixel_convention", kPixelConvention},
          {"items", items}};
  if (plan.handoff) ident["handoff"] = {{"from", plan.handoff->from}, {"to", plan.handoff->to}, {"clicks", clicks_name(clicks)}};
  return ident;
}

// Why item `id` is not complete, "" when it is: its record (written last) missing, damaged or
// written for another dataset (its dataset_hash is not the hash of this folder's dataset.json), or
// a file it lists missing or not matching its recorded hash. `file` is the file at fault.
std::string item_problem(const fs::path& dir, const std::string& id, const std::string& dataset_hash, json* record = nullptr,
                         std::string* file = nullptr) {
  const std::string rel = "items/" + id + ".json";
  if (file) *file = rel;
  std::error_code ec;
  if (!fs::is_regular_file(dir / rel, ec)) return "missing";
  json j;
  try {
    j = json::parse(read_file(dir / rel));
  } catch (const json::exception&) {
    return "damaged (not JSON)";
  }
  if (!j.is_object() || !j.contains("files") || !j["files"].is_object()) return "damaged (no files)";
  if (j.value("dataset_hash", "") != dataset_hash) return "written for another dataset (its dataset_hash is not this dataset.json's)";
  for (auto it = j["files"].begin(); it != j["files"].end(); ++it) {
    if (file) *file = it.key();
    if (!fs::is_regular_file(dir / it.key(), ec)) return "missing (item '" + id + "')";
    if (!it.value().is_string() || hash_hex(hash_bytes(read_file(dir / it.key()))) != it.value().get<std::string>())
      return "damaged: does not match its hash in " + rel;
  }
  if (record) *record = std::move(j);
  return "";
}

// The seed of a dataset's measurement streams: the campaign seed and the plan's name.
uint64_t measurement_seed(uint64_t seed, const std::string& plan_name) {
  return stream_key(seed, 0, "measurements/" + plan_name);
}

// Prism `pi`'s centring offset (site frame) in a prism survey: the plan's one survey, or an
// item's own. The same in every item of the survey; truth/errors.json records it.
geometry::Vec3d prism_centring(uint64_t seed, const std::string& plan_name, const std::string& survey, uint64_t pi,
                               double sigma_m) {
  const CounterRng c(stream_key(seed, 0, "rocky8/prism-centring/" + plan_name + (survey.empty() ? "" : "/" + survey)));
  return sigma_m * geometry::Vec3d(c.normal(pi, 0), c.normal(pi, 1), c.normal(pi, 2));
}

// Files that do not depend on the items (every shard writes the same bytes).
void write_static_files(const fs::path& dir, const scenes::Scene& scene, const json& ident, const rover::ErrorProfile& profile,
                        const scenes::Plan& plan, json& files) {
  const std::string& session = plan.session;
  const bool noise = profile.noise;
  put(dir, "dataset.json", dump(ident), files);
  // What a calibration is given: the cameras, the prisms' CAD positions, the instruments.
  const rover::Rig& rig = scene.rover.rig;
  const CounterRng cad_rng(stream_key(scene.seed, 0, "prism-cad"));
  json cams = json::array();
  for (const auto& c : rig.cameras) {
    json cj = {{"name", c.name}, {"mount", c.mount == rover::Mount::masthead ? "masthead" : "body"},
               {"kind", camera::kind_name(c.model.kind())}, {"width", c.model.width}, {"height", c.model.height}};
    // The lens design a calibration assumes: CAHVORE's type (and linearity for the general type).
    if (const auto* e = std::get_if<camera::Cahvore<double>>(&c.model.params)) {
      cj["cahvore_type"] = e->type;
      cj["cahvore_parameter"] = e->parameter;
    }
    cams.push_back(std::move(cj));
  }
  json prisms = json::array();
  for (const auto& p : rover::cad_prisms(rig.prisms_in_rover, scene.rover.prism_cad_error_m, cad_rng)) prisms.push_back(vec_json(p));
  const auto& j = scene.rover.joints;
  put(dir, "rig.json",
      dump({{"frame_conventions", "rover: x forward, y right, z down; total station frame: its own, z down"},
            {"pixel_convention", kPixelConvention},
            {"cameras", cams},
            {"prisms_cad_m", prisms},
            // The encoders' specification: steps, the reading's noise (before quantisation), limits.
            {"encoders", {{"pan_resolution_rad", j.pan.resolution_rad}, {"tilt_resolution_rad", j.tilt.resolution_rad},
                          {"pan_noise_rad", noise ? j.pan.noise_rad : 0.0}, {"tilt_noise_rad", noise ? j.tilt.noise_rad : 0.0},
                          {"pan_limits_rad", {j.pan.min_rad, j.pan.max_rad}}, {"tilt_limits_rad", {j.tilt.min_rad, j.tilt.max_rad}}}},
            {"total_station", {{"noise_m", noise ? scene.station.noise_m : 0.0}}}}),
      files);
  // Truth, kept apart: the mast, the prisms, the station and each camera in its mount frame.
  json truth_prisms = json::array();
  for (const auto& p : rig.prisms_in_rover) truth_prisms.push_back(vec_json(p));
  json models = json::object();
  for (const auto& c : rig.cameras) {
    const std::string rel = "truth/models/" + c.name + camera::model_extension(c.model);
    put(dir, rel,
        camera::format_model(c.model, {"mastsim true model of " + c.name + " in the " +
                                           (c.mount == rover::Mount::masthead ? "masthead" : "rover") + " frame"}),
        files);
    models[c.name] = rel.substr(6);
  }
  put(dir, "truth/rig.json",
      dump({{"mast", {{"translation_m", vec_json(rig.mast.translation)}, {"rotation_rad", vec_json(rig.mast.rotation)},
                      {"pan_offset_rad", rig.mast.pan_offset}, {"tilt_offset_rad", rig.mast.tilt_offset}}},
            {"prisms_in_rover_m", truth_prisms},
            {"site_from_station", rigid_json(scene.station.site_from_station)},
            {"station_noise_m", noise ? scene.station.noise_m : 0.0},
            {"encoder_noise_rad", noise ? j.pan.noise_rad : 0.0},
            {"models", models}}),
      files);
  // The error profile's sources beyond the default noise, as drawn for this seed (docs/errors.md).
  if (profile.mechanics.active() || profile.prism_centring_m > 0 || profile.tape_aim_m > 0 || profile.mount_shift_mast_rad > 0 ||
      profile.mount_shift_body_rad > 0 || profile.click_aim_px > 0 || profile.settle_tilt_rad > 0 || profile.settle_yaw_rad > 0 ||
      profile.lens_decentering > 0) {
    const rover::MastMechanics& m = profile.mechanics;
    // The prisms' centring offsets of a survey (site frame), in the prisms' order.
    const auto centring_offsets = [&](const std::string& survey) {
      json offsets = json::array();
      for (uint64_t pi = 0; pi < rig.prisms_in_rover.size(); ++pi)
        offsets.push_back(vec_json(prism_centring(ident["seed"].get<uint64_t>(), plan.name, survey, pi, profile.prism_centring_m)));
      return offsets;
    };
    json survey = {{"prism_centring_sigma_m", profile.prism_centring_m}, {"prism_centring_offsets_site_m", centring_offsets("")},
                   {"tape_aim_sigma_m", profile.tape_aim_m}};
    // Items with their own prism survey (the plan's "survey" fields): each survey's offsets.
    for (const scenes::PlanItem& it : plan.items)
      if (!it.survey.empty() && !survey["prism_centring_offsets_by_survey_site_m"].contains(it.survey))
        survey["prism_centring_offsets_by_survey_site_m"][it.survey] = centring_offsets(it.survey);
    auto te = [](const rover::Transmission& t) {
      return json{{"once_per_rev_rad", t.once_amp}, {"once_phase_rad", t.once_phase}, {"mesh_rad", t.mesh_amp},
                  {"mesh_phase_rad", t.mesh_phase}, {"mesh_per_rev", t.mesh_per_rev}};
    };
    const Eigen::AngleAxisd settle(session_settling(profile, ident["seed"].get<uint64_t>(), session));
    json lens = {{"sigma", profile.lens_decentering}, {"convention", "Brown-Conrady decentering P1, P2 (OpenCV's), in the CAHV part's normalised coordinates"},
                 {"cameras", json::object()}};
    for (const auto& c : rig.cameras)
      lens["cameras"][c.name] = {{"p1", c.model.decentering.p1}, {"p2", c.model.decentering.p2}};
    put(dir, "truth/errors.json",
        dump({{"profile", profile.name},
              {"mechanics",
               {{"pan_transmission", te(m.pan_te)}, {"tilt_transmission", te(m.tilt_te)},
                {"pan_backlash_rad", m.pan_backlash}, {"tilt_preload_rad", m.tilt_preload}, {"sag_rad", m.sag},
                {"pan_wobble_rad", m.pan_wobble}, {"pan_wobble_phase_rad", m.pan_wobble_phase},
                {"tilt_wobble_rad", m.tilt_wobble}, {"tilt_wobble_phase_rad", m.tilt_wobble_phase}}},
              {"survey", survey},
              {"click_aim_sigma_px", profile.click_aim_px},
              // The cameras' true mount-frame models (truth/models/) carry the shift in sessions
              // after the camera calibration's.
              {"session", session},
              {"mount_shift",
               {{"sigma_masthead_rad", profile.mount_shift_mast_rad}, {"sigma_body_rad", profile.mount_shift_body_rad},
                {"applied", session != "camera-cal"}}},
              // The items' true poses (truth/<item>/item.json) carry it.
              {"settling",
               {{"sigma_roll_pitch_rad", profile.settle_tilt_rad}, {"sigma_yaw_rad", profile.settle_yaw_rad},
                {"rotation_vector_rad", vec_json(geometry::Vec3d(settle.angle() * settle.axis()))},
                {"applied", settle.angle() != 0}}},
              // The true lenses beyond their JPL models (truth/models/ say so in a comment).
              {"lens", lens}}),
        files);
  }
}

}  // namespace

geometry::Mat3d session_settling(const rover::ErrorProfile& profile, uint64_t seed, const std::string& session) {
  if (session == "camera-cal" || session == "approach") return geometry::Mat3d::Identity();
  return rover::settling(profile, seed);
}

namespace {

// The scene's rover pose settled as the session has it (untouched where there is no settling,
// so that the default profile's bytes stay).
void settle_rover(scenes::Scene& s, const rover::ErrorProfile& profile, uint64_t seed, const std::string& session) {
  const geometry::Mat3d settle = session_settling(profile, seed, session);
  if (settle != geometry::Mat3d::Identity()) s.rover.site_from_rover = s.rover.site_from_rover * geometry::Rigid3::from_rotation(settle);
}

}  // namespace

scenes::Scene session_scene(const scenes::Scene& scene, const std::string& session, const rover::ErrorProfile& profile,
                            uint64_t seed) {
  scenes::Scene s = scene;
  s.rover.rig.mechanics = profile.mechanics;
  settle_rover(s, profile, seed, session);
  // Each lens's decentering, in every session: the glass does not change.
  for (rover::RigCamera& c : s.rover.rig.cameras) c.model.decentering = rover::lens_decentering(profile, seed, c.name);
  if (session != "camera-cal")
    for (rover::RigCamera& c : s.rover.rig.cameras) {
      const geometry::Mat3d r = rover::mount_shift(profile, seed, c.name, c.mount == rover::Mount::body);
      if (r == geometry::Mat3d::Identity()) continue;
      // A turn about the camera's centre, in its mount frame.
      c.model = camera::move_model(c.model, geometry::Rigid3{r, c.model.c() - r * c.model.c()});
    }
  return s;
}

int pan_approach(const scenes::Plan& plan, size_t index, const std::string& camera) {
  int approach = 1;
  double last = 0;
  const auto move_to = [&](double pan) {
    approach = rover::approach_after(approach, last, pan);
    last = pan;
  };
  for (size_t i = 0; i <= index && i < plan.items.size(); ++i) {
    const scenes::PlanItem& it = plan.items[i];
    move_to(it.pan);
    if (i == index && !it.repointed(camera)) break;
    if (it.repoint) move_to(it.repoint->pan);
  }
  return approach;
}

namespace {

// Renders one item and writes its files, then its record (last, so an interrupted item is
// simply redone).
int write_item(const fs::path& dir, const scenes::Scene& scene, const scenes::Plan& plan, size_t index, uint64_t seed,
               const rover::ErrorProfile& profile, Clicks clicks, int threads, const std::string& dataset_hash) {
  const bool noise = profile.noise;
  const scenes::PlanItem& item = plan.items[index];
  // What is measured anew in every dataset (sensor noise, encoder readings, survey shots, tape
  // aims, handoff targets) draws from the plan's own streams, so that two datasets of one seed
  // do not repeat each other's noise. What the rover and its mast are (settling, mechanics,
  // mount shift) is the seed's alone: every dataset of a campaign sees the same hardware.
  const uint64_t draws = measurement_seed(seed, plan.name);
  // The item's own rover pose (the scene's, or the plan's tilted rover), settled in the session.
  scenes::Scene s = scenes::scene_for_item(scene, item);
  settle_rover(s, profile, seed, plan.session);
  const int approach = pan_approach(plan, index);
  const rover::MastMechanics::Angles physical = s.rover.rig.mechanics.physical(item.pan, item.tilt, approach);
  // The true model of `cam` as exposed: at the item's joints, or at its repoint's.
  const auto true_model = [&](const std::string& cam, bool site) {
    const auto [pan, tilt] = item.joints(cam);
    const int a = item.repointed(cam) ? pan_approach(plan, index, cam) : approach;
    return site ? s.camera_in_site(cam, pan, tilt, a) : s.rover.rig.model_in_rover(s.rover.rig.camera(cam), pan, tilt, a);
  };
  const camera::CameraModel first = true_model(item.cameras.front(), true);
  const render::World world(s, first.c());
  json files = json::object();
  std::vector<scenes::Feature> features = scenes::scene_features(s);
  for (size_t k = 0; k < item.targets.size(); ++k) {
    features.push_back({"target/" + std::to_string(k), "target", item.targets[k], geometry::Vec3d::Zero()});
  }
  const io::Metadata meta = {{"pixel_convention", kPixelConvention}, {"Software", std::string("mastsim ") + kVersion}};
  // A handoff item keeps its frames: its targets are chosen from them.
  std::map<std::string, render::Frame> frames;
  std::map<std::string, HandoffView> views;
  for (size_t c = 0; c < item.cameras.size(); ++c) {
    const std::string& cam = item.cameras[c];
    const camera::CameraModel model = true_model(cam, true);
    render::RenderOptions o;
    o.spp = plan.spp;
    o.seed = draws;
    o.item = index * 64 + c;
    o.threads = threads;
    o.sensor.noise = noise;
    render::Frame f = render::render_frame(world, model, o);
    const std::string img = "images/" + item.id + "/" + cam + ".png";
    fs::create_directories((dir / img).parent_path());
    io::write_png(dir / img, f.width, f.height, f.image.dn.data(), f.image.bits, meta);
    files[img] = hash_hex(hash_bytes(read_file(dir / img)));
    const std::string ext = camera::model_extension(model);
    put(dir, "truth/" + item.id + "/" + cam + ext, site_model_text(model), files);
    put(dir, "truth/" + item.id + "/" + cam + "_rover" + ext, camera::format_model(true_model(cam, false), {"mastsim true model, rover frame"}),
        files);
    json feats = json::array();
    for (const auto& t : render::feature_truth(world, model, features)) {
      json fj = {{"id", t.feature.id}, {"kind", t.feature.kind}, {"xyz", vec_json(t.feature.xyz)},
                 {"in_frame", t.in_frame}, {"visible", t.visible}};
      fj["uv"] = t.projects ? json{t.uv.x(), t.uv.y()} : json();
      feats.push_back(std::move(fj));
    }
    put(dir, "truth/" + item.id + "/" + cam + ".json",
        dump({{"camera", cam}, {"model", cam + ext}, {"frame", "site"}, {"pixel_convention", kPixelConvention},
              {"width", model.width}, {"height", model.height}, {"features", feats}}),
        files);
    if (plan.handoff) {
      views[cam].model = model;
      frames.emplace(cam, std::move(f));
    }
  }
  json handoff_targets;
  if (plan.handoff) {
    for (auto& [cam, v] : views) v.frame = &frames.at(cam);
    HandoffTargets t = choose_handoff_targets(world, s, *plan.handoff, item, index, draws, clicks, views, profile.click_aim_px);
    handoff_targets = std::move(t.targets);
    put(dir, "truth/" + item.id + "/targets.json", dump({{"pixel_convention", kPixelConvention}, {"frame", "rover"}, {"rows", t.truth}}),
        files);
    put(dir, "truth/" + item.id + "/person_clicks.json",
        dump({{"pixel_convention", kPixelConvention}, {"click_aim_sigma_px", profile.click_aim_px}, {"rows", t.person_clicks}}), files);
  }
  // The joints as the encoders read them, and what the total station sees.
  const CounterRng enc(stream_key(draws, index, "encoders"));
  const auto& jm = s.rover.joints;
  const double pan = noise ? jm.pan.read(item.pan, enc.normal(0)) : jm.pan.read(item.pan, 0);
  const double tilt = noise ? jm.tilt.read(item.tilt, enc.normal(1)) : jm.tilt.read(item.tilt, 0);
  json repoint_record;
  if (item.repoint) {
    // The second pose's readings: draws 2 and 3 of the item's encoder stream.
    const double rp = noise ? jm.pan.read(item.repoint->pan, enc.normal(2)) : jm.pan.read(item.repoint->pan, 0);
    const double rt = noise ? jm.tilt.read(item.repoint->tilt, enc.normal(3)) : jm.tilt.read(item.repoint->tilt, 0);
    repoint_record = {{"cameras", item.repoint->cameras}, {"pan_rad", rp}, {"tilt_rad", rt}};
  }
  rover::TotalStation station = s.station;
  if (!noise) station.noise_m = 0;
  const CounterRng ts(stream_key(draws, index, "total-station"));
  const geometry::Vec3d eye = station.site_from_station.translation;
  json shots = json::array();
  uint64_t counter = 0;
  // The error profile's target centring: a prism's offset is the session's (this dataset's plan),
  // the same in every item; a tape's aim is new at every shot.
  const CounterRng aiming(stream_key(draws, index, "rocky8/tape-aim"));
  uint64_t prism_index = 0;
  for (const auto& f : features) {
    if (f.kind != "tape" && f.kind != "prism") continue;
    ++counter;
    const uint64_t pi = f.kind == "prism" ? prism_index++ : 0;
    const bool facing = f.normal.isZero() || f.normal.dot(eye - f.xyz) > 0;
    if (!facing || render::occluded(world, eye, f.xyz, render::sight_margin(f))) continue;
    geometry::Vec3d target = f.xyz;
    if (f.kind == "prism" && profile.prism_centring_m > 0)
      target += prism_centring(seed, plan.name, item.survey, pi, profile.prism_centring_m);
    if (f.kind == "tape" && profile.tape_aim_m > 0)
      target += profile.tape_aim_m * geometry::Vec3d(aiming.normal(counter, 0), aiming.normal(counter, 1), aiming.normal(counter, 2));
    shots.push_back({{"target", f.id}, {"kind", f.kind}, {"xyz_m", vec_json(station.measure(target, ts, counter))}});
  }
  json item_truth = {{"site_from_rover", rigid_json(s.rover.site_from_rover)}, {"pan_rad", item.pan}, {"tilt_rad", item.tilt}};
  if (s.rover.rig.mechanics.active()) {
    // The mechanics' doing: the physical joint angles and the move that led here.
    item_truth["pan_approach"] = approach;
    item_truth["physical_pan_rad"] = physical.pan;
    item_truth["physical_tilt_rad"] = physical.tilt;
  }
  if (item.repoint) {
    json rt = {{"cameras", item.repoint->cameras}, {"pan_rad", item.repoint->pan}, {"tilt_rad", item.repoint->tilt}};
    if (s.rover.rig.mechanics.active()) {
      const int a = pan_approach(plan, index, item.repoint->cameras.front());
      const rover::MastMechanics::Angles ph = s.rover.rig.mechanics.physical(item.repoint->pan, item.repoint->tilt, a);
      rt["pan_approach"] = a;
      rt["physical_pan_rad"] = ph.pan;
      rt["physical_tilt_rad"] = ph.tilt;
    }
    item_truth["repoint"] = std::move(rt);
  }
  put(dir, "truth/" + item.id + "/item.json", dump(item_truth), files);
  // The boards' drawings, as a lab knows them (not their poses): dot grid, tag and tape positions.
  json boards = json::array();
  for (const scenes::Board& b : s.boards) {
    json tapes = json::object();
    for (int i = 0; i < 3; ++i) tapes[b.name + "/tape/" + std::to_string(i)] = vec_json(b.tape_in_board(i));
    boards.push_back({{"name", b.name}, {"tag_id", b.tag_id}, {"rows", b.rows}, {"cols", b.cols},
                      {"spacing_m", b.spacing}, {"dot_diameter_m", b.dot_diameter}, {"margin_m", b.margin},
                      {"tag_size_m", b.tag_size}, {"tapes_in_board_m", tapes}});
  }
  json record = {{"id", item.id},       {"index", index},  {"cameras", item.cameras},
                 {"pan_rad", pan},      {"tilt_rad", tilt}, {"total_station", shots},
                 {"boards", boards},    {"files", files},       {"dataset_hash", dataset_hash}};
  if (plan.handoff) record["targets"] = handoff_targets;
  if (item.repoint) record["repoint"] = std::move(repoint_record);
  if (!item.survey.empty()) record["survey"] = item.survey;
  fs::create_directories(dir / "items");
  write_file_atomic(dir / "items" / (item.id + ".json"), dump(record));
  return static_cast<int>(item.cameras.size());
}

std::string csv_number(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

// A merge refuses an item record or an item's folder that is not one of the dataset's items (a
// shard of another plan, or a folder copied over this one).
void check_no_strangers(const fs::path& dir, const json& ident) {
  std::set<std::string> records, folders;
  for (const auto& id : ident["items"]) {
    records.insert(id.get<std::string>() + ".json");
    folders.insert(id.get<std::string>());
  }
  const std::string what = "an item of this dataset (plan '" + ident["plan"].value("name", "") + "')";
  refuse_strangers(dir / "items", records, "item", what);
  refuse_strangers(dir / "images", folders, "item", what);
}

// Joint log, total-station measurements and the manifest, from the item records.
void finish(const fs::path& dir, const json& ident) {
  // No other run writes into the folder now (a full run, or merge after every shard): a temporary
  // file left by a killed write is stale.
  remove_atomic_temporaries(dir);
  std::string joints = "item,camera,pan_rad,tilt_rad\n";
  std::string ts = "item,target,kind,x_m,y_m,z_m\n";
  // Handoff datasets: the targets as a user gives them, and their truth (docs/handoff.md).
  const bool handoff = ident.contains("handoff");
  std::string targets = "target,kind,left_u,left_v,right_u,right_v\n";
  std::string truth_targets = "target,camera,u,v,x,y,z,range_m,texture,edge_px,view_change_deg,visible\n";
  std::string person_clicks = "target,camera,u,v\n";
  bool every_item_clicked = true;
  json items = json::array();
  std::vector<std::string> missing;
  const std::string dataset_hash = hash_hex(hash_bytes(dump(ident)));
  check_no_strangers(dir, ident);
  for (const auto& id_json : ident["items"]) {
    const std::string id = id_json.get<std::string>();
    json rec;
    std::string file;
    const std::string problem = item_problem(dir, id, dataset_hash, &rec, &file);
    if (problem == "missing") {
      missing.push_back(id);
      continue;
    }
    if (!problem.empty())
      throw InputError((dir / file).string(), 0, file.rfind("items/", 0) == 0 ? "record" : "file",
                       problem + ": run its shard again with --resume");
    for (const auto& cam : rec["cameras"]) {
      // A re-pointed camera's line has its pose's readings.
      const json* pose = &rec;
      if (rec.contains("repoint"))
        for (const auto& c : rec["repoint"]["cameras"])
          if (c == cam) pose = &rec["repoint"];
      joints += id + "," + cam.get<std::string>() + "," + csv_number((*pose)["pan_rad"]) + "," + csv_number((*pose)["tilt_rad"]) + "\n";
    }
    for (const auto& s : rec["total_station"]) {
      ts += id + "," + s["target"].get<std::string>() + "," + s["kind"].get<std::string>() + "," + csv_number(s["xyz_m"][0]) +
            "," + csv_number(s["xyz_m"][1]) + "," + csv_number(s["xyz_m"][2]) + "\n";
    }
    if (handoff) {
      for (const auto& t : rec.value("targets", json::array())) {
        targets += t["target"].get<std::string>() + "," + t["kind"].get<std::string>() + "," + csv_number(t["left"][0]) + "," +
                   csv_number(t["left"][1]) + "," + csv_number(t["right"][0]) + "," + csv_number(t["right"][1]) + "\n";
      }
      const json tt = json::parse(read_file(dir / "truth" / id / "targets.json"));
      for (const auto& r : tt["rows"]) {
        const bool has_uv = r["uv"].is_array();
        truth_targets += r["target"].get<std::string>() + "," + r["camera"].get<std::string>() + "," +
                         (has_uv ? csv_number(r["uv"][0]) : "") + "," + (has_uv ? csv_number(r["uv"][1]) : "") + "," +
                         csv_number(r["xyz"][0]) + "," + csv_number(r["xyz"][1]) + "," + csv_number(r["xyz"][2]) + "," +
                         csv_number(r["range_m"]) + "," + csv_number(r["texture"]) + "," + csv_number(r["edge_px"]) + "," +
                         csv_number(r["view_change_deg"]) + "," + (r["visible"].get<bool>() ? "1" : "0") + "\n";
      }
      // Items rendered before the person's clicks existed (a dataset resumed across versions) have
      // none: the dataset then has no truth/person_clicks.csv, rather than some of its clicks.
      if (!fs::exists(dir / "truth" / id / "person_clicks.json")) {
        every_item_clicked = false;
      } else {
        const json pc = json::parse(read_file(dir / "truth" / id / "person_clicks.json"));
        for (const auto& r : pc["rows"])
          person_clicks += r["target"].get<std::string>() + "," + r["camera"].get<std::string>() + "," + csv_number(r["uv"][0]) +
                           "," + csv_number(r["uv"][1]) + "\n";
      }
    }
    items.push_back({{"id", id}, {"index", rec["index"]}, {"record", "items/" + id + ".json"},
                     {"record_hash", hash_hex(hash_bytes(read_file(dir / "items" / (id + ".json"))))},
                     {"files", rec["files"]}});
  }
  if (!missing.empty()) {
    std::string list;
    for (size_t i = 0; i < missing.size() && i < 8; ++i) list += (i ? ", " : "") + missing[i];
    if (missing.size() > 8) list += ", ...";
    throw InputError(dir.string(), 0, "items", std::to_string(missing.size()) + " of " + std::to_string(ident["items"].size()) +
                                                   " items are missing (" + list + "): run the missing shards, or --resume");
  }
  json files = json::object();
  put(dir, "joints.csv", joints, files);
  put(dir, "total_station.csv", ts, files);
  if (handoff) {
    put(dir, "targets.csv", targets, files);
    put(dir, "truth/targets.csv", truth_targets, files);
    if (every_item_clicked) {
      put(dir, "truth/person_clicks.csv", person_clicks, files);
    } else {
      fs::remove(dir / "truth" / "person_clicks.csv");
    }
  }
  for (const char* f : {"dataset.json", "rig.json", "truth/rig.json"}) files[f] = hash_hex(hash_bytes(read_file(dir / f)));
  for (const auto& e : fs::directory_iterator(dir / "truth" / "models")) {
    files["truth/models/" + e.path().filename().string()] = hash_hex(hash_bytes(read_file(e.path())));
  }
  json manifest = ident;
  manifest["files"] = files;
  manifest["item_files"] = items;
  write_file_atomic(dir / "manifest.json", dump(manifest));
}

}  // namespace

DatasetSummary generate_dataset(const DatasetRequest& req) {
  const auto t0 = std::chrono::steady_clock::now();
  const scenes::Scene scene = load_scene_or_default(req.scene);
  scenes::Plan plan = scenes::load_plan(req.plan, scene);
  if (req.spp > 0) plan.spp = req.spp;
  const Clicks clicks = parse_clicks(req.clicks);
  if (!plan.handoff && clicks != Clicks::integer)
    throw InputError("--clicks", 0, "", "only a handoff plan has target clicks (plan '" + plan.name + "' is not one)");
  rover::ErrorProfile profile;
  try {
    profile = rover::make_error_profile(req.noise ? req.profile : "off", req.seed);
  } catch (const std::invalid_argument& e) {
    throw InputError("--noise", 0, req.profile, e.what());
  }
  const json ident = identity(scene, plan, req.seed, profile, clicks);
  // The true rover in this plan's session.
  const scenes::Scene truth_scene = session_scene(scene, plan.session, profile, req.seed);
  const std::string ident_text = dump(ident);
  const std::string dataset_hash = hash_hex(hash_bytes(ident_text));
  // The folder: new, empty, or holding this very dataset.
  std::error_code ec;
  if (fs::exists(req.out, ec)) {
    if (!fs::is_directory(req.out, ec)) throw InputError(req.out.string(), 0, "--out", "is not a folder");
    // A run killed before it wrote dataset.json leaves at most temporaries: that folder is empty.
    bool empty = true;
    for (auto it = fs::recursive_directory_iterator(req.out, ec); empty && !ec && it != fs::recursive_directory_iterator();
         it.increment(ec)) {
      empty = it->is_directory(ec) || is_atomic_temporary(it->path());
    }
    if (!empty) {
      const fs::path id_file = req.out / "dataset.json";
      if (!fs::is_regular_file(id_file, ec)) {
        throw InputError(req.out.string(), 0, "--out", "is not empty and holds no mastsim dataset: choose another folder");
      }
      if (read_file(id_file) != ident_text) {
        throw InputError(id_file.string(), 0, "dataset.json",
                         "the folder holds another dataset (scene, plan, seed, noise or software version differ): nothing "
                         "was changed; choose another folder");
      }
    }
  }
  DatasetSummary sum;
  sum.items = static_cast<int>(plan.items.size());
  std::vector<size_t> todo;
  for (size_t i = 0; i < plan.items.size(); ++i) {
    if (static_cast<int>(i % static_cast<size_t>(req.shard.n)) + 1 != req.shard.k) continue;
    if (item_problem(req.out, plan.items[i].id, dataset_hash).empty()) {
      if (!req.resume) {
        throw InputError(req.out.string(), 0, "--out",
                         "item '" + plan.items[i].id + "' is already written: use --resume to finish this dataset");
      }
      ++sum.skipped;
      continue;
    }
    todo.push_back(i);
  }
  fs::create_directories(req.out);
  json static_files = json::object();
  write_static_files(req.out, truth_scene, ident, profile, plan, static_files);
  const bool tty = req.progress && ::isatty(STDERR_FILENO);
  for (size_t k = 0; k < todo.size(); ++k) {
    if (tty) {
      const int width = 30, filled = static_cast<int>(width * k / std::max<size_t>(1, todo.size()));
      std::fprintf(stderr, "\rdataset %s [%s%s] %zu/%zu %-24s", plan.name.c_str(), std::string(static_cast<size_t>(filled), '#').c_str(),
                   std::string(static_cast<size_t>(width - filled), ' ').c_str(), k, todo.size(), plan.items[todo[k]].id.c_str());
      std::fflush(stderr);
    }
    sum.images += write_item(req.out, truth_scene, plan, todo[k], req.seed, profile, clicks, req.threads, dataset_hash);
    ++sum.written;
  }
  if (tty) std::fprintf(stderr, "\rdataset %s [%s] %zu/%zu %-24s\n", plan.name.c_str(), std::string(30, '#').c_str(), todo.size(), todo.size(), "done");
  if (req.shard.n == 1) {
    finish(req.out, ident);
    sum.finished = true;
  }
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return sum;
}

DatasetSummary merge_dataset(const fs::path& dir) {
  const fs::path id_file = dir / "dataset.json";
  std::error_code ec;
  if (!fs::is_regular_file(id_file, ec)) throw InputError(dir.string(), 0, "dataset.json", "missing: not a mastsim dataset folder");
  json ident;
  try {
    ident = json::parse(read_file(id_file));
  } catch (const json::exception& e) {
    throw InputError(id_file.string(), 0, "json", e.what());
  }
  if (ident.value("mastsim_dataset", 0) != kDatasetVersion || !ident.contains("items")) {
    throw InputError(id_file.string(), 0, "mastsim_dataset", "not a dataset of this format version");
  }
  DatasetSummary sum;
  sum.items = static_cast<int>(ident["items"].size());
  const std::string before = fs::exists(dir / "manifest.json", ec) ? read_file(dir / "manifest.json") : "";
  finish(dir, ident);
  if (!before.empty() && before != read_file(dir / "manifest.json")) {
    throw InputError((dir / "manifest.json").string(), 0, "manifest.json", "did not match the dataset's files; it was rewritten");
  }
  sum.finished = true;
  return sum;
}

}  // namespace mastsim::harness
