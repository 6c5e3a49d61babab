// The rover frames a calibration fits from the prisms: items whose prism shots agree share one,
// except across prism surveys (an item's "survey"), which set the prisms up anew.
#include <gtest/gtest.h>

#include "calib/frames.hpp"

namespace mastsim::calib {
namespace {

// Four prisms 0.4-0.6 m apart (rover frame = station frame, so a frame fitted to exact shots is
// the identity) and items that shoot them exactly, one survey each as given.
io::Dataset dataset(const std::vector<std::pair<std::string, std::string>>& items, const Vec3d& offset_of_last) {
  io::Dataset ds;
  ds.station_noise_m = 0.002;
  ds.prisms_cad = {{0.3, 0.25, -1.0}, {0.3, -0.25, -1.0}, {-0.3, 0.25, -1.1}, {-0.3, -0.25, -0.9}};
  for (size_t i = 0; i < items.size(); ++i) {
    io::DatasetItem it;
    it.id = items[i].first;
    it.survey = items[i].second;
    for (size_t k = 0; k < ds.prisms_cad.size(); ++k)
      it.shots.push_back({"prism/" + std::to_string(k), "prism", ds.prisms_cad[k] + (i + 1 == items.size() ? offset_of_last : Vec3d::Zero())});
    ds.items.push_back(std::move(it));
  }
  return ds;
}

// The last item's shots are 0.5 mm off the others', well within the same-station tolerance
// (7 σ = 14 mm). In the same survey they pool: one frame, a quarter of the shots moved, so its
// translation is 0.125 mm. In a survey of its own it gets its own frame, which fits its own
// shots exactly: 0.5 mm (1e-9 m: the absolute orientation's round-off on millimetre shots).
TEST(RoverFrames, ASurveyOfItsOwnNeverPoolsWithAnother) {
  const Vec3d off(0.0005, 0, 0);
  const RoverFrames pooled = rover_frames(dataset({{"a", ""}, {"b", ""}, {"c", ""}, {"d", ""}}, off));
  ASSERT_EQ(pooled.frames.size(), 1u);
  EXPECT_NEAR((pooled.frames[0].rover_from_station.translation + off / 4).norm(), 0, 1e-9);

  const RoverFrames split = rover_frames(dataset({{"a", ""}, {"b", ""}, {"c", "pancam"}, {"d", "navcam"}}, off));
  ASSERT_EQ(split.frames.size(), 3u);
  EXPECT_EQ(split.item_frame, (std::vector<int>{0, 0, 1, 2}));
  EXPECT_EQ(split.frames[0].items, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(split.frames[0].shots, 8);
  EXPECT_NEAR(split.frames[0].rover_from_station.translation.norm(), 0, 1e-9);
  EXPECT_NEAR(split.frames[1].rover_from_station.translation.norm(), 0, 1e-9);
  EXPECT_NEAR((split.frames[2].rover_from_station.translation + off).norm(), 0, 1e-9);

  // Items of one survey still pool, wherever they stand in the dataset's order.
  const RoverFrames mixed = rover_frames(dataset({{"a", "pancam"}, {"b", "navcam"}, {"c", "pancam"}}, Vec3d::Zero()));
  EXPECT_EQ(mixed.item_frame, (std::vector<int>{0, 1, 0}));
}

}  // namespace
}  // namespace mastsim::calib
