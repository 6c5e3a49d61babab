#pragma once
// mastsim::testing: the assertions of testing/assertions.hpp as GoogleMock matchers, for
// EXPECT_THAT and for composing (Each, Not, AllOf, ...):
//   EXPECT_THAT(uv, NearFeature(view, "inner_centre/dot/2/3", 0.5));
//   EXPECT_THAT(detections, MatchTruth(view.visible("inner_centre/", "dot"), tolerance));
//   EXPECT_THAT(estimated_pose, PoseWithin(true_pose, 0.002, 0.001));
//   EXPECT_THAT(point, PointWithin(true_point, 0.003));
// A failure explains itself with the assertion's message (what was off, by how much, where).
// NearFeature keeps a reference to the view: the view must outlive the matcher.
#include <gmock/gmock.h>

#include <functional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "testing/assertions.hpp"

namespace mastsim::testing {

// A matcher of T from a check returning an AssertionResult, described by `description`.
template <class T>
class CheckMatcher {
 public:
  using is_gtest_matcher = void;
  CheckMatcher(std::function<::testing::AssertionResult(const T&)> check, std::string description)
      : check_(std::move(check)), description_(std::move(description)) {}
  bool MatchAndExplain(const T& value, std::ostream* os) const {
    const ::testing::AssertionResult r = check_(value);
    if (os) *os << r.message();
    return static_cast<bool>(r);
  }
  void DescribeTo(std::ostream* os) const { *os << description_; }
  void DescribeNegationTo(std::ostream* os) const { *os << "not " << description_; }

 private:
  std::function<::testing::AssertionResult(const T&)> check_;
  std::string description_;
};

inline CheckMatcher<camera::Vec2d> NearFeature(const View& view, std::string feature_id, double tolerance_px) {
  const std::string what = "is within " + ::testing::PrintToString(tolerance_px) + " px of " + feature_id;
  return {[&view, id = std::move(feature_id), tolerance_px](const camera::Vec2d& uv) {
            return PixelNearFeature(view, id, uv, tolerance_px);
          },
          what};
}
inline CheckMatcher<std::vector<camera::Vec2d>> MatchTruth(std::vector<render::FeatureTruth> truth,
                                                          DetectionTolerance tolerance) {
  const std::string what = "match the " + std::to_string(truth.size()) + " truth features";
  return {[truth = std::move(truth), tolerance](const std::vector<camera::Vec2d>& detections) {
            return DetectionsMatchTruth(detections, truth, tolerance);
          },
          what};
}
inline CheckMatcher<geometry::Rigid3> PoseWithin(geometry::Rigid3 truth, double max_translation_m, double max_rotation_rad) {
  return {[=](const geometry::Rigid3& estimate) { return PoseNear(estimate, truth, max_translation_m, max_rotation_rad); },
          "is within " + ::testing::PrintToString(max_translation_m) + " m and " +
              ::testing::PrintToString(max_rotation_rad) + " rad of the true pose"};
}
inline CheckMatcher<geometry::Vec3d> PointWithin(geometry::Vec3d truth, double tolerance_m) {
  return {[=](const geometry::Vec3d& estimate) { return PointNear(estimate, truth, tolerance_m); },
          "is within " + ::testing::PrintToString(tolerance_m) + " m of the true point"};
}

}  // namespace mastsim::testing
