#pragma once
// An AprilTag (family tag36h11) as an exact function of tag-plane coordinates, for analytic board
// textures. The codes and bit layout come from the real libapriltag family table (tag36h11_create);
// the cell grid is built the way the library's own renderer apriltag_to_image() builds it.
//
// Tag coordinates (s, t) in [0, 1]^2 cover the whole tag including its outer white border:
// s to the right, t down (image-like), (0, 0) the top-left corner of the outer white border.
// The tag is cells() x cells() square cells; for tag36h11 that is 10: one white border cell each
// side, a one-cell black border, and the 6 x 6 data bits. Cell (cx, cy) spans
// [cx / cells(), (cx + 1) / cells()) x [cy / cells(), (cy + 1) / cells()).
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

namespace mastsim::scenes {

class TagPattern {
 public:
  // tag36h11 id in [0, family_size()); throws std::invalid_argument otherwise.
  explicit TagPattern(int id);

  // Number of codes in tag36h11 (587).
  static int family_size();

  int id() const { return id_; }
  // total_width of the family: 10 for tag36h11.
  int cells() const { return cells_; }

  // Colour at (s, t); true = black. Points outside [0, 1]^2 are white (not part of the tag).
  bool black(double s, double t) const;
  // Colour of cell (cx, cy), column cx (along s) and row cy (along t), each in [0, cells()).
  bool cell_black(int cx, int cy) const { return cells_black_[static_cast<size_t>(cy * cells_ + cx)] != 0; }

  // Corners of the black square (the quad the detector fits), in (s, t), in the order libapriltag
  // reports apriltag_detection_t::p[0..3]: p[i] is the image of the detector's ideal tag corner
  // (-1, 1), (1, 1), (1, -1), (-1, -1), whose x runs along s and y along t. So, for the tag drawn
  // upright in an image with y down:
  //   [0] bottom-left (s_lo, t_hi), [1] bottom-right (s_hi, t_hi),
  //   [2] top-right (s_hi, t_lo),   [3] top-left (s_lo, t_lo)
  // i.e. counter-clockwise as seen on screen, starting bottom-left. The order is attached to the
  // tag, not to the image: a tag rotated in the image still reports its own bottom-left first.
  // For tag36h11, s_lo = t_lo = 0.1 and s_hi = t_hi = 0.9.
  std::array<Eigen::Vector2d, 4> detector_corners() const;

  // Fraction of the rectangle [s0, s1] x [t0, t1] that is black: the exact area integral over the
  // cells, divided by the rectangle's area (bounds may be given in either order; parts outside
  // [0, 1]^2 count as white). A rectangle of zero width or height returns black() at its centre.
  double black_fraction(double s0, double t0, double s1, double t1) const;

 private:
  // Cell index containing coordinate u in [0, 1], consistent with the boundaries k / cells().
  int cell_of(double u) const;

  int id_ = 0;
  int cells_ = 0;
  double square_lo_ = 0.0, square_hi_ = 0.0;  // extent of the black square along s and t
  std::vector<uint8_t> cells_black_;          // cells_ * cells_, row-major (row = cy)
};

}  // namespace mastsim::scenes
