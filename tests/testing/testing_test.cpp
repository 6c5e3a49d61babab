// The GoogleTest helpers (testing/): views rendered with truth, and each assertion passing on the
// truth and failing, with a message that says what was off, by how much and where, on a
// perturbed input (gtest-spi.h captures the failure and its text).
#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "geometry/rotation.hpp"
#include "io/image_io.hpp"
#include "testing/testing.hpp"

namespace mastsim::testing {
namespace {

// The inner_centre board (3.9 m away) in a 320 x 240 window of the left Navcam at pan -0.4 rad,
// tilt -0.2 rad: all 100 dots visible, 16 px apart, about 8 px across.
constexpr const char* kBoard = "inner_centre";
ViewSpec board_spec() {
  ViewSpec s;
  s.camera = "navcam_left";
  s.pan = -0.4;
  s.tilt = -0.2;
  s.window = window_around(default_renderer().full_model(s), {745, 387}, 320, 240);
  return s;
}

const View& board_view() {
  static const View v = render_view(board_spec());
  return v;
}

// Dark blobs (dots) as connected components below half the board's white level, with their
// centroid: a plain detector, independent of the truth.
std::vector<camera::Vec2d> dark_blobs(const View& v, int min_area, int max_area) {
  const int w = v.width(), h = v.height();
  const int white = *std::max_element(v.dn().begin(), v.dn().end());
  const int threshold = white / 3;
  std::vector<char> seen(v.dn().size(), 0);
  std::vector<camera::Vec2d> out;
  std::vector<int> stack;
  for (int start = 0; start < w * h; ++start) {
    if (seen[start] || v.dn()[start] >= threshold || v.frame.ids[start] == 0) continue;
    const uint16_t id = v.frame.ids[start];
    double sx = 0, sy = 0;
    int area = 0;
    bool touches_edge = false;
    stack = {start};
    seen[start] = 1;
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      const int x = i % w, y = i / w;
      sx += x, sy += y, ++area;
      touches_edge |= x == 0 || y == 0 || x == w - 1 || y == h - 1;
      for (const auto& [dx, dy] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const int nx = x + dx, ny = y + dy;
        if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
        const int j = ny * w + nx;
        if (!seen[j] && v.dn()[j] < threshold && v.frame.ids[j] == id) {
          seen[j] = 1;
          stack.push_back(j);
        }
      }
    }
    if (!touches_edge && area >= min_area && area <= max_area) out.emplace_back(sx / area, sy / area);
  }
  return out;
}

TEST(TestingView, WindowIsTheSubframeOfTheFullFrame) {
  const View& v = board_view();
  EXPECT_EQ(v.width(), 320);
  EXPECT_EQ(v.height(), 240);
  EXPECT_EQ(v.dn().size(), 320u * 240u);
  EXPECT_EQ(v.frame.depth.size(), v.dn().size());
  EXPECT_EQ(v.frame.ids.size(), v.dn().size());
  const Window& win = *v.spec.window;
  const camera::CameraModel expected = camera::subframe(v.full_model, win.x0, win.y0, 320, 240);
  EXPECT_EQ(camera::format_model(v.model), camera::format_model(expected));
  EXPECT_EQ(v.visible(std::string(kBoard) + "/", "dot").size(), 100u);
  // A visible dot's truth is its projection through the view's model.
  const render::FeatureTruth* f = v.feature(std::string(kBoard) + "/dot/4/5");
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(f->uv, *camera::project(v.model, f->feature.xyz));
  EXPECT_EQ(v.feature("no/such/feature"), nullptr);
}

TEST(TestingView, SameSpecAndSeedGiveTheSameBytes) {
  const View again = render_view(board_spec());
  EXPECT_EQ(again.dn(), board_view().dn());
  EXPECT_EQ(again.frame.depth, board_view().frame.depth);
  EXPECT_EQ(again.frame.ids, board_view().frame.ids);
  ViewSpec other = board_spec();
  other.seed = 2;
  EXPECT_NE(render_view(other).dn(), board_view().dn());  // sensor noise is seeded
}

TEST(TestingView, BadWindowIsRefused) {
  ViewSpec s = board_spec();
  s.window = Window{900, 700, 320, 240};
  EXPECT_THROW(render_view(s), std::invalid_argument);
}

TEST(TestingView, WriteOnlyWhenAsked) {
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / "mastsim_testing_write";
  std::filesystem::remove_all(dir);
  board_view().write(dir);
  for (const char* f : {"image.png", "depth.exr", "ids.png", "camera.cahvor", "truth.csv"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / f)) << f;
  }
  EXPECT_EQ(io::read_image_u16(dir / "image.png").data, board_view().dn());
  EXPECT_EQ(camera::format_model(camera::read_model_file(dir / "camera.cahvor")), camera::format_model(board_view().model));
}

TEST(TestingAssertions, PixelNearFeature) {
  const std::string id = std::string(kBoard) + "/dot/2/3";
  const camera::Vec2d uv = board_view().feature(id)->uv;
  EXPECT_PIXEL_NEAR_FEATURE(board_view(), id, uv, 1e-9);
  // 0.6 px right and 0.8 px down: 1 px off, twice the tolerance.
  EXPECT_NONFATAL_FAILURE(EXPECT_PIXEL_NEAR_FEATURE(board_view(), id, uv + camera::Vec2d(0.6, 0.8), 0.5),
                          "px from the projection");
  EXPECT_NONFATAL_FAILURE(EXPECT_PIXEL_NEAR_FEATURE(board_view(), id, uv + camera::Vec2d(0.6, 0.8), 0.5),
                          "is 1 px from the projection");
  EXPECT_NONFATAL_FAILURE(EXPECT_PIXEL_NEAR_FEATURE(board_view(), id, uv + camera::Vec2d(0.6, 0.8), 0.5),
                          "inner_centre/dot/2/3 (tolerance 0.5 px): off by (0.6, 0.8) px");
  EXPECT_NONFATAL_FAILURE(EXPECT_PIXEL_NEAR_FEATURE(board_view(), "board9/dot/0/0", uv, 0.5),
                          "the scene has no feature \"board9/dot/0/0\"");
  EXPECT_FATAL_FAILURE(ASSERT_PIXEL_NEAR_FEATURE(board_view(), "inner_centre/dot/2/3", camera::Vec2d(0, 0), 0.5),
                       "inner_centre/dot/2/3");
}

// The rendered dots where the truth says: the plain detector's centroids against the truth.
// 0.25 px rms: a dark-pixel centroid of an 8 px dot quantises its edge (about 0.1 px), and
// perspective moves an ellipse's centroid off the projected centre by a few hundredths here.
constexpr double kCentroidRmsPx = 0.25;

TEST(TestingAssertions, DetectionsMatchTruth) {
  const std::vector<render::FeatureTruth> dots = board_view().visible(std::string(kBoard) + "/", "dot");
  // Dots are about 50 px in area; the tag's dark cells merge into larger or smaller blobs.
  const std::vector<camera::Vec2d> found = dark_blobs(board_view(), 20, 120);
  DetectionTolerance tol;
  tol.match_radius_px = 2;
  tol.max_rms_px = kCentroidRmsPx;
  tol.max_spurious = 4;  // the tag's cells
  EXPECT_DETECTIONS_MATCH_TRUTH(found, dots, tol);
  const DetectionReport r = match_detections(found, dots, tol.match_radius_px);
  EXPECT_EQ(r.matched.size(), 100u);
  RecordProperty("centroid_rms_px", std::to_string(r.rms_px));

  std::vector<camera::Vec2d> exact;
  for (const auto& t : dots) exact.push_back(t.uv);
  tol.max_spurious = 0;
  EXPECT_DETECTIONS_MATCH_TRUTH(exact, dots, tol);
  // Three dots missed, two spurious detections, one dot 1.5 px off (still matched).
  std::vector<camera::Vec2d> bad(exact.begin() + 3, exact.end());
  bad.push_back({5, 5});
  bad.push_back({300, 7});
  bad[10] += camera::Vec2d(1.5, 0);
  EXPECT_NONFATAL_FAILURE(EXPECT_DETECTIONS_MATCH_TRUTH(bad, dots, tol), "missed 3 (allowed 0), spurious 2 (allowed 0)");
  EXPECT_NONFATAL_FAILURE(EXPECT_DETECTIONS_MATCH_TRUTH(bad, dots, tol), dots[0].feature.id);
  EXPECT_NONFATAL_FAILURE(EXPECT_DETECTIONS_MATCH_TRUTH(bad, dots, tol), "detection 97 at (5, 5)");
  tol.max_missed = 3;
  tol.max_spurious = 2;
  tol.max_rms_px = 0.1;  // 1.5 px on one of 97: rms 0.152 px
  EXPECT_NONFATAL_FAILURE(EXPECT_DETECTIONS_MATCH_TRUTH(bad, dots, tol), "rms 0.1523 px (allowed 0.1)");
  EXPECT_NONFATAL_FAILURE(EXPECT_DETECTIONS_MATCH_TRUTH(bad, dots, tol),
                          dots[13].feature.id + " at " );
  EXPECT_NONFATAL_FAILURE(EXPECT_DETECTIONS_MATCH_TRUTH(bad, dots, tol), "off by 1.5 px (1.5, 0)");
}

TEST(TestingAssertions, PoseNear) {
  const scenes::Board& b = default_renderer().scene().boards.at(5);
  ASSERT_EQ(b.name, kBoard);
  const geometry::Rigid3 truth = b.site_from_board;
  EXPECT_POSE_NEAR(truth, truth, 0, 0);
  // 3 mm along x, 2 mrad about z.
  geometry::Rigid3 off = truth;
  off.translation += geometry::Vec3d(0.003, 0, 0);
  off.rotation = truth.rotation * geometry::rot_z(0.002);
  EXPECT_NONFATAL_FAILURE(EXPECT_POSE_NEAR(off, truth, 0.001, 0.01), "translation off by 0.003 m (0.003, 0, 0) (allowed 0.001 m)");
  EXPECT_NONFATAL_FAILURE(EXPECT_POSE_NEAR(off, truth, 0.01, 0.001), "rotation off by 0.002 rad");
  EXPECT_NONFATAL_FAILURE(EXPECT_POSE_NEAR(off, truth, 0.01, 0.001), "about the axis (0, 0, 1) of the true frame");
}

// The rendered depth where the truth says: the point at a dot's nearest pixel centre, along
// that pixel's ray at the rendered range, lies on the board within the half-pixel offset from
// the dot's centre: 0.5 px × 3.9 m / 1280 px ≈ 1.5 mm (√2 for the diagonal), bounded at 3 mm.
constexpr double kDepthPointM = 0.003;

TEST(TestingAssertions, PointNear) {
  const render::FeatureTruth& t = *board_view().feature(std::string(kBoard) + "/dot/5/5");
  const int x = static_cast<int>(std::lround(t.uv.x())), y = static_cast<int>(std::lround(t.uv.y()));
  const auto ray = camera::unproject(board_view().model, camera::Vec2d(x, y));
  ASSERT_TRUE(ray);
  const geometry::Vec3d p = ray->origin + ray->direction * board_view().depth_at(x, y);
  EXPECT_POINT_NEAR(p, t.feature.xyz, kDepthPointM);
  EXPECT_NONFATAL_FAILURE(EXPECT_POINT_NEAR(p + geometry::Vec3d(0, 0.01, 0), t.feature.xyz, kDepthPointM),
                          "m from the truth");
  EXPECT_NONFATAL_FAILURE(EXPECT_POINT_NEAR(t.feature.xyz + geometry::Vec3d(0, 0.01, 0), t.feature.xyz, kDepthPointM),
                          "is 0.01 m from the truth");
  EXPECT_NONFATAL_FAILURE(EXPECT_POINT_NEAR(t.feature.xyz + geometry::Vec3d(0, 0.01, 0), t.feature.xyz, kDepthPointM),
                          "(allowed 0.003 m): off by (0, 0.01, 0)");
}

TEST(TestingAssertions, ImageMatchesGolden) {
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / "mastsim_testing_golden";
  std::filesystem::remove_all(dir);
  const std::filesystem::path golden = dir / "board.png";
  write_golden(board_view(), golden);
  // The same spec and seed: the same bytes, so a zero tolerance holds.
  EXPECT_IMAGE_MATCHES_GOLDEN(render_view(board_spec()), golden, GoldenTolerance{});

  // 1000 pixels (1.3 %) brighter by 20 DN, one of them by 40 DN.
  View changed = board_view();
  for (size_t i = 0; i < 1000; ++i) changed.frame.image.dn[i * 50] = static_cast<uint16_t>(changed.dn()[i * 50] + 20);
  changed.frame.image.dn[120 * 320 + 200] = static_cast<uint16_t>(board_view().dn()[120 * 320 + 200] + 40);
  GoldenTolerance tol;
  tol.changed_dn = 2;
  tol.max_changed_share = 0.01;
  tol.max_dn = 50;
  tol.diff_path = dir / "board.diff.png";
  EXPECT_NONFATAL_FAILURE(EXPECT_IMAGE_MATCHES_GOLDEN(changed, golden, tol),
                          "1.302 % of 76800 pixels changed by more than 2 DN (allowed 1 %)");
  ASSERT_TRUE(std::filesystem::exists(tol.diff_path));
  const io::ImageU16 diff = io::read_image_u16(tol.diff_path);
  EXPECT_EQ(diff.data[0], 128 + 127 * 20 / 40);
  EXPECT_EQ(diff.data[120 * 320 + 200], 255);
  EXPECT_EQ(diff.data[1], 0);
  tol.max_changed_share = 0.02;
  tol.max_dn = 30;
  EXPECT_NONFATAL_FAILURE(EXPECT_IMAGE_MATCHES_GOLDEN(changed, golden, tol), "max |difference| 40 DN at (200, 120)");
  EXPECT_NONFATAL_FAILURE(EXPECT_IMAGE_MATCHES_GOLDEN(changed, golden, tol), "(allowed 30 DN)");
  EXPECT_NONFATAL_FAILURE(EXPECT_IMAGE_MATCHES_GOLDEN(changed, golden, tol), "diff image written to");
  tol.max_dn = 40;
  EXPECT_IMAGE_MATCHES_GOLDEN(changed, golden, tol);

  ViewSpec small = board_spec();
  small.window->width = 160;
  EXPECT_NONFATAL_FAILURE(EXPECT_IMAGE_MATCHES_GOLDEN(render_view(small), golden, tol), "image is 160 x 240, golden");
  EXPECT_NONFATAL_FAILURE(EXPECT_IMAGE_MATCHES_GOLDEN(board_view(), dir / "missing.png", tol), "does not exist");
}

TEST_F(ViewTest, FixtureRendersTheDefaultScene) {
  ViewSpec s = board_spec();
  s.window = Window{0, 0, 64, 48};
  const View v = render(s);
  EXPECT_EQ(v.width(), 64);
  EXPECT_EQ(v.height(), 48);
  EXPECT_EQ(renderer().scene().name, "rocky8-default");
}

}  // namespace
}  // namespace mastsim::testing

namespace mastsim::testing {
namespace {

// A scene file, and the repository's golden render of it (golden/cahv, made by `mastsim render`
// with auto-exposure, 9 spp, seed 3: scripts/regenerate-golden.sh). Not byte for byte: the
// Renderer builds its Embree world around the camera's centre at pan 0, tilt 0, the CLI around
// the view's own, and float geometry rounds differently in the two frames, moving a few edge
// samples (measured: 1 pixel of 19200, by 1 DN). Allowed: 0.1 % of the pixels, 2 DN.
constexpr double kWorldOriginChangedShare = 1e-3;
constexpr int kWorldOriginMaxDn = 2;

TEST(TestingGolden, SceneFileViewMatchesTheCliGoldenRender) {
  const Renderer scene(std::filesystem::path(MASTSIM_SOURCE_DIR) / "golden" / "scene.json");
  render::RenderOptions cli;
  cli.spp = 9;
  cli.seed = 3;
  cli.auto_exposure.enabled = true;
  ViewSpec spec;
  spec.camera = "mast_cahv";
  spec.tilt = -0.35;
  const View v = scene.render(spec, cli);
  GoldenTolerance tol;
  tol.max_changed_share = kWorldOriginChangedShare;
  tol.max_dn = kWorldOriginMaxDn;
  EXPECT_IMAGE_MATCHES_GOLDEN(v, std::filesystem::path(MASTSIM_SOURCE_DIR) / "golden/cahv/image.png", tol);
  // The truth is the CLI's: the same model, so the same projections.
  EXPECT_EQ(camera::format_model(v.model),
            camera::format_model(camera::read_model_file(std::filesystem::path(MASTSIM_SOURCE_DIR) / "golden/cahv/camera.cahvor")));
}

}  // namespace
}  // namespace mastsim::testing

namespace mastsim::testing {
namespace {

// The matchers (testing/matchers.hpp) say the same as the assertions they wrap.
TEST(TestingMatchers, PassOnTruthAndExplainFailures) {
  const std::string id = std::string(kBoard) + "/dot/2/3";
  const camera::Vec2d uv = board_view().feature(id)->uv;
  EXPECT_THAT(uv, NearFeature(board_view(), id, 1e-9));
  EXPECT_THAT(uv + camera::Vec2d(0.6, 0.8), ::testing::Not(NearFeature(board_view(), id, 0.5)));
  EXPECT_NONFATAL_FAILURE(EXPECT_THAT(uv + camera::Vec2d(0.6, 0.8), NearFeature(board_view(), id, 0.5)),
                          "is within 0.5 px of inner_centre/dot/2/3");
  EXPECT_NONFATAL_FAILURE(EXPECT_THAT(uv + camera::Vec2d(0.6, 0.8), NearFeature(board_view(), id, 0.5)),
                          "off by (0.6, 0.8) px");

  const std::vector<render::FeatureTruth> dots = board_view().visible(std::string(kBoard) + "/", "dot");
  std::vector<camera::Vec2d> exact;
  for (const auto& t : dots) exact.push_back(t.uv);
  EXPECT_THAT(exact, MatchTruth(dots, DetectionTolerance{}));
  const std::vector<camera::Vec2d> fewer(exact.begin() + 1, exact.end());
  EXPECT_NONFATAL_FAILURE(EXPECT_THAT(fewer, MatchTruth(dots, DetectionTolerance{})), "missed 1 (allowed 0)");

  const geometry::Rigid3 truth = default_renderer().scene().boards.at(5).site_from_board;
  geometry::Rigid3 off = truth;
  off.translation.z() += 0.004;
  EXPECT_THAT(off, PoseWithin(truth, 0.005, 0));
  EXPECT_NONFATAL_FAILURE(EXPECT_THAT(off, PoseWithin(truth, 0.001, 0)), "translation off by 0.004 m (0, 0, 0.004)");
  EXPECT_THAT(off.translation, PointWithin(truth.translation, 0.005));
  EXPECT_NONFATAL_FAILURE(EXPECT_THAT(off.translation, PointWithin(truth.translation, 0.001)),
                          "is 0.004 m from the truth");
}

}  // namespace
}  // namespace mastsim::testing
