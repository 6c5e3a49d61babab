// The rover frames a calibration fits from the prisms: items whose prism shots agree share one,
// except across prism surveys (an item's "survey"), which set the prisms up anew.
#include <gtest/gtest.h>

#include <cmath>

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

// The prism means a frame keeps carry all that its fit used: the frame from two datasets' means
// pooled is the frame fitted to every shot of both (a least-squares fit sees the shots only
// through each prism's sum), to the round-off of millimetre shots.
TEST(RoverFrames, PooledPrismMeansGiveTheFitToEveryShot) {
  io::Dataset a = dataset({{"a", ""}, {"b", ""}}, Vec3d::Zero()), b = dataset({{"c", ""}, {"d", ""}, {"e", ""}}, Vec3d::Zero());
  // Shots scattered by a few millimetres, differently in each dataset and item.
  double s = 0.37;
  const auto scatter = [&](io::Dataset& ds) {
    for (auto& it : ds.items) {
      for (auto& shot : it.shots) {
        for (int i = 0; i < 3; ++i) shot.xyz_in_station[i] += 0.002 * std::sin(s += 1.9);
      }
    }
  };
  scatter(a);
  scatter(b);
  const RoverFrames fa = rover_frames(a), fb = rover_frames(b);
  ASSERT_EQ(fa.frames.size(), 1u);
  ASSERT_EQ(fb.frames.size(), 1u);
  ASSERT_EQ(fa.frames[0].prisms.size(), 4u);
  EXPECT_EQ(fa.frames[0].prisms[2].shots, 2);
  // Each frame from its own means is the frame fitted to its shots.
  const auto own = frame_from_prism_means(a.prisms_cad, fa.frames[0].prisms);
  ASSERT_TRUE(own);
  EXPECT_LT((own->translation - fa.frames[0].rover_from_station.translation).norm(), 1e-12);
  // Pooled: as if one dataset had every shot.
  io::Dataset all = a;
  for (const auto& it : b.items) all.items.push_back(it);
  const RoverFrames fall = rover_frames(all);
  ASSERT_EQ(fall.frames.size(), 1u);
  const auto pooled = frame_from_prism_means(a.prisms_cad, pool_prism_means(fa.frames[0].prisms, fb.frames[0].prisms));
  ASSERT_TRUE(pooled);
  EXPECT_LT((pooled->translation - fall.frames[0].rover_from_station.translation).norm(), 1e-12);
  EXPECT_LT((pooled->rotation - fall.frames[0].rover_from_station.rotation).norm(), 1e-12);
  // And it is not either dataset's own frame (the test can fail).
  EXPECT_GT((pooled->translation - fa.frames[0].rover_from_station.translation).norm(), 1e-5);
  // A prism index outside the CAD list, or collinear prisms, give no frame.
  EXPECT_FALSE(frame_from_prism_means(a.prisms_cad, {{7, Vec3d::Zero(), 3}, {0, Vec3d::Zero(), 3}, {1, Vec3d::Zero(), 3}}));
  EXPECT_FALSE(frame_from_prism_means(a.prisms_cad, {{0, Vec3d(0, 0, 0), 3}, {1, Vec3d(1, 0, 0), 3}, {2, Vec3d(2, 0, 0), 3}}));
}

}  // namespace
}  // namespace mastsim::calib
