#pragma once
// The Embree scene of a mastsim Scene, built in a frame centred at a chosen origin (the camera
// centre) so float geometry loses no accuracy far from the site origin (as pbrt renders in a
// camera-centred frame). Every Embree geometry is one object with an id (1-based; 0 = sky).
#include <embree3/rtcore.h>

#include <string>
#include <vector>

#include "scenes/scene.hpp"

namespace mastsim::render {

using geometry::Vec3d;

enum class Material { terrain, rock, board, brick, prism, pole, body };

// Radius of the prism spheres: a prism's centre is hidden by its own surface.
inline constexpr double kPrismRadius = 0.03;

struct Object {
  uint16_t id = 0;  // geomID + 1
  std::string name;
  Material material = Material::body;
  int index = -1;   // into scene.boards / bricks / rocks
  float albedo = 0.4f;
};

// One object of a scene as triangles in the site frame: what World gives Embree, and what the glTF
// export (render/scene_export.hpp) writes, so both hold the same surfaces.
struct Part {
  Object object;  // its id is 0 until World attaches it
  std::vector<Vec3d> vertices_in_site;
  std::vector<uint32_t> indices;  // three per triangle
};

// The scene's objects, in World's order (terrain, boards, bricks, rocks, prisms, then the rover's
// body, mast pole and prism poles): a part's index is its World geometry id. A brick's first two
// triangles are its front face (z = 0 of its frame).
std::vector<Part> tessellate(const scenes::Scene& scene);

class World {
 public:
  World(const scenes::Scene& scene, const Vec3d& origin);
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  RTCScene handle() const { return scene_; }
  // The packet width whose kernels are native on this World's device (render/embree_device.hpp).
  int packet_width() const { return packet_width_; }
  const Vec3d& origin() const { return origin_; }
  const scenes::Scene& scene() const { return scene_ref_; }
  const Object& object(unsigned geom_id) const { return objects_[geom_id]; }
  size_t object_count() const { return objects_.size(); }
  size_t triangle_count() const { return triangles_; }

 private:
  void add(Part part);

  const scenes::Scene& scene_ref_;
  Vec3d origin_;
  RTCDevice device_ = nullptr;
  RTCScene scene_ = nullptr;
  int packet_width_ = 16;
  std::vector<Object> objects_;
  size_t triangles_ = 0;
  std::string error_;
};

}  // namespace mastsim::render
