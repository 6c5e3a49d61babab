#pragma once
// `mastsim dataset`: what a lab records with a real rover, a total station and a calibration
// board, generated from the simulated world (layout in docs/dataset.md).
#include <filesystem>
#include <optional>
#include <string>

#include "geometry/rigid.hpp"
#include "harness/campaign.hpp"

namespace mastsim::scenes {
struct Plan;
struct Scene;
}
namespace mastsim::rover {
struct ErrorProfile;
}

namespace mastsim::harness {

struct DatasetRequest {
  std::optional<std::filesystem::path> scene;
  std::string plan;  // a built-in plan name or a plan file
  std::filesystem::path out;
  uint64_t seed = 1;
  bool noise = true;  // false: no total-station, sensor or encoder noise
  // With noise: the error profile, "default" or "rocky8" (rover/error_profile.hpp,
  // docs/errors.md). Part of the dataset's identity.
  std::string profile = "default";
  int spp = 0;        // samples per pixel; 0: the plan's
  // Handoff plans: how the current pair's target points are given (integer, detected, exact;
  // docs/handoff.md). Part of the dataset's identity.
  std::string clicks = "integer";
  Shard shard;
  bool resume = false;
  int threads = 0;
  bool progress = false;
};

struct DatasetSummary {
  int items = 0;     // in the plan
  int written = 0;   // rendered by this run
  int skipped = 0;   // already complete (--resume)
  int images = 0;    // written by this run
  bool finished = false;  // manifest.json written
  double seconds = 0;
};

// The rover's settling in a session (rover::settling): none in the camera calibration's, where
// it stood first, nor on the approach, which drives; the seed's draw in every other.
geometry::Mat3d session_settling(const rover::ErrorProfile& profile, uint64_t seed, const std::string& session);

// The true rover of a session under an error profile: the scene's, with the profile's mast
// mechanics, and (in every session but the camera calibration's) each camera's mount shift and
// the rover's settling (session_settling).
scenes::Scene session_scene(const scenes::Scene& scene, const std::string& session, const rover::ErrorProfile& profile,
                            uint64_t seed);

// The sign of the pan move that brings the mast to item `index` of `plan` (+1 or -1), at the pose
// that exposes `camera` (the item's first pose when empty or not re-pointed): the items' poses,
// each item's repoint after its first, are taken in order from pan 0, and a move that leaves the
// pan unchanged keeps the sign before it. What the error profile's backlash sees
// (rover/mechanics.hpp).
int pan_approach(const scenes::Plan& plan, size_t index, const std::string& camera = "");

// Validates the scene, plan, shard and folder before writing anything; a folder that holds
// another dataset (other scene, plan, seed, noise or software version) is refused. An unsharded
// run finishes the dataset (joints.csv, total_station.csv, rig.json, truth/, manifest.json).
DatasetSummary generate_dataset(const DatasetRequest& request);

// Checks that every item of the dataset in `dir` is complete and its files match their hashes,
// then finishes the manifest; on a finished dataset it only checks. The result is byte-identical
// to an unsharded run. Throws InputError (exit 2) for a folder that is not a dataset or is
// incomplete.
DatasetSummary merge_dataset(const std::filesystem::path& dir);

}  // namespace mastsim::harness
