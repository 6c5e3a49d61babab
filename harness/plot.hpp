#pragma once
// Small PNG plots for reports, drawn with OpenCV (lines, circles, text) and written atomically
// through io::write_png.
//
// Two kinds:
//  - ScatterPlot: several labelled series of 2-D points in data units, axes with "nice" ticks
//    (1, 2, 5 × 10^k) and labels, a title, a legend, and optional reference circles and boxes
//    (e.g. a 1-px circle, the image outline). E.g. pointing landing errors (dx, dy). It also
//    draws polylines (connected series, solid or dashed, with optional vertex markers; a
//    non-finite point breaks the line) and reference lines across the plot (x = c or y = c),
//    and need not be equal-aspect: e.g. error per target index, or precision curves.
//  - ResidualPlot: an image-sized frame (the camera's W × H, scaled to fit max_side), an arrow
//    from each point along its residual multiplied by arrow_scale, and a scale legend. E.g. a
//    camera's calibration residuals over its image.
//
// Images are 8-bit GREY (one channel: io::write_png writes single-channel images), white
// background, black axes; series are told apart by marker shape and grey level (marker()
// gives a default per series index). Pixel coordinates follow the project convention: (0,0) is
// the centre of the top-left pixel, x right, y down.
//
// Typical use:
//   plot::ScatterPlot p;
//   p.title = "first pointing"; p.x_label = "dx [px]"; p.y_label = "dy [px]";
//   p.series.push_back({"10 m", points, plot::marker(0)});
//   p.circles.push_back({{0, 0}, 1.3, "1.3 px"});
//   plot::write_png(out / "landing.png", plot::render_scatter(p));
//
//   plot::ScatterPlot c;  // curves: share against threshold, axes of different units
//   c.equal_aspect = false; c.x_range = plot::Range{0, 10}; c.y_range = plot::Range{0, 1};
//   c.lines.push_back({"method a", curve, plot::line_style(0), std::nullopt});
//   c.ref_lines.push_back({plot::Axis::x, 2.5, "2.5 px"});
//   c.legend_corner = plot::Corner::bottom_right;
//
//   plot::ResidualPlot r;
//   r.title = "navcam_left residuals"; r.image_width = 1024; r.image_height = 768;
//   r.sets.push_back({"board 0", image_points, residuals, plot::marker(0)});
//   plot::write_png(out / "navcam_left_residuals.png", plot::render_residuals(r));
//
// Bad input (sizes not positive, mismatched point/residual counts, a non-finite range) throws
// std::invalid_argument; non-finite points are skipped when drawing.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace mastsim::harness::plot {

using Point = Eigen::Vector2d;

enum class Shape { circle, square, triangle, diamond, plus, cross };

struct Marker {
  Shape shape = Shape::circle;
  bool filled = false;
  int grey = 0;      // 0 (black) .. 200 (light grey)
  int radius = 4;    // half size, plot pixels
};
// A distinct default marker for series i (cycles through shapes, filled/hollow and grey levels).
Marker marker(int i);

struct Series {
  std::string label;
  std::vector<Point> points;  // data units
  Marker style;
};

struct RefCircle {
  Point centre{0, 0};
  double radius = 1;  // data units
  std::string label;  // shown next to the circle (empty: none)
};

// How a polyline is stroked.
struct LineStyle {
  int grey = 0;        // 0 (black) .. 200 (light grey)
  int thickness = 1;   // plot pixels
  bool dashed = false; // 7 px on, 4 px off, measured along the line from its first point
};
// A distinct default line style for line i (cycles through grey levels, then dashing, then
// thickness).
LineStyle line_style(int i);

// A connected series: consecutive finite points are joined in order; a non-finite point (NaN)
// ends one piece of the line and the next finite point starts another.
struct Line {
  std::string label;
  std::vector<Point> points;  // data units
  LineStyle style;
  std::optional<Marker> vertices;  // a marker at every finite point (nullopt: the line only)
};

enum class Axis { x, y };
// A thin grey reference line across the whole plot area: x = value (Axis::x, a vertical line)
// or y = value (Axis::y, horizontal). E.g. a threshold.
struct RefLine {
  Axis axis = Axis::x;
  double value = 0;   // data units
  std::string label;  // drawn inside the plot area at the line's top (x) or right (y) end
};

enum class Corner { top_right, top_left, bottom_right, bottom_left };

struct RefBox {
  Point lo{0, 0}, hi{1, 1};  // data units
  std::string label;
};

struct Range {
  double lo = 0, hi = 1;
};

struct ScatterPlot {
  std::string title, x_label, y_label;
  int width = 640, height = 640;  // the whole image, pixels
  std::vector<Series> series;
  std::vector<Line> lines;  // drawn under the series' markers
  std::vector<RefCircle> circles;
  std::vector<RefBox> boxes;
  std::vector<RefLine> ref_lines;
  // Data range shown; default: the extent of all finite points of series and lines (plus the
  // references when include_references: circles, boxes and reference lines on their axis),
  // padded by 8 % on each side, at least 1e-12 wide.
  std::optional<Range> x_range, y_range;
  bool include_references = false;
  bool equal_aspect = true;  // one data unit is the same length on both axes (the smaller span grows, centred)
  bool y_up = true;          // y grows upwards (false: downwards, as image rows)
  bool legend = true;  // labelled series and lines, in that order
  Corner legend_corner = Corner::top_right;
};

// Where the data land: the plot area's pixel bounds and the data range it shows.
struct Frame {
  double left = 0, top = 0, right = 0, bottom = 0;  // plot-area bounds, pixel coordinates
  Range x, y;
  bool y_up = true;
  // Data -> pixel: x.lo maps to left, x.hi to right; y.lo to bottom (y_up) or top.
  Point to_pixel(const Point& data) const;
  bool inside(const Point& pixel) const;
};

// The frame render_scatter() draws into (same layout rules).
Frame scatter_frame(const ScatterPlot& plot);

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> grey;  // row-major, width·height
  uint8_t at(int x, int y) const { return grey[static_cast<size_t>(y) * width + x]; }
};

Image render_scatter(const ScatterPlot& plot);

struct ResidualSet {
  std::string label;
  std::vector<Point> points;     // image pixels of the camera
  std::vector<Point> residuals;  // per point, image pixels (the arrow goes from point to point + scale·residual)
  Marker style;
};

struct ResidualPlot {
  std::string title;
  int image_width = 0, image_height = 0;  // the camera image's size, pixels
  int max_side = 1024;                    // the image frame is scaled to fit max_side × max_side
  std::vector<ResidualSet> sets;
  // Arrow length in image pixels per residual pixel; 0: automatic, so that the longest
  // residual spans a tenth of the image width (rounded down to 1, 2 or 5 × 10^k).
  double arrow_scale = 0;
  // Residual length of the legend's arrow, pixels; 0: automatic (a 1-2-5 value near the rms).
  double legend_px = 0;
};

// The image frame of a residual plot: `to_pixel` maps camera-image pixels to plot pixels.
struct ResidualFrame {
  double left = 0, top = 0;  // plot position of the camera image's corner (-0.5, -0.5)
  double scale = 1;          // plot pixels per camera-image pixel
  double arrow_scale = 1;    // image pixels of arrow per pixel of residual (resolved when automatic)
  double legend_px = 1;      // the legend arrow's residual length (resolved)
  Point to_pixel(const Point& image_px) const {
    return {left + (image_px.x() + 0.5) * scale - 0.5, top + (image_px.y() + 0.5) * scale - 0.5};
  }
};

ResidualFrame residual_frame(const ResidualPlot& plot);
Image render_residuals(const ResidualPlot& plot);

// Places images side by side (top-aligned, white fill).
Image hconcat(const std::vector<Image>& images);
// Places images one below the other (left-aligned, white fill).
Image vconcat(const std::vector<Image>& images);

// Writes an 8-bit grey PNG atomically (io::write_png: temporary file, then rename).
void write_png(const std::filesystem::path& path, const Image& image);

// A "nice" tick step (1, 2 or 5 × 10^k) giving about `target` intervals over `span`.
double nice_step(double span, int target = 6);

}  // namespace mastsim::harness::plot
