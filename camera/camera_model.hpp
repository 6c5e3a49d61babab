#pragma once
// A camera model chosen at run time: CAHV, CAHVOR or CAHVORE parameters plus image size and the
// optional covariances a JPL model file carries.
#include <optional>
#include <string>
#include <variant>

#include "camera/cahvore.hpp"

namespace mastsim::camera {

// The pixel convention every metadata file states (docs/conventions.md).
inline constexpr const char* kPixelConvention = "(0,0) is the centre of the top-left pixel; x right, y down";

enum class ModelKind { cahv, cahvor, cahvore };

using ModelParams = std::variant<Cahv<double>, Cahvor<double>, Cahvore<double>>;

struct CameraModel {
  ModelParams params;
  int width = 0;   // pixels; 0 when the file gave no Dimensions
  int height = 0;
  // S: covariance of the parameters in file order (12, 18 or 21 square).
  std::optional<Eigen::MatrixXd> covariance;
  // S internal: covariance of (hs, hc, vs, vc, theta).
  std::optional<Eigen::Matrix<double, 5, 5>> internal_covariance;

  ModelKind kind() const { return static_cast<ModelKind>(params.index()); }
  int num_params() const;
  const Vec3d& c() const;
  const Vec3d& a() const;
  const Vec3d& h() const;
  const Vec3d& v() const;
  bool has_size() const { return width > 0 && height > 0; }
  // ((W-1)/2, (H-1)/2): the image centre in the pixel-centre convention.
  Vec2d image_centre() const { return {(width - 1) / 2.0, (height - 1) / 2.0}; }
};

// "CAHV", "CAHVOR" or "CAHVORE".
std::string kind_name(ModelKind kind);

std::optional<Vec2d> project(const CameraModel& m, const Vec3d& p);
std::optional<Ray> unproject(const CameraModel& m, const Vec2d& q);

}  // namespace mastsim::camera
