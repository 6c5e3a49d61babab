#include "scenes/apriltag.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

namespace mastsim::scenes {
namespace {

using FamilyPtr = std::unique_ptr<apriltag_family_t, decltype(&tag36h11_destroy)>;

FamilyPtr make_family() {
  FamilyPtr family(tag36h11_create(), &tag36h11_destroy);
  if (!family) throw std::runtime_error("tag36h11_create failed");
  return family;
}

}  // namespace

int TagPattern::family_size() {
  static const int n = static_cast<int>(make_family()->ncodes);
  return n;
}

TagPattern::TagPattern(int id) : id_(id) {
  const FamilyPtr family = make_family();
  const apriltag_family_t& fam = *family;
  if (id < 0 || static_cast<uint32_t>(id) >= fam.ncodes) {
    throw std::invalid_argument("TagPattern: tag36h11 id " + std::to_string(id) + " out of range [0, " +
                                std::to_string(fam.ncodes) + ")");
  }
  const int total = fam.total_width;
  const int at_border = fam.width_at_border;
  if (total <= 0 || at_border <= 0 || at_border > total || fam.nbits == 0 || fam.nbits > 64) {
    throw std::logic_error("TagPattern: unexpected tag36h11 family geometry");
  }
  cells_ = total;
  cells_black_.assign(static_cast<size_t>(total * total), 1);  // background black

  // One-cell white ring around the black border (for normal-border families it is the outermost
  // ring; for reversed-border families it is the border itself), as apriltag_to_image() draws it.
  const int white_width = at_border + (fam.reversed_border ? 0 : 2);
  const int white_lo = (total - white_width) / 2, white_hi = white_lo + white_width - 1;
  for (int cy = white_lo; cy <= white_hi; ++cy) {
    for (int cx = white_lo; cx <= white_hi; ++cx) {
      if (cx == white_lo || cx == white_hi || cy == white_lo || cy == white_hi) {
        cells_black_[static_cast<size_t>(cy * total + cx)] = 0;
      }
    }
  }

  // Data bits: bit i (bit_x[i], bit_y[i]), in "bit coordinates" whose origin is the black border's
  // top-left cell, is the code's bit (nbits - 1 - i), most significant first; 1 = white. bit_x/bit_y
  // are stored as uint32_t but may hold negative values (cells outside the border); read as int32.
  const int border_start = (total - at_border) / 2;
  const uint64_t code = fam.codes[id];
  for (uint32_t i = 0; i < fam.nbits; ++i) {
    const int cx = static_cast<int32_t>(fam.bit_x[i]) + border_start;
    const int cy = static_cast<int32_t>(fam.bit_y[i]) + border_start;
    if (cx < 0 || cy < 0 || cx >= total || cy >= total) {
      throw std::logic_error("TagPattern: tag36h11 bit position outside the tag");
    }
    if ((code >> (fam.nbits - 1 - i)) & 1u) cells_black_[static_cast<size_t>(cy * total + cx)] = 0;
  }

  // The detector's ideal tag coordinates [-1, 1] span the width_at_border cells of the black square.
  square_lo_ = static_cast<double>(border_start) / total;
  square_hi_ = static_cast<double>(border_start + at_border) / total;
}

int TagPattern::cell_of(double u) const {
  int c = std::clamp(static_cast<int>(std::floor(u * cells_)), 0, cells_ - 1);
  // Make the boundaries exactly the doubles k / cells_ used by black_fraction().
  if (c > 0 && u < static_cast<double>(c) / cells_) --c;
  if (c + 1 < cells_ && u >= static_cast<double>(c + 1) / cells_) ++c;
  return c;
}

bool TagPattern::black(double s, double t) const {
  if (!(s >= 0.0 && s <= 1.0 && t >= 0.0 && t <= 1.0)) return false;  // also rejects NaN
  return cell_black(cell_of(s), cell_of(t));
}

std::array<Eigen::Vector2d, 4> TagPattern::detector_corners() const {
  const double lo = square_lo_, hi = square_hi_;
  return {Eigen::Vector2d(lo, hi), Eigen::Vector2d(hi, hi), Eigen::Vector2d(hi, lo), Eigen::Vector2d(lo, lo)};
}

double TagPattern::black_fraction(double s0, double t0, double s1, double t1) const {
  if (s1 < s0) std::swap(s0, s1);
  if (t1 < t0) std::swap(t0, t1);
  const double area = (s1 - s0) * (t1 - t0);
  if (!(area > 0.0)) return black(0.5 * (s0 + s1), 0.5 * (t0 + t1)) ? 1.0 : 0.0;

  const double a0 = std::max(s0, 0.0), a1 = std::min(s1, 1.0);
  const double b0 = std::max(t0, 0.0), b1 = std::min(t1, 1.0);
  if (!(a1 > a0 && b1 > b0)) return 0.0;
  const int cx0 = cell_of(a0), cx1 = cell_of(a1), cy0 = cell_of(b0), cy1 = cell_of(b1);
  const double n = cells_;
  double black_area = 0.0;
  for (int cy = cy0; cy <= cy1; ++cy) {
    const double h = std::min(b1, (cy + 1) / n) - std::max(b0, cy / n);
    if (!(h > 0.0)) continue;
    double w_sum = 0.0;
    for (int cx = cx0; cx <= cx1; ++cx) {
      if (!cell_black(cx, cy)) continue;
      const double w = std::min(a1, (cx + 1) / n) - std::max(a0, cx / n);
      if (w > 0.0) w_sum += w;
    }
    black_area += w_sum * h;
  }
  return std::clamp(black_area / area, 0.0, 1.0);
}

}  // namespace mastsim::scenes
