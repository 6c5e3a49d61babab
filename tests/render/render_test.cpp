// Scenes with analytic answers: the depth of a plane, and the centroid of a projected dot.
#include <gtest/gtest.h>

#include <Eigen/LU>

#include "camera/cahv.hpp"
#include "render/renderer.hpp"
#include "render/truth.hpp"
#include "scenes/scene.hpp"

namespace mastsim::render {
namespace {

// One ideal body-mounted camera (no imperfections: an exact CAHV or CAHVOR), no terrain, no
// rover body or prisms; one board.
std::string scene_json(const std::string& kind, const std::string& board, int w = 160, int h = 120) {
  return R"({"mastsim_scene": 1, "name": "analytic",
    "lighting": {"sun_azimuth_deg": 180, "sun_elevation_deg": 30, "sky_ambient": 0.3},
    "rover": {"body": false, "prisms_m": [],
      "cameras": [{"name": "cam", "mount": "body", "kind": ")" + kind + R"(", "width": )" + std::to_string(w) +
         R"(, "height": )" + std::to_string(h) + R"(, "focal_mm": 6, "pixel_um": 20, "position_m": [0, 0, -1],
         "imperfect": false, "distortion_px": 4}]},
    "boards": [)" + board + "]}";
}

scenes::Scene parse(const std::string& json) { return scenes::parse_scene(json, "test scene", "."); }

RenderOptions noise_free(int spp = 16) {
  RenderOptions o;
  o.spp = spp;
  o.sensor.noise = false;
  o.sensor.bits = 16;
  return o;
}

TEST(Render, PlaneDepthIsTheAnalyticRange) {
  // A 7 m board 5 m ahead, turned 20° about the vertical: every pixel sees it.
  const scenes::Scene scene = parse(scene_json("CAHVOR",
      R"({"name": "wall", "position_m": [5, 0, -1], "face_toward_m": [0.3, -1.71, -1], "rows": 2, "cols": 2,
          "spacing_m": 3, "dot_diameter_m": 0.05, "margin_m": 2})"));
  const camera::CameraModel m = scene.camera_in_site("cam", 0, 0);
  const World world(scene, m.c());
  const Frame f = render_frame(world, m, noise_free(1));
  const scenes::Board& b = scene.boards[0];
  const Vec3d n = b.site_from_board.rotation.col(2), p0 = b.site_from_board.translation;
  double worst = 0;
  for (int y = 0; y < f.height; ++y) {
    for (int x = 0; x < f.width; ++x) {
      const auto ray = camera::unproject(m, camera::Vec2d(x, y));
      ASSERT_TRUE(ray);
      const double t = n.dot(p0 - ray->origin) / n.dot(ray->direction);
      const float d = f.depth[static_cast<size_t>(y) * f.width + x];
      worst = std::max(worst, std::abs(d - t) / t);
      ASSERT_EQ(f.ids[static_cast<size_t>(y) * f.width + x], world.object(0).id);
    }
  }
  // float32 storage of the range: 6e-8 relative; the acceptance bound is 1e-5.
  EXPECT_LT(worst, 1e-5);
  RecordProperty("worst_relative_depth", std::to_string(worst));
}

// The centre of the ellipse that a circle of radius r at (a0, b0) on the plane
// X = c + a·e1 + b·e2 projects to through CAHV m: the image conic of the circle under the
// plane-to-image homography, and its centre (= the ellipse's area centroid).
camera::Vec2d ellipse_centre(const camera::Cahv<double>& m, const Vec3d& c, const Vec3d& e1, const Vec3d& e2,
                             double a0, double b0, double r) {
  Eigen::Matrix3d g;
  const Vec3d d = c - m.c;
  g << e1.dot(m.h), e2.dot(m.h), d.dot(m.h), e1.dot(m.v), e2.dot(m.v), d.dot(m.v), e1.dot(m.a), e2.dot(m.a), d.dot(m.a);
  Eigen::Matrix3d q;
  q << 1, 0, -a0, 0, 1, -b0, -a0, -b0, a0 * a0 + b0 * b0 - r * r;
  const Eigen::Matrix3d gi = g.inverse();
  const Eigen::Matrix3d ci = gi.transpose() * q * gi;
  return -ci.topLeftCorner<2, 2>().inverse() * ci.block<2, 1>(0, 2);
}

TEST(Render, DotCentroidIsTheProjectedEllipseCentre) {
  // 2 × 2 dots of 0.2 m at 3 m, the board turned and leaned so perspective moves the ellipse
  // centre away from the projection of the dot centre (by about 0.1 px here).
  const scenes::Scene scene = parse(scene_json("CAHV",
      R"({"name": "board", "position_m": [3, 0.1, -1.05], "face_toward_m": [0.3, -1.2, -1.6], "lean_deg": 25,
          "rows": 2, "cols": 2, "spacing_m": 0.32, "dot_diameter_m": 0.2, "margin_m": 0.5})", 240, 180));
  const camera::CameraModel m = scene.camera_in_site("cam", 0, 0);
  ASSERT_EQ(m.kind(), camera::ModelKind::cahv);
  const auto& cahv = std::get<camera::Cahv<double>>(m.params);
  const World world(scene, m.c());
  const Frame f = render_frame(world, m, noise_free(16));
  const scenes::Board& b = scene.boards[0];
  const Vec3d e1 = b.site_from_board.rotation.col(0), e2 = b.site_from_board.rotation.col(1);
  // The board is flat and lit evenly: white and dot radiance are constants.
  const Vec3d normal = -b.site_from_board.rotation.col(2);
  const double sun = std::max(0.0, normal.dot(scene.lighting.to_sun)) * scene.lighting.sun_irradiance;
  const double white = b.albedo * (sun + scene.lighting.sky_ambient);
  const double dark = b.dot_albedo * (sun + scene.lighting.sky_ambient);
  double worst = 0, bias = 0;
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 2; ++c) {
      const Vec3d dot = b.dot_in_board(r, c);
      const camera::Vec2d truth = ellipse_centre(cahv, b.site_from_board.translation, e1, e2, dot.x(), dot.y(),
                                                 b.dot_diameter / 2);
      const auto centre_proj = camera::project(m, b.site_from_board * dot);
      ASSERT_TRUE(centre_proj);
      bias = std::max(bias, (*centre_proj - truth).norm());
      // Coverage-weighted centroid over a window holding the dot and white board only.
      double sw = 0, sx = 0, sy = 0;
      const int half = 16;
      for (int y = static_cast<int>(truth.y()) - half; y <= static_cast<int>(truth.y()) + half; ++y) {
        for (int x = static_cast<int>(truth.x()) - half; x <= static_cast<int>(truth.x()) + half; ++x) {
          ASSERT_TRUE(x >= 0 && y >= 0 && x < f.width && y < f.height);
          const double cover = (white - f.radiance[static_cast<size_t>(y) * f.width + x]) / (white - dark);
          sw += cover;
          sx += cover * x;
          sy += cover * y;
        }
      }
      const camera::Vec2d centroid(sx / sw, sy / sw);
      worst = std::max(worst, (centroid - truth).norm());
    }
  }
  // The acceptance bound; stratified 4×4 sampling with 8×8 refinement on edge pixels leaves a few
  // thousandths of a pixel.
  EXPECT_LT(worst, 0.01);
  // And the test can tell the ellipse centre from the projected dot centre.
  EXPECT_GT(bias, 0.03);
  RecordProperty("worst_centroid_px", std::to_string(worst));
  RecordProperty("perspective_bias_px", std::to_string(bias));
  std::printf("dot centroid error %.4f px (perspective bias %.3f px)\n", worst, bias);
}

TEST(Render, HighSampleCountsStayWithinTheStratifier) {
  // spp 1024 uses a 32 × 32 grid, and edge refinement may not go finer.
  const scenes::Scene scene = parse(scene_json("CAHV",
      R"({"name": "b", "position_m": [3, 0, -1], "rows": 2, "cols": 2, "spacing_m": 0.3, "dot_diameter_m": 0.2,
          "margin_m": 0.5})", 24, 18));
  const camera::CameraModel m = scene.camera_in_site("cam", 0, 0);
  const World world(scene, m.c());
  for (const int spp : {300, 1024}) {
    const Frame f = render_frame(world, m, noise_free(spp));
    EXPECT_GT(f.refined_pixels, 0u);
    EXPECT_EQ(f.primary_rays, static_cast<uint64_t>(24 * 18 * (spp + 1) + f.refined_pixels * 32 * 32));
  }
}

TEST(Render, OutputDoesNotDependOnThreadCount) {
  const scenes::Scene scene = scenes::default_scene();
  camera::CameraModel m = scene.camera_in_site("hazcam_left", 0, 0);
  const World world(scene, m.c());
  RenderOptions one = noise_free(4);
  one.sensor.noise = true;
  one.threads = 1;
  RenderOptions two = one;
  two.threads = 2;
  const Frame a = render_frame(world, m, one), b = render_frame(world, m, two);
  EXPECT_EQ(a.image.dn, b.image.dn);
  EXPECT_EQ(a.radiance, b.radiance);
  EXPECT_EQ(a.ids, b.ids);
  EXPECT_EQ(std::memcmp(a.depth.data(), b.depth.data(), a.depth.size() * sizeof(float)), 0);
}

TEST(Truth, VisibilityFollowsOcclusionAndFacing) {
  const scenes::Scene scene = scenes::default_scene();
  const camera::CameraModel m = scene.camera_in_site("navcam_left", 0, -0.45);
  const World world(scene, m.c());
  const auto truth = feature_truth(world, m, scenes::scene_features(scene));
  int visible_dots = 0, hidden = 0;
  for (const auto& t : truth) {
    if (t.visible) {
      EXPECT_TRUE(t.in_frame);
      if (t.feature.kind == "dot") ++visible_dots;
      // A visible feature: the ray through its pixel hits (nearly) the feature itself.
      EXPECT_FALSE(occluded(world, m.c(), t.feature.xyz));
    } else if (t.in_frame) {
      ++hidden;
    }
  }
  EXPECT_GT(visible_dots, 100);
  // And some in-frame features are hidden: brick back corners, tapes facing away.
  EXPECT_GT(hidden, 0);
}

}  // namespace
}  // namespace mastsim::render
