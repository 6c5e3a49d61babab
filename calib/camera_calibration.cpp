#include "calib/camera_calibration.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <mutex>
#include <thread>

#include <opencv2/core.hpp>

#include "calib/detect.hpp"
#include "core/error.hpp"
#include "io/image_io.hpp"

namespace mastsim::calib {

namespace {

BoardLayout layout_of(const io::BoardDrawing& b) {
  BoardLayout l;
  l.rows = b.rows;
  l.cols = b.cols;
  l.spacing = b.spacing;
  l.dot_diameter = b.dot_diameter;
  l.margin = b.margin;
  l.tag_size = b.tag_size;
  return l;
}

bool same_layout(const BoardLayout& a, const BoardLayout& b) {
  return a.rows == b.rows && a.cols == b.cols && a.spacing == b.spacing && a.dot_diameter == b.dot_diameter &&
         a.margin == b.margin && a.tag_size == b.tag_size;
}

ImageObservations observe_image(const io::Dataset& ds, const DatasetObservations& obs, size_t item,
                                const std::string& cam) {
  const io::DatasetItem& it = ds.items[item];
  ImageObservations out;
  out.item = item;
  out.camera = cam;
  if (it.boards.empty()) return out;
  const std::filesystem::path path = ds.image_path(it, cam);
  io::ImageU16 img = io::read_image_u16(path, 1);
  const io::DatasetCamera& spec = ds.camera(cam);
  if (img.width != spec.width || img.height != spec.height) {
    throw InputError(path.string(), 0, "size", std::to_string(img.width) + "x" + std::to_string(img.height) +
                                                   ", rig.json says " + std::to_string(spec.width) + "x" +
                                                   std::to_string(spec.height));
  }
  const cv::Mat mat(img.height, img.width, CV_16UC1, img.data.data());
  // Boards of one drawing are measured together (detect_boards takes one layout).
  std::vector<BoardLayout> layouts;
  for (const auto& b : it.boards) {
    const BoardLayout l = layout_of(b);
    if (std::none_of(layouts.begin(), layouts.end(), [&](const BoardLayout& x) { return same_layout(x, l); })) layouts.push_back(l);
  }
  std::vector<bool> seen(it.boards.size(), false);
  for (const BoardLayout& layout : layouts) {
    // Tags found on a half-size image first (twice as fast), on the full one when that misses one
    // of the item's boards of this layout (a small, far tag, or one really out of view).
    DetectOptions opt;
    opt.tag_decimate = 2;
    opt.expected_tags = static_cast<int>(
        std::count_if(it.boards.begin(), it.boards.end(), [&](const io::BoardDrawing& b) { return same_layout(layout_of(b), layout); }));
    for (const BoardDetection& d : detect_boards(mat, layout, opt)) {
      size_t b = 0;
      while (b < it.boards.size() && !(it.boards[b].tag_id == d.tag_id && same_layout(layout_of(it.boards[b]), layout))) ++b;
      if (b == it.boards.size()) {
        out.notes.push_back("tag " + std::to_string(d.tag_id) + ": not one of the item's boards, ignored");
        continue;
      }
      if (seen[b]) continue;  // the same board found twice: keep the first
      seen[b] = true;
      const io::BoardDrawing& board = it.boards[b];
      const auto pose = obs.boards[item].find(board.name);
      if (pose == obs.boards[item].end()) {
        out.notes.push_back("board " + board.name + ": seen, but its tapes were not measured (no pose)");
        continue;
      }
      for (const DotDetection& dot : d.dots) {
        out.dots.push_back({board.name, dot.row, dot.col, pose->second.rover_from_board * board.dot_in_board(dot.row, dot.col),
                            dot.uv});
      }
      out.rejected_dots += static_cast<int>(d.rejected.size());
    }
  }
  for (size_t b = 0; b < it.boards.size(); ++b) {
    if (!seen[b]) out.notes.push_back("board " + it.boards[b].name + ": not found");
  }
  return out;
}

}  // namespace

DatasetObservations observe_dataset(const io::Dataset& ds, int threads, const std::function<void(int, int)>& progress) {
  DatasetObservations obs;
  obs.frames = rover_frames(ds);
  obs.boards.resize(ds.items.size());
  for (size_t i = 0; i < ds.items.size(); ++i) {
    const io::DatasetItem& it = ds.items[i];
    const Rigid3& rover_from_station = obs.frames.frames[static_cast<size_t>(obs.frames.item_frame[i])].rover_from_station;
    for (const auto& b : it.boards) {
      std::string why;
      if (const auto pose = board_pose(b, it.shots, rover_from_station, &why)) {
        obs.boards[i][b.name] = *pose;
      } else {
        obs.notes.push_back("item " + it.id + ": " + why);
      }
    }
    for (const auto& cam : it.cameras) obs.images.push_back({i, cam, {}, {}, 0});
  }
  // Images are independent: each worker takes the next one; results land in their own slots.
  const int n = static_cast<int>(obs.images.size());
  const int workers = std::max(1, std::min(n, threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency())));
  std::atomic<int> next{0}, done{0};
  std::exception_ptr failure;
  std::mutex mu;
  auto work = [&] {
    for (int k; (k = next++) < n;) {
      try {
        ImageObservations o = observe_image(ds, obs, obs.images[static_cast<size_t>(k)].item, obs.images[static_cast<size_t>(k)].camera);
        obs.images[static_cast<size_t>(k)] = std::move(o);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(mu);
        if (!failure) failure = std::current_exception();
        next = n;
      }
      const int d = ++done;
      if (progress) {
        const std::lock_guard<std::mutex> lock(mu);
        progress(d, n);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  return obs;
}

CameraCalibration collect_camera(const io::Dataset& ds, const DatasetObservations& obs, const std::string& camera) {
  CameraCalibration cal;
  cal.name = camera;
  cal.spec = ds.camera(camera);
  const std::string where = ds.dir.string();
  double pan_lo = 1e9, pan_hi = -1e9, tilt_lo = 1e9, tilt_hi = -1e9, pan_sum = 0, tilt_sum = 0;
  int frame = -1;
  for (size_t k = 0; k < obs.images.size(); ++k) {
    const ImageObservations& im = obs.images[k];
    if (im.camera != camera || im.dots.empty()) continue;
    const io::DatasetItem& it = ds.items[im.item];
    const int f = obs.frames.item_frame[im.item];
    if (frame >= 0 && f != frame) {
      throw InputError(where, 0, camera, "its calibration images were taken in different rover poses (item '" + it.id +
                                             "' has other prism positions): calibrate each pose apart");
    }
    frame = f;
    cal.images.push_back(k);
    pan_lo = std::min(pan_lo, it.pan), pan_hi = std::max(pan_hi, it.pan), pan_sum += it.pan;
    tilt_lo = std::min(tilt_lo, it.tilt), tilt_hi = std::max(tilt_hi, it.tilt), tilt_sum += it.tilt;
    const Rigid3& rover_from_station = obs.frames.frames[static_cast<size_t>(f)].rover_from_station;
    std::map<std::string, int> index;
    for (const auto& d : im.dots) {
      auto b = index.find(d.board);
      if (b == index.end()) {
        BoardPrior prior;
        prior.rover_from_board = obs.boards[im.item].at(d.board).rover_from_board;
        prior.sigma_m = std::max(ds.station_noise_m, 1e-4);  // a noise-free survey still rounds: 0.1 mm floor
        for (const auto& [in_board, in_station] : measured_tapes(it.board(d.board), it.shots)) {
          prior.tapes_in_board.push_back(in_board);
          prior.tapes_in_rover.push_back(rover_from_station * in_station);
        }
        b = index.emplace(d.board, static_cast<int>(cal.boards.size())).first;
        cal.boards.push_back(std::move(prior));
        cal.board_ids.emplace_back(im.item, d.board);
      }
      cal.p.push_back(d.p_in_rover);
      cal.q.push_back(d.uv);
      cal.dots_in_board.push_back(it.board(d.board).dot_in_board(d.row, d.col));
      cal.board_of.push_back(b->second);
      cal.dot_ids.push_back(d.board + "/dot/" + std::to_string(d.row) + "/" + std::to_string(d.col));
    }
  }
  if (cal.images.empty()) throw InputError(where, 0, camera, "no board was detected in any of its images");
  if (cal.spec.mount == rover::Mount::masthead && (pan_hi - pan_lo > kSamePoseTolerance || tilt_hi - tilt_lo > kSamePoseTolerance)) {
    throw InputError(where, 0, camera, "its calibration images show several mast poses (joint readings differ by more than " +
                                           std::to_string(kSamePoseTolerance) + " rad)");
  }
  cal.frame = frame;
  cal.pan = pan_sum / static_cast<double>(cal.images.size());
  cal.tilt = tilt_sum / static_cast<double>(cal.images.size());
  return cal;
}

void fit_cameras(std::vector<CameraCalibration>& cals, const std::string& where, const FitOptions& base, bool refine_boards) {
  auto options_of = [&](const CameraCalibration& cal) {
    FitOptions opt = base;
    opt.kind = cal.spec.kind == camera::ModelKind::cahvore ? camera::ModelKind::cahvore : camera::ModelKind::cahvor;
    opt.cahvore_type = cal.spec.cahvore_type;
    opt.cahvore_parameter = cal.spec.cahvore_parameter;
    return opt;
  };
  auto points = [](const std::vector<CameraCalibration*>& group) {
    std::string s;
    for (const auto* c : group) s += (s.empty() ? "" : ", ") + c->name + " " + std::to_string(c->p.size()) + " points in " +
                                     std::to_string(c->images.size()) + " images";
    return s;
  };
  std::map<int, std::vector<CameraCalibration*>> frames;
  for (auto& c : cals) frames[c.frame].push_back(&c);
  for (auto& [frame, group] : frames) {
    std::string why;
    if (!refine_boards) {
      for (CameraCalibration* c : group) {
        const auto fit = fit_model(c->p, c->q, c->spec.width, c->spec.height, options_of(*c), &why);
        if (!fit) throw InputError(where, 0, c->name, "calibration failed with " + points({c}) + ": " + why);
        c->fit = *fit;
      }
      continue;
    }
    // One problem per rover frame: a board one item shows to several cameras is one pose.
    std::map<std::pair<size_t, std::string>, int> shared;
    std::vector<BoardPrior> boards;
    std::vector<BoardFitCamera> in;
    for (const CameraCalibration* c : group) {
      BoardFitCamera bc{c->name, c->dots_in_board, {}, c->q, c->spec.width, c->spec.height, options_of(*c)};
      std::vector<int> index;
      for (size_t b = 0; b < c->boards.size(); ++b) {
        const auto [it, fresh] = shared.emplace(c->board_ids[b], static_cast<int>(boards.size()));
        if (fresh) boards.push_back(c->boards[b]);
        index.push_back(it->second);
      }
      for (const int b : c->board_of) bc.board_of.push_back(index[static_cast<size_t>(b)]);
      in.push_back(std::move(bc));
    }
    const auto fit = fit_models_with_boards(in, boards, &why);
    if (!fit) {
      throw InputError(where, 0, group.size() == 1 ? group.front()->name : "rover frame " + std::to_string(frame),
                       "calibration failed with " + points(group) + ": " + why);
    }
    for (size_t k = 0; k < group.size(); ++k) {
      CameraCalibration& c = *group[k];
      const BoardFitResult& r = (*fit)[k];
      c.fit = r.fit;
      c.boards_refined = true;
      c.sigma_px = r.sigma_px;
      c.tape_rms_residual_m = r.tape_rms_residual_m;
      for (size_t j = 0; j < group.size(); ++j) {
        if (j != k) c.cross_covariance[group[j]->name] = r.cross_covariance[j];
      }
      for (size_t i = 0; i < c.p.size(); ++i) c.p[i] = r.rover_from_board[static_cast<size_t>(in[k].board_of[i])] * c.dots_in_board[i];
    }
  }
}

std::vector<CameraCalibration> calibrate_cameras(const io::Dataset& ds, const DatasetObservations& obs,
                                                 const std::vector<std::string>& cameras, const FitOptions& base,
                                                 bool refine_boards) {
  std::vector<CameraCalibration> cals;
  for (const auto& c : cameras) cals.push_back(collect_camera(ds, obs, c));
  fit_cameras(cals, ds.dir.string(), base, refine_boards);
  return cals;
}

}  // namespace mastsim::calib
