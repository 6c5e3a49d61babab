// harness/plot: data land where the frame says, arrows point where the residual says, files are
// written atomically.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "harness/plot.hpp"
#include "io/image_io.hpp"

namespace mastsim::harness::plot {
namespace {

namespace fs = std::filesystem;

// Darkness-weighted centroid of the pixels darker than `below` in a (2r+1)² window.
Point dark_centroid(const Image& im, const Point& c, int r, int below = 160) {
  double sw = 0, sx = 0, sy = 0;
  const int cx = static_cast<int>(std::lround(c.x())), cy = static_cast<int>(std::lround(c.y()));
  for (int y = cy - r; y <= cy + r; ++y)
    for (int x = cx - r; x <= cx + r; ++x) {
      if (x < 0 || y < 0 || x >= im.width || y >= im.height) continue;
      const int v = im.at(x, y);
      if (v >= below) continue;
      const double w = 255 - v;
      sw += w;
      sx += w * x;
      sy += w * y;
    }
  return sw > 0 ? Point(sx / sw, sy / sw) : Point(NAN, NAN);
}

ScatterPlot one_point_plot(const Point& p) {
  ScatterPlot plot;
  plot.title = "one point";
  plot.x_label = "x";
  plot.y_label = "y";
  plot.x_range = Range{0, 2};
  plot.y_range = Range{-1, 1};
  plot.equal_aspect = false;
  plot.legend = false;
  Marker m;
  m.shape = Shape::square;
  m.filled = true;
  m.radius = 4;
  plot.series.push_back({"p", {p}, m});
  return plot;
}

// The frame is the affine map of the data range onto the plot area; a filled, symmetric marker
// is drawn centred on it. Tolerance 0.35 px: the marker is drawn with 1/16-px fixed point and
// anti-aliased, so its darkness centroid sits within a fraction of a pixel of the centre.
TEST(Plot, ScatterPointLandsAtTheFramePixel) {
  const Point p(1.37, -0.42);
  const ScatterPlot plot = one_point_plot(p);
  const Frame f = scatter_frame(plot);
  // Independent mapping: x.lo -> left, x.hi -> right, y.lo -> bottom, y.hi -> top (y up).
  const double ex = f.left + (p.x() - 0) / 2.0 * (f.right - f.left);
  const double ey = f.bottom - (p.y() + 1) / 2.0 * (f.bottom - f.top);
  const Point px = f.to_pixel(p);
  EXPECT_NEAR(px.x(), ex, 1e-12);
  EXPECT_NEAR(px.y(), ey, 1e-12);
  EXPECT_TRUE(f.inside(px));

  const Image im = render_scatter(plot);
  ASSERT_EQ(im.width, plot.width);
  ASSERT_EQ(im.height, plot.height);
  EXPECT_LT(im.at(static_cast<int>(std::lround(ex)), static_cast<int>(std::lround(ey))), 60);
  const Point c = dark_centroid(im, px, 7);
  EXPECT_NEAR(c.x(), px.x(), 0.35);
  EXPECT_NEAR(c.y(), px.y(), 0.35);
  // 20 px away (an empty part of the plot: at most a light grid line) nothing is dark.
  EXPECT_GT(im.at(static_cast<int>(std::lround(ex)) - 20, static_cast<int>(std::lround(ey)) + 20), 170);
}

TEST(Plot, YUpAndYDown) {
  ScatterPlot plot = one_point_plot({1, 0.5});
  const Frame up = scatter_frame(plot);
  EXPECT_LT(up.to_pixel({1, 0.5}).y(), up.to_pixel({1, -0.5}).y());  // larger y is higher (smaller row)
  plot.y_up = false;
  const Frame down = scatter_frame(plot);
  EXPECT_GT(down.to_pixel({1, 0.5}).y(), down.to_pixel({1, -0.5}).y());
}

// Equal aspect: one data unit is the same number of pixels on both axes (to rounding), and all
// points stay inside the area.
TEST(Plot, EqualAspectAutoRange) {
  ScatterPlot plot;
  plot.width = 800;
  plot.height = 500;
  plot.series.push_back({"a", {{-3, 0.1}, {5, 0.2}, {1, -0.3}}, marker(0)});
  plot.series.push_back({"b", {{0, 0}, {NAN, 1}}, marker(1)});  // a NaN point is skipped
  const Frame f = scatter_frame(plot);
  const double ux = (f.x.hi - f.x.lo) / (f.right - f.left), uy = (f.y.hi - f.y.lo) / (f.bottom - f.top);
  EXPECT_NEAR(ux, uy, 1e-12 * ux);
  for (const Series& s : plot.series)
    for (const Point& p : s.points)
      if (std::isfinite(p.x()) && std::isfinite(p.y())) {
        EXPECT_TRUE(f.inside(f.to_pixel(p)));
      }
  EXPECT_NO_THROW(render_scatter(plot));
}

TEST(Plot, NiceSteps) {
  EXPECT_DOUBLE_EQ(nice_step(10, 6), 2);
  EXPECT_DOUBLE_EQ(nice_step(1, 6), 0.2);
  EXPECT_DOUBLE_EQ(nice_step(3e-7, 6), 5e-8);
  EXPECT_DOUBLE_EQ(nice_step(1000, 4), 200);
  EXPECT_DOUBLE_EQ(nice_step(0, 6), 1);
}

// A residual arrow starts at the point's plot pixel and ends at point + scale·residual. The
// automatic scale makes the longest residual a tenth of the image width, rounded down to
// 1-2-5: 0.1 · 1000 / 2 = 50.
TEST(Plot, ResidualArrowsFollowTheResidual) {
  ResidualPlot plot;
  plot.title = "residuals";
  plot.image_width = 1000;
  plot.image_height = 750;
  plot.max_side = 800;
  const Point p(300, 400), r(2, 0), p2(700, 200), r2(0, -1);
  plot.sets.push_back({"set", {p, p2}, {r, r2}, marker(0)});
  const ResidualFrame f = residual_frame(plot);
  EXPECT_DOUBLE_EQ(f.scale, 0.8);
  EXPECT_DOUBLE_EQ(f.arrow_scale, 50);
  EXPECT_DOUBLE_EQ(f.legend_px, 1);  // rms sqrt((4 + 1)/2) = 1.58 -> 1
  // Pixel-centre convention: the image corner (-0.5, -0.5) sits at (left, top) shifted by -0.5.
  EXPECT_NEAR(f.to_pixel({-0.5, -0.5}).x(), f.left - 0.5, 1e-12);
  EXPECT_NEAR(f.to_pixel({999.5, 749.5}).x(), f.left + 800 - 0.5, 1e-12);

  const Image im = render_residuals(plot);
  // Half-way along the first arrow (horizontal, 100 image px = 80 plot px long) the line is dark;
  // 10 plot px above it nothing is.
  const Point a = f.to_pixel(p), b = f.to_pixel(p + f.arrow_scale * r);
  EXPECT_NEAR((b - a).norm(), 80, 1e-9);
  const Point mid = 0.5 * (a + b);
  const int mx = static_cast<int>(std::lround(mid.x())), my = static_cast<int>(std::lround(mid.y()));
  EXPECT_LT(std::min(im.at(mx, my), std::min(im.at(mx, my - 1), im.at(mx, my + 1))), 120);
  EXPECT_GT(im.at(mx, my - 10), 200);
  // The second arrow points up (residual -y): its far end is dark, and below the point nothing.
  const Point b2 = f.to_pixel(p2 + f.arrow_scale * r2);
  const Point q = 0.5 * (f.to_pixel(p2) + b2);
  EXPECT_LT(im.at(static_cast<int>(std::lround(q.x())), static_cast<int>(std::lround(q.y()))), 120);
  const Point below = f.to_pixel(p2 + Point(0, 25));
  EXPECT_GT(im.at(static_cast<int>(std::lround(below.x())), static_cast<int>(std::lround(below.y()))), 200);
}

TEST(Plot, BadInputThrows) {
  ResidualPlot plot;
  plot.image_width = 100;
  plot.image_height = 80;
  plot.sets.push_back({"bad", {{1, 1}, {2, 2}}, {{0, 1}}, marker(0)});
  EXPECT_THROW(render_residuals(plot), std::invalid_argument);
  ResidualPlot empty;
  EXPECT_THROW(render_residuals(empty), std::invalid_argument);
  ScatterPlot s;
  s.x_range = Range{1, 1};
  EXPECT_THROW(render_scatter(s), std::invalid_argument);
}

class PlotFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "mastsim_plot_test_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

// The PNG holds exactly the rendered grey values; the folder holds only the finished file (the
// temporary was renamed); writing into a missing folder throws and leaves nothing.
TEST_F(PlotFiles, WritesThePixelsAtomically) {
  ScatterPlot plot = one_point_plot({0.5, 0.5});
  plot.circles.push_back({{1, 0}, 0.5, "r = 0.5"});
  plot.boxes.push_back({{0.2, -0.8}, {1.8, 0.8}, "box"});
  const Image im = hconcat({render_scatter(plot), render_scatter(one_point_plot({1.5, -0.5}))});
  EXPECT_EQ(im.width, 2 * plot.width);
  const fs::path out = dir_ / "plot.png";
  write_png(out, im);
  const io::ImageU16 back = io::read_image_u16(out, 1);
  ASSERT_EQ(back.width, im.width);
  ASSERT_EQ(back.height, im.height);
  for (size_t i = 0; i < im.grey.size(); ++i) ASSERT_EQ(back.data[i], im.grey[i]) << i;
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename().string());
  EXPECT_EQ(names, std::vector<std::string>{"plot.png"});

  EXPECT_ANY_THROW(write_png(dir_ / "missing" / "plot.png", im));
  EXPECT_FALSE(fs::exists(dir_ / "missing"));
}

}  // namespace
}  // namespace mastsim::harness::plot
