#include "harness/plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "io/image_io.hpp"

namespace mastsim::harness::plot {
namespace {

constexpr int kShift = 4;  // OpenCV fixed-point drawing: coordinates in 1/16 pixel
constexpr double kSub = 1 << kShift;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kFontScale = 0.42;
constexpr double kTitleScale = 0.55;

// Scatter layout, pixels: title band, margins for tick labels and axis labels.
constexpr double kTop = 34, kLeft = 78, kRight = 16, kBottom = 50;

cv::Point fixed(const Point& p) {
  return {static_cast<int>(std::lround(p.x() * kSub)), static_cast<int>(std::lround(p.y() * kSub))};
}

bool finite(const Point& p) { return std::isfinite(p.x()) && std::isfinite(p.y()); }

cv::Size text_size(const std::string& s, double scale) {
  int baseline = 0;
  return cv::getTextSize(s, kFont, scale, 1, &baseline);
}

void text(cv::Mat& img, const std::string& s, double x, double y, double scale = kFontScale, int grey = 0) {
  cv::putText(img, s, cv::Point(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y))), kFont, scale,
              cv::Scalar(grey), 1, cv::LINE_AA);
}

// Text centred horizontally on x with its baseline at y.
void text_centred(cv::Mat& img, const std::string& s, double x, double y, double scale = kFontScale) {
  text(img, s, x - text_size(s, scale).width / 2.0, y, scale);
}

// Vertical text (reading bottom to top) centred on (x, y).
void text_vertical(cv::Mat& img, const std::string& s, double x, double y) {
  const cv::Size sz = text_size(s, kFontScale);
  cv::Mat patch(sz.height + 8, sz.width + 4, CV_8UC1, cv::Scalar(255));
  text(patch, s, 2, sz.height + 2);
  cv::Mat rotated;
  cv::rotate(patch, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int x0 = static_cast<int>(std::lround(x - rotated.cols / 2.0));
  const int y0 = static_cast<int>(std::lround(y - rotated.rows / 2.0));
  const cv::Rect dst = cv::Rect(x0, y0, rotated.cols, rotated.rows) & cv::Rect(0, 0, img.cols, img.rows);
  if (dst.area() <= 0) return;
  const cv::Rect src(dst.x - x0, dst.y - y0, dst.width, dst.height);
  cv::Mat roi = img(dst);
  cv::min(roi, rotated(src), roi);
}

void draw_marker(cv::Mat& img, const Point& c, const Marker& m) {
  const double r = m.radius;
  const cv::Scalar colour(std::clamp(m.grey, 0, 255));
  const int thick = m.filled ? cv::FILLED : 1;
  auto poly = [&](std::vector<Point> pts) {
    std::vector<cv::Point> v;
    for (const Point& p : pts) v.push_back(fixed(c + p));
    if (m.filled) {
      cv::fillConvexPoly(img, v, colour, cv::LINE_AA, kShift);
    } else {
      const std::vector<std::vector<cv::Point>> vv{v};
      cv::polylines(img, vv, true, colour, 1, cv::LINE_AA, kShift);
    }
  };
  switch (m.shape) {
    case Shape::circle:
      cv::circle(img, fixed(c), static_cast<int>(std::lround(r * kSub)), colour, thick, cv::LINE_AA, kShift);
      break;
    case Shape::square:
      poly({{-r, -r}, {r, -r}, {r, r}, {-r, r}});
      break;
    case Shape::triangle:
      poly({{0, -1.15 * r}, {r, 0.85 * r}, {-r, 0.85 * r}});
      break;
    case Shape::diamond:
      poly({{0, -1.3 * r}, {1.3 * r, 0}, {0, 1.3 * r}, {-1.3 * r, 0}});
      break;
    case Shape::plus:
      cv::line(img, fixed(c + Point(-r, 0)), fixed(c + Point(r, 0)), colour, m.filled ? 2 : 1, cv::LINE_AA, kShift);
      cv::line(img, fixed(c + Point(0, -r)), fixed(c + Point(0, r)), colour, m.filled ? 2 : 1, cv::LINE_AA, kShift);
      break;
    case Shape::cross:
      cv::line(img, fixed(c + Point(-r, -r)), fixed(c + Point(r, r)), colour, m.filled ? 2 : 1, cv::LINE_AA, kShift);
      cv::line(img, fixed(c + Point(-r, r)), fixed(c + Point(r, -r)), colour, m.filled ? 2 : 1, cv::LINE_AA, kShift);
      break;
  }
}

std::string tick_label(double v, double step) {
  if (std::abs(v) < step * 1e-9) v = 0;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

Range padded(double lo, double hi) {
  if (!(lo <= hi)) return {-1, 1};
  double span = hi - lo;
  const double mag = std::max(std::abs(lo), std::abs(hi));
  const double min_span = std::max(1e-12, mag * 1e-9);
  if (span < min_span) {
    const double c = 0.5 * (lo + hi);
    const double half = std::max(min_span, mag > 0 ? mag * 0.1 : 1.0) / 2;
    return {c - half, c + half};
  }
  return {lo - 0.08 * span, hi + 0.08 * span};
}

void check_range(const Range& r, const char* name) {
  if (!std::isfinite(r.lo) || !std::isfinite(r.hi) || !(r.hi > r.lo))
    throw std::invalid_argument(std::string("plot: ") + name + " range must be finite with hi > lo");
}

Image to_image(const cv::Mat& m) {
  Image out;
  out.width = m.cols;
  out.height = m.rows;
  out.grey.resize(static_cast<size_t>(m.cols) * m.rows);
  for (int y = 0; y < m.rows; ++y) std::copy_n(m.ptr<uint8_t>(y), m.cols, out.grey.data() + static_cast<size_t>(y) * m.cols);
  return out;
}

// The largest 1, 2 or 5 × 10^k not above x (x > 0).
double nice_floor(double x) {
  const double p = std::pow(10.0, std::floor(std::log10(x)));
  const double m = x / p;
  return (m >= 5 ? 5 : m >= 2 ? 2 : 1) * p;
}

std::string fmt_g(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

// A clipped, optionally dashed stroke of one polyline piece (pixel coordinates, all finite).
// `phase` carries the dash pattern's position along the line across its segments.
constexpr double kDashOn = 7, kDashOff = 4;

// Liang-Barsky: clips the segment a-b to the box; false when nothing is left.
bool clip_segment(Point& a, Point& b, double x0, double y0, double x1, double y1) {
  double t0 = 0, t1 = 1;
  const Point d = b - a;
  const double p[4] = {-d.x(), d.x(), -d.y(), d.y()};
  const double q[4] = {a.x() - x0, x1 - a.x(), a.y() - y0, y1 - a.y()};
  for (int i = 0; i < 4; ++i) {
    if (p[i] == 0) {
      if (q[i] < 0) return false;
      continue;
    }
    const double r = q[i] / p[i];
    if (p[i] < 0) {
      t0 = std::max(t0, r);
    } else {
      t1 = std::min(t1, r);
    }
    if (t0 > t1) return false;
  }
  const Point a0 = a;
  a = a0 + t0 * d;
  b = a0 + t1 * d;
  return true;
}

void stroke(cv::Mat& img, const std::vector<Point>& piece, const LineStyle& s) {
  const cv::Scalar colour(std::clamp(s.grey, 0, 255));
  const int thick = std::max(1, s.thickness);
  // Clip box: the image plus a margin, so fixed-point coordinates stay small.
  const double x0 = -16, y0 = -16, x1 = img.cols + 16.0, y1 = img.rows + 16.0;
  double along = 0;  // distance from the piece's start, plot pixels
  for (size_t i = 1; i < piece.size(); ++i) {
    const Point a = piece[i - 1], b = piece[i];
    const double len = (b - a).norm();
    if (!s.dashed) {
      Point ca = a, cb = b;
      if (clip_segment(ca, cb, x0, y0, x1, y1)) cv::line(img, fixed(ca), fixed(cb), colour, thick, cv::LINE_AA, kShift);
      continue;
    }
    // Dashes: on for kDashOn, off for kDashOff, continuing the pattern from the previous segment.
    double t = 0;
    while (t < len) {
      const double period_pos = std::fmod(along + t, kDashOn + kDashOff);
      const bool on = period_pos < kDashOn;
      const double step = std::min(len - t, on ? kDashOn - period_pos : kDashOn + kDashOff - period_pos);
      if (on && step > 0) {
        Point ca = a + (b - a) * (t / len), cb = a + (b - a) * ((t + step) / len);
        if (clip_segment(ca, cb, x0, y0, x1, y1)) cv::line(img, fixed(ca), fixed(cb), colour, thick, cv::LINE_AA, kShift);
      }
      t += std::max(step, 1e-9);
    }
    along += len;
  }
}

// Draws a line in the frame: consecutive finite points joined, a non-finite point (in data or,
// for extreme values, in pixels) breaking it.
void draw_line(cv::Mat& img, const Frame& f, const Line& line) {
  std::vector<Point> piece;
  auto flush = [&] {
    if (piece.size() >= 2) stroke(img, piece, line.style);
    piece.clear();
  };
  for (const Point& p : line.points) {
    const Point px = finite(p) ? f.to_pixel(p) : Point(NAN, NAN);
    if (!finite(px)) {
      flush();
      continue;
    }
    piece.push_back(px);
  }
  flush();
  if (line.vertices) {
    for (const Point& p : line.points) {
      if (!finite(p)) continue;
      const Point px = f.to_pixel(p);
      if (px.x() > -1e6 && px.x() < 1e6 && px.y() > -1e6 && px.y() < 1e6) draw_marker(img, px, *line.vertices);
    }
  }
}

struct LegendEntry {
  std::string label;
  std::optional<Marker> marker;
  std::optional<LineStyle> line;
};

void draw_legend(cv::Mat& img, const std::vector<LegendEntry>& entries, const Frame& f, Corner corner) {
  if (entries.empty()) return;
  int wmax = 0;
  bool any_line = false;
  for (const auto& e : entries) {
    wmax = std::max(wmax, text_size(e.label, kFontScale).width);
    any_line = any_line || e.line.has_value();
  }
  const double extra = any_line ? 12 : 0;  // room for a line sample
  const double row = 17, w = wmax + 34 + extra, h = row * static_cast<double>(entries.size()) + 8;
  const bool right = corner == Corner::top_right || corner == Corner::bottom_right;
  const bool top = corner == Corner::top_right || corner == Corner::top_left;
  const double x0 = right ? f.right - w - 6 : f.left + 6, y0 = top ? f.top + 6 : f.bottom - h - 6;
  cv::rectangle(img, fixed({x0, y0}), fixed({x0 + w, y0 + h}), cv::Scalar(255), cv::FILLED, cv::LINE_8, kShift);
  cv::rectangle(img, fixed({x0, y0}), fixed({x0 + w, y0 + h}), cv::Scalar(120), 1, cv::LINE_8, kShift);
  for (size_t i = 0; i < entries.size(); ++i) {
    const double cy = y0 + 4 + row * (static_cast<double>(i) + 0.5);
    if (entries[i].line) stroke(img, {{x0 + 4, cy}, {x0 + 22 + extra, cy}}, *entries[i].line);
    if (entries[i].marker) draw_marker(img, {x0 + 13 + extra / 2, cy}, *entries[i].marker);
    text(img, entries[i].label, x0 + 26 + extra, cy + 5);
  }
}

}  // namespace

Marker marker(int i) {
  static const Shape kShapes[] = {Shape::circle, Shape::square, Shape::triangle, Shape::diamond, Shape::plus, Shape::cross};
  Marker m;
  m.shape = kShapes[i % 6];
  m.filled = (i / 6) % 2 == 1;
  m.grey = ((i / 12) % 3) * 70;
  return m;
}

LineStyle line_style(int i) {
  static const int kGreys[] = {0, 110, 165};
  LineStyle s;
  s.grey = kGreys[i % 3];
  s.dashed = (i / 3) % 2 == 1;
  s.thickness = (i / 6) % 2 == 0 ? 2 : 1;
  return s;
}

double nice_step(double span, int target) {
  if (!(span > 0) || !std::isfinite(span) || target < 1) return 1;
  const double raw = span / target;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

Point Frame::to_pixel(const Point& d) const {
  const double px = left + (d.x() - x.lo) / (x.hi - x.lo) * (right - left);
  const double fy = (d.y() - y.lo) / (y.hi - y.lo) * (bottom - top);
  return {px, y_up ? bottom - fy : top + fy};
}

bool Frame::inside(const Point& p) const { return p.x() >= left && p.x() <= right && p.y() >= top && p.y() <= bottom; }

Frame scatter_frame(const ScatterPlot& plot) {
  if (plot.width < 160 || plot.height < 160) throw std::invalid_argument("plot: width and height must be at least 160");
  Frame f;
  f.left = kLeft;
  f.top = kTop;
  f.right = plot.width - kRight;
  f.bottom = plot.height - kBottom;
  f.y_up = plot.y_up;
  double xlo = std::numeric_limits<double>::infinity(), xhi = -xlo, ylo = xlo, yhi = -xlo;
  auto grow = [&](const Point& p) {
    if (!finite(p)) return;
    xlo = std::min(xlo, p.x());
    xhi = std::max(xhi, p.x());
    ylo = std::min(ylo, p.y());
    yhi = std::max(yhi, p.y());
  };
  for (const Series& s : plot.series)
    for (const Point& p : s.points) grow(p);
  for (const Line& l : plot.lines)
    for (const Point& p : l.points) grow(p);
  if (plot.include_references) {
    for (const RefLine& r : plot.ref_lines) {
      if (!std::isfinite(r.value)) continue;
      if (r.axis == Axis::x) {
        xlo = std::min(xlo, r.value);
        xhi = std::max(xhi, r.value);
      } else {
        ylo = std::min(ylo, r.value);
        yhi = std::max(yhi, r.value);
      }
    }
    for (const RefCircle& c : plot.circles) {
      grow(c.centre - Point(c.radius, c.radius));
      grow(c.centre + Point(c.radius, c.radius));
    }
    for (const RefBox& b : plot.boxes) {
      grow(b.lo);
      grow(b.hi);
    }
  }
  f.x = plot.x_range ? *plot.x_range : padded(xlo, xhi);
  f.y = plot.y_range ? *plot.y_range : padded(ylo, yhi);
  check_range(f.x, "x");
  check_range(f.y, "y");
  if (plot.equal_aspect) {
    const double ux = (f.x.hi - f.x.lo) / (f.right - f.left), uy = (f.y.hi - f.y.lo) / (f.bottom - f.top);
    const double u = std::max(ux, uy);
    const double cx = 0.5 * (f.x.lo + f.x.hi), cy = 0.5 * (f.y.lo + f.y.hi);
    const double hx = 0.5 * u * (f.right - f.left), hy = 0.5 * u * (f.bottom - f.top);
    if (!plot.x_range || ux < u) f.x = {cx - hx, cx + hx};
    if (!plot.y_range || uy < u) f.y = {cy - hy, cy + hy};
  }
  return f;
}

Image render_scatter(const ScatterPlot& plot) {
  const Frame f = scatter_frame(plot);
  cv::Mat img(plot.height, plot.width, CV_8UC1, cv::Scalar(255));

  // Grid and ticks.
  const double xs = nice_step(f.x.hi - f.x.lo), ys = nice_step(f.y.hi - f.y.lo);
  for (double v = std::ceil(f.x.lo / xs) * xs; v <= f.x.hi + 1e-9 * xs; v += xs) {
    const double px = f.to_pixel({v, f.y.lo}).x();
    cv::line(img, fixed({px, f.top}), fixed({px, f.bottom}), cv::Scalar(230), 1, cv::LINE_8, kShift);
    cv::line(img, fixed({px, f.bottom}), fixed({px, f.bottom + 5}), cv::Scalar(0), 1, cv::LINE_8, kShift);
    text_centred(img, tick_label(v, xs), px, f.bottom + 19);
  }
  for (double v = std::ceil(f.y.lo / ys) * ys; v <= f.y.hi + 1e-9 * ys; v += ys) {
    const double py = f.to_pixel({f.x.lo, v}).y();
    cv::line(img, fixed({f.left, py}), fixed({f.right, py}), cv::Scalar(230), 1, cv::LINE_8, kShift);
    cv::line(img, fixed({f.left - 5, py}), fixed({f.left, py}), cv::Scalar(0), 1, cv::LINE_8, kShift);
    const std::string label = tick_label(v, ys);
    text(img, label, f.left - 8 - text_size(label, kFontScale).width, py + 5);
  }
  // Zero lines, when in range.
  if (f.x.lo < 0 && f.x.hi > 0) {
    const double px = f.to_pixel({0, 0}).x();
    cv::line(img, fixed({px, f.top}), fixed({px, f.bottom}), cv::Scalar(180), 1, cv::LINE_8, kShift);
  }
  if (f.y.lo < 0 && f.y.hi > 0) {
    const double py = f.to_pixel({0, 0}).y();
    cv::line(img, fixed({f.left, py}), fixed({f.right, py}), cv::Scalar(180), 1, cv::LINE_8, kShift);
  }

  // Data and references, clipped to the plot area.
  cv::Mat area = img.clone();
  const double upx = (f.x.hi - f.x.lo) / (f.right - f.left);  // data units per pixel along x
  for (const RefCircle& c : plot.circles) {
    if (!finite(c.centre) || !(c.radius > 0) || !std::isfinite(c.radius)) continue;
    const Point pc = f.to_pixel(c.centre);
    const double rx = c.radius / upx, ry = c.radius / (f.y.hi - f.y.lo) * (f.bottom - f.top);
    if (rx > 1e6 || ry > 1e6) continue;
    cv::ellipse(area, fixed(pc), cv::Size(static_cast<int>(std::lround(rx * kSub)), static_cast<int>(std::lround(ry * kSub))),
                0, 0, 360, cv::Scalar(90), 1, cv::LINE_AA, kShift);
    if (!c.label.empty()) text(area, c.label, pc.x() + rx * 0.7071 + 3, pc.y() - ry * 0.7071 - 3, kFontScale, 90);
  }
  for (const RefBox& b : plot.boxes) {
    if (!finite(b.lo) || !finite(b.hi)) continue;
    const Point a = f.to_pixel(b.lo), c = f.to_pixel(b.hi);
    const Point lo(std::min(a.x(), c.x()), std::min(a.y(), c.y())), hi(std::max(a.x(), c.x()), std::max(a.y(), c.y()));
    if ((hi - lo).maxCoeff() > 1e6) continue;
    cv::rectangle(area, fixed(lo), fixed(hi), cv::Scalar(90), 1, cv::LINE_AA, kShift);
    if (!b.label.empty()) text(area, b.label, lo.x() + 3, lo.y() - 4, kFontScale, 90);
  }
  for (const RefLine& r : plot.ref_lines) {
    if (!std::isfinite(r.value)) continue;
    const bool vertical = r.axis == Axis::x;
    const Point p = f.to_pixel(vertical ? Point(r.value, f.y.lo) : Point(f.x.lo, r.value));
    const double at = vertical ? p.x() : p.y();
    if (!(std::abs(at) < 1e6)) continue;
    const Point a = vertical ? Point(at, f.top) : Point(f.left, at), b = vertical ? Point(at, f.bottom) : Point(f.right, at);
    cv::line(area, fixed(a), fixed(b), cv::Scalar(150), 1, cv::LINE_8, kShift);
    if (!r.label.empty()) {
      if (vertical) {
        text(area, r.label, at + 3, f.top + 14, kFontScale, 90);
      } else {
        text(area, r.label, f.right - 4 - text_size(r.label, kFontScale).width, at - 4, kFontScale, 90);
      }
    }
  }
  for (const Line& l : plot.lines) draw_line(area, f, l);
  for (const Series& s : plot.series)
    for (const Point& p : s.points)
      if (finite(p)) {
        const Point px = f.to_pixel(p);
        if (px.x() > -1e6 && px.x() < 1e6 && px.y() > -1e6 && px.y() < 1e6) draw_marker(area, px, s.style);
      }
  const cv::Rect roi(static_cast<int>(std::ceil(f.left)), static_cast<int>(std::ceil(f.top)),
                     static_cast<int>(std::floor(f.right) - std::ceil(f.left)) + 1,
                     static_cast<int>(std::floor(f.bottom) - std::ceil(f.top)) + 1);
  area(roi).copyTo(img(roi));

  cv::rectangle(img, fixed({f.left, f.top}), fixed({f.right, f.bottom}), cv::Scalar(0), 1, cv::LINE_8, kShift);
  if (!plot.title.empty()) text_centred(img, plot.title, 0.5 * (f.left + f.right), 22, kTitleScale);
  if (!plot.x_label.empty()) text_centred(img, plot.x_label, 0.5 * (f.left + f.right), plot.height - 10);
  if (!plot.y_label.empty()) text_vertical(img, plot.y_label, 14, 0.5 * (f.top + f.bottom));
  if (plot.legend) {
    std::vector<LegendEntry> entries;
    for (const Series& s : plot.series)
      if (!s.label.empty()) entries.push_back({s.label, s.style, std::nullopt});
    for (const Line& l : plot.lines)
      if (!l.label.empty()) entries.push_back({l.label, l.vertices, l.style});
    draw_legend(img, entries, f, plot.legend_corner);
  }
  return to_image(img);
}

ResidualFrame residual_frame(const ResidualPlot& plot) {
  if (plot.image_width < 1 || plot.image_height < 1) throw std::invalid_argument("plot: the image size must be positive");
  if (plot.max_side < 64) throw std::invalid_argument("plot: max_side must be at least 64");
  ResidualFrame f;
  f.scale = std::min(static_cast<double>(plot.max_side) / plot.image_width, static_cast<double>(plot.max_side) / plot.image_height);
  f.left = 10;
  f.top = kTop;
  double max_len = 0, sum2 = 0;
  size_t n = 0;
  for (const ResidualSet& s : plot.sets) {
    if (s.points.size() != s.residuals.size())
      throw std::invalid_argument("plot: residual set '" + s.label + "' has " + std::to_string(s.points.size()) +
                                  " points but " + std::to_string(s.residuals.size()) + " residuals");
    for (const Point& r : s.residuals)
      if (finite(r)) {
        max_len = std::max(max_len, r.norm());
        sum2 += r.squaredNorm();
        ++n;
      }
  }
  if (plot.arrow_scale < 0 || !std::isfinite(plot.arrow_scale)) throw std::invalid_argument("plot: arrow_scale must be >= 0");
  if (plot.legend_px < 0 || !std::isfinite(plot.legend_px)) throw std::invalid_argument("plot: legend_px must be >= 0");
  f.arrow_scale = plot.arrow_scale > 0 ? plot.arrow_scale
                  : max_len > 0       ? nice_floor(0.1 * plot.image_width / max_len)
                                      : 1;
  const double rms = n > 0 ? std::sqrt(sum2 / static_cast<double>(n)) : 0;
  f.legend_px = plot.legend_px > 0 ? plot.legend_px : rms > 0 ? nice_floor(rms) : 1;
  return f;
}

Image render_residuals(const ResidualPlot& plot) {
  const ResidualFrame f = residual_frame(plot);
  const double w = plot.image_width * f.scale, h = plot.image_height * f.scale;
  const int width = static_cast<int>(std::ceil(f.left + w + 10));
  const int height = static_cast<int>(std::ceil(f.top + h + 44));
  cv::Mat img(height, width, CV_8UC1, cv::Scalar(255));
  cv::Mat area = img.clone();
  for (const ResidualSet& s : plot.sets) {
    Marker m = s.style;
    m.radius = std::min(m.radius, 2);
    for (size_t i = 0; i < s.points.size(); ++i) {
      if (!finite(s.points[i])) continue;
      const Point a = f.to_pixel(s.points[i]);
      if (finite(s.residuals[i])) {
        const Point b = f.to_pixel(s.points[i] + f.arrow_scale * s.residuals[i]);
        const double len = (b - a).norm();
        if (len > 0.5 && len < 1e6)
          cv::arrowedLine(area, fixed(a), fixed(b), cv::Scalar(std::clamp(m.grey, 0, 255)), 1, cv::LINE_AA, kShift,
                          std::min(0.3, 6.0 / len));
      }
      draw_marker(area, a, m);
    }
  }
  const Point c0 = f.to_pixel({-0.5, -0.5}), c1 = f.to_pixel({plot.image_width - 0.5, plot.image_height - 0.5});
  const cv::Rect roi(static_cast<int>(std::floor(c0.x())), static_cast<int>(std::floor(c0.y())),
                     static_cast<int>(std::ceil(c1.x()) - std::floor(c0.x())) + 1,
                     static_cast<int>(std::ceil(c1.y()) - std::floor(c0.y())) + 1);
  const cv::Rect clipped = roi & cv::Rect(0, 0, width, height);
  area(clipped).copyTo(img(clipped));
  cv::rectangle(img, fixed(c0), fixed(c1), cv::Scalar(0), 1, cv::LINE_8, kShift);
  if (!plot.title.empty()) text_centred(img, plot.title, 0.5 * width, 22, kTitleScale);

  // Scale legend: an arrow of legend_px residual, then the sets' markers.
  const double ly = f.top + h + 26;
  const double len = f.legend_px * f.arrow_scale * f.scale;
  const double lx = f.left + 4;
  if (len > 0.5 && len < width) {
    cv::arrowedLine(img, fixed({lx, ly}), fixed({lx + len, ly}), cv::Scalar(0), 1, cv::LINE_AA, kShift, std::min(0.3, 6.0 / len));
  }
  std::string legend = fmt_g(f.legend_px) + " px residual (arrows x" + fmt_g(f.arrow_scale) + ")";
  double x = lx + std::min(len, width * 0.5) + 8;
  text(img, legend, x, ly + 5);
  x += text_size(legend, kFontScale).width + 18;
  for (const ResidualSet& s : plot.sets) {
    if (s.label.empty()) continue;
    draw_marker(img, {x, ly}, s.style);
    text(img, s.label, x + 9, ly + 5);
    x += text_size(s.label, kFontScale).width + 26;
  }
  return to_image(img);
}

Image hconcat(const std::vector<Image>& images) {
  Image out;
  for (const Image& im : images) {
    out.width += im.width;
    out.height = std::max(out.height, im.height);
  }
  out.grey.assign(static_cast<size_t>(out.width) * out.height, 255);
  int x0 = 0;
  for (const Image& im : images) {
    for (int y = 0; y < im.height; ++y)
      std::copy_n(im.grey.data() + static_cast<size_t>(y) * im.width, im.width,
                  out.grey.data() + static_cast<size_t>(y) * out.width + x0);
    x0 += im.width;
  }
  return out;
}

Image vconcat(const std::vector<Image>& images) {
  Image out;
  for (const Image& im : images) {
    out.width = std::max(out.width, im.width);
    out.height += im.height;
  }
  out.grey.assign(static_cast<size_t>(out.width) * out.height, 255);
  int y0 = 0;
  for (const Image& im : images) {
    for (int y = 0; y < im.height; ++y)
      std::copy_n(im.grey.data() + static_cast<size_t>(y) * im.width, im.width,
                  out.grey.data() + static_cast<size_t>(y + y0) * out.width);
    y0 += im.height;
  }
  return out;
}

void write_png(const std::filesystem::path& path, const Image& image) {
  if (image.width < 1 || image.height < 1 || image.grey.size() != static_cast<size_t>(image.width) * image.height)
    throw std::invalid_argument("plot: empty or inconsistent image for " + path.string());
  const std::vector<uint16_t> dn(image.grey.begin(), image.grey.end());
  io::write_png(path, image.width, image.height, dn.data(), 8);
}

}  // namespace mastsim::harness::plot
