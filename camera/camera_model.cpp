#include "camera/camera_model.hpp"

namespace mastsim::camera {

int CameraModel::num_params() const {
  return std::visit([](const auto& p) { return std::decay_t<decltype(p)>::kNumParams; }, params);
}
const Vec3d& CameraModel::c() const {
  return std::visit([](const auto& p) -> const Vec3d& { return p.c; }, params);
}
const Vec3d& CameraModel::a() const {
  return std::visit([](const auto& p) -> const Vec3d& { return p.a; }, params);
}
const Vec3d& CameraModel::h() const {
  return std::visit([](const auto& p) -> const Vec3d& { return p.h; }, params);
}
const Vec3d& CameraModel::v() const {
  return std::visit([](const auto& p) -> const Vec3d& { return p.v; }, params);
}

std::string kind_name(ModelKind kind) {
  switch (kind) {
    case ModelKind::cahv:
      return "CAHV";
    case ModelKind::cahvor:
      return "CAHVOR";
    case ModelKind::cahvore:
      return "CAHVORE";
  }
  return "?";
}

std::optional<Vec2d> project(const CameraModel& m, const Vec3d& p) {
  return std::visit([&](const auto& model) { return project(model, p); }, m.params);
}

std::optional<Ray> unproject(const CameraModel& m, const Vec2d& q) {
  return std::visit([&](const auto& model) { return unproject(model, q); }, m.params);
}

}  // namespace mastsim::camera
