#pragma once
// Random but realistic camera models, for property tests and for the imperfect "true" cameras
// of simulated rigs: focal lengths 400-4000 px (fish-eyes sized to a 90-130° horizontal field),
// principal point 5-30 px off centre, H/V skew up to 0.05°, O up to 3° off A, distortion of 3-40
// px at the image corners, pupil terms E up to 2 cm.
#include <random>

#include "camera/camera_model.hpp"

namespace mastsim::camera {

struct RandomModelSpec {
  ModelKind kind = ModelKind::cahvor;
  int cahvore_type = 0;       // 1, 2 or 3; 0 picks one at random
  bool skew = true;           // H'/V' up to 0.05° from orthogonal
  bool pupil = true;          // CAHVORE: non-zero E
  double max_offset_m = 5.0;  // |C| components
  int width = 0;              // image width (height = 3/4 of it); 0 picks one at random
};

CameraModel random_model(std::mt19937_64& rng, const RandomModelSpec& spec);

}  // namespace mastsim::camera
