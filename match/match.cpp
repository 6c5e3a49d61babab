#include "match/match.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace mastsim::match {

namespace {

std::string fmt(const char* f, double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, x);
  return buf;
}

// Keys' cubic convolution kernel (a = -0.5) and its derivative.
inline void keys(double t, double w[4], double dw[4]) {
  // Taps at offsets -1, 0, 1, 2 from floor(x); t = x - floor(x) in [0, 1).
  constexpr double a = -0.5;
  const double d[4] = {t + 1, t, 1 - t, 2 - t};  // distances to the taps
  for (int k = 0; k < 4; ++k) {
    const double s = d[k];
    double v, dv;  // value and derivative with respect to the distance
    if (s <= 1) {
      v = ((a + 2) * s - (a + 3)) * s * s + 1;
      dv = (3 * (a + 2) * s - 2 * (a + 3)) * s;
    } else {
      v = ((a * s - 5 * a) * s + 8 * a) * s - 4 * a;
      dv = (3 * a * s - 10 * a) * s + 8 * a;
    }
    w[k] = v;
    // d(distance)/dx: +1 for the taps left of x (k = 0, 1), -1 for those right of it.
    dw[k] = k < 2 ? dv : -dv;
  }
}

double distance_to_polyline(const Vec2d& p, const std::vector<Vec2d>& line) {
  if (line.size() == 1) return (p - line[0]).norm();
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i + 1 < line.size(); ++i) {
    const Vec2d a = line[i], ab = line[i + 1] - line[i];
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (p - (a + t * ab)).norm());
  }
  return best;
}

// The bounding box of a non-empty polyline.
void band_box(const std::vector<Vec2d>& band, Vec2d& lo, Vec2d& hi) {
  lo = hi = band.front();
  for (const Vec2d& p : band) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
}

// A Gaussian blur's kernel size: ±3σ (OpenCV's default for floats is ±4σ, whose outer 0.27 % of
// the weight reaches past the 3σ margins the crops keep; and a third more taps).
cv::Size gaussian_size(double sigma) {
  const int k = 2 * static_cast<int>(std::ceil(3 * sigma)) + 1;
  return cv::Size(k, k);
}

// The pixels of `im` covering image pixels [x_lo, x_hi] × [y_lo, y_hi] plus `margin` on each
// side, clipped to the window, in window coordinates; none when the box is not finite or what is
// left is under 2·margin + min_inner pixels wide.
bool crop_rect(const GreyWindow& im, double x_lo, double y_lo, double x_hi, double y_hi, int margin, int min_inner,
               cv::Rect& out) {
  if (!(std::isfinite(x_lo) && std::isfinite(y_lo) && std::isfinite(x_hi) && std::isfinite(y_hi)) || im.v.empty()) return false;
  const auto clampi = [](double v) { return static_cast<int>(std::clamp(v, -1e8, 1e8)); };
  const int gx0 = std::max(0, clampi(std::floor(x_lo)) - im.x0 - margin);
  const int gy0 = std::max(0, clampi(std::floor(y_lo)) - im.y0 - margin);
  const int gx1 = std::min(im.width - 1, clampi(std::ceil(x_hi)) - im.x0 + margin);
  const int gy1 = std::min(im.height - 1, clampi(std::ceil(y_hi)) - im.y0 + margin);
  if (gx1 - gx0 < 2 * margin + min_inner || gy1 - gy0 < 2 * margin + min_inner) return false;
  out = cv::Rect(gx0, gy0, gx1 - gx0 + 1, gy1 - gy0 + 1);
  return true;
}

}  // namespace

bool sample_bicubic(const GreyWindow& im, double x, double y, double& value, double* gx, double* gy) {
  const double lx = x - im.x0, ly = y - im.y0;
  if (!(std::abs(lx) < 1e9 && std::abs(ly) < 1e9)) return false;  // NaN or absurd: no sample
  const double fx = std::floor(lx), fy = std::floor(ly);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  if (ix < 1 || iy < 1 || ix + 2 > im.width - 1 || iy + 2 > im.height - 1) return false;
  if (!gx && !gy) {
    // Values only: the inline single-precision path (match.hpp).
    value = detail::bicubic_value_inside(im, lx, ly);
    return true;
  }
  double wx[4], dwx[4], wy[4], dwy[4];
  keys(lx - fx, wx, dwx);
  keys(ly - fy, wy, dwy);
  double v = 0, vx = 0, vy = 0;
  for (int j = 0; j < 4; ++j) {
    const float* row = &im.v[static_cast<size_t>(iy - 1 + j) * im.width + (ix - 1)];
    double r = 0, rx = 0;
    for (int i = 0; i < 4; ++i) {
      r += wx[i] * row[i];
      rx += dwx[i] * row[i];
    }
    v += wy[j] * r;
    vx += wy[j] * rx;
    vy += dwy[j] * r;
  }
  value = v;
  if (gx) *gx = vx;
  if (gy) *gy = vy;
  return true;
}

double correlation(const std::vector<double>& a, const std::vector<double>& b) {
  const double n = static_cast<double>(a.size());
  if (a.empty() || a.size() != b.size()) return 0;
  double ma = 0, mb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    ma += a[i];
    mb += b[i];
  }
  ma /= n;
  mb /= n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0;
}

GreyWindow blurred_crop(const GreyWindow& im, double x_lo, double y_lo, double x_hi, double y_hi, double sigma) {
  const int m = static_cast<int>(std::ceil(3 * sigma)) + 1;
  GreyWindow out;
  cv::Rect rect;
  if (!crop_rect(im, x_lo, y_lo, x_hi, y_hi, m, 4, rect)) return out;
  const int gx0 = rect.x, gy0 = rect.y, gx1 = rect.x + rect.width - 1, gy1 = rect.y + rect.height - 1;
  const cv::Mat whole(im.height, im.width, CV_32F, const_cast<float*>(im.v.data()));
  cv::Mat blurred;
  cv::GaussianBlur(whole(rect), blurred, gaussian_size(sigma), sigma, sigma, cv::BORDER_REPLICATE);
  // Keep only what lies at least m pixels inside the source window.
  const int kx0 = std::max(gx0, m), ky0 = std::max(gy0, m);
  const int kx1 = std::min(gx1, im.width - 1 - m), ky1 = std::min(gy1, im.height - 1 - m);
  if (kx1 < kx0 || ky1 < ky0) return out;
  out.x0 = im.x0 + kx0;
  out.y0 = im.y0 + ky0;
  out.width = kx1 - kx0 + 1;
  out.height = ky1 - ky0 + 1;
  out.v.resize(static_cast<size_t>(out.width) * out.height);
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x)
      out.v[static_cast<size_t>(y) * out.width + x] = blurred.at<float>(ky0 - gy0 + y, kx0 - gx0 + x);
  return out;
}

ScaledWindow blurred_crop_scaled(const GreyWindow& im, double x_lo, double y_lo, double x_hi, double y_hi, double sigma) {
  ScaledWindow out;
  // Each halving is anti-aliased. cv::pyrDown's own 5-tap kernel is σ = 1 and passes 29 % at the
  // new Nyquist frequency; what it folds lands at low frequencies only from near the old Nyquist
  // frequency, where the kernel passes almost nothing, and the rest folds into the band that the
  // blur still to come removes. So a plain halving is enough while at least 1.6 of the next
  // level's pixels of blur remain after it; otherwise the level is first blurred to σ = 1.6 (4 %
  // at the new Nyquist frequency). Halvings continue while at least 1.2 coarse pixels of blur
  // remain to be applied at the end (a sampled Gaussian narrower than that departs from the
  // continuous one: at 0.85 px the result was 6 % of the signal off the direct blur on white
  // noise, at 2.4 px 0.5 %). (A full-resolution pre-blur is most of the cost: 240 µs on
  // a 400 × 400 crop, against 46 µs for the halving.)
  constexpr double kAntiAlias = 1.6;
  int levels = 0;
  bool pre_blur[4] = {false, false, false, false};
  double rest = sigma;  // blur still to apply, in the current level's pixels
  while (levels < 4) {
    const double plain = rest > 1 ? std::sqrt(rest * rest - 1) / 2 : 0;
    if (plain >= kAntiAlias) {
      rest = plain;
      ++levels;
      continue;
    }
    const double next = rest > kAntiAlias ? std::sqrt(rest * rest - kAntiAlias * kAntiAlias) / 2 : 0;
    if (next < 1.2) break;
    rest = next;
    pre_blur[levels++] = true;
  }
  const double f = std::pow(2.0, levels);
  // Bicubic sampling reaches two (coarse) pixels beyond a point; one more coarse pixel for the
  // rounding of the halvings' sizes and of the margin to whole coarse pixels.
  const double support = 3 * f + 1;
  x_lo -= support;
  y_lo -= support;
  x_hi += support;
  y_hi += support;
  if (levels == 0) {
    out.window = blurred_crop(im, x_lo, y_lo, x_hi, y_hi, sigma);
    out.origin = Vec2d(out.window.x0, out.window.y0);
    out.window.x0 = out.window.y0 = 0;
    return out;
  }
  // The full-resolution margin that the replicated borders cannot reach through: each halving
  // reads 2 px of its input either side (cv::pyrDown's 5 taps) after its pre-blur's 3σ, and the
  // last blur 3σ of the coarse level; one pixel more for rounding.
  const double pre = std::sqrt(kAntiAlias * kAntiAlias - 1);
  double reach_fine = 3 * rest * f + 1;
  for (int l = 0; l < levels; ++l) reach_fine += ((pre_blur[l] ? std::ceil(3 * pre) : 0) + 2) * std::pow(2.0, l);
  const int m = static_cast<int>(std::ceil(reach_fine));
  cv::Rect rect;
  if (!crop_rect(im, x_lo, y_lo, x_hi, y_hi, m, 8, rect)) return out;
  const cv::Mat whole(im.height, im.width, CV_32F, const_cast<float*>(im.v.data()));
  cv::Mat cur = whole(rect);
  for (int l = 0; l < levels; ++l) {
    cv::Mat smooth, down;
    if (pre_blur[l]) cv::GaussianBlur(cur, smooth, gaussian_size(pre), pre, pre, cv::BORDER_REPLICATE);
    else smooth = cur;
    cv::pyrDown(smooth, down, cv::Size((smooth.cols + 1) / 2, (smooth.rows + 1) / 2), cv::BORDER_REPLICATE);
    cur = down;
  }
  cv::Mat blurred;
  cv::GaussianBlur(cur, blurred, gaussian_size(rest), rest, rest, cv::BORDER_REPLICATE);
  // Drop what the replicated borders reach: m full-resolution pixels from each side of the crop.
  const int k = static_cast<int>(std::ceil(m / f));
  const int kx0 = k, ky0 = k, kx1 = blurred.cols - 1 - k, ky1 = blurred.rows - 1 - k;
  if (kx1 - kx0 < 8 || ky1 - ky0 < 8) return out;
  out.window.width = kx1 - kx0 + 1;
  out.window.height = ky1 - ky0 + 1;
  out.window.v.resize(static_cast<size_t>(out.window.width) * out.window.height);
  for (int y = 0; y < out.window.height; ++y)
    for (int x = 0; x < out.window.width; ++x)
      out.window.v[static_cast<size_t>(y) * out.window.width + x] = blurred.at<float>(ky0 + y, kx0 + x);
  out.factor = f;
  out.origin = Vec2d(im.x0 + rect.x + kx0 * f, im.y0 + rect.y + ky0 * f);
  return out;
}

double Template::valid_fraction() const {
  if (valid.empty()) return 0;
  size_t k = 0;
  for (const uint8_t b : valid) k += b != 0;
  return static_cast<double>(k) / static_cast<double>(valid.size());
}

Peak ncc_search(const Template& t, const GreyWindow& dst, const std::vector<Vec2d>& band, double band_px,
                const SearchOptions& opt) {
  Peak res;
  const int h = t.half, n = t.n();
  if (h < 1 || t.v.size() != static_cast<size_t>(n) * n || t.valid.size() != t.v.size()) {
    res.reason = "malformed template";
    return res;
  }
  // Candidate centres: within band_px of the band, with the whole template (and the refinement's
  // margin) inside the dst window.
  const int margin = h + 4;
  double bx0 = dst.x0 + margin, by0 = dst.y0 + margin;
  double bx1 = dst.x0 + dst.width - 1 - margin, by1 = dst.y0 + dst.height - 1 - margin;
  if (!band.empty()) {
    Vec2d lo, hi;
    band_box(band, lo, hi);
    bx0 = std::max(bx0, lo.x() - band_px);
    by0 = std::max(by0, lo.y() - band_px);
    bx1 = std::min(bx1, hi.x() + band_px);
    by1 = std::min(by1, hi.y() + band_px);
  }
  if (!(bx0 <= bx1 && by0 <= by1)) {
    res.reason = "the search region is outside the image";
    return res;
  }
  const int cx0 = static_cast<int>(std::ceil(bx0)), cy0 = static_cast<int>(std::ceil(by0));
  const int cx1 = static_cast<int>(std::floor(bx1)), cy1 = static_cast<int>(std::floor(by1));
  if (cx1 < cx0 || cy1 < cy0) {
    res.reason = "the search region is outside the image";
    return res;
  }
  bool holes = false;
  cv::Mat tm(n, n, CV_32F), mask(n, n, CV_32F);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const size_t k = static_cast<size_t>(j) * n + i;
      const bool ok = t.valid[k] != 0;
      holes |= !ok;
      tm.at<float>(j, i) = ok ? static_cast<float>(t.v[k]) : 0.f;
      mask.at<float>(j, i) = ok ? 1.f : 0.f;
    }
  cv::Mat region(cy1 - cy0 + n, cx1 - cx0 + n, CV_32F);
  for (int y = 0; y < region.rows; ++y)
    for (int x = 0; x < region.cols; ++x) region.at<float>(y, x) = dst.at(cx0 - h - dst.x0 + x, cy0 - h - dst.y0 + y);
  cv::Mat score;
  if (holes)
    cv::matchTemplate(region, tm, score, cv::TM_CCOEFF_NORMED, mask);
  else
    cv::matchTemplate(region, tm, score, cv::TM_CCOEFF_NORMED);
  // Admissible positions, then the best, the second best outside the exclusion radius.
  cv::Mat admissible(score.rows, score.cols, CV_8U, cv::Scalar(0));
  double best = -2;
  int px = -1, py = -1;
  for (int y = 0; y < score.rows; ++y)
    for (int x = 0; x < score.cols; ++x) {
      const double s = score.at<float>(y, x);
      if (!std::isfinite(s)) continue;
      if (!band.empty() && distance_to_polyline(Vec2d(cx0 + x, cy0 + y), band) > band_px) continue;
      admissible.at<uint8_t>(y, x) = 1;
      if (s > best) {
        best = s;
        px = x;
        py = y;
      }
    }
  if (px < 0) {
    res.reason = "no admissible position in the search region";
    return res;
  }
  res.pixel = Vec2d(cx0 + px, cy0 + py);
  res.score = best;
  auto vertex = [&](int ax, int ay) {
    const int lx = px - ax, ly = py - ay, rx = px + ax, ry = py + ay;
    if (lx < 0 || ly < 0 || rx >= score.cols || ry >= score.rows || !admissible.at<uint8_t>(ly, lx) ||
        !admissible.at<uint8_t>(ry, rx))
      return 0.0;
    const double l = score.at<float>(ly, lx), r = score.at<float>(ry, rx);
    const double curvature = l - 2 * best + r;
    return curvature < 0 ? std::clamp(0.5 * (l - r) / curvature, -0.5, 0.5) : 0.0;
  };
  res.subpixel = res.pixel + Vec2d(vertex(1, 0), vertex(0, 1));
  double second = -1, ring = 0;
  int ring_n = 0;
  bool border = false;
  for (int y = 0; y < score.rows; ++y)
    for (int x = 0; x < score.cols; ++x) {
      if (!admissible.at<uint8_t>(y, x)) continue;
      const double s = score.at<float>(y, x);
      const int dx = x - px, dy = y - py;
      const double d = std::sqrt(static_cast<double>(dx * dx + dy * dy));
      if (d > opt.exclusion_px && s > second) {
        // Only a local maximum counts: the main peak's own shoulder is not a second peak.
        bool local_max = true;
        for (int ny = std::max(0, y - 1); ny <= std::min(score.rows - 1, y + 1) && local_max; ++ny)
          for (int nx = std::max(0, x - 1); nx <= std::min(score.cols - 1, x + 1); ++nx)
            if (admissible.at<uint8_t>(ny, nx) && score.at<float>(ny, nx) > s) local_max = false;
        if (local_max) second = s;
      }
      if (std::max(std::abs(dx), std::abs(dy)) == 2) {
        ring += s;
        ++ring_n;
      }
      if (d == 0) {
        // On the border: a neighbour of the peak is not admissible.
        for (int ny = y - 1; ny <= y + 1; ++ny)
          for (int nx = x - 1; nx <= x + 1; ++nx)
            if (nx < 0 || ny < 0 || nx >= score.cols || ny >= score.rows || !admissible.at<uint8_t>(ny, nx)) border = true;
      }
    }
  res.second = second;
  res.sharpness = ring_n > 0 ? best - ring / ring_n : 0;
  res.on_border = border;
  res.ok = true;
  return res;
}

namespace {

// Bicubic values (and gradients) on the n × n grid corner + (i, j): every point has the same
// fractional offset, so the kernel weights are computed once and the 4 × 4 convolution is done
// as a horizontal then a vertical pass (sample_bicubic's values to rounding). False when the grid
// reaches the window's edge.
bool sample_grid(const GreyWindow& im, const Vec2d& corner, int n, std::vector<double>& v, std::vector<double>* gx,
                 std::vector<double>* gy) {
  const double lx = corner.x() - im.x0, ly = corner.y() - im.y0;
  if (!(std::abs(lx) < 1e9 && std::abs(ly) < 1e9)) return false;
  const double fx = std::floor(lx), fy = std::floor(ly);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  if (ix < 1 || iy < 1 || ix + n + 1 > im.width - 1 || iy + n + 1 > im.height - 1) return false;
  double wx[4], dwx[4], wy[4], dwy[4];
  keys(lx - fx, wx, dwx);
  keys(ly - fy, wy, dwy);
  const int rows = n + 3;
  thread_local std::vector<double> hr, hx;
  hr.assign(static_cast<size_t>(rows) * n, 0);
  hx.assign(static_cast<size_t>(rows) * n, 0);
  for (int y = 0; y < rows; ++y) {
    const float* row = &im.v[static_cast<size_t>(iy - 1 + y) * im.width + (ix - 1)];
    for (int x = 0; x < n; ++x) {
      double r = 0, rx = 0;
      for (int i = 0; i < 4; ++i) {
        r += wx[i] * row[x + i];
        rx += dwx[i] * row[x + i];
      }
      hr[static_cast<size_t>(y) * n + x] = r;
      hx[static_cast<size_t>(y) * n + x] = rx;
    }
  }
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      double a = 0, ax = 0, ay = 0;
      for (int j = 0; j < 4; ++j) {
        const double r = hr[static_cast<size_t>(y + j) * n + x];
        a += wy[j] * r;
        ax += wy[j] * hx[static_cast<size_t>(y + j) * n + x];
        ay += dwy[j] * r;
      }
      const size_t k = static_cast<size_t>(y) * n + x;
      v[k] = a;
      if (gx) (*gx)[k] = ax;
      if (gy) (*gy)[k] = ay;
    }
  return true;
}

}  // namespace

namespace {

// The template's valid values (a) and dst's samples at them (b), and their correlation.
double valid_correlation(const Template& tp, const std::vector<double>& vals, std::vector<double>& a, std::vector<double>& b) {
  for (size_t k = 0; k < tp.v.size(); ++k)
    if (tp.valid[k]) {
      a.push_back(tp.v[k]);
      b.push_back(vals[k]);
    }
  return correlation(a, b);
}

// The translation refinement (the 2 × 2 part stays the given warp), forward additive: Gauss-Newton
// with the parameter set fixed at compile time (fixed-size normal equations: a third of the time
// of dynamic ones on a 31 × 31 template).
template <bool Photometric>
Refinement refine_translation(const Template& tp, const GreyWindow& dst, const Vec2d& start, const Eigen::Matrix2d& warp,
                        const RefineOptions& opt) {
  Refinement res;
  const int h = tp.half, n = tp.n();
  if (h < 1 || tp.v.size() != static_cast<size_t>(n) * n || tp.valid.size() != tp.v.size()) {
    res.reason = "malformed template";
    return res;
  }
  Vec2d t = start;
  const Eigen::Matrix2d& A = warp;
  double g = 1, b = 0;
  constexpr int np = 2 + (Photometric ? 2 : 0);
  std::vector<double> vals(tp.v.size());
  Eigen::Matrix<double, np, np> H;
  Eigen::Matrix<double, np, 1> r, J;
  // A pure translation samples a regular grid: the separable path (the same sums, in another
  // order only across taps; a third of the time).
  const bool grid = warp == Eigen::Matrix2d::Identity();
  std::vector<double> gvals, ggx, ggy;
  if (grid) {
    gvals.resize(tp.v.size());
    ggx.resize(tp.v.size());
    ggy.resize(tp.v.size());
  }
  auto gather = [&](bool grad) {
    if (grad) {
      H.setZero();
      r.setZero();
    }
    if (grid && !sample_grid(dst, t - Vec2d(h, h), n, gvals, grad ? &ggx : nullptr, grad ? &ggy : nullptr)) return false;
    for (int j = -h; j <= h; ++j)
      for (int i = -h; i <= h; ++i) {
        const size_t k = static_cast<size_t>(j + h) * n + (i + h);
        if (!tp.valid[k]) continue;
        double v, gx = 0, gy = 0;
        if (grid) {
          v = gvals[k];
          gx = ggx[k];
          gy = ggy[k];
        } else {
          const Vec2d p = t + A * Vec2d(i, j);
          if (!sample_bicubic(dst, p.x(), p.y(), v, grad ? &gx : nullptr, grad ? &gy : nullptr)) return false;
        }
        vals[k] = v;
        if (!grad) continue;
        J[0] = gx;
        J[1] = gy;
        int c = 2;
        if constexpr (Photometric) {
          J[c++] = -tp.v[k];
          J[c++] = -1;
        }
        const double e = v - (g * tp.v[k] + b);
        H.noalias() += J * J.transpose();
        r.noalias() += J * e;
      }
    return true;
  };
  if (!gather(false)) {
    res.reason = "the match is too close to the image edge";
    return res;
  }
  bool converged = false;
  int it = 0;
  for (; it < opt.max_iterations; ++it) {
    if (!gather(true)) {
      res.reason = "the refinement left the image";
      return res;
    }
    const Eigen::Matrix<double, np, 1> step = -H.ldlt().solve(r);
    if (!step.allFinite()) {
      res.reason = "the refinement is singular (no texture?)";
      return res;
    }
    t += step.template head<2>();
    if constexpr (Photometric) {
      g += step[2];
      b += step[3];
    }
    if ((t - start).norm() > opt.max_move_px) {
      res.reason = "the refinement moved " + fmt("%.2f", (t - start).norm()) + " px from its start";
      return res;
    }
    if (step.template head<2>().norm() < opt.tolerance_px) {
      converged = true;
      ++it;
      break;
    }
  }
  res.iterations = it;
  if (!converged) {
    res.reason = "the refinement did not converge";
    return res;
  }
  if (!gather(false)) {
    res.reason = "the refinement left the image";
    return res;
  }
  std::vector<double> a, bv;
  res.ncc = valid_correlation(tp, vals, a, bv);
  res.pixel = t;
  res.warp = A;
  res.gain = g;
  res.bias = b;
  res.ok = true;
  return res;
}

// The affine refinement, inverse compositional (Baker and Matthews, IJCV 2004): the Jacobian is
// the template's, so the 6 × 6 normal matrix is built once and each iteration only samples dst's
// values (no gradients, no outer products: a fifth of the forward-additive cost per iteration).
// Gain and bias are projected out (the same paper's "project out" for linear appearance: the
// error and the steepest-descent images are made orthogonal to 1 and T), so the normal matrix
// does not change with them; the step is divided by the current gain, because dst's gradient
// is the gain times the template's. The fixed point is the forward-additive one to first order;
// without noise both are the exact alignment.
template <bool Photometric, bool Curved>
Refinement refine_inverse(const Template& tp, const GreyWindow& dst, const Vec2d& start, const Eigen::Matrix2d& warp,
                          const RefineOptions& opt) {
  // The parameters: translation, the 2 × 2 part and, curved, the three curvature terms.
  constexpr int P = Curved ? 9 : 6;
  using VecP = Eigen::Matrix<double, P, 1>;
  using MatP = Eigen::Matrix<double, P, P>;
  Refinement res;
  const int h = tp.half, n = tp.n();
  if (h < 1 || tp.v.size() != static_cast<size_t>(n) * n || tp.valid.size() != tp.v.size()) {
    res.reason = "malformed template";
    return res;
  }
  // The template's gradient: central differences, of fourth order where the template reaches
  // (the template is a sample of a blurred image, so its differences are close to the blurred
  // signal's derivative), one-sided at its edges and holes. The gradient only steers the steps:
  // the fixed point is where dst matches the template, however the gradient is approximated.
  // The validity is read through a border of two invalid pixels, so no lookup needs a test.
  const int np = n + 4;
  std::vector<uint8_t> pv(static_cast<size_t>(np) * np, 0);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) pv[static_cast<size_t>(j + 2) * np + (i + 2)] = tp.valid[static_cast<size_t>(j) * n + i] != 0;
  auto ok = [&](int i, int j) { return pv[static_cast<size_t>(j + h + 2) * np + (i + h + 2)] != 0; };
  auto at = [&](int i, int j) { return static_cast<double>(tp.v[static_cast<size_t>(j + h) * n + (i + h)]); };
  auto diff = [&](int i, int j, int di, int dj) {
    const bool fwd = ok(i + di, j + dj), back = ok(i - di, j - dj);
    if (fwd && back && ok(i + 2 * di, j + 2 * dj) && ok(i - 2 * di, j - 2 * dj))
      return (8 * (at(i + di, j + dj) - at(i - di, j - dj)) - (at(i + 2 * di, j + 2 * dj) - at(i - 2 * di, j - 2 * dj))) / 12;
    if (fwd && back) return (at(i + di, j + dj) - at(i - di, j - dj)) / 2;
    return fwd ? at(i + di, j + dj) - at(i, j) : at(i, j) - at(i - di, j - dj);
  };
  // The fit's pixels: their offsets (as doubles, as the warp uses them), template values and
  // steepest-descent images (P × N, so the normal matrix is one matrix product).
  const Vec2d dir = Curved ? opt.curvature_direction.normalized() : Vec2d::Zero();
  const double inv_h2 = 1.0 / (static_cast<double>(h) * h);
  std::vector<double> pi, pj, tv;
  pi.reserve(tp.v.size());
  pj.reserve(tp.v.size());
  tv.reserve(tp.v.size());
  Eigen::Matrix<double, P, Eigen::Dynamic> SD(P, static_cast<Eigen::Index>(tp.v.size()));
  Eigen::Index N = 0;
  for (int j = -h; j <= h; ++j)
    for (int i = -h; i <= h; ++i) {
      // A gradient needs a neighbour on at least one side along each axis.
      if (!ok(i, j) || !(ok(i - 1, j) || ok(i + 1, j)) || !(ok(i, j - 1) || ok(i, j + 1))) continue;
      const double gx = diff(i, j, 1, 0), gy = diff(i, j, 0, 1);
      pi.push_back(i);
      pj.push_back(j);
      tv.push_back(at(i, j));
      if constexpr (Curved) {
        const double gd = (gx * dir.x() + gy * dir.y()) * inv_h2;
        SD.col(N++) << gx, gy, gx * i, gx * j, gy * i, gy * j, gd * i * i, gd * i * j, gd * j * j;
      } else {
        SD.col(N++) << gx, gy, gx * i, gx * j, gy * i, gy * j;
      }
    }
  if (N < 16) {
    res.reason = "the template has too few valid pixels";
    return res;
  }
  SD.conservativeResize(Eigen::NoChange, N);
  const Eigen::Map<const Eigen::VectorXd> T(tv.data(), N);
  const double count = static_cast<double>(N);
  const double tmean = T.mean();
  const Eigen::VectorXd Tc = T.array() - tmean;
  const double tnorm2 = Tc.squaredNorm();
  if (Photometric) {
    if (!(tnorm2 > 1e-12 * count)) {
      res.reason = "the refinement is singular (no texture?)";
      return res;
    }
    // Orthogonal to 1 and to T - mean(T) (which spans the same space as 1 and T).
    const VecP s1 = SD.rowwise().sum(), st = SD * Tc;
    SD -= (s1 / count) * Eigen::RowVectorXd::Ones(N) + (st / tnorm2) * Tc.transpose();
  }
  const MatP H = SD * SD.transpose();
  // The affine stage's normal matrix (the top-left 6 × 6 of the curved one).
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H.template topLeftCorner<6, 6>());
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-9 * std::max(1.0, ldlt.vectorD().maxCoeff()))) {
    res.reason = "the refinement is singular (no texture?)";
    return res;
  }
  Vec2d t = start;
  Eigen::Matrix2d A = warp;
  Eigen::Vector3d q = Eigen::Vector3d::Zero();  // the curvature (curved stage)
  Vec2d Ad = Vec2d::Zero();                      // A·d: where the curvature moves a sample
  Eigen::VectorXd vals(N);  // dst at the fit's pixels
  // The template's corners under the warp bound every sample (an affine map keeps the square
  // convex): inside the window's bicubic margin (1 px left/top, 2 px right/bottom, less a hair for
  // rounding), no sample needs its own test.
  // With the curvature, a sample is off the affine square by at most |A d| (|q0| + |q1| + |q2|)
  // (each term's weight is at most 1 on the template).
  auto inside = [&] {
    double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
    const double bend = Curved ? Ad.norm() * q.template lpNorm<1>() : 0.0;
    for (const int si : {-h, h})
      for (const int sj : {-h, h}) {
        const Vec2d corner = t + A * Vec2d(si, sj) - Vec2d(dst.x0, dst.y0);
        x0 = std::min(x0, corner.x());
        x1 = std::max(x1, corner.x());
        y0 = std::min(y0, corner.y());
        y1 = std::max(y1, corner.y());
      }
    const double m = 1e-6 + bend;  // a hair for rounding, and the curvature's reach
    return x0 >= 1 + m && y0 >= 1 + m && x1 <= dst.width - 2 - m && y1 <= dst.height - 2 - m;
  };
  // dst at the current warp over the fit's pixels, and the step's right-hand side with it:
  // r = SD (vals - T), or SD vals when SD ⊥ T (photometric), summed pixel by pixel in order.
  VecP r = VecP::Zero();
  int stage = 0;  // 1: with the curvature (curved, below); 0: affine only
  auto sample = [&] {
    if (!inside()) return false;
    const double ox = t.x() - dst.x0, oy = t.y() - dst.y0;
    const double a00 = A(0, 0), a01 = A(0, 1), a10 = A(1, 0), a11 = A(1, 1);
    double r0 = 0, r1 = 0, r2 = 0, r3 = 0, r4 = 0, r5 = 0;
    const double* sd = SD.data();
    // Without curvature (or after the curved refinement failed), the affine samples and six sums.
    // The two loops are written out apiece: one loop over an array of K sums (unrolled) gave the
    // same bytes but a 5 % slower handoff refinement (measured with `mastsim bench handoff`).
    if (!Curved || stage == 0) {
      for (Eigen::Index k = 0; k < N; ++k, sd += P) {
        const double i = pi[static_cast<size_t>(k)], j = pj[static_cast<size_t>(k)];
        const double v = detail::bicubic_value_inside(dst, ox + (a00 * i + a01 * j), oy + (a10 * i + a11 * j));
        vals[k] = v;
        const double e = Photometric ? v : v - tv[static_cast<size_t>(k)];
        r0 += sd[0] * e;
        r1 += sd[1] * e;
        r2 += sd[2] * e;
        r3 += sd[3] * e;
        r4 += sd[4] * e;
        r5 += sd[5] * e;
      }
      r.template head<6>() << r0, r1, r2, r3, r4, r5;
    } else if constexpr (Curved) {
      double r6 = 0, r7 = 0, r8 = 0;
      const double q0 = q[0] * inv_h2, q1 = q[1] * inv_h2, q2 = q[2] * inv_h2;
      for (Eigen::Index k = 0; k < N; ++k, sd += 9) {
        const double i = pi[static_cast<size_t>(k)], j = pj[static_cast<size_t>(k)];
        const double b = (q0 * i + q1 * j) * i + q2 * j * j;
        const double v = detail::bicubic_value_inside(dst, ox + (a00 * i + a01 * j) + Ad.x() * b, oy + (a10 * i + a11 * j) + Ad.y() * b);
        vals[k] = v;
        const double e = Photometric ? v : v - tv[static_cast<size_t>(k)];
        r0 += sd[0] * e;
        r1 += sd[1] * e;
        r2 += sd[2] * e;
        r3 += sd[3] * e;
        r4 += sd[4] * e;
        r5 += sd[5] * e;
        r6 += sd[6] * e;
        r7 += sd[7] * e;
        r8 += sd[8] * e;
      }
      r.template tail<3>() << r6, r7, r8;
      r.template head<6>() << r0, r1, r2, r3, r4, r5;
    }
    return true;
  };
  if (!inside()) {
    res.reason = "the match is too close to the image edge";
    return res;
  }
  // Converged when a step moves the template's centre by less than the tolerance and its corners
  // by less than ten times that (the 2 × 2 part converges more slowly than the position, which it
  // moves only to second order).
  const double corner_tolerance = 10 * opt.tolerance_px / h;
  bool converged = false;
  int it = 0;
  double g = 1;
  // Curved: the curvature is estimated with the rest from the first iteration (stage 1), with
  // its prior weighted by lambda = (the residual variance at the current warp, gain and bias
  // fitted) / sigma², re-estimated each iteration: while the fit is still off, the larger
  // residual holds the curvature back; at convergence lambda is the fit's own. Where it fails (it
  // leaves the image or its start's reach, or does not converge within kCurvedIterations), the
  // plain affine refinement runs again from the start (stage 0) and ends without curvature.
  constexpr int kCurvedIterations = 20;
  int curved_iterations = 0;
  double lambda = 0;
  if constexpr (Curved) {
    stage = 1;
    Ad = A * dir;
  }
  // Stage 1's failure: back to the start, affine only (true); stage 0's: the refinement fails.
  auto give_up = [&](const std::string& why) {
    if (stage == 1) {
      t = start;
      A = warp;
      q.setZero();
      Ad = Vec2d::Zero();
      stage = 0;
      return true;
    }
    res.reason = why;
    return false;
  };
  for (; it < opt.max_iterations || stage == 1; ++it) {
    if (stage == 1 && ++curved_iterations > kCurvedIterations) {
      give_up("");
      continue;
    }
    if (!sample()) {
      if (give_up("the refinement left the image")) continue;
      return res;
    }
    if constexpr (Photometric) {
      // SD ⊥ 1 and T: SDᵀ(dst - g T - b) = SDᵀ dst (r, from the samples).
      g = Tc.dot(vals) / tnorm2;
      if (!(g > 1e-3)) {
        if (give_up("the refinement lost the template's contrast")) continue;
        return res;
      }
    }
    if (Curved && stage == 1) {
      // The image noise: the residual at the current warp, gain and bias fitted.
      const Eigen::Map<const Eigen::VectorXd> V(vals.data(), N);
      const double vm = V.mean(), gl = Tc.dot(V) / tnorm2;
      const double noise2 = ((V.array() - vm) - gl * Tc.array()).square().mean();
      lambda = std::max(noise2, 1e-12) / (opt.curvature_sigma_px * opt.curvature_sigma_px);
    }
    VecP dp = VecP::Zero();
    if constexpr (Curved) {
      if (stage == 1) {
        // MAP step: (g² H + λ P) dp = g r + λ P q, P the curvature's block; the new curvature
        // is q - dp_q (below).
        MatP Hq = g * g * H;
        VecP rq = g * r;
        for (int c = 0; c < 3; ++c) {
          Hq(6 + c, 6 + c) += lambda;
          rq[6 + c] += lambda * q[c];
        }
        dp = Hq.ldlt().solve(rq);
      }
    }
    if (stage == 0) dp.template head<6>() = ldlt.solve(r.template head<6>()) / g;
    // W(x) = t + A (x + d q·φ(x)) composed with the inverse of x -> (I + D) x + d' + d dq·φ(x)
    // (the curvature's part to first order in its step).
    Eigen::Matrix2d M;
    M << 1 + dp[2], dp[3], dp[4], 1 + dp[5];
    if (!dp.allFinite() || !(std::abs(M.determinant()) > 1e-6)) {
      if (give_up("the refinement is singular (no texture?)")) continue;
      return res;
    }
    const Eigen::Matrix2d AM = A * M.inverse();
    const Vec2d t_new = t - AM * dp.template head<2>();
    const double moved = (t_new - t).norm(), da = (AM - A).norm();
    t = t_new;
    A = AM;
    double dq = 0;
    if constexpr (Curved) {
      if (stage == 1) {
        q -= dp.template tail<3>();
        dq = dp.template tail<3>().template lpNorm<Eigen::Infinity>();
        Ad = A * dir;
      }
    }
    if ((t - start).norm() > opt.max_move_px) {
      if (give_up("the refinement moved " + fmt("%.2f", (t - start).norm()) + " px from its start")) continue;
      return res;
    }
    if (moved < opt.tolerance_px && da < corner_tolerance && dq < 10 * opt.tolerance_px) {
      // A curved result whose samples reach outside the window: the affine refinement resumes.
      if (Curved && stage == 1 && !inside() && give_up("")) continue;
      converged = true;
      ++it;
      break;
    }
  }
  res.iterations = it;
  res.curvature = q;
  if (!converged) {
    res.reason = "the refinement did not converge";
    return res;
  }
  if (!inside() || !(A.determinant() > 0.25 * std::abs(warp.determinant()))) {
    res.reason = "the refined warp is implausible";
    return res;
  }
  // The score, gain and bias from the last iteration's samples, over the fit's pixels: its warp
  // is within the tolerance of the result's.
  const std::vector<double>& a = tv;
  const std::vector<double> bv(vals.data(), vals.data() + N);
  res.ncc = correlation(a, bv);
  // The gain and bias of dst against the template over the valid pixels (least squares).
  if (Photometric) {
    double ma = 0, mb = 0, sab = 0, saa = 0;
    for (size_t k = 0; k < a.size(); ++k) {
      ma += a[k];
      mb += bv[k];
    }
    ma /= static_cast<double>(a.size());
    mb /= static_cast<double>(a.size());
    for (size_t k = 0; k < a.size(); ++k) {
      sab += (a[k] - ma) * (bv[k] - mb);
      saa += (a[k] - ma) * (a[k] - ma);
    }
    res.gain = saa > 0 ? sab / saa : 1;
    res.bias = mb - res.gain * ma;
  }
  res.pixel = t;
  res.warp = A;
  res.ok = true;
  return res;
}

}  // namespace

Refinement refine(const Template& tp, const GreyWindow& dst, const Vec2d& start, const Eigen::Matrix2d& warp,
                  const RefineOptions& opt) {
  if (opt.affine) {
    if (opt.curvature_sigma_px > 0 && opt.curvature_direction.norm() > 0)
      return opt.photometric ? refine_inverse<true, true>(tp, dst, start, warp, opt)
                             : refine_inverse<false, true>(tp, dst, start, warp, opt);
    return opt.photometric ? refine_inverse<true, false>(tp, dst, start, warp, opt)
                           : refine_inverse<false, false>(tp, dst, start, warp, opt);
  }
  return opt.photometric ? refine_translation<true>(tp, dst, start, warp, opt) : refine_translation<false>(tp, dst, start, warp, opt);
}

MatchResult match_patch(const GreyWindow& src_in, const Vec2d& src_pixel, const GreyWindow& dst_in,
                        const Eigen::Matrix2d& predicted, const std::vector<Vec2d>& band, double band_px,
                        const MatchOptions& opt) {
  MatchResult res;
  const int h = opt.half, n = 2 * h + 1;
  if (!(std::abs(predicted.determinant()) > 1e-6) || !predicted.allFinite()) {
    res.reason = "the predicted warp is singular";
    return res;
  }
  GreyWindow src_b, dst_b;
  const GreyWindow* srcp = &src_in;
  const GreyWindow* dstp = &dst_in;
  if (opt.blur_sigma > 0) {
    // Only what the template and the search need.
    const double rs = 1.5 * h * std::max(1.0, predicted.inverse().norm()) + 4;
    src_b = blurred_crop(src_in, src_pixel.x() - rs, src_pixel.y() - rs, src_pixel.x() + rs, src_pixel.y() + rs,
                         opt.blur_sigma);
    double lx = dst_in.x0, ly = dst_in.y0, hx = dst_in.x0 + dst_in.width - 1, hy = dst_in.y0 + dst_in.height - 1;
    if (!band.empty()) {
      Vec2d blo, bhi;
      band_box(band, blo, bhi);
      const double rd = band_px + 1.5 * h * std::max(1.0, predicted.norm()) + opt.max_refine_px + 8;
      lx = std::max(lx, blo.x() - rd);
      ly = std::max(ly, blo.y() - rd);
      hx = std::min(hx, bhi.x() + rd);
      hy = std::min(hy, bhi.y() + rd);
    }
    dst_b = blurred_crop(dst_in, lx, ly, hx, hy, opt.blur_sigma);
    if (src_b.v.empty() || dst_b.v.empty()) {
      res.reason = "the patch or the search region is outside the image";
      return res;
    }
    srcp = &src_b;
    dstp = &dst_b;
  }
  const GreyWindow& src = *srcp;
  const GreyWindow& dst = *dstp;
  // The template in src geometry, T(u) = src(src_pixel + u) (refined with A starting at the
  // prediction), and warped into dst geometry for the coarse search, T'(v) = src(src_pixel + A⁻¹ v).
  const Eigen::Matrix2d inv = predicted.inverse();
  Template tmpl, warped;
  tmpl.half = warped.half = h;
  tmpl.v.resize(static_cast<size_t>(n) * n);
  warped.v.resize(tmpl.v.size());
  tmpl.valid.assign(tmpl.v.size(), 1);
  warped.valid.assign(tmpl.v.size(), 1);
  for (int j = -h; j <= h; ++j)
    for (int i = -h; i <= h; ++i) {
      const size_t k = static_cast<size_t>(j + h) * n + (i + h);
      double v = 0;
      if (!sample_bicubic(src, src_pixel.x() + i, src_pixel.y() + j, v)) {
        res.reason = "the patch around the source pixel is not inside the source image";
        return res;
      }
      tmpl.v[k] = v;
      const Vec2d s = src_pixel + inv * Vec2d(i, j);
      if (!sample_bicubic(src, s.x(), s.y(), v)) {
        res.reason = "the warped patch is not inside the source image";
        return res;
      }
      // The coarse search's template is single precision, as OpenCV takes it.
      warped.v[k] = static_cast<float>(v);
    }
  const Peak peak = ncc_search(warped, dst, band, band_px);
  res.peak = peak;
  if (!peak.ok) {
    res.reason = peak.reason;
    return res;
  }
  res.ncc = peak.score;
  if (!(peak.score >= opt.min_ncc)) {
    res.reason = "no match: best NCC " + fmt("%.3f", peak.score) + " below " + fmt("%.2f", opt.min_ncc);
    return res;
  }
  RefineOptions ro;
  ro.affine = opt.affine;
  ro.photometric = opt.photometric;
  ro.max_iterations = opt.max_iterations;
  ro.max_move_px = opt.max_refine_px;
  const Refinement r = refine(tmpl, dst, peak.pixel, predicted, ro);
  if (!r.ok) {
    res.reason = r.reason;
    if (res.reason.rfind("the refinement moved", 0) == 0) res.reason += " (NCC peak)";
    return res;
  }
  res.refined_ncc = r.ncc;
  res.pixel = r.pixel;
  res.ok = true;
  return res;
}

}  // namespace mastsim::match
