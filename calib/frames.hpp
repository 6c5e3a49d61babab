#pragma once
// Everything in the rover frame (paper §III.B): the total station measures the four prisms on the
// rover and the three tapes on each board in its own frame; the prisms' CAD positions give
// rover_from_station by absolute orientation, and the tapes' drawing positions give each board's
// pose, so every dot is a known point in the rover frame.
//
// Items whose prism shots agree (the rover and the station did not move between them) share one
// rover frame fitted to all their prism shots, as the paper recommends ("use the same prism
// measurements"): two shots of the same prism agree when they differ by less than
// kSameStationFactor · σ_station (σ per axis, so the difference of two shots has a per-axis σ of
// √2·σ and a 3-D norm beyond 5·√2·σ ≈ 7σ essentially never happens by chance) or 1 mm, whichever
// is larger. A tilted rover (the Hazcam items) moves its prisms by decimetres and gets its own frame.
// Items of different prism surveys (their records' "survey") never share a frame: the prisms were
// set up anew, so shots that agree within the noise still come from another centring.
#include <optional>
#include <string>
#include <vector>

#include "geometry/rigid.hpp"
#include "io/dataset_reader.hpp"

namespace mastsim::calib {

using geometry::Rigid3;
using geometry::Vec3d;

inline constexpr double kSameStationFactor = 7.0;

// One prism's shots in a frame: their mean in the station frame and how many. The absolute
// orientation over all the shots depends on them only through these, so a later session of the
// same setup can pool its shots with them (calibrate mast).
struct PrismMean {
  int prism = 0;  // index into the rig's prisms
  Vec3d mean_in_station = Vec3d::Zero();
  int shots = 0;
};

struct RoverFrame {
  Rigid3 rover_from_station;
  double rms_residual_m = 0;  // prism fit residual (rms over all pooled shots)
  int shots = 0;              // prism shots used
  std::vector<std::string> items;
  std::vector<PrismMean> prisms;  // by prism index
};

// rover_from_station fitted to the prisms' CAD positions from per-prism means, each weighted by
// its shots (the same result as the fit to the shots themselves). No value when they are
// (nearly) collinear.
std::optional<Rigid3> frame_from_prism_means(const std::vector<Vec3d>& prisms_cad, const std::vector<PrismMean>& means);

// Two frames' prism means pooled: per prism, the shot-weighted mean of both.
std::vector<PrismMean> pool_prism_means(const std::vector<PrismMean>& a, const std::vector<PrismMean>& b);

struct RoverFrames {
  std::vector<RoverFrame> frames;
  std::vector<int> item_frame;  // per dataset item: index into frames
};

// Throws InputError naming total_station.csv when an item has fewer than three prism shots or
// its prisms are (nearly) collinear, or a prism id is not one of rig.json's prisms.
RoverFrames rover_frames(const io::Dataset& ds);

struct BoardPose {
  Rigid3 rover_from_board;
  double rms_residual_m = 0;  // tape fit residual
  int tapes = 0;
};

// The board's tapes that the station measured: (position in the board frame, measured position in
// the station frame), in the order of the shots.
std::vector<std::pair<Vec3d, Vec3d>> measured_tapes(const io::BoardDrawing& board, const std::vector<io::StationShot>& shots);

// The board's pose from its measured tapes. No value (reason in *why) with fewer than three tapes
// measured (the others were out of the station's sight) or collinear ones.
std::optional<BoardPose> board_pose(const io::BoardDrawing& board, const std::vector<io::StationShot>& shots,
                                    const Rigid3& rover_from_station, std::string* why = nullptr);

}  // namespace mastsim::calib
