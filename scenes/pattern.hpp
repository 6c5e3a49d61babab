#pragma once
// What the front faces of boards and bricks look like: the albedo at a point of the face, in the
// object's own frame, and whether it is retro-reflective tape. The renderer shades with it and the
// glTF export (render/scene_export.hpp) bakes it into textures, so both draw the same pattern.
#include "scenes/apriltag.hpp"
#include "scenes/scene.hpp"

namespace mastsim::scenes {

struct PatternPoint {
  float albedo;
  bool retro;  // reflective tape
};

// A board's front (z = 0) at (x, y): a dot of the grid, a tape, the tag's black cells, else the
// board's white. `tag` is TagPattern(b.tag_id), built once by the caller.
inline PatternPoint board_pattern(const Board& b, const TagPattern& tag, double x, double y) {
  // Dots: the nearest grid dot.
  const double fc = x / b.spacing + (b.cols - 1) / 2.0, fr = y / b.spacing + (b.rows - 1) / 2.0;
  const double c = std::round(fc), r = std::round(fr);
  if (c >= 0 && c < b.cols && r >= 0 && r < b.rows) {
    const double dx = (fc - c) * b.spacing, dy = (fr - r) * b.spacing;
    if (dx * dx + dy * dy < b.dot_diameter * b.dot_diameter / 4) return {static_cast<float>(b.dot_albedo), false};
  }
  for (int i = 0; i < 3; ++i) {
    const Vec3d t = b.tape_in_board(i);
    if ((x - t.x()) * (x - t.x()) + (y - t.y()) * (y - t.y()) < b.tape_diameter * b.tape_diameter / 4) {
      return {static_cast<float>(b.tape_albedo), true};
    }
  }
  const Vec3d tc = b.tag_centre_in_board();
  const double ts = (x - tc.x()) / b.tag_size + 0.5, tt = (y - tc.y()) / b.tag_size + 0.5;
  if (ts >= 0 && ts <= 1 && tt >= 0 && tt <= 1 && tag.black(ts, tt)) return {static_cast<float>(b.dot_albedo), false};
  return {static_cast<float>(b.albedo), false};
}

// A brick's front face (z = 0) at (x, y): one of its four tapes, else the brick's albedo.
inline PatternPoint brick_front_pattern(const Brick& b, double x, double y) {
  const double r2 = b.tape_diameter * b.tape_diameter / 4;
  for (int i = 0; i < 4; ++i) {
    const Vec3d c = b.tape_in_brick(i);
    if ((x - c.x()) * (x - c.x()) + (y - c.y()) * (y - c.y()) < r2) return {static_cast<float>(b.tape_albedo), true};
  }
  return {static_cast<float>(b.albedo), false};
}

}  // namespace mastsim::scenes
