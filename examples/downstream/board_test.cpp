// Image-in-the-loop tests of OpenCV's dot-grid detector against mastsim's truth.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>

#include "camera/camera_model.hpp"
#include "testing/testing.hpp"

using namespace mastsim::testing;

// The README's test, as written there: the inner_centre board, 3.9 m away, in a 320 x 240
// window of the left Navcam; its 100 dots found by cv::findCirclesGrid. Blob centroids of 8 px
// dots are off by edge quantisation and blur, about 0.1-0.2 px; half a pixel would be a detector
// that is wrong, not one that is rough.
TEST(MyDetector, FindsTheBoardDots) {
  ViewSpec spec;  // a camera of the default scene's rig at pan and tilt (rad), 4 spp
  spec.pan = -0.4;
  spec.tilt = -0.2;
  spec.window = window_around(default_renderer().full_model(spec), {745, 387}, 320, 240);
  const View view = render_view(spec);  // image, depth, ids, exact model, truth
  std::vector<uint8_t> dn(view.dn().begin(), view.dn().end());  // 8-bit DN
  std::vector<cv::Point2f> found;
  const cv::Mat image(view.height(), view.width(), CV_8UC1, dn.data());
  ASSERT_TRUE(cv::findCirclesGrid(image, {10, 10}, found));
  std::vector<mastsim::camera::Vec2d> uv;
  for (const auto& p : found) uv.emplace_back(p.x, p.y);
  DetectionTolerance tolerance;  // matched within 2 px, none missed or spurious
  tolerance.max_rms_px = 0.5;
  EXPECT_DETECTIONS_MATCH_TRUTH(uv, view.visible("inner_centre/", "dot"), tolerance);
}

// The depth image against the truth: the dot's nearest pixel, along its ray at the rendered
// range, lies within half a pixel of the dot's centre on the board: 0.5 px at 3.9 m through a
// 1280 px focal length is 1.5 mm (2.1 mm on the diagonal), bounded at 3 mm.
TEST(MyDepth, DotDepthIsOnTheBoard) {
  ViewSpec spec;  // a camera of the default scene's rig at pan and tilt (rad), 4 spp
  spec.pan = -0.4;
  spec.tilt = -0.2;
  spec.window = window_around(default_renderer().full_model(spec), {745, 387}, 320, 240);
  const View view = render_view(spec);
  const auto& dot = *view.feature("inner_centre/dot/5/5");
  const int x = static_cast<int>(std::lround(dot.uv.x())), y = static_cast<int>(std::lround(dot.uv.y()));
  const auto ray = mastsim::camera::unproject(view.model, {x, y});
  ASSERT_TRUE(ray);
  const mastsim::geometry::Vec3d point = ray->origin + view.depth_at(x, y) * ray->direction;
  EXPECT_POINT_NEAR(point, dot.feature.xyz, 0.003);
  EXPECT_THAT(point, PointWithin(dot.feature.xyz, 0.003));  // the same as a GoogleMock matcher
}

// Not a user's test: the package's own check that a program linking it loads the installed
// OpenImageIO module (found on the run path mastsimConfig.cmake sets), not a build tree's.
TEST(InstalledPackage, ImageModuleComesFromThePrefix) {
  const auto dir = std::filesystem::path(::testing::TempDir()) / "downstream_view";
  ViewSpec tiny;
  tiny.window = Window{0, 0, 32, 24};
  render_view(tiny).write(dir);  // loads the module
  std::ifstream maps("/proc/self/maps");
  std::string line, loaded;
  while (std::getline(maps, line)) {
    if (line.find("libmastsim_oiio.so") != std::string::npos) loaded = line.substr(line.find('/'));
  }
  ASSERT_FALSE(loaded.empty()) << "libmastsim_oiio.so is not mapped";
  EXPECT_EQ(std::filesystem::canonical(loaded), std::filesystem::canonical(MASTSIM_EXPECTED_OIIO_MODULE));
}
