#include "render/world.hpp"

#include <cmath>
#include <stdexcept>

#include "render/embree_device.hpp"

namespace mastsim::render {
namespace {

// Embree reports errors through this callback (it must not throw across the C API); World checks
// rtcGetDeviceError after each build step.
void embree_error(void* message, RTCError code, const char* str) {
  *static_cast<std::string*>(message) = "Embree error " + std::to_string(static_cast<int>(code)) + ": " + (str ? str : "");
}

void add_mesh(std::vector<Part>& parts, std::vector<Vec3d> v, std::vector<uint32_t> idx, Object obj) {
  parts.push_back({std::move(obj), std::move(v), std::move(idx)});
}

void add_box(std::vector<Part>& parts, const geometry::Rigid3& site_from_box, const Vec3d& lo, const Vec3d& hi, Object obj) {
  std::vector<Vec3d> v;
  for (int i = 0; i < 8; ++i) {
    v.push_back(site_from_box * Vec3d(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z()));
  }
  // Faces: the front (z = lo.z) first, as two triangles, so primitive ids 0 and 1 are the front.
  const std::vector<uint32_t> idx = {0, 2, 3, 0, 3, 1,  4, 5, 7, 4, 7, 6,  0, 1, 5, 0, 5, 4,
                                     2, 6, 7, 2, 7, 3,  0, 4, 6, 0, 6, 2,  1, 3, 7, 1, 7, 5};
  add_mesh(parts, std::move(v), std::move(idx), std::move(obj));
}

void add_cylinder(std::vector<Part>& parts, const Vec3d& a, const Vec3d& b, double radius, Object obj) {
  const Vec3d axis = (b - a).normalized();
  const Vec3d u = axis.unitOrthogonal(), w = axis.cross(u);
  const int n = 12;
  std::vector<Vec3d> v;
  std::vector<uint32_t> idx;
  for (int i = 0; i < n; ++i) {
    const double t = 2 * camera::kPi * i / n;
    const Vec3d r = radius * (std::cos(t) * u + std::sin(t) * w);
    v.push_back(a + r);
    v.push_back(b + r);
  }
  for (uint32_t i = 0; i < static_cast<uint32_t>(n); ++i) {
    const uint32_t j = (i + 1) % n;
    idx.insert(idx.end(), {2 * i, 2 * j, 2 * j + 1, 2 * i, 2 * j + 1, 2 * i + 1});
  }
  add_mesh(parts, std::move(v), std::move(idx), std::move(obj));
}

void add_sphere(std::vector<Part>& parts, const Vec3d& centre, double radius, Object obj) {
  // A UV sphere: 16 × 8 facets, fine at the prisms' size in the images.
  const int nu = 16, nv = 8;
  std::vector<Vec3d> v;
  std::vector<uint32_t> idx;
  for (int j = 0; j <= nv; ++j) {
    const double phi = camera::kPi * j / nv;
    for (int i = 0; i < nu; ++i) {
      const double th = 2 * camera::kPi * i / nu;
      v.push_back(centre + radius * Vec3d(std::sin(phi) * std::cos(th), std::sin(phi) * std::sin(th), std::cos(phi)));
    }
  }
  for (int j = 0; j < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      const uint32_t a = static_cast<uint32_t>(j * nu + i), b = static_cast<uint32_t>(j * nu + (i + 1) % nu);
      const uint32_t c = a + static_cast<uint32_t>(nu), d = b + static_cast<uint32_t>(nu);
      idx.insert(idx.end(), {a, b, d, a, d, c});
    }
  }
  add_mesh(parts, std::move(v), std::move(idx), std::move(obj));
}

}  // namespace

std::vector<Part> tessellate(const scenes::Scene& scene) {
  std::vector<Part> parts;
  if (const scenes::Mesh* t = scene.terrain_mesh()) {
    std::vector<Vec3d> v;
    v.reserve(t->positions.size());
    for (const auto& p : t->positions) v.push_back(p.cast<double>());
    add_mesh(parts, std::move(v), t->indices, {0, "terrain", Material::terrain, -1, t->base_albedo});
  }
  for (size_t i = 0; i < scene.boards.size(); ++i) {
    const scenes::Board& b = scene.boards[i];
    const double hx = b.width() / 2, hy = b.height() / 2;
    std::vector<Vec3d> v = {b.site_from_board * Vec3d(-hx, -hy, 0), b.site_from_board * Vec3d(hx, -hy, 0),
                            b.site_from_board * Vec3d(hx, hy, 0), b.site_from_board * Vec3d(-hx, hy, 0)};
    add_mesh(parts, std::move(v), {0, 2, 1, 0, 3, 2}, {0, b.name, Material::board, static_cast<int>(i), static_cast<float>(b.albedo)});
  }
  for (size_t i = 0; i < scene.bricks.size(); ++i) {
    const scenes::Brick& b = scene.bricks[i];
    add_box(parts, b.site_from_brick, Vec3d(-b.size.x() / 2, -b.size.y() / 2, 0), Vec3d(b.size.x() / 2, b.size.y() / 2, b.size.z()),
            {0, b.name, Material::brick, static_cast<int>(i), static_cast<float>(b.albedo)});
  }
  for (size_t i = 0; i < scene.rocks.size(); ++i) {
    const scenes::Rock& r = scene.rocks[i];
    std::vector<Vec3d> v;
    v.reserve(r.mesh->positions.size());
    for (const auto& p : r.mesh->positions) v.push_back(r.site_from_rock * p.cast<double>());
    add_mesh(parts, std::move(v), r.mesh->indices, {0, r.name, Material::rock, static_cast<int>(i), r.mesh->base_albedo});
  }
  const auto prisms = scene.prisms_in_site();
  const geometry::Rigid3& site_from_rover = scene.rover.site_from_rover;
  for (size_t i = 0; i < prisms.size(); ++i) {
    add_sphere(parts, prisms[i], kPrismRadius, {0, "prism/" + std::to_string(i), Material::prism, static_cast<int>(i), 0.9f});
  }
  if (scene.rover.body) {
    // A plain body box, the mast pole up to the pan/tilt head, and one pole under each prism.
    add_box(parts, site_from_rover, Vec3d(-0.45, -0.32, -0.62), Vec3d(0.40, 0.32, -0.30), {0, "rover_body", Material::body, -1, 0.45f});
    const Vec3d head = scene.rover.rig.mast.rover_from_mast().translation;
    add_cylinder(parts, site_from_rover * Vec3d(head.x(), head.y(), -0.62), site_from_rover * (head + Vec3d(0, 0, 0.12)), 0.035,
                 {0, "mast_pole", Material::pole, -1, 0.5f});
    for (size_t i = 0; i < scene.rover.rig.prisms_in_rover.size(); ++i) {
      const Vec3d p = scene.rover.rig.prisms_in_rover[i];
      add_cylinder(parts, site_from_rover * Vec3d(p.x(), p.y(), -0.62), site_from_rover * (p + Vec3d(0, 0, 0.035)), 0.008,
                   {0, "prism_pole/" + std::to_string(i), Material::pole, static_cast<int>(i), 0.5f});
    }
  }
  return parts;
}

World::World(const scenes::Scene& scene, const Vec3d& origin) : scene_ref_(scene), origin_(origin) {
  device_ = new_embree_device();
  packet_width_ = native_packet_width(device_);
  rtcSetDeviceErrorFunction(device_, embree_error, &error_);
  scene_ = rtcNewScene(device_);
  rtcSetSceneBuildQuality(scene_, RTC_BUILD_QUALITY_HIGH);
  for (Part& part : tessellate(scene)) add(std::move(part));
  rtcCommitScene(scene_);
  if (rtcGetDeviceError(device_) != RTC_ERROR_NONE || !error_.empty()) {
    throw std::runtime_error(error_.empty() ? "Embree: scene build failed" : error_);
  }
}

World::~World() {
  if (scene_) rtcReleaseScene(scene_);
  if (device_) rtcReleaseDevice(device_);
}

void World::add(Part part) {
  const std::vector<Vec3d>& v = part.vertices_in_site;
  const std::vector<uint32_t>& idx = part.indices;
  RTCGeometry g = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* verts = static_cast<float*>(
      rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), v.size()));
  for (size_t i = 0; i < v.size(); ++i) {
    const Vec3d p = v[i] - origin_;
    verts[3 * i] = static_cast<float>(p.x());
    verts[3 * i + 1] = static_cast<float>(p.y());
    verts[3 * i + 2] = static_cast<float>(p.z());
  }
  auto* tris = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), idx.size() / 3));
  std::copy(idx.begin(), idx.end(), tris);
  rtcCommitGeometry(g);
  const unsigned id = rtcAttachGeometry(scene_, g);
  rtcReleaseGeometry(g);
  part.object.id = static_cast<uint16_t>(id + 1);
  if (objects_.size() != id) throw std::logic_error("Embree geometry ids are not sequential");
  objects_.push_back(std::move(part.object));
  triangles_ += idx.size() / 3;
}


}  // namespace mastsim::render
