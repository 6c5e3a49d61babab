#pragma once
// mastsim::testing: assertions against truth in GoogleTest's style (docs/testing.md). Each
// returns a ::testing::AssertionResult whose failure message says what was off, by how much and
// where; the EXPECT_/ASSERT_ macros below wrap them as GoogleTest's own assertions do. Tolerances
// are always explicit arguments: the caller names and justifies them.
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "camera/camera_model.hpp"
#include "geometry/rigid.hpp"
#include "render/truth.hpp"
#include "testing/view.hpp"

namespace mastsim::testing {

// A pixel position (a detection, a refined corner) against the truth projection of one feature of
// the view. Fails if the feature is unknown, does not project, or is farther than tolerance_px.
::testing::AssertionResult PixelNearFeature(const View& view, const std::string& feature_id, const camera::Vec2d& uv,
                                            double tolerance_px);

// Detections (unlabelled pixel positions) against truth features (usually view.visible(...)):
// each truth feature is paired with at most one detection within match_radius_px, closest pairs
// first (ties by index, so the result is deterministic).
struct DetectionTolerance {
  double match_radius_px = 2.0;  // a detection farther than this from every feature is spurious
  double max_rms_px = 0.5;       // rms error over the matched pairs
  int max_missed = 0;            // truth features without a detection
  int max_spurious = 0;          // detections without a feature
};
struct DetectionReport {
  struct Pair {
    size_t detection = 0, truth = 0;
    double error_px = 0;
  };
  std::vector<Pair> matched;          // in truth order
  std::vector<size_t> missed;         // indices into the truth
  std::vector<size_t> spurious;       // indices into the detections
  double rms_px = 0, max_px = 0;      // over the matched pairs (0 if none)
};
DetectionReport match_detections(const std::vector<camera::Vec2d>& detections,
                                 const std::vector<render::FeatureTruth>& truth, double match_radius_px);
::testing::AssertionResult DetectionsMatchTruth(const std::vector<camera::Vec2d>& detections,
                                                const std::vector<render::FeatureTruth>& truth,
                                                const DetectionTolerance& tolerance);

// An estimated pose against the true one (any frame pair, as long as both are the same):
// translation error |t_est - t_true| and rotation error angle(R_true^T R_est).
::testing::AssertionResult PoseNear(const geometry::Rigid3& estimate, const geometry::Rigid3& truth,
                                    double max_translation_m, double max_rotation_rad);
// An estimated 3-D point against the true one.
::testing::AssertionResult PointNear(const geometry::Vec3d& estimate, const geometry::Vec3d& truth, double tolerance_m);

// An image against a golden image file (PNG or TIFF of raw DN, as View::write or write_golden
// writes it). A pixel is "changed" when it differs by more than changed_dn; the image fails when
// more than max_changed_share of the pixels changed or any pixel differs by more than max_dn. On
// failure a diff image is written (8-bit PNG: 0 where unchanged, 128 + 127 |d| / max|d| where
// changed) and named in the message. With the environment variable MASTSIM_UPDATE_GOLDEN=1 the
// golden file is (re)written from the image instead, and the assertion passes saying so.
struct GoldenTolerance {
  int changed_dn = 0;              // a pixel differing by more than this has changed
  double max_changed_share = 0;    // allowed fraction of changed pixels, [0, 1]
  int max_dn = 0;                  // allowed largest |difference| anywhere
  std::filesystem::path diff_path; // empty: <TempDir>/<golden file stem>.diff.png
};
::testing::AssertionResult ImageMatchesGolden(int width, int height, const std::vector<uint16_t>& dn, int bits,
                                              const std::filesystem::path& golden, const GoldenTolerance& tolerance);
::testing::AssertionResult ImageMatchesGolden(const View& view, const std::filesystem::path& golden,
                                              const GoldenTolerance& tolerance);
// Writes a view's image as a golden file (PNG of the raw DN).
void write_golden(const View& view, const std::filesystem::path& golden);

}  // namespace mastsim::testing

// EXPECT_/ASSERT_ forms, arguments as the functions above take them.
#define EXPECT_PIXEL_NEAR_FEATURE(...) EXPECT_TRUE(::mastsim::testing::PixelNearFeature(__VA_ARGS__))
#define ASSERT_PIXEL_NEAR_FEATURE(...) ASSERT_TRUE(::mastsim::testing::PixelNearFeature(__VA_ARGS__))
#define EXPECT_DETECTIONS_MATCH_TRUTH(...) EXPECT_TRUE(::mastsim::testing::DetectionsMatchTruth(__VA_ARGS__))
#define ASSERT_DETECTIONS_MATCH_TRUTH(...) ASSERT_TRUE(::mastsim::testing::DetectionsMatchTruth(__VA_ARGS__))
#define EXPECT_POSE_NEAR(...) EXPECT_TRUE(::mastsim::testing::PoseNear(__VA_ARGS__))
#define ASSERT_POSE_NEAR(...) ASSERT_TRUE(::mastsim::testing::PoseNear(__VA_ARGS__))
#define EXPECT_POINT_NEAR(...) EXPECT_TRUE(::mastsim::testing::PointNear(__VA_ARGS__))
#define ASSERT_POINT_NEAR(...) ASSERT_TRUE(::mastsim::testing::PointNear(__VA_ARGS__))
#define EXPECT_IMAGE_MATCHES_GOLDEN(...) EXPECT_TRUE(::mastsim::testing::ImageMatchesGolden(__VA_ARGS__))
#define ASSERT_IMAGE_MATCHES_GOLDEN(...) ASSERT_TRUE(::mastsim::testing::ImageMatchesGolden(__VA_ARGS__))
