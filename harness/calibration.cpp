#include "harness/calibration.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <map>
#include <set>
#include <thread>

#include "calib/body_fit.hpp"
#include "calib/calibration_files.hpp"
#include "calib/camera_calibration.hpp"
#include "calib/mast_fit.hpp"
#include "calib/opencv_peer.hpp"
#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "harness/calib_scoring.hpp"
#include "geometry/triangulate.hpp"
#include "harness/plot.hpp"
#include "harness/progress.hpp"
#include "io/json.hpp"
#include "rover/mechanics.hpp"

namespace mastsim::harness {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

json vec_json(const Eigen::Vector2d& v) { return {v.x(), v.y()}; }
using io::vec_json;

// Detection progress (images done of total) as a bar on a terminal.
std::function<void(int, int)> detection_progress(bool enabled) {
  const auto bar = enabled ? progress_bar("detect") : std::function<void(double)>();
  if (!bar) return {};
  return [bar](int done, int total) { bar(static_cast<double>(done) / std::max(1, total)); };
}

void prepare_out(const fs::path& out) {
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_directory(out, ec)) throw InputError(out.string(), 0, "--out", "is not a folder");
}

void write_files(const fs::path& out, const std::map<std::string, std::string>& files) {
  for (const auto& [rel, text] : files) {
    fs::create_directories((out / rel).parent_path());
    write_file_atomic(out / rel, text);
  }
}

// Residual vectors (model − measured) of a fit, over the image.
plot::Image residual_image(const std::string& title, int width, int height, const camera::CameraModel& model,
                           const std::vector<Vec3d>& p, const std::vector<Vec2d>& q, const std::set<int>& outliers) {
  plot::ResidualPlot r;
  r.title = title;
  r.image_width = width;
  r.image_height = height;
  plot::ResidualSet in{"inliers", {}, {}, plot::marker(0)}, out{"outliers", {}, {}, plot::marker(1)};
  for (size_t i = 0; i < p.size(); ++i) {
    const auto x = camera::project(model, p[i]);
    if (!x) continue;
    auto& set = outliers.count(static_cast<int>(i)) ? out : in;
    set.points.push_back(q[i]);
    set.residuals.push_back(*x - q[i]);
  }
  r.sets.push_back(std::move(in));
  if (!out.points.empty()) r.sets.push_back(std::move(out));
  return plot::render_residuals(r);
}

// One calibration run's models scored against truth: per camera unaligned, and aligned with one
// rigid transform per rover frame (shared by the cameras calibrated in it).
struct Scored {
  ProjectionScore raw, aligned;
};
std::vector<Scored> score_models(const std::vector<Projector>& models, const std::vector<std::vector<GridPoint>>& grids,
                                 const std::vector<int>& frame, std::map<int, Rigid3>* alignments = nullptr) {
  std::vector<Scored> out(models.size());
  std::set<int> frames(frame.begin(), frame.end());
  for (const int f : frames) {
    std::vector<Projector> m;
    std::vector<std::vector<GridPoint>> g;
    std::vector<size_t> idx;
    for (size_t c = 0; c < models.size(); ++c) {
      if (frame[c] != f) continue;
      m.push_back(models[c]);
      g.push_back(grids[c]);
      idx.push_back(c);
    }
    const Rigid3 t = align_frames(m, g);
    if (alignments) (*alignments)[f] = t;
    for (size_t k = 0; k < idx.size(); ++k) {
      out[idx[k]].raw = score_projection(m[k], g[k]);
      out[idx[k]].aligned = score_projection(m[k], g[k], t);
    }
  }
  return out;
}

// The OpenCV peer's figures to 8 significant digits. cv::calibrateCamera is reproducible only to
// about 1e-9 relative: on the same detections its result moves with where the process's heap put
// things (measured on the Hazcam, where the pinhole model fits badly and the minimum is flat: the
// focal length moved 2e-9 relative between runs), so the digits beyond those are not the peer's.
double peer_figure(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.8g", x);
  return std::strtod(buf, nullptr);
}

std::string fmt(double x, int digits = 3) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, x);
  return buf;
}

// Calibration takes one mast pose per item (the item is the mast fit's joint state): a dataset
// whose items re-point the mast between cameras is refused.
io::Dataset read_calibration_dataset(const fs::path& dir) {
  io::Dataset ds = io::read_dataset(dir);
  for (const io::DatasetItem& it : ds.items)
    if (!it.repointed.empty())
      throw InputError((dir / "items" / (it.id + ".json")).string(), 0, "repoint",
                       "the item re-points the mast between its cameras: calibration takes one mast pose per item");
  return ds;
}

}  // namespace

json calibrate_cameras(const CalibrateCamerasRequest& req) {
  const auto t0 = Clock::now();
  prepare_out(req.out);
  const io::Dataset ds = read_calibration_dataset(req.dataset);
  const calib::DatasetObservations obs = calib::observe_dataset(ds, req.threads, detection_progress(req.progress));
  const double t_detect = seconds_since(t0);

  // The cameras to calibrate, in rig order; a board no image of its item shows is an error.
  std::vector<std::string> cams;
  for (const auto& c : ds.cameras) {
    bool has = false;
    for (const auto& im : obs.images) has = has || im.camera == c.name;
    if (has && (!req.camera || *req.camera == c.name)) cams.push_back(c.name);
  }
  if (req.camera && cams.empty()) throw InputError("--camera", 0, *req.camera, "no images of this camera in " + ds.dir.string());
  for (size_t i = 0; i < ds.items.size(); ++i) {
    const auto& ic = ds.items[i].cameras;
    if (std::none_of(ic.begin(), ic.end(), [&](const std::string& c) { return std::count(cams.begin(), cams.end(), c) > 0; })) continue;
    for (const auto& b : ds.items[i].boards) {
      bool seen = false;
      for (const auto& im : obs.images) {
        if (im.item != i) continue;
        for (const auto& d : im.dots) seen = seen || d.board == b.name;
      }
      if (!seen) {
        throw InputError(ds.dir.string(), 0, "items/" + ds.items[i].id + ".json",
                         "board " + b.name + " (tag " + std::to_string(b.tag_id) + ") was never seen in the item's images");
      }
    }
  }
  std::vector<calib::CameraCalibration> cals = calib::calibrate_cameras(ds, obs, cams);
  const double t_fit = seconds_since(t0) - t_detect;
  double t_budget = 0;

  json report = {{"mastsim_report", "cameras"},
                 {"dataset", ds.dir.string()},
                 {"frame", "rover"},
                 {"pixel_convention", camera::kPixelConvention}};
  json frames = json::array();
  for (const auto& f : obs.frames.frames) {
    frames.push_back({{"items", f.items}, {"prism_shots", f.shots}, {"prism_rms_residual_mm", f.rms_residual_m * 1e3}});
  }
  json cj = json::object();
  std::map<std::string, plot::Image> plots;
  for (const auto& c : cals) {
    std::set<int> outliers(c.fit.outliers.begin(), c.fit.outliers.end());
    int rejected = 0;
    for (const size_t k : c.images) rejected += obs.images[k].rejected_dots;
    cj[c.name] = {{"kind", camera::kind_name(c.fit.model.kind())},
                  {"model", c.name + camera::model_extension(c.fit.model)},
                  {"mount", c.spec.mount == rover::Mount::masthead ? "masthead" : "body"},
                  {"pan_rad", c.pan},
                  {"tilt_rad", c.tilt},
                  {"rover_frame", c.frame},
                  {"images", c.images.size()},
                  {"points", c.p.size()},
                  {"rejected_dots", rejected},
                  {"outliers", c.fit.outliers.size()},
                  {"residual_rms_px", vec_json(c.fit.residual_rms_px)},
                  {"residual_max_px", c.fit.max_residual_px},
                  {"iterations", c.fit.iterations},
                  {"converged", c.fit.converged}};
    if (c.boards_refined) {
      cj[c.name]["image_sigma_px"] = c.sigma_px;
      cj[c.name]["tape_rms_residual_mm"] = c.tape_rms_residual_m * 1e3;
    }
    json notes = json::array();  // boards missed or unusable, per image
    for (const auto& im : obs.images) {
      if (im.camera != c.name) continue;
      for (const auto& n : im.notes) notes.push_back(ds.items[im.item].id + ": " + n);
    }
    cj[c.name]["notes"] = notes;
    plots["residuals_" + c.name + ".png"] =
        residual_image(c.name + " calibration residuals (model - measured)", c.spec.width, c.spec.height, c.fit.model, c.p,
                       c.q, outliers);
  }

  // The OpenCV peer on the same detections.
  std::vector<std::optional<calib::OpenCvCalibration>> peers(cals.size());
  if (req.peer) {
    for (size_t i = 0; i < cals.size(); ++i) {
      std::string why;
      peers[i] = calib::opencv_calibrate(ds, obs, cals[i], &why);
      json pj = {{"model", "pinhole k1 k2 p1 p2 k3 (cv::calibrateCamera), pose by cv::solvePnP on the rover-frame dots"}};
      if (peers[i]) {
        const auto& p = *peers[i];
        pj["views"] = p.views;
        pj["residual_rms_px"] = peer_figure(p.pnp_rms_px);
        pj["calibrate_camera_rms_px"] = peer_figure(p.rms_px);
        pj["significant_digits"] = 8;
      } else {
        pj["error"] = why;
      }
      cj[cals[i].name]["opencv"] = pj;
    }
  }

  // Scoring against truth.
  json budget;
  if (ds.has_truth()) {
    const DatasetTruth truth = read_truth(ds);
    // Each image's true dots, read once for the detection error and the budget.
    std::map<std::pair<size_t, std::string>, std::map<std::string, DatasetTruth::Dot>> true_dots;
    auto dots_of = [&](size_t item, const std::string& cam) -> const std::map<std::string, DatasetTruth::Dot>& {
      auto it = true_dots.find({item, cam});
      if (it == true_dots.end()) it = true_dots.emplace(std::make_pair(item, cam), truth.dots(ds, item, cam)).first;
      return it->second;
    };
    std::vector<std::vector<GridPoint>> grids;
    std::vector<int> frame;
    std::vector<Projector> ours, theirs;
    std::vector<int> peer_frame;
    std::vector<std::vector<GridPoint>> peer_grids;
    std::vector<size_t> peer_index;
    for (size_t i = 0; i < cals.size(); ++i) {
      const auto& c = cals[i];
      const size_t item = obs.images[c.images.front()].item;
      grids.push_back(truth_grid(truth.model_in_rover(ds, c.name, item)));
      frame.push_back(c.frame);
      ours.push_back(projector(c.fit.model));
      if (peers[i]) {
        const calib::OpenCvCalibration p = *peers[i];
        theirs.push_back([p](const Vec3d& x) { return calib::opencv_project(p, x); });
        peer_frame.push_back(c.frame);
        peer_grids.push_back(grids.back());
        peer_index.push_back(i);
      }
      // Detection error: measured uv against the exact projection of the dot centre.
      double sum = 0;
      int n = 0;
      for (const size_t k : c.images) {
        const auto& dots = dots_of(obs.images[k].item, c.name);
        for (const auto& d : obs.images[k].dots) {
          const auto t = dots.find(d.board + "/dot/" + std::to_string(d.row) + "/" + std::to_string(d.col));
          if (t == dots.end()) continue;
          sum += (d.uv - t->second.uv).squaredNorm();
          ++n;
        }
      }
      cj[c.name]["truth"]["detection_rms_px"] = n ? std::sqrt(sum / n) : 0.0;
    }
    std::map<int, Rigid3> align;
    const auto scored = score_models(ours, grids, frame, &align);
    for (size_t i = 0; i < cals.size(); ++i) {
      json& t = cj[cals[i].name]["truth"];
      t["projection_rms_px"] = scored[i].raw.rms_px;
      t["projection_max_px"] = scored[i].raw.max_px;
      t["projection_rms_px_aligned"] = scored[i].aligned.rms_px;
      t["projection_max_px_aligned"] = scored[i].aligned.max_px;
      t["grid_points"] = scored[i].raw.points;
      t["grid_failed"] = scored[i].raw.failed;
      const camera::CameraModel tm = truth.model_in_rover(ds, cals[i].name, obs.images[cals[i].images.front()].item);
      t["center_error_mm"] = (cals[i].fit.model.c() - tm.c()).norm() * 1e3;
      t["axis_error_mrad"] = std::acos(std::clamp(cals[i].fit.model.a().dot(tm.a()), -1.0, 1.0)) * 1e3;
    }
    for (size_t f = 0; f < obs.frames.frames.size(); ++f) {
      // The prism fit's error: estimated rover_from_station against the true one.
      const size_t item = static_cast<size_t>(std::find(obs.frames.item_frame.begin(), obs.frames.item_frame.end(), static_cast<int>(f)) -
                                              obs.frames.item_frame.begin());
      const RigidError e = rigid_error(obs.frames.frames[f].rover_from_station * truth.rover_from_station(item).inverse());
      frames[f]["truth"] = {{"translation_mm", vec_json(e.translation_mm)}, {"rotation_mrad", vec_json(e.rotation_mrad)}};
      if (align.count(static_cast<int>(f))) {
        const RigidError a = rigid_error(align[static_cast<int>(f)]);
        frames[f]["truth"]["alignment"] = {{"translation_mm", vec_json(a.translation_mm)}, {"rotation_mrad", vec_json(a.rotation_mrad)}};
      }
    }
    if (!theirs.empty()) {
      const auto ps = score_models(theirs, peer_grids, peer_frame);
      for (size_t k = 0; k < peer_index.size(); ++k) {
        cj[cals[peer_index[k]].name]["opencv"]["truth"] = {{"projection_rms_px", peer_figure(ps[k].raw.rms_px)},
                                                           {"projection_max_px", peer_figure(ps[k].raw.max_px)},
                                                           {"projection_rms_px_aligned", peer_figure(ps[k].aligned.rms_px)},
                                                           {"grid_failed", ps[k].raw.failed}};
      }
    }

    // Error budget: the calibration again with one error source at a time, the others replaced by
    // their exact values from truth, scored the same way.
    if (req.budget) {
      const auto tb = Clock::now();
      struct Variant {
        std::string name, what;
      };
      const std::vector<Variant> variants = {
          {"total_station", "board tapes measured by the total station (noise), rover frame and image points exact"},
          {"prism_frame", "rover frame from the measured prisms (station noise, CAD error), board points and image points exact"},
          {"image", "detected image points (sensor noise and detection error), 3-D points exact"}};
      // Every board's true pose (from its true dots), per camera.
      std::vector<std::vector<std::optional<Rigid3>>> true_board(cals.size());
      for (size_t ci = 0; ci < cals.size(); ++ci) {
        for (const auto& [item, name] : cals[ci].board_ids) {
          const io::BoardDrawing& drawing = ds.items[item].board(name);
          const auto& dots = dots_of(item, cals[ci].name);
          std::vector<Vec3d> in_board, in_rover;
          for (int r = 0; r < drawing.rows; ++r) {
            for (int col = 0; col < drawing.cols; ++col) {
              const auto t = dots.find(name + "/dot/" + std::to_string(r) + "/" + std::to_string(col));
              if (t == dots.end()) continue;
              in_board.push_back(drawing.dot_in_board(r, col));
              in_rover.push_back(t->second.p_in_rover);
            }
          }
          const auto pose = geometry::absolute_orientation(in_board, in_rover);
          true_board[ci].push_back(pose ? std::optional<Rigid3>(pose->to_from_from) : std::nullopt);
        }
      }
      json runs = json::object();
      // Each variant's inputs (read from truth here, in order), then the variants' fits on their
      // own threads (each fit is single-threaded and deterministic), then their scores.
      std::vector<std::vector<calib::CameraCalibration>> inputs;
      for (const auto& v : variants) {
        std::vector<calib::CameraCalibration> again = cals;
        for (size_t ci = 0; ci < cals.size(); ++ci) {
          auto& c = again[ci];
          // The camera's inputs with every source but v's exact: tapes in the rover frame and dots.
          std::vector<calib::BoardPrior>& boards = c.boards;
          for (size_t b = 0; b < boards.size(); ++b) {
            if (!true_board[ci][b]) continue;
            const Rigid3& true_pose = *true_board[ci][b];
            const auto& [item, name] = c.board_ids[b];
            const Rigid3 true_rs = truth.rover_from_station(item);
            const Rigid3 est_from_true =
                obs.frames.frames[static_cast<size_t>(obs.frames.item_frame[item])].rover_from_station * true_rs.inverse();
            // Same tapes, same order as collect_camera put them in the prior.
            const auto tapes = calib::measured_tapes(ds.items[item].board(name), ds.items[item].shots);
            for (size_t k = 0; k < tapes.size(); ++k) {
              const Vec3d exact = true_pose * tapes[k].first;
              boards[b].tapes_in_rover[k] = v.name == "total_station" ? true_rs * tapes[k].second
                                            : v.name == "prism_frame" ? est_from_true * exact
                                                                      : exact;
            }
            boards[b].rover_from_board = v.name == "prism_frame" ? est_from_true * true_pose : true_pose;
          }
          std::vector<Vec2d>& q = c.q;
          if (v.name != "image") {
            for (size_t i = 0; i < q.size(); ++i) {
              const auto& dots = dots_of(c.board_ids[static_cast<size_t>(c.board_of[i])].first, c.name);
              const auto t = dots.find(c.dot_ids[i]);
              if (t != dots.end()) q[i] = t->second.uv;
            }
          }
        }
        inputs.push_back(std::move(again));
      }
      std::vector<std::vector<Projector>> fitted(variants.size());
      std::vector<std::exception_ptr> failures(variants.size());
      auto fit_variant = [&](size_t k) {
        try {
          calib::fit_cameras(inputs[k], ds.dir.string());
          for (const auto& c : inputs[k]) fitted[k].push_back(projector(c.fit.model));
        } catch (const InputError&) {
          fitted[k].assign(inputs[k].size(), Projector([](const Vec3d&) { return std::optional<Vec2d>(); }));
        } catch (...) {
          failures[k] = std::current_exception();
        }
      };
      if (req.threads == 1) {
        for (size_t k = 0; k < variants.size(); ++k) fit_variant(k);
      } else {
        std::vector<std::thread> pool;
        for (size_t k = 0; k < variants.size(); ++k) pool.emplace_back(fit_variant, k);
        for (auto& t : pool) t.join();
      }
      for (const auto& f : failures) {
        if (f) std::rethrow_exception(f);
      }
      for (size_t k = 0; k < variants.size(); ++k) {
        const auto& v = variants[k];
        json per = json::object();
        const auto s = score_models(fitted[k], grids, frame);
        for (size_t i = 0; i < cals.size(); ++i) {
          per[cals[i].name] = {{"projection_rms_px", s[i].raw.rms_px}, {"projection_rms_px_aligned", s[i].aligned.rms_px}};
        }
        runs[v.name] = {{"what", v.what}, {"cameras", per}};
      }
      json all = json::object();
      for (size_t i = 0; i < cals.size(); ++i) {
        all[cals[i].name] = {{"projection_rms_px", scored[i].raw.rms_px}, {"projection_rms_px_aligned", scored[i].aligned.rms_px}};
      }
      runs["all"] = {{"what", "every source, as calibrated"}, {"cameras", all}};
      budget = {{"method", "each source alone (the others exact, from truth), scored like the calibration"},
                {"sources", runs}};
      t_budget = seconds_since(tb);
    }
  }
  report["rover_frames"] = frames;
  report["cameras"] = cj;
  if (!budget.is_null()) report["error_budget"] = budget;
  // Timings apart from the report, so that the report is the same bytes in every run.
  const json timing = {{"detection", t_detect}, {"fit", t_fit}, {"error_budget", t_budget}, {"total", seconds_since(t0)}};

  // Markdown summary.
  std::string md = "# Camera calibration: " + ds.dir.filename().string() + "\n\n";
  md += "Rover frame (" + std::string(camera::kPixelConvention) + "). Residuals are model − measured over the inliers.\n\n";
  md += "| camera | points | residual rms x / y (px) |";
  const bool truth = ds.has_truth();
  if (truth) md += " vs truth rms / max (px) | frame-aligned rms (px) | OpenCV vs truth rms / aligned (px) |";
  md += "\n| --- | --- | --- |";
  if (truth) md += " --- | --- | --- |";
  md += "\n";
  for (const auto& c : cals) {
    const json& j = cj[c.name];
    md += "| " + c.name + " | " + std::to_string(c.p.size()) + " | " + fmt(c.fit.residual_rms_px.x()) + " / " +
          fmt(c.fit.residual_rms_px.y()) + " |";
    if (truth) {
      const json& t = j["truth"];
      md += " " + fmt(t["projection_rms_px"]) + " / " + fmt(t["projection_max_px"]) + " | " + fmt(t["projection_rms_px_aligned"]) + " |";
      if (j.contains("opencv") && j["opencv"].contains("truth")) {
        md += " " + fmt(j["opencv"]["truth"]["projection_rms_px"]) + " / " + fmt(j["opencv"]["truth"]["projection_rms_px_aligned"]) + " |";
      } else {
        md += " — |";
      }
    }
    md += "\n";
  }
  if (!budget.is_null()) {
    md += "\nError budget (frame-aligned rms vs truth, px; each source alone):\n\n| camera |";
    for (const char* s : {"total_station", "prism_frame", "image", "all"}) md += std::string(" ") + s + " |";
    md += "\n| --- | --- | --- | --- | --- |\n";
    for (const auto& c : cals) {
      md += "| " + c.name + " |";
      for (const char* s : {"total_station", "prism_frame", "image", "all"}) {
        md += " " + fmt(budget["sources"][s]["cameras"][c.name]["projection_rms_px_aligned"]) + " |";
      }
      md += "\n";
    }
  }

  // Everything is computed: write.
  fs::create_directories(req.out);
  write_files(req.out, calib::camera_calibration_files(cals, obs.frames));
  write_file_atomic(req.out / "cameras_report.json", report.dump(1) + "\n");
  write_file_atomic(req.out / "cameras_timing.json", timing.dump(1) + "\n");
  write_file_atomic(req.out / "cameras_summary.md", md);
  for (const auto& [name, img] : plots) plot::write_png(req.out / name, img);
  return report;
}

json calibrate_mast(const CalibrateMastRequest& req) {
  const auto t0 = Clock::now();
  prepare_out(req.out);
  if (req.params != 4 && req.params != 6) throw InputError("--params", 0, std::to_string(req.params), "must be 6 or 4");
  const io::Dataset ds = read_calibration_dataset(req.dataset);
  const std::vector<calib::CalibratedCamera> cal = calib::read_camera_calibration(req.cameras);
  calib::DatasetObservations obs = calib::observe_dataset(ds, req.threads, detection_progress(req.progress));
  const double t_detect = seconds_since(t0);

  // The mast cameras with a calibration and images here.
  std::vector<calib::MastCamera> cams;
  std::vector<const calib::CalibratedCamera*> cam_cal;
  for (const auto& c : cal) {
    if (c.mount != rover::Mount::masthead) continue;
    bool has = false;
    for (const auto& im : obs.images) has = has || (im.camera == c.name && !im.dots.empty());
    if (!has) continue;
    cams.push_back({c.name, c.model_in_rover, c.pan, c.tilt});
    cam_cal.push_back(&c);
  }
  if (cams.empty()) {
    throw InputError(ds.dir.string(), 0, "images", "no board was detected in any image of a mast camera calibrated in " +
                                                       req.cameras.string());
  }
  // The rover frame: the paper keeps the same prism measurements for camera and mast calibration.
  // When this dataset's prisms show the same rover and station pose as the cameras' calibration
  // frame (every prism where both frames put it agrees within kSameStationFactor·σ, or 1 mm), the
  // board points use that frame; otherwise this dataset's own prism fit, and the report says so.
  const Rigid3 cal_frame = cam_cal.front()->rover_from_station;
  bool one_cal_frame = true;
  for (const auto* c : cam_cal) {
    one_cal_frame = one_cal_frame && (c->rover_from_station.translation - cal_frame.translation).norm() < 1e-9 &&
                    (c->rover_from_station.rotation - cal_frame.rotation).norm() < 1e-12;
  }
  const double tol = std::max(calib::kSameStationFactor * ds.station_noise_m, 1e-3);
  bool reuse = one_cal_frame && obs.frames.frames.size() == 1;
  if (reuse) {
    const Rigid3 own_inv = obs.frames.frames[0].rover_from_station.inverse(), cal_inv = cal_frame.inverse();
    for (const Vec3d& p : ds.prisms_cad) reuse = reuse && (own_inv * p - cal_inv * p).norm() <= tol;
  }
  // With the rig pose refined, the mast images place the mast cameras in whatever frame the board
  // points are in, and the body cameras follow when they see boards here. The frame can then be
  // the one that every prism shot of the setup determines: the camera calibration's pooled with
  // this dataset's (each prism's shots' mean, weighted by their number), rather than the camera
  // calibration's alone, whose roll four prisms 40-60 cm apart fix only to a milliradian.
  Rigid3 frame = cal_frame;
  int frame_shots = 0;
  bool pooled = false;
  if (reuse && req.refine_rig_pose && !cam_cal.front()->frame_prisms.empty()) {
    const auto means = calib::pool_prism_means(cam_cal.front()->frame_prisms, obs.frames.frames[0].prisms);
    if (const auto f = calib::frame_from_prism_means(ds.prisms_cad, means)) {
      frame = *f;
      pooled = true;
      for (const auto& m : means) frame_shots += m.shots;
    }
  }
  if (reuse) {
    obs.frames.frames[0].rover_from_station = frame;
    for (size_t i = 0; i < ds.items.size(); ++i) {
      obs.boards[i].clear();
      for (const auto& b : ds.items[i].boards) {
        if (auto pose = calib::board_pose(b, ds.items[i].shots, frame)) obs.boards[i][b.name] = *pose;
      }
    }
    for (auto& im : obs.images) {
      for (auto& d : im.dots) {
        d.p_in_rover = obs.boards[im.item].at(d.board).rover_from_board * ds.items[im.item].board(d.board).dot_in_board(d.row, d.col);
      }
    }
  }
  // The physical boards, when their poses are fitted too: a board that several items show (the
  // same name and drawing in the same rover frame, every tape the surveys share where both put it
  // within the same-station tolerance) stayed put while the mast moved, so it is one pose, held
  // to every survey of it.
  std::vector<calib::BoardPrior> priors;
  std::vector<std::pair<std::string, int>> prior_key;  // (board name, rover frame)
  std::map<std::pair<size_t, std::string>, int> prior_of;  // (item, board) -> prior
  int surveys = 0;
  const bool refine_boards = req.refine_boards.value_or(req.params == 6);
  if (refine_boards) {
    for (size_t i = 0; i < ds.items.size(); ++i) {
      const int f = obs.frames.item_frame[i];
      const Rigid3& rover_from_station = obs.frames.frames[static_cast<size_t>(f)].rover_from_station;
      for (const auto& b : ds.items[i].boards) {
        const auto pose = obs.boards[i].find(b.name);
        if (pose == obs.boards[i].end()) continue;  // no pose from the survey: its dots are not used
        std::vector<Vec3d> in_board, in_rover;
        for (const auto& [pb, ps] : calib::measured_tapes(b, ds.items[i].shots)) {
          in_board.push_back(pb);
          in_rover.push_back(rover_from_station * ps);
        }
        int match = -1;
        for (size_t k = 0; k < priors.size() && match < 0; ++k) {
          if (prior_key[k] != std::make_pair(b.name, f)) continue;
          bool same = true;
          int common = 0;
          for (size_t t = 0; t < in_board.size(); ++t) {
            for (size_t u = 0; u < priors[k].tapes_in_board.size(); ++u) {
              if ((priors[k].tapes_in_board[u] - in_board[t]).norm() > 1e-9) continue;
              ++common;
              same = same && (priors[k].tapes_in_rover[u] - in_rover[t]).norm() <= tol;
            }
          }
          if (same && common >= 3) match = static_cast<int>(k);
        }
        if (match < 0) {
          match = static_cast<int>(priors.size());
          calib::BoardPrior prior;
          prior.rover_from_board = pose->second.rover_from_board;
          // The survey σ; a noise-free survey is exact (the floor only keeps the weights finite):
          // a looser prior would let the boards drift to absorb the detections' last 0.01 px of bias.
          prior.sigma_m = std::max(ds.station_noise_m, 1e-6);
          priors.push_back(std::move(prior));
          prior_key.emplace_back(b.name, f);
        }
        auto& prior = priors[static_cast<size_t>(match)];
        prior.tapes_in_board.insert(prior.tapes_in_board.end(), in_board.begin(), in_board.end());
        prior.tapes_in_rover.insert(prior.tapes_in_rover.end(), in_rover.begin(), in_rover.end());
        prior_of[{i, b.name}] = match;
        ++surveys;
      }
    }
  }
  if (req.backlash && req.refine_joints.value_or(false))
    throw InputError("--joints", 0, "", "backlash and refined are two joint models: give one");
  // The direction of the last pan move before each item (+1 from pan 0, as the mast starts from
  // its stow), as joint state 0 (+1) or 1 (-1).
  std::vector<int> approach_state(ds.items.size(), 0);
  {
    int approach = 1;
    double last = 0;
    for (size_t i = 0; i < ds.items.size(); ++i) {
      approach = rover::approach_after(approach, last, ds.items[i].pan);
      last = ds.items[i].pan;
      approach_state[i] = approach > 0 ? 0 : 1;
    }
  }
  std::vector<calib::MastObservation> mobs;
  std::vector<size_t> mob_item;  // each observation's item
  std::vector<std::vector<size_t>> per_cam(cams.size());
  std::set<int> boards_seen;
  for (const auto& im : obs.images) {
    for (size_t c = 0; c < cams.size(); ++c) {
      if (cams[c].name != im.camera) continue;
      for (const auto& d : im.dots) {
        per_cam[c].push_back(mobs.size());
        calib::MastObservation o{static_cast<int>(c), ds.items[im.item].pan, ds.items[im.item].tilt, d.p_in_rover, d.uv, 1.0};
        // The cameras of an item share its joints; with the backlash model, the items of one
        // approach direction share one pan correction.
        o.joint_state = req.backlash ? approach_state[im.item] : static_cast<int>(im.item);
        if (refine_boards) {
          o.board = prior_of.at({im.item, d.board});
          o.p_in_board = ds.items[im.item].board(d.board).dot_in_board(d.row, d.col);
          boards_seen.insert(o.board);
        }
        mobs.push_back(o);
        mob_item.push_back(im.item);
      }
    }
  }
  calib::MastFitOptions opt;
  opt.params = req.params;
  // The board survey's errors make residuals of about a pixel that are systematic per board, not
  // outliers: a Huber scale of 2 px keeps them in. The four-parameter model's misfit is systematic
  // too (tens of pixels on a tilted mast), so it is plain least squares, as in the paper.
  opt.huber_px = req.params == 6 ? 2.0 : 1e4;
  opt.refine_rig_pose = req.refine_rig_pose;
  // A reading's error: the encoder's noise, then its step (uniform: step / √12). Exact encoders
  // (neither) leave nothing to refine.
  const double joint_sigma_pan = std::hypot(ds.pan_noise, ds.pan_resolution / std::sqrt(12.0));
  const double joint_sigma_tilt = std::hypot(ds.tilt_noise, ds.tilt_resolution / std::sqrt(12.0));
  const bool refine_joints = !req.backlash &&
                             req.refine_joints.value_or(req.params == 6 && (ds.pan_noise > 0 || ds.tilt_noise > 0)) &&
                             joint_sigma_pan > 0 && joint_sigma_tilt > 0;
  if (refine_joints) {
    opt.joint_sigma_pan = joint_sigma_pan;
    opt.joint_sigma_tilt = joint_sigma_tilt;
  }
  if (req.backlash) {
    // The two pan corrections are free but for a loose prior (10 mrad, thirty times a harmonic
    // drive's lost motion), which fixes only their common part, redundant with θ_zm; the tilt is
    // held to its readings (1e-7 rad).
    opt.joint_sigma_pan = 1e-2;
    opt.joint_sigma_tilt = 1e-7;
    opt.shared_joint_corrections = true;
  }
  const bool corrected = refine_joints || req.backlash;
  bool correlated = true;  // every pair of mast cameras has its cross-covariance
  for (size_t i = 0; i < cams.size(); ++i) {
    for (size_t j = 0; j < cams.size(); ++j) correlated = correlated && (i == j || cam_cal[i]->cross_covariance.count(cams[j].name) > 0);
  }
  const bool refine_models = req.refine_models.value_or(
      req.params == 6 && correlated &&
      std::all_of(cams.begin(), cams.end(), [](const calib::MastCamera& c) { return c.model_in_rover.covariance.has_value(); }));
  opt.refine_models = refine_models;
  for (size_t i = 0; refine_models && i < cams.size(); ++i) {
    for (size_t j = i + 1; j < cams.size(); ++j) {
      const auto c = cam_cal[i]->cross_covariance.find(cams[j].name);
      if (c != cam_cal[i]->cross_covariance.end()) opt.model_cross_covariance[{static_cast<int>(i), static_cast<int>(j)}] = c->second;
    }
  }
  std::string why;
  const auto fit = calib::fit_mast(cams, mobs, priors, opt, &why);
  if (!fit) throw InputError(ds.dir.string(), 0, "mast", "mast calibration failed with " + std::to_string(mobs.size()) + " points: " + why);
  // The body cameras (the Hazcams), placed in this session's rover frame where its images show
  // them boards: their own calibration's frame is another prism survey's (the rover tilted),
  // which the paper names as the source of its Navcam-to-Hazcam bias. One rigid correction of
  // the group keeps their relative poses (calib/body_fit.hpp); a board whose pose the mast images
  // refined gives its points at that pose, the others at their survey.
  std::vector<const calib::CalibratedCamera*> body;
  std::vector<calib::BodyObservation> body_obs;
  std::optional<calib::BodyFitResult> body_fit;
  std::string body_why;
  for (const auto& c : cal) {
    if (c.mount != rover::Mount::body || !req.place_body_cameras) continue;
    const int k = static_cast<int>(body.size());
    bool has = false;
    for (const auto& im : obs.images) {
      // The session's frame is its first item's (where the truth scores it too); items of another
      // rover pose would place the cameras in another frame.
      if (im.camera != c.name || obs.frames.item_frame[im.item] != 0) continue;
      for (const auto& d : im.dots) {
        Vec3d p = d.p_in_rover;
        if (refine_boards) {
          const auto pr = prior_of.find({im.item, d.board});
          if (pr != prior_of.end() && boards_seen.count(pr->second)) {
            p = fit->rover_from_board.at(static_cast<size_t>(pr->second)) * ds.items[im.item].board(d.board).dot_in_board(d.row, d.col);
          }
        }
        body_obs.push_back({k, p, d.uv, 1.0});
        has = true;
      }
    }
    if (has) body.push_back(&c);
  }
  if (!body.empty() && !refine_boards) {
    // Three surveyed tapes fix a board to millimetres: placing the cameras on them alone would
    // trade one survey's error for another's.
    body_why = "the boards' poses are not refined (--boards fixed), and their survey alone places the body cameras no better than "
               "their own frame";
  } else if (!body.empty()) {
    std::vector<camera::CameraModel> models;
    for (const auto* c : body) models.push_back(c->model_in_rover);
    body_fit = calib::fit_body_pose(models, body_obs, 2.0, &body_why);
  }
  const double t_fit = seconds_since(t0) - t_detect;

  calib::CalibratedMast result;
  if (body_fit) {
    for (const auto* c : body) result.body_in_rover[c->name] = camera::move_model(c->model_in_rover, body_fit->correction);
  }
  result.mast = fit->mast;
  result.params = req.params;
  result.covariance = fit->covariance_total;  // what ψ is known to: image noise and the models' own errors
  for (size_t c = 0; c < cams.size(); ++c) result.model_in_masthead[cams[c].name] = fit->model_in_masthead[c];
  if (req.backlash && fit->joint_correction.size() == 2) {
    // The rig carries the backlash model (mast.json's pan_backlash_rad): the pan offset takes the
    // two corrections' mean, and after a move of sign s the pan is reading + offset − s·b/2, so
    // b is the correction after negative moves minus the one after positive moves.
    const double plus = fit->joint_correction[0].x(), minus = fit->joint_correction[1].x();
    result.mast.pan_offset += (plus + minus) / 2;
    result.pan_backlash = minus - plus;
  }

  json report = {{"mastsim_report", "mast"},
                 {"dataset", ds.dir.string()},
                 {"cameras_calibration", req.cameras.string()},
                 {"params", req.params},
                 {"pixel_convention", camera::kPixelConvention},
                 {"rover_frame", pooled ? "the cameras' calibration frame's prism shots pooled with this dataset's (same rover and station pose)"
                                 : reuse ? "the cameras' calibration frame (same prism measurements)"
                                         : "this dataset's prism fit"},
                 {"points", mobs.size()},
                 {"outliers", fit->outliers.size()},
                 {"converged", fit->converged},
                 {"iterations", fit->iterations},
                 {"start", fit->start},
                 {"sigma0", fit->sigma0}};
  if (pooled) report["rover_frame_prism_shots"] = frame_shots;
  {
    const RigidError rc = rigid_error(fit->rig_correction);
    report["rig_pose"] = {{"refined", req.refine_rig_pose},
                          {"correction", {{"translation_mm", vec_json(rc.translation_mm)}, {"rotation_mrad", vec_json(rc.rotation_mrad)}}}};
  }
  // The items with points in the fit (their index is the joint state), and their joints: the
  // readings, corrected when the joints were fitted.
  std::set<size_t> items_used;
  for (const size_t item : mob_item) items_used.insert(item);
  const auto joints_of = [&](size_t item) {
    Eigen::Vector2d j(ds.items[item].pan, ds.items[item].tilt);
    if (corrected) j += fit->joint_correction.at(req.backlash ? static_cast<size_t>(approach_state[item]) : item);
    return j;
  };
  report["joints"] = {{"refined", refine_joints}, {"backlash", req.backlash}};
  if (req.backlash) {
    const auto& jc = fit->joint_correction;
    const double plus = jc.size() > 0 ? jc[0].x() : 0, minus = jc.size() > 1 ? jc[1].x() : 0;
    report["joints"]["pan_correction_mrad"] = {{"after_positive_moves", plus * 1e3}, {"after_negative_moves", minus * 1e3}};
    // As the mechanics define it: positive for a drive whose output trails the motor.
    report["joints"]["pan_lost_motion_mrad"] = (minus - plus) * 1e3;
  }
  if (refine_joints) {
    // The corrections of the items' readings, rms and largest per axis.
    Eigen::Vector2d sum2 = Eigen::Vector2d::Zero(), largest = Eigen::Vector2d::Zero();
    for (const size_t i : items_used) {
      sum2 += fit->joint_correction[i].cwiseAbs2();
      largest = largest.cwiseMax(fit->joint_correction[i].cwiseAbs());
    }
    report["joints"]["sigma_mrad"] = {joint_sigma_pan * 1e3, joint_sigma_tilt * 1e3};
    report["joints"]["states"] = items_used.size();
    report["joints"]["correction_rms_mrad"] = vec_json(Eigen::Vector2d((sum2 / static_cast<double>(items_used.size())).cwiseSqrt() * 1e3));
    report["joints"]["correction_max_mrad"] = vec_json(Eigen::Vector2d(largest * 1e3));
  }
  report["models"] = {{"refined", refine_models}, {"cross_covariance", refine_models && !opt.model_cross_covariance.empty()}};
  if (refine_models) {
    // How far the mast images moved each model: its projections against the camera
    // calibration's, over the grid of its image at 1-20 m, at the calibration joints.
    json change = json::object();
    for (size_t c = 0; c < cams.size(); ++c) {
      change[cams[c].name] = score_projection(projector(fit->model_in_rover[c]), truth_grid(cams[c].model_in_rover, 9, 7)).rms_px;
    }
    report["models"]["change_rms_px"] = change;
  }
  report["boards"] = {{"refined", refine_boards}};
  if (refine_boards) {
    json sigma = json::object();
    for (size_t c = 0; c < cams.size(); ++c) sigma[cams[c].name] = fit->sigma_px[c];
    report["boards"]["physical"] = boards_seen.size();
    report["boards"]["surveys"] = surveys;
    report["boards"]["tape_rms_residual_mm"] = fit->tape_rms_residual_m * 1e3;
    report["boards"]["image_sigma_px"] = sigma;
  }
  // σ of ψ: from the mast images alone, and with the camera models' own uncertainty (their
  // calibration covariance) propagated, which is the one to compare errors with.
  const Eigen::Matrix<double, 6, 1> sd = fit->covariance_total.diagonal().cwiseMax(0).cwiseSqrt();
  const Eigen::Matrix<double, 6, 1> sd_image = fit->covariance.diagonal().cwiseMax(0).cwiseSqrt();
  report["mast"] = {{"translation_m", vec_json(fit->mast.translation)},
                    {"rotation_rad", vec_json(fit->mast.rotation)},
                    {"translation_sigma_mm", vec_json(Vec3d(sd.head<3>() * 1e3))},
                    {"rotation_sigma_mrad", vec_json(Vec3d(sd.tail<3>() * 1e3))},
                    {"translation_sigma_images_only_mm", vec_json(Vec3d(sd_image.head<3>() * 1e3))},
                    {"rotation_sigma_images_only_mrad", vec_json(Vec3d(sd_image.tail<3>() * 1e3))}};
  json rms = json::object(), rmax = json::object();
  std::map<std::string, plot::Image> plots;
  const rover::Rig fitted = calib::fitted_rig(cams, *fit);
  std::set<int> outliers(fit->outliers.begin(), fit->outliers.end());
  for (size_t c = 0; c < cams.size(); ++c) {
    rms[cams[c].name] = vec_json(fit->residual_rms_px[c]);
    rmax[cams[c].name] = fit->residual_max_px[c];
    // Residuals of every image of this camera, each through the fitted model at its joints.
    plot::ResidualPlot r;
    const io::DatasetCamera& spec = ds.camera(cams[c].name);
    r.title = cams[c].name + " mast calibration residuals (" + std::to_string(req.params) + " parameters)";
    r.image_width = spec.width;
    r.image_height = spec.height;
    plot::ResidualSet in{"inliers", {}, {}, plot::marker(0)}, out{"outliers", {}, {}, plot::marker(1)};
    for (const size_t k : per_cam[c]) {
      const auto& o = mobs[k];
      const Eigen::Vector2d j = joints_of(mob_item[k]);
      const auto x = camera::project(fitted.model_in_rover(fitted.camera(cams[c].name), j[0], j[1]), o.p_in_rover);
      if (!x) continue;
      auto& set = outliers.count(static_cast<int>(k)) ? out : in;
      set.points.push_back(o.q);
      set.residuals.push_back(*x - o.q);
    }
    r.sets.push_back(std::move(in));
    if (!out.points.empty()) r.sets.push_back(std::move(out));
    plots["mast_residuals_" + cams[c].name + ".png"] = plot::render_residuals(r);
  }
  report["residual_rms_px"] = rms;
  report["residual_max_px"] = rmax;
  {
    json b = {{"placed", body_fit.has_value()}, {"points", body_obs.size()}};
    json names = json::array();
    for (const auto* c : body) names.push_back(c->name);
    b["cameras"] = names;
    if (!body.empty() && !body_fit) b["why_not"] = body_why;
    if (body_fit) {
      const RigidError e = rigid_error(body_fit->correction);
      const Eigen::Matrix<double, 6, 1> bsd = body_fit->covariance.diagonal().cwiseMax(0).cwiseSqrt();
      b["correction"] = {{"translation_mm", vec_json(e.translation_mm)}, {"rotation_mrad", vec_json(e.rotation_mrad)},
                         {"about_m", vec_json(body_fit->centre)},
                         {"rotation_sigma_mrad", vec_json(Vec3d(bsd.head<3>() * 1e3))},
                         {"translation_sigma_mm", vec_json(Vec3d(bsd.tail<3>() * 1e3))}};
      json br = json::object(), bm = json::object();
      for (size_t k = 0; k < body.size(); ++k) {
        br[body[k]->name] = vec_json(body_fit->residual_rms_px[k]);
        bm[body[k]->name] = body_fit->residual_max_px[k];
      }
      b["residual_rms_px"] = br;
      b["residual_max_px"] = bm;
      b["outliers"] = body_fit->outliers.size();
      b["sigma0"] = body_fit->sigma0;
      b["converged"] = body_fit->converged;
    }
    report["body_cameras"] = b;
  }

  if (ds.has_truth()) {
    const DatasetTruth truth = read_truth(ds);
    json t;
    t["translation_error_mm"] = vec_json(Vec3d((fit->mast.translation - truth.mast.translation) * 1e3));
    t["rotation_error_mrad"] = vec_json(Vec3d((fit->mast.rotation - truth.mast.rotation) * 1e3));
    // Calibrated against true projections over the whole pan/tilt range (joint limits, 5 x 4 poses).
    std::vector<Projector> models;
    std::vector<std::vector<GridPoint>> grids;
    std::vector<size_t> owner;
    for (size_t c = 0; c < cams.size(); ++c) {
      const auto tm = truth.model_in_mount.find(cams[c].name);
      if (tm == truth.model_in_mount.end()) continue;
      for (int i = 0; i < 5; ++i) {
        for (int j = 0; j < 4; ++j) {
          const double pan = ds.pan_min + (ds.pan_max - ds.pan_min) * i / 4.0;
          const double tilt = ds.tilt_min + (ds.tilt_max - ds.tilt_min) * j / 3.0;
          grids.push_back(truth_grid(camera::move_model(tm->second, truth.mast.rover_from_masthead(pan, tilt)), 9, 7));
          models.push_back(projector(fitted.model_in_rover(fitted.camera(cams[c].name), pan, tilt)));
          owner.push_back(c);
        }
      }
    }
    const Rigid3 align = align_frames(models, grids);
    json pr = json::object(), pa = json::object(), pm = json::object();
    for (size_t c = 0; c < cams.size(); ++c) {
      std::vector<GridPoint> all;
      double s_raw = 0, s_al = 0, m_raw = 0;
      int n_raw = 0, n_al = 0;
      for (size_t k = 0; k < models.size(); ++k) {
        if (owner[k] != c) continue;
        const ProjectionScore a = score_projection(models[k], grids[k]), b = score_projection(models[k], grids[k], align);
        s_raw += a.rms_px * a.rms_px * a.points, n_raw += a.points, m_raw = std::max(m_raw, a.max_px);
        s_al += b.rms_px * b.rms_px * b.points, n_al += b.points;
      }
      pr[cams[c].name] = n_raw ? std::sqrt(s_raw / n_raw) : 0.0;
      pm[cams[c].name] = m_raw;
      pa[cams[c].name] = n_al ? std::sqrt(s_al / n_al) : 0.0;
    }
    t["projection_rms_px"] = pr;
    t["projection_max_px"] = pm;
    t["projection_rms_px_aligned"] = pa;
    {
      // The items' joints against their truth: as read, and as fitted.
      Eigen::Vector2d read2 = Eigen::Vector2d::Zero(), fit2 = Eigen::Vector2d::Zero();
      for (const size_t i : items_used) {
        const Eigen::Vector2d tj(truth.items[i].pan, truth.items[i].tilt);
        read2 += (Eigen::Vector2d(ds.items[i].pan, ds.items[i].tilt) - tj).cwiseAbs2();
        fit2 += (joints_of(i) - tj).cwiseAbs2();
      }
      const double m = static_cast<double>(items_used.size());
      t["joint_error_rms_mrad"] = {{"readings", vec_json(Eigen::Vector2d((read2 / m).cwiseSqrt() * 1e3))},
                                   {"fitted", vec_json(Eigen::Vector2d((fit2 / m).cwiseSqrt() * 1e3))}};
    }
    const Rigid3 used = obs.frames.frames[0].rover_from_station;
    const RigidError fe = rigid_error(used * truth.rover_from_station(0).inverse());
    t["rover_frame_error"] = {{"translation_mm", vec_json(fe.translation_mm)}, {"rotation_mrad", vec_json(fe.rotation_mrad)}};
    // The body cameras against their truth in this session, as their own calibration left them
    // and as placed here: projections over the image at 1-20 m, and the centre's error. Also
    // against the truth carried into this session's estimated rover frame (the frame error
    // above): there a placement that shares the mast cameras' frame leaves only the camera's own
    // calibration error, while its own session's frame differs by that survey's error.
    const Rigid3 est_from_true = used * truth.rover_from_station(0).inverse();
    for (size_t k = 0; k < body.size(); ++k) {
      const std::string& name = body[k]->name;
      if (!truth.model_in_mount.count(name)) continue;
      const camera::CameraModel tm = truth.model_in_rover(ds, name, 0);
      const auto grid = truth_grid(tm, 9, 7);
      const Projector own = projector(body[k]->model_in_rover);
      json bt = {{"projection_rms_px_own_frame", score_projection(own, grid).rms_px},
                 {"projection_rms_px_own_frame_in_session_frame", score_projection(own, grid, est_from_true).rms_px},
                 {"centre_error_mm_own_frame", vec_json(Vec3d((body[k]->model_in_rover.c() - tm.c()) * 1e3))}};
      if (body_fit) {
        const camera::CameraModel& placed = result.body_in_rover.at(name);
        const Projector placed_projector = projector(placed);
        bt["projection_rms_px"] = score_projection(placed_projector, grid).rms_px;
        bt["projection_rms_px_in_session_frame"] = score_projection(placed_projector, grid, est_from_true).rms_px;
        bt["centre_error_mm"] = vec_json(Vec3d((placed.c() - tm.c()) * 1e3));
      }
      t["body_cameras"][name] = bt;
    }
    report["truth"] = t;
  }
  const json timing = {{"detection", t_detect}, {"fit", t_fit}, {"total", seconds_since(t0)}};

  // Markdown: Table V beside the paper's.
  static const std::map<std::string, std::pair<double, double>> paper6 = {{"pancam", {0.854, 1.102}}, {"navcam", {1.129, 1.002}}};
  static const std::map<std::string, std::pair<double, double>> paper4 = {{"pancam", {2.871, 22.294}}, {"navcam", {2.784, 7.934}}};
  std::string md = "# Mast calibration (" + std::to_string(req.params) + " parameters): " + ds.dir.filename().string() + "\n\n";
  md += "psi = t (" + fmt(fit->mast.translation.x(), 4) + ", " + fmt(fit->mast.translation.y(), 4) + ", " +
        fmt(fit->mast.translation.z(), 4) + ") m, theta (" + fmt(fit->mast.rotation.x(), 4) + ", " + fmt(fit->mast.rotation.y(), 4) +
        ", " + fmt(fit->mast.rotation.z(), 4) + ") rad; " + std::to_string(mobs.size()) + " points, rover frame: " +
        report["rover_frame"].get<std::string>() + ".\n\n";
  // What was fitted besides ψ: the paper's eq. 9-10 hold all of it.
  md += std::string("Also fitted: rig-pose correction ") + (req.refine_rig_pose ? "yes" : "no") + "; board poses " +
        (refine_boards ? "yes (tape rms " + fmt(fit->tape_rms_residual_m * 1e3, 2) + " mm)" : std::string("no")) +
        "; joints " +
        (refine_joints ? "yes (sigma " + fmt(joint_sigma_pan * 1e3, 3) + " mrad, corrections rms " +
                             fmt(report["joints"]["correction_rms_mrad"][0], 3) + " / " +
                             fmt(report["joints"]["correction_rms_mrad"][1], 3) + " mrad)"
                       : std::string("no")) +
        "; camera models " +
        (refine_models ? std::string("yes (held to the camera calibration's covariance") +
                             (opt.model_cross_covariance.empty() ? "" : ", the cameras' cross-covariances included") + ")"
                       : std::string("no")) +
        ".\n\n";
  md += "| camera | residual rms x / y (px) | paper Table V x / y (px) |";
  if (report.contains("truth")) md += " vs truth rms (px) | frame-aligned (px) |";
  md += "\n| --- | --- | --- |";
  if (report.contains("truth")) md += " --- | --- |";
  md += "\n";
  for (const auto& c : cams) {
    const std::string base = c.name.substr(0, c.name.find('_'));
    const auto& paper = req.params == 6 ? paper6 : paper4;
    const auto pp = paper.find(base);
    md += "| " + c.name + " | " + fmt(rms[c.name][0]) + " / " + fmt(rms[c.name][1]) + " | " +
          (pp != paper.end() ? fmt(pp->second.first) + " / " + fmt(pp->second.second) : std::string("—")) + " |";
    if (report.contains("truth")) {
      md += " " + fmt(report["truth"]["projection_rms_px"][c.name]) + " | " + fmt(report["truth"]["projection_rms_px_aligned"][c.name]) + " |";
    }
    md += "\n";
  }
  if (report.contains("truth")) {
    const json& t = report["truth"];
    md += "\nvs truth: translation error (" + fmt(t["translation_error_mm"][0], 2) + ", " + fmt(t["translation_error_mm"][1], 2) + ", " +
          fmt(t["translation_error_mm"][2], 2) + ") mm, rotation error (" + fmt(t["rotation_error_mrad"][0], 3) + ", " +
          fmt(t["rotation_error_mrad"][1], 3) + ", " + fmt(t["rotation_error_mrad"][2], 3) + ") mrad; rover frame error (" +
          fmt(t["rover_frame_error"]["translation_mm"][0], 2) + ", " + fmt(t["rover_frame_error"]["translation_mm"][1], 2) + ", " +
          fmt(t["rover_frame_error"]["translation_mm"][2], 2) + ") mm, (" + fmt(t["rover_frame_error"]["rotation_mrad"][0], 3) + ", " +
          fmt(t["rover_frame_error"]["rotation_mrad"][1], 3) + ", " + fmt(t["rover_frame_error"]["rotation_mrad"][2], 3) + ") mrad.\n";
  }

  if (body_fit) {
    const json& b = report["body_cameras"];
    md += "\nBody cameras placed in this session's rover frame from " + std::to_string(body_obs.size()) + " points: correction (" +
          fmt(b["correction"]["translation_mm"][0], 2) + ", " + fmt(b["correction"]["translation_mm"][1], 2) + ", " +
          fmt(b["correction"]["translation_mm"][2], 2) + ") mm, (" + fmt(b["correction"]["rotation_mrad"][0], 3) + ", " +
          fmt(b["correction"]["rotation_mrad"][1], 3) + ", " + fmt(b["correction"]["rotation_mrad"][2], 3) + ") mrad";
    for (const auto* c : body) {
      md += "; " + c->name + " residual rms " + fmt(b["residual_rms_px"][c->name][0]) + " / " + fmt(b["residual_rms_px"][c->name][1]) + " px";
      if (report.contains("truth") && report["truth"].contains("body_cameras") && report["truth"]["body_cameras"].contains(c->name)) {
        const json& bt = report["truth"]["body_cameras"][c->name];
        md += ", vs truth " + fmt(bt["projection_rms_px_own_frame"]) + " px in its own frame, " + fmt(bt["projection_rms_px"]) + " px placed";
      }
    }
    md += ".\n";
  } else if (!body.empty()) {
    md += "\nBody cameras not placed in this session's frame: " + body_why + ".\n";
  }

  fs::create_directories(req.out);
  write_files(req.out, calib::mast_calibration_files(result));
  write_file_atomic(req.out / "mast_report.json", report.dump(1) + "\n");
  write_file_atomic(req.out / "mast_timing.json", timing.dump(1) + "\n");
  write_file_atomic(req.out / "mast_summary.md", md);
  for (const auto& [name, img] : plots) plot::write_png(req.out / name, img);
  return report;
}

}  // namespace mastsim::harness
