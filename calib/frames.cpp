#include "calib/frames.hpp"

#include <algorithm>
#include <map>

#include "core/error.hpp"
#include "geometry/triangulate.hpp"

namespace mastsim::calib {


namespace {

// Prism shots of an item: prism index -> station position.
std::map<int, Vec3d> prism_shots(const io::Dataset& ds, const io::DatasetItem& it) {
  std::map<int, Vec3d> out;
  const std::string file = (ds.dir / "total_station.csv").string();
  for (const auto& s : it.shots) {
    if (s.kind != "prism") continue;
    int k = -1;
    if (s.target.rfind("prism/", 0) == 0) {
      try {
        size_t used = 0;
        k = std::stoi(s.target.substr(6), &used);
        if (used != s.target.size() - 6) k = -1;
      } catch (const std::exception&) {
        k = -1;
      }
    }
    if (k < 0 || k >= static_cast<int>(ds.prisms_cad.size())) {
      throw InputError(file, 0, "target", "item '" + it.id + "': '" + s.target + "' is not one of rig.json's " +
                                              std::to_string(ds.prisms_cad.size()) + " prisms");
    }
    out[k] = s.xyz_in_station;
  }
  return out;
}

}  // namespace

RoverFrames rover_frames(const io::Dataset& ds) {
  const std::string file = (ds.dir / "total_station.csv").string();
  const double tol = std::max(kSameStationFactor * ds.station_noise_m, 1e-3);
  struct Group {
    std::map<int, std::vector<Vec3d>> shots;  // per prism
    std::vector<std::string> items;
    std::string survey;
  };
  std::vector<Group> groups;
  RoverFrames out;
  for (const auto& it : ds.items) {
    const auto shots = prism_shots(ds, it);
    if (shots.size() < 3) {
      throw InputError(file, 0, "prism", "item '" + it.id + "' has " + std::to_string(shots.size()) +
                                             " prism shots: the rover frame needs at least three");
    }
    int found = -1;
    for (size_t g = 0; g < groups.size() && found < 0; ++g) {
      // A new survey set the prisms up anew: its frame is its own, however close its shots.
      if (groups[g].survey != it.survey) continue;
      bool same = true, common = false;
      for (const auto& [k, p] : shots) {
        const auto e = groups[g].shots.find(k);
        if (e == groups[g].shots.end()) continue;
        common = true;
        if ((e->second.front() - p).norm() > tol) same = false;
      }
      if (same && common) found = static_cast<int>(g);
    }
    if (found < 0) {
      found = static_cast<int>(groups.size());
      groups.emplace_back();
      groups.back().survey = it.survey;
    }
    for (const auto& [k, p] : shots) groups[static_cast<size_t>(found)].shots[k].push_back(p);
    groups[static_cast<size_t>(found)].items.push_back(it.id);
    out.item_frame.push_back(found);
  }
  for (const Group& g : groups) {
    std::vector<Vec3d> cad, station;
    for (const auto& [k, list] : g.shots) {
      for (const Vec3d& p : list) {
        cad.push_back(ds.prisms_cad[static_cast<size_t>(k)]);
        station.push_back(p);
      }
    }
    const auto fit = geometry::absolute_orientation(cad, station);
    if (!fit) {
      throw InputError(file, 0, "prism", "items " + g.items.front() + "…: the measured prisms are (nearly) collinear");
    }
    std::vector<PrismMean> means;
    for (const auto& [k, list] : g.shots) {
      PrismMean m{k, Vec3d::Zero(), static_cast<int>(list.size())};
      for (const Vec3d& p : list) m.mean_in_station += p;
      m.mean_in_station /= static_cast<double>(list.size());
      means.push_back(m);
    }
    out.frames.push_back({fit->to_from_from.inverse(), fit->rms_residual, static_cast<int>(cad.size()), g.items, means});
  }
  return out;
}

std::optional<Rigid3> frame_from_prism_means(const std::vector<Vec3d>& prisms_cad, const std::vector<PrismMean>& means) {
  // Each mean repeated by its count: the least-squares fit to the shots sees the same sums.
  std::vector<Vec3d> cad, station;
  for (const PrismMean& m : means) {
    if (m.prism < 0 || m.prism >= static_cast<int>(prisms_cad.size()) || m.shots <= 0) return std::nullopt;
    for (int i = 0; i < m.shots; ++i) {
      cad.push_back(prisms_cad[static_cast<size_t>(m.prism)]);
      station.push_back(m.mean_in_station);
    }
  }
  const auto fit = geometry::absolute_orientation(cad, station);
  if (!fit) return std::nullopt;
  return fit->to_from_from.inverse();
}

std::vector<PrismMean> pool_prism_means(const std::vector<PrismMean>& a, const std::vector<PrismMean>& b) {
  std::map<int, PrismMean> by;
  for (const auto* list : {&a, &b}) {
    for (const PrismMean& m : *list) {
      if (m.shots <= 0) continue;
      PrismMean& p = by.try_emplace(m.prism, PrismMean{m.prism, Vec3d::Zero(), 0}).first->second;
      p.mean_in_station = (p.mean_in_station * p.shots + m.mean_in_station * m.shots) / static_cast<double>(p.shots + m.shots);
      p.shots += m.shots;
    }
  }
  std::vector<PrismMean> out;
  for (const auto& [k, m] : by) out.push_back(m);
  return out;
}

std::vector<std::pair<Vec3d, Vec3d>> measured_tapes(const io::BoardDrawing& board, const std::vector<io::StationShot>& shots) {
  std::vector<std::pair<Vec3d, Vec3d>> out;
  for (const auto& s : shots) {
    const auto t = board.tapes_in_board.find(s.target);
    if (t != board.tapes_in_board.end()) out.emplace_back(t->second, s.xyz_in_station);
  }
  return out;
}

std::optional<BoardPose> board_pose(const io::BoardDrawing& board, const std::vector<io::StationShot>& shots,
                                    const Rigid3& rover_from_station, std::string* why) {
  std::vector<Vec3d> in_board, in_rover;
  for (const auto& [b, st] : measured_tapes(board, shots)) {
    in_board.push_back(b);
    in_rover.push_back(rover_from_station * st);
  }
  if (in_board.size() < 3) {
    if (why) *why = "board " + board.name + ": " + std::to_string(in_board.size()) + " of its tapes measured, needs 3";
    return std::nullopt;
  }
  const auto fit = geometry::absolute_orientation(in_board, in_rover);
  if (!fit) {
    if (why) *why = "board " + board.name + ": its measured tapes are collinear";
    return std::nullopt;
  }
  return BoardPose{fit->to_from_from, fit->rms_residual, static_cast<int>(in_board.size())};
}

}  // namespace mastsim::calib
