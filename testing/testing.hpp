#pragma once
// mastsim::testing, all of it: views rendered with truth (testing/view.hpp), the assertions
// (testing/assertions.hpp), the same as GoogleMock matchers (testing/matchers.hpp) and a
// GoogleTest fixture. docs/testing.md describes the API.
#include <gtest/gtest.h>

#include "testing/assertions.hpp"
#include "testing/matchers.hpp"
#include "testing/view.hpp"

namespace mastsim::testing {

// A fixture for tests that render views: TEST_F(ViewTest, ...) { View v = render({...}); }.
// Renders the embedded default scene; a derived fixture overrides renderer() for a scene file.
class ViewTest : public ::testing::Test {
 protected:
  virtual const Renderer& renderer() const { return default_renderer(); }
  View render(const ViewSpec& spec) const { return renderer().render(spec); }
};

}  // namespace mastsim::testing
