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

// A plot with no grid in the way: fixed ranges, no labels, no legend, ticks only at the border.
ScatterPlot line_plot() {
  ScatterPlot plot;
  plot.width = 400;
  plot.height = 300;
  plot.x_range = Range{0, 10};
  plot.y_range = Range{0, 10};
  plot.equal_aspect = false;
  plot.legend = false;
  return plot;
}

// Darkest value within `r` pixels across a point (the line is anti-aliased, so its centre row
// may fall between pixels).
int darkest_near(const Image& im, const Point& p, int r = 1) {
  int v = 255;
  const int cx = static_cast<int>(std::lround(p.x())), cy = static_cast<int>(std::lround(p.y()));
  for (int y = cy - r; y <= cy + r; ++y)
    for (int x = cx - r; x <= cx + r; ++x)
      if (x >= 0 && y >= 0 && x < im.width && y < im.height) v = std::min(v, static_cast<int>(im.at(x, y)));
  return v;
}

// Not equal-aspect: each axis maps its own range onto the plot area.
TEST(Plot, NonEqualAspectKeepsBothRanges) {
  ScatterPlot plot = line_plot();
  plot.x_range = Range{0, 100};
  plot.y_range = Range{0, 1};
  const Frame f = scatter_frame(plot);
  EXPECT_DOUBLE_EQ(f.x.lo, 0);
  EXPECT_DOUBLE_EQ(f.x.hi, 100);
  EXPECT_DOUBLE_EQ(f.y.lo, 0);
  EXPECT_DOUBLE_EQ(f.y.hi, 1);
  EXPECT_NEAR(f.to_pixel({100, 1}).x(), f.right, 1e-12);
  EXPECT_NEAR(f.to_pixel({100, 1}).y(), f.top, 1e-12);
}

// A polyline joins its points in order: dark along each segment (at the frame's pixels), light
// beside it; a NaN point breaks it, so nothing is drawn between its neighbours.
TEST(Plot, PolylineJoinsPointsAndBreaksAtNaN) {
  ScatterPlot plot = line_plot();
  LineStyle style;
  style.thickness = 1;
  plot.lines.push_back({"l", {{1, 2}, {4, 2}, {4, 7}, {NAN, NAN}, {7, 7}, {9, 3}}, style, std::nullopt});
  const Frame f = scatter_frame(plot);
  const Image im = render_scatter(plot);
  // Along the horizontal segment, the vertical one and the last one: dark.
  for (const Point& d : {Point(2.5, 2), Point(4, 4.5), Point(8, 5)}) EXPECT_LT(darkest_near(im, f.to_pixel(d)), 110) << d.transpose();
  // Beside them (12 px off): light. Between (4, 7) and (7, 7), broken by the NaN: light.
  EXPECT_GT(darkest_near(im, f.to_pixel({2.5, 2}) + Point(0, 12)), 200);
  EXPECT_GT(darkest_near(im, f.to_pixel({4, 4.5}) + Point(12, 0)), 200);
  EXPECT_GT(darkest_near(im, f.to_pixel({5.5, 7})), 200);
  // The auto range takes the lines' points.
  ScatterPlot autorange;
  autorange.equal_aspect = false;
  autorange.lines.push_back({"l", {{-3, 1}, {5, 2}}, style, std::nullopt});
  const Frame fa = scatter_frame(autorange);
  EXPECT_LT(fa.x.lo, -3);
  EXPECT_GT(fa.x.hi, 5);
  EXPECT_TRUE(fa.inside(fa.to_pixel({-3, 1})) && fa.inside(fa.to_pixel({5, 2})));
}

// A dashed line has gaps (7 px on, 4 off): along it, some pixels are dark and some are light.
TEST(Plot, DashedLineHasGaps) {
  ScatterPlot plot = line_plot();
  LineStyle dashed;
  dashed.dashed = true;
  dashed.thickness = 1;
  plot.lines.push_back({"d", {{1, 5}, {9, 5}}, dashed, std::nullopt});
  const Frame f = scatter_frame(plot);
  const Image im = render_scatter(plot);
  const int y = static_cast<int>(std::lround(f.to_pixel({0, 5}).y()));
  int dark = 0, light = 0;
  for (int x = static_cast<int>(f.to_pixel({1.5, 5}).x()); x < f.to_pixel({8.5, 5}).x(); ++x) {
    const int v = std::min({im.at(x, y - 1), im.at(x, y), im.at(x, y + 1)});
    dark += v < 110;
    light += v > 220;
  }
  EXPECT_GT(dark, 60);
  EXPECT_GT(light, 30);
  // Solid: no gaps.
  plot.lines[0].style.dashed = false;
  const Image solid = render_scatter(plot);
  for (int x = static_cast<int>(f.to_pixel({1.5, 5}).x()); x < f.to_pixel({8.5, 5}).x(); ++x)
    EXPECT_LT(std::min({solid.at(x, y - 1), solid.at(x, y), solid.at(x, y + 1)}), 110) << x;
}

// Vertex markers sit on the line's points; reference lines cross the whole plot area; a line
// far outside the range is clipped without trouble.
TEST(Plot, VerticesAndReferenceLines) {
  ScatterPlot plot = line_plot();
  Marker m;
  m.shape = Shape::square;
  m.filled = true;
  m.radius = 4;
  plot.lines.push_back({"v", {{2, 8}, {3, 8}, {3, -1e9}}, line_style(0), m});
  plot.ref_lines.push_back({Axis::x, 6, ""});
  plot.ref_lines.push_back({Axis::y, 1, ""});
  const Frame f = scatter_frame(plot);
  const Image im = render_scatter(plot);
  const Point c = dark_centroid(im, f.to_pixel({2, 8}) + Point(-2, 0), 5, 60);  // the left half of the marker, not the line
  EXPECT_NEAR(c.y(), f.to_pixel({2, 8}).y(), 0.5);
  EXPECT_LT(darkest_near(im, f.to_pixel({3, 4})), 110);  // the segment to (3, -1e9), clipped
  for (const double y : {1.5, 5.0, 9.5}) EXPECT_LT(darkest_near(im, f.to_pixel({6, y})), 170) << y;
  for (const double x : {0.5, 4.0, 9.5}) EXPECT_LT(darkest_near(im, f.to_pixel({x, 1})), 170) << x;
  EXPECT_GT(darkest_near(im, f.to_pixel({6, 5}) + Point(6, 0)), 200);
  // include_references widens the auto range to the reference lines.
  ScatterPlot wide;
  wide.equal_aspect = false;
  wide.series.push_back({"s", {{0, 0}, {1, 1}}, marker(0)});
  wide.ref_lines.push_back({Axis::x, 5, ""});
  EXPECT_LT(scatter_frame(wide).x.hi, 5);
  wide.include_references = true;
  EXPECT_GT(scatter_frame(wide).x.hi, 5);
}

// The legend goes in the corner asked for: its box border is drawn there.
TEST(Plot, LegendCorner) {
  ScatterPlot plot = line_plot();
  plot.legend = true;
  plot.lines.push_back({"curve", {{0, 0}, {1, 1}}, line_style(0), std::nullopt});
  const Frame f = scatter_frame(plot);
  auto box_at = [&](const Image& im, double x, double y) { return darkest_near(im, {x, y}, 3) < 200; };
  plot.legend_corner = Corner::bottom_right;
  const Image br = render_scatter(plot);
  plot.legend_corner = Corner::top_left;
  const Image tl = render_scatter(plot);
  // The box's outer corner is 6 px in from the plot area's corner.
  EXPECT_TRUE(box_at(br, f.right - 6, f.bottom - 6));
  EXPECT_FALSE(box_at(br, f.left + 6, f.top + 6));
  EXPECT_TRUE(box_at(tl, f.left + 6, f.top + 6));
  EXPECT_FALSE(box_at(tl, f.right - 6, f.bottom - 6));
}

TEST(Plot, LineStylesDiffer) {
  for (int i = 0; i < 12; ++i)
    for (int j = 0; j < i; ++j) {
      const LineStyle a = line_style(i), b = line_style(j);
      EXPECT_FALSE(a.grey == b.grey && a.dashed == b.dashed && a.thickness == b.thickness) << i << " " << j;
    }
}

TEST(Plot, Vconcat) {
  Image a, b;
  a.width = 3;
  a.height = 2;
  a.grey.assign(6, 10);
  b.width = 5;
  b.height = 1;
  b.grey.assign(5, 20);
  const Image v = vconcat({a, b});
  EXPECT_EQ(v.width, 5);
  EXPECT_EQ(v.height, 3);
  EXPECT_EQ(v.at(2, 1), 10);
  EXPECT_EQ(v.at(4, 1), 255);  // white fill beside the narrower image
  EXPECT_EQ(v.at(4, 2), 20);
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
