#include "camera/camera_model.hpp"

#include "camera/internal.hpp"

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

Vec2d decenter(const CameraModel& m, const Vec2d& q) {
  if (!m.decentering.active()) return q;
  const InternalParams in = internal_params(m.a(), m.h(), m.v());
  double dx, dy;
  m.decentering.offset((q.x() - in.hc) / in.hs, (q.y() - in.vc) / in.vs, dx, dy);
  return {q.x() + in.hs * dx, q.y() + in.vs * dy};
}

std::optional<Vec2d> undecenter(const CameraModel& m, const Vec2d& q) {
  if (!m.decentering.active()) return q;
  const InternalParams in = internal_params(m.a(), m.h(), m.v());
  double u, v;
  if (!detail::undecenter_normalised(m.decentering, (q.x() - in.hc) / in.hs, (q.y() - in.vc) / in.vs, u, v)) return std::nullopt;
  return Vec2d(in.hc + in.hs * u, in.vc + in.vs * v);
}

std::optional<Vec2d> project(const CameraModel& m, const Vec3d& p) {
  const auto q = std::visit([&](const auto& model) { return project(model, p); }, m.params);
  if (!q || !m.decentering.active()) return q;
  return decenter(m, *q);
}

std::optional<Ray> unproject(const CameraModel& m, const Vec2d& q) {
  if (!m.decentering.active()) return std::visit([&](const auto& model) { return unproject(model, q); }, m.params);
  const auto u = undecenter(m, q);
  if (!u) return std::nullopt;
  return std::visit([&](const auto& model) { return unproject(model, *u); }, m.params);
}

}  // namespace mastsim::camera
