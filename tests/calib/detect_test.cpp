// calib/detect: boards rendered in-process through exact CAHVOR cameras, detections scored
// against the renderer's feature truth (the detector itself never sees the truth).
#include "calib/detect.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <utility>
#include <string>

#include "render/renderer.hpp"
#include "render/truth.hpp"
#include "scenes/scene.hpp"

namespace mastsim::calib {
namespace {

// One ideal body-mounted CAHVOR camera (f = 800 px, 640 × 480), no terrain, rover body or
// prisms; one board given as JSON.
std::string scene_json(const std::string& board) {
  return R"({"mastsim_scene": 1, "name": "detect",
    "lighting": {"sun_azimuth_deg": 180, "sun_elevation_deg": 30, "sky_ambient": 0.3},
    "rover": {"body": false, "prisms_m": [],
      "cameras": [{"name": "cam", "mount": "body", "kind": "CAHVOR", "width": 640, "height": 480,
         "focal_mm": 8, "pixel_um": 10, "position_m": [0, 0, -1], "imperfect": false, "distortion_px": 4}]},
    "boards": [)" + board + "]}";
}

struct Shot {
  scenes::Scene scene;
  cv::Mat image;
  std::map<std::string, render::FeatureTruth> truth;  // by feature id
};

Shot render_board(const std::string& board, bool noise) {
  Shot s{scenes::parse_scene(scene_json(board), "test scene", "."), {}, {}};
  const camera::CameraModel m = s.scene.camera_in_site("cam", 0, 0);
  const render::World world(s.scene, m.c());
  render::RenderOptions o;
  o.spp = 16;
  o.threads = 2;
  if (!noise) {
    o.sensor.noise = false;
    o.sensor.bits = 16;
  }
  const render::Frame f = render::render_frame(world, m, o);
  s.image = cv::Mat(f.height, f.width, CV_16UC1);
  for (int y = 0; y < f.height; ++y) {
    for (int x = 0; x < f.width; ++x) s.image.at<uint16_t>(y, x) = f.image.dn[static_cast<size_t>(y) * f.width + x];
  }
  for (const auto& t : render::feature_truth(world, m, scenes::scene_features(s.scene))) s.truth[t.feature.id] = t;
  return s;
}

BoardLayout layout_of(const scenes::Board& b) {
  return {b.rows, b.cols, b.spacing, b.dot_diameter, b.margin, b.tag_size};
}

struct DetectionScore {
  int visible = 0, found = 0, found_visible = 0;
  double rms = 0, max = 0, rms_raw = 0, max_raw = 0;
};

// Scores the one detection against truth; every detected dot must be a visible truth dot.
DetectionScore score(const Shot& s, const BoardDetection& d, const std::string& label) {
  DetectionScore sc;
  const std::string prefix = s.scene.boards[0].name + "/";  // feature ids: <board name>/dot/<row>/<col>
  for (const auto& [id, t] : s.truth) {
    if (t.feature.kind == "dot" && t.visible) ++sc.visible;
  }
  double s2 = 0, s2r = 0;
  for (const DotDetection& dot : d.dots) {
    const std::string id = prefix + "dot/" + std::to_string(dot.row) + "/" + std::to_string(dot.col);
    const auto it = s.truth.find(id);
    EXPECT_NE(it, s.truth.end()) << id;
    if (it == s.truth.end()) continue;
    EXPECT_TRUE(it->second.visible) << label << ": detected a dot the truth calls not visible: " << id;
    ++sc.found;
    if (it->second.visible) ++sc.found_visible;
    const double e = (dot.uv - it->second.uv).norm(), er = (dot.centroid - it->second.uv).norm();
    if (e > 0.05) std::printf("  %s: error %.3f px (raw %.3f), area %.1f px\n", id.c_str(), e, er, dot.area_px);
    s2 += e * e;
    s2r += er * er;
    sc.max = std::max(sc.max, e);
    sc.max_raw = std::max(sc.max_raw, er);
  }
  if (sc.found > 0) {
    sc.rms = std::sqrt(s2 / sc.found);
    sc.rms_raw = std::sqrt(s2r / sc.found);
  }
  std::printf("%-22s visible %3d found %3d rejected %3zu | corrected rms %.4f max %.4f | raw rms %.4f max %.4f px\n",
              label.c_str(), sc.visible, sc.found, d.rejected.size(), sc.rms, sc.max, sc.rms_raw, sc.max_raw);
  return sc;
}

const BoardDetection* only_board(const std::vector<BoardDetection>& all) {
  EXPECT_EQ(all.size(), 1u);
  return all.size() == 1 ? &all[0] : nullptr;
}

// Noise-free bounds: rms 0.05 px, max 0.15 px. The renderer's stratified 16 spp with 8 × 8 edge
// refinement leaves a few thousandths of a pixel in a dot's coverage centroid (render_test
// DotCentroidIsTheProjectedEllipseCentre), 16-bit DN quantisation is negligible; what remains
// is the detector's own: the light level L taken from a ring of pixels, the support disc cutting
// through partially covered pixels of the faint antialiased fringe, and the perspective
// correction using one board-wide homography for a camera with 4 px of CAHVOR distortion (its
// second-order effect over one dot is ~1e-3 px).
void expect_accurate(const DetectionScore& sc, double rms, double max) {
  EXPECT_EQ(sc.found_visible, sc.visible);
  EXPECT_LT(sc.rms, rms);
  EXPECT_LT(sc.max, max);
}

TEST(DetectBoards, FrontalBoard) {
  const Shot s = render_board(R"({"name": "b", "position_m": [1.2, 0.02, -1.03], "face_toward_m": [0, 0, -1], "tag_id": 7})",
                              false);
  const auto all = detect_boards(s.image, layout_of(s.scene.boards[0]));
  const BoardDetection* d = only_board(all);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->tag_id, 7);
  EXPECT_EQ(d->dots.size(), 100u);
  for (const auto& r : d->rejected) ADD_FAILURE() << r;
  // Tag corners against truth (tag_corner features are clockwise from the top-left; the
  // detector's order is bottom-left, bottom-right, top-right, top-left).
  const int to_truth[4] = {3, 2, 1, 0};
  for (int k = 0; k < 4; ++k) {
    const auto& t = s.truth.at(s.scene.boards[0].name + "/tag_corner/" + std::to_string(to_truth[k]));
    EXPECT_LT((d->tag_corners[static_cast<size_t>(k)] - t.uv).norm(), 0.5) << "corner " << k;
  }
  expect_accurate(score(s, *d, "frontal 1.2 m"), 0.05, 0.15);
}

TEST(DetectBoards, ObliqueCloseBoardAndPerspectiveCorrection) {
  // Turned 40° about the vertical and leaned back 15°, close: the perspective bias is large.
  const double a = 40 * std::numbers::pi / 180;
  char board[256];
  std::snprintf(board, sizeof board,
                R"({"name": "b", "position_m": [1.05, 0.0, -1.0], "face_toward_m": [%.6f, %.6f, -1.0], "lean_deg": 15})",
                1.05 - std::cos(a), std::sin(a));
  const Shot s = render_board(board, false);
  const auto all = detect_boards(s.image, layout_of(s.scene.boards[0]));
  const BoardDetection* d = only_board(all);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->tag_id, 0);
  for (const auto& r : d->rejected) ADD_FAILURE() << r;
  const DetectionScore sc = score(s, *d, "oblique 40° 1.05 m");
  expect_accurate(sc, 0.05, 0.15);
  // The correction matters here: the raw centroids are measurably worse.
  EXPECT_LT(sc.rms, 0.5 * sc.rms_raw);
}

TEST(DetectBoards, FarBoard) {
  const Shot s = render_board(R"({"name": "b", "position_m": [3.0, 0.3, -1.1], "face_toward_m": [0, 0, -1], "tag_id": 3})",
                              false);
  const auto all = detect_boards(s.image, layout_of(s.scene.boards[0]));
  const BoardDetection* d = only_board(all);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->tag_id, 3);
  for (const auto& r : d->rejected) ADD_FAILURE() << r;
  expect_accurate(score(s, *d, "far 3 m"), 0.05, 0.15);
}

TEST(DetectBoards, PartlyOutOfFrameRejectsWithReasons) {
  // The left third of the board is outside the image; the tag (bottom-right) is inside.
  const Shot s = render_board(R"({"name": "b", "position_m": [1.2, -0.33, -1.0], "face_toward_m": [0, -0.33, -1]})",
                              false);
  const auto all = detect_boards(s.image, layout_of(s.scene.boards[0]));
  const BoardDetection* d = only_board(all);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->dots.size() + d->rejected.size(), 100u);
  EXPECT_GT(d->rejected.size(), 10u);
  int outside = 0;
  for (const auto& r : d->rejected) {
    EXPECT_NE(r.find(": "), std::string::npos) << r;
    if (r.find("outside the image") != std::string::npos) ++outside;
  }
  EXPECT_GT(outside, 10);
  if (!d->rejected.empty()) std::printf("e.g. rejected \"%s\"\n", d->rejected.front().c_str());
  // No wrong ones: every detection is a visible dot, accurately placed.
  const DetectionScore sc = score(s, *d, "partly out of frame");
  EXPECT_GT(sc.found, 40);
  EXPECT_LT(sc.rms, 0.05);
  EXPECT_LT(sc.max, 0.15);
}

// The three poses with the default sensor (shot and read noise, 8-bit DN): rms below 0.15 px.
TEST(DetectBoards, SensorNoiseAtEachPose) {
  const double a = 40 * std::numbers::pi / 180;
  char oblique[256];
  std::snprintf(oblique, sizeof oblique,
                R"({"name": "b", "position_m": [1.05, 0.0, -1.0], "face_toward_m": [%.6f, %.6f, -1.0], "lean_deg": 15})",
                1.05 - std::cos(a), std::sin(a));
  const std::pair<std::string, std::string> poses[] = {
      {"noise, frontal 1.2 m", R"({"name": "b", "position_m": [1.2, 0.02, -1.03], "face_toward_m": [0, 0, -1]})"},
      {"noise, oblique 40°", oblique},
      {"noise, far 3 m", R"({"name": "b", "position_m": [3.0, 0.3, -1.1], "face_toward_m": [0, 0, -1]})"}};
  for (const auto& [label, board] : poses) {
    const Shot s = render_board(board, true);
    const auto all = detect_boards(s.image, layout_of(s.scene.boards[0]));
    const BoardDetection* d = only_board(all);
    ASSERT_TRUE(d) << label;
    EXPECT_EQ(d->tag_id, 0);
    for (const auto& r : d->rejected) ADD_FAILURE() << label << ": " << r;
    const DetectionScore sc = score(s, *d, label);
    EXPECT_EQ(sc.found_visible, sc.visible) << label;
    EXPECT_LT(sc.rms, 0.15) << label;
  }
}

TEST(DetectBoards, SensorNoiseTurnedBoard) {
  const double a = 25 * std::numbers::pi / 180;
  char board[256];
  std::snprintf(board, sizeof board,
                R"({"name": "b", "position_m": [1.5, 0.05, -1.0], "face_toward_m": [%.6f, %.6f, -1.0]})",
                1.5 - std::cos(a), 0.05 - std::sin(a));
  const Shot s = render_board(board, true);  // default sensor: shot and read noise, 8 bits
  const auto all = detect_boards(s.image, layout_of(s.scene.boards[0]));
  const BoardDetection* d = only_board(all);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->tag_id, 0);
  for (const auto& r : d->rejected) ADD_FAILURE() << r;
  expect_accurate(score(s, *d, "noise, 25° 1.5 m"), 0.15, 0.5);
}

TEST(DetectBoards, BlurredDotsAreRejected) {
  // A wide PSF (σ = 1.5 px): the dots are smeared, so none may pass as sharp.
  const std::string board = R"({"name": "b", "position_m": [1.5, 0.0, -1.0], "face_toward_m": [0, 0, -1]})";
  Shot s{scenes::parse_scene(scene_json(board), "test scene", "."), {}, {}};
  const camera::CameraModel m = s.scene.camera_in_site("cam", 0, 0);
  const render::World world(s.scene, m.c());
  render::RenderOptions o;
  o.threads = 2;
  o.sensor.noise = false;
  o.sensor.bits = 16;
  o.sensor.psf_sigma_px = 1.5;
  const render::Frame f = render::render_frame(world, m, o);
  cv::Mat image(f.height, f.width, CV_16UC1);
  std::copy(f.image.dn.begin(), f.image.dn.end(), image.ptr<uint16_t>(0));
  const auto all = detect_boards(image, layout_of(s.scene.boards[0]));
  ASSERT_EQ(all.size(), 1u);  // the tag survives this blur
  for (const BoardDetection& d : all) {
    EXPECT_TRUE(d.dots.empty()) << d.dots.size() << " blurred dots accepted";
    EXPECT_EQ(d.rejected.size(), 100u);
    int blurred = 0;
    for (const auto& r : d.rejected) {
      blurred += r.find("blurred") != std::string::npos;
      std::printf("  %s\n", r.c_str());
    }
    // Near the tag the reason is the blur; far from it, with no dot to refine the tag's
    // homography, the prediction may land off the dot and the reason is another one.
    EXPECT_GT(blurred, 50);
  }
  std::printf("blurred: %zu tags found\n", all.size());
}

TEST(DetectBoards, OccludedDotsAreRejectedAndTwoBoardsFound) {
  // A small 3 × 3 board (tag 5) in front of the main board (tag 0) hides part of it.
  const Shot s = render_board(
      R"({"name": "main", "position_m": [1.5, 0.0, -1.0], "face_toward_m": [0, 0, -1]}, )"
      R"({"name": "front", "position_m": [1.2, -0.08, -0.98], "face_toward_m": [0, 0, -1], "rows": 3, "cols": 3,
          "tag_id": 5, "margin_m": 0.09, "tag_size_m": 0.06})",
      false);
  const auto all = detect_boards(s.image, layout_of(s.scene.boards[0]));
  for (const auto& b : all) std::printf("tag %d: %zu dots\n", b.tag_id, b.dots.size());
  ASSERT_EQ(all.size(), 2u);
  const BoardDetection& d = all[0].tag_id == 0 ? all[0] : all[1];
  ASSERT_EQ(d.tag_id, 0);
  EXPECT_EQ((all[0].tag_id == 0 ? all[1] : all[0]).tag_id, 5);
  const DetectionScore sc = score(s, d, "main board, occluded");
  EXPECT_LT(sc.visible, 100);
  EXPECT_GT(sc.found, 40);
  EXPECT_LT(sc.rms, 0.05);
  EXPECT_LT(sc.max, 0.15);
  int occluded = 0;
  for (const auto& r : d.rejected) occluded += r.find("occluded") != std::string::npos || r.find("border") != std::string::npos;
  EXPECT_GT(occluded, 0);
  for (const auto& r : d.rejected) std::printf("  %s\n", r.c_str());
}

TEST(DetectBoards, ConicCentreOfAFrontalCircleIsItsImage) {
  Eigen::Matrix3d H;
  H << 800, 0, 320, 0, 800, 240, 0, 0, 1;
  const Eigen::Vector2d c = conic_centre(H, Eigen::Vector2d(0.1, -0.05), 0.0125);
  EXPECT_NEAR(c.x(), 400, 1e-9);
  EXPECT_NEAR(c.y(), 200, 1e-9);
}

TEST(DetectBoards, RejectsBadInput) {
  EXPECT_THROW(detect_boards(cv::Mat(10, 10, CV_32FC1), BoardLayout{}), std::invalid_argument);
  BoardLayout bad;
  bad.dot_diameter = 0.1;
  EXPECT_THROW(detect_boards(cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)), bad), std::invalid_argument);
  EXPECT_TRUE(detect_boards(cv::Mat(64, 64, CV_8UC1, cv::Scalar(200)), BoardLayout{}).empty());
}

}  // namespace
}  // namespace mastsim::calib
