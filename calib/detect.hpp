#pragma once
// Dot-grid calibration boards in an image: board identity and orientation from its AprilTag
// (tag36h11, real libapriltag detector), then subpixel dot centres.
//
// Pixels follow mastsim (docs/conventions.md): (0, 0) is the centre of the top-left pixel.
// libapriltag puts pixel centres at +0.5; its corners are shifted by -0.5 here.
//
// Board frame (docs/scene.md "Boards"): x right, y down as seen from the front, origin at the
// board centre. Dot (row, col) sits at ((col - (cols-1)/2)·spacing, (row - (rows-1)/2)·spacing);
// the tag is centred at ((cols-1)/2·spacing + margin/2, (rows-1)/2·spacing + margin/2) and its
// black square (the quad the detector fits) is 0.8 · tag_size across.
//
// Per board: the board-plane-to-image homography from the four tag corners, grown outward from
// the tag by refitting it on the measured dots; each dot is the coverage-weighted centroid
// (L − I)/(L − D) of its dark blob inside a support disc of radius min(spacing/2, 2.5 r) on the
// board plane, re-centred until it settles, with L and D from the local light ring and dark core.
// Dots partly outside the image, on an uneven background (shadow edge), touching the support border, too small vs the predicted area
// (occluded), too large, too blurred or too faint, or off the homography prediction are rejected
// with a reason. Finally the homography is refitted on all good dots, every dot is re-measured
// once, and the perspective bias of a circle's centroid is removed: the centroid of the image of
// a circle is the centre of its image conic C = H^-T Q H^-1, not H·centre; uv is the measured
// centroid minus (conic centre − H·centre), i.e. an estimate of the projection of the dot centre.
#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace mastsim::calib {

struct BoardLayout {
  int rows = 10, cols = 10;
  double spacing = 0.05;       // dot pitch, metres
  double dot_diameter = 0.025;
  double margin = 0.10;        // from the outer dot centres to the board edge
  double tag_size = 0.08;      // outer tag size including its white border
};

struct DotDetection {
  int row = 0, col = 0;
  Eigen::Vector2d uv{0, 0};       // estimated projection of the dot centre (bias corrected)
  double area_px = 0;             // measured dark area, pixels (sum of coverage weights)
  Eigen::Vector2d centroid{0, 0}; // raw coverage-weighted centroid, before the perspective correction
};

struct BoardDetection {
  int tag_id = -1;
  // The tag's black-square corners in mastsim pixels, in libapriltag's order: bottom-left,
  // bottom-right, top-right, top-left of the tag as drawn on the board (docs: scenes/apriltag.hpp).
  std::array<Eigen::Vector2d, 4> tag_corners{};
  std::vector<DotDetection> dots;        // good dots, row-major order
  std::vector<std::string> rejected;     // "dot R/C: reason", one per grid dot not in `dots`
  Eigen::Matrix3d board_to_image = Eigen::Matrix3d::Identity();  // final homography (board metres → pixels)
};

struct DetectOptions {
  double max_blur_px = 2.5;        // reject when the mean 15–85 % edge width exceeds this
  double min_area_ratio = 0.85;    // measured / predicted dark area
  double max_area_ratio = 1.2;
  double min_contrast = 0.3;       // (L − D) / L
  double max_ring_spread = 0.2;    // (p90 − p10) of the light ring, and any pixel above L, / (L − D)
  double min_dot_diameter_px = 2.5;
  int max_hamming = 1;             // tag decoding
  // libapriltag's quad_decimate: quads are found on an image this many times smaller (their edges
  // are then refined on the full image). 2 is about twice as fast, but misses tags under ~12 px:
  // when fewer than expected_tags are found that way, they are searched for again on the full
  // image (before any dot is measured).
  double tag_decimate = 1;
  int expected_tags = 0;
};

// One entry per AprilTag found (tag36h11); every tag is measured with the same `layout`, so a
// caller with boards of different layouts picks the entries by tag_id. `image` is CV_8UC1 or
// CV_16UC1 (linear DN; a 16-bit image is scaled by its maximum for the tag detector only).
// Throws std::invalid_argument for another image type or a bad layout.
std::vector<BoardDetection> detect_boards(const cv::Mat& image_u8_or_u16, const BoardLayout& layout,
                                          const DetectOptions& options = {});

// The centre of the image ellipse of the circle of radius r centred at (a0, b0) on the board
// plane under the homography H (board → image): the centre of the conic H^-T Q H^-1.
Eigen::Vector2d conic_centre(const Eigen::Matrix3d& H, const Eigen::Vector2d& centre, double r);

}  // namespace mastsim::calib
