#include "scenes/gltf.hpp"

// The one translation unit that compiles tinygltf, stb_image and stb_image_write. The stb
// functions are static here so that no other library's copy can clash with them.
#define TINYGLTF_IMPLEMENTATION
#define STB_IMAGE_IMPLEMENTATION
#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STB_IMAGE_STATIC
#define STB_IMAGE_WRITE_STATIC
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wall"
#pragma GCC diagnostic ignored "-Wextra"
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#include <tiny_gltf.h>
#pragma GCC diagnostic pop

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "core/atomic_file.hpp"
#include "core/error.hpp"

namespace mastsim::scenes {

double srgb_to_linear(double c) {
  c = std::clamp(c, 0.0, 1.0);
  return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
}

double linear_to_srgb(double l) {
  l = std::clamp(l, 0.0, 1.0);
  return l <= 0.0031308 ? 12.92 * l : 1.055 * std::pow(l, 1.0 / 2.4) - 0.055;
}

uint8_t linear_to_srgb8(double l) {
  if (!(l == l)) l = 0.0;  // NaN
  return static_cast<uint8_t>(std::lround(255.0 * linear_to_srgb(l)));
}

float srgb8_to_linear(uint8_t c) {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[i] = static_cast<float>(srgb_to_linear(i / 255.0));
    return t;
  }();
  return table[c];
}

namespace {

using Matrix4 = Eigen::Matrix4d;

std::string idx(const char* array, size_t i) { return std::string(array) + "[" + std::to_string(i) + "]"; }

// Whether a bufferView's bytes lie inside its buffer (the buffer itself known to exist).
bool view_in_buffer(const tinygltf::BufferView& bv, const std::vector<unsigned char>& data) {
  return bv.byteOffset <= data.size() && bv.byteLength <= data.size() - bv.byteOffset;
}

// A typed, bounds-checked view of an accessor's elements.
struct AccessorView {
  const unsigned char* data = nullptr;  // null: all zeros (accessor without bufferView)
  size_t stride = 0, count = 0;
  int component_type = 0, components = 0;
  bool normalized = false;

  double component(size_t element, int c) const {
    if (data == nullptr) return 0.0;
    const unsigned char* p = data + element * stride;
    switch (component_type) {
      case TINYGLTF_COMPONENT_TYPE_FLOAT: {
        float f;
        std::memcpy(&f, p + 4 * c, 4);
        return f;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
        const double v = p[c];
        return normalized ? v / 255.0 : v;
      }
      case TINYGLTF_COMPONENT_TYPE_BYTE: {
        const double v = static_cast<signed char>(p[c]);
        return normalized ? std::max(v / 127.0, -1.0) : v;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t u;
        std::memcpy(&u, p + 2 * c, 2);
        return normalized ? u / 65535.0 : u;
      }
      case TINYGLTF_COMPONENT_TYPE_SHORT: {
        int16_t s;
        std::memcpy(&s, p + 2 * c, 2);
        return normalized ? std::max(s / 32767.0, -1.0) : s;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        uint32_t u;
        std::memcpy(&u, p + 4 * c, 4);
        return u;
      }
      default:
        return 0.0;
    }
  }
  uint64_t index(size_t element) const {
    if (data == nullptr) return 0;
    const unsigned char* p = data + element * stride;
    switch (component_type) {
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
        return p[0];
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t u;
        std::memcpy(&u, p, 2);
        return u;
      }
      default: {
        uint32_t u;
        std::memcpy(&u, p, 4);
        return u;
      }
    }
  }
};

class Loader {
 public:
  Loader(const tinygltf::Model& model, std::string source) : m_(model), src_(std::move(source)) {}

  Mesh run() {
    std::vector<int> roots;
    std::string roots_field;
    if (!m_.scenes.empty()) {
      const int s = m_.defaultScene >= 0 ? m_.defaultScene : 0;
      if (static_cast<size_t>(s) >= m_.scenes.size()) fail("scene", "no scene " + std::to_string(s));
      roots = m_.scenes[s].nodes;
      roots_field = idx("scenes", s) + ".nodes";
    } else if (!m_.nodes.empty()) {
      std::vector<bool> is_child(m_.nodes.size(), false);
      for (size_t n = 0; n < m_.nodes.size(); ++n) {
        for (const int c : m_.nodes[n].children) {
          if (c < 0 || static_cast<size_t>(c) >= m_.nodes.size()) {
            fail(idx("nodes", n) + ".children", "no node " + std::to_string(c));
          }
          is_child[c] = true;
        }
      }
      for (size_t n = 0; n < m_.nodes.size(); ++n) {
        if (!is_child[n]) roots.push_back(static_cast<int>(n));
      }
      roots_field = "nodes";
    } else {
      for (size_t mi = 0; mi < m_.meshes.size(); ++mi) add_mesh(static_cast<int>(mi), Matrix4::Identity());
    }
    for (const int r : roots) {
      if (r < 0 || static_cast<size_t>(r) >= m_.nodes.size()) fail(roots_field, "no node " + std::to_string(r));
      visit(r, Matrix4::Identity());
    }
    if (out_.indices.empty()) {
      fail(skipped_primitives_ > 0 ? first_skipped_ : std::string("meshes"),
           skipped_primitives_ > 0 ? "no triangle primitive (only points or lines)"
                                   : "no triangle primitive in the scene");
    }
    finish_material();
    return std::move(out_);
  }

 private:
  [[noreturn]] void fail(const std::string& field, const std::string& message) const {
    throw InputError(src_, 0, field, message);
  }

  void visit(int n, const Matrix4& parent) {
    if (visited_.empty()) visited_.assign(m_.nodes.size(), false);
    if (visited_[n]) fail(idx("nodes", n), "reached twice: the node hierarchy is not a tree");
    visited_[n] = true;
    const tinygltf::Node& node = m_.nodes[n];
    const Matrix4 world = parent * local_transform(node, idx("nodes", n));
    if (node.mesh >= 0) {
      if (static_cast<size_t>(node.mesh) >= m_.meshes.size()) {
        fail(idx("nodes", n) + ".mesh", "no mesh " + std::to_string(node.mesh));
      }
      add_mesh(node.mesh, world);
    }
    for (const int c : node.children) {
      if (c < 0 || static_cast<size_t>(c) >= m_.nodes.size()) {
        fail(idx("nodes", n) + ".children", "no node " + std::to_string(c));
      }
      visit(c, world);
    }
  }

  Matrix4 local_transform(const tinygltf::Node& node, const std::string& field) const {
    Matrix4 t = Matrix4::Identity();
    auto finite = [&](const std::vector<double>& v, const char* name) {
      for (const double x : v) {
        if (!std::isfinite(x)) fail(field + "." + name, "not a finite number");
      }
    };
    if (!node.matrix.empty()) {
      if (node.matrix.size() != 16) fail(field + ".matrix", "needs 16 numbers");
      finite(node.matrix, "matrix");
      for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) t(r, c) = node.matrix[4 * c + r];  // column-major
      }
      return t;
    }
    if (!node.scale.empty()) {
      if (node.scale.size() != 3) fail(field + ".scale", "needs 3 numbers");
      finite(node.scale, "scale");
      t = Eigen::Vector4d(node.scale[0], node.scale[1], node.scale[2], 1.0).asDiagonal();
    }
    if (!node.rotation.empty()) {
      if (node.rotation.size() != 4) fail(field + ".rotation", "needs 4 numbers");
      finite(node.rotation, "rotation");
      Eigen::Quaterniond q(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
      if (q.norm() == 0.0) fail(field + ".rotation", "a zero quaternion");
      Matrix4 r = Matrix4::Identity();
      r.topLeftCorner<3, 3>() = q.normalized().toRotationMatrix();
      t = r * t;
    }
    if (!node.translation.empty()) {
      if (node.translation.size() != 3) fail(field + ".translation", "needs 3 numbers");
      finite(node.translation, "translation");
      Matrix4 tr = Matrix4::Identity();
      tr.topRightCorner<3, 1>() = Eigen::Vector3d(node.translation[0], node.translation[1], node.translation[2]);
      t = tr * t;
    }
    return t;
  }

  AccessorView view(int accessor, const std::string& field, int want_type) const {
    if (accessor < 0 || static_cast<size_t>(accessor) >= m_.accessors.size()) {
      fail(field, "no accessor " + std::to_string(accessor));
    }
    const tinygltf::Accessor& a = m_.accessors[accessor];
    const std::string name = idx("accessors", accessor);
    if (a.sparse.isSparse) fail(field, name + " is sparse, which is not supported");
    if (a.type != want_type) fail(field, name + " has the wrong type");
    AccessorView v;
    v.count = a.count;
    v.component_type = a.componentType;
    v.components = tinygltf::GetNumComponentsInType(static_cast<uint32_t>(a.type));
    v.normalized = a.normalized;
    const int csize = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(a.componentType));
    if (csize <= 0 || v.components <= 0) fail(field, name + " has an unknown component type");
    const size_t element = static_cast<size_t>(csize) * static_cast<size_t>(v.components);
    if (a.bufferView < 0) {  // all zeros: no data bounds the count
      if (v.count > (size_t{1} << 26)) fail(field, name + " has too many elements for an accessor without data");
      return v;
    }
    if (static_cast<size_t>(a.bufferView) >= m_.bufferViews.size()) {
      fail(field, name + ": no bufferView " + std::to_string(a.bufferView));
    }
    const tinygltf::BufferView& bv = m_.bufferViews[a.bufferView];
    const std::string bvname = idx("bufferViews", a.bufferView);
    if (bv.buffer < 0 || static_cast<size_t>(bv.buffer) >= m_.buffers.size()) {
      fail(field, bvname + ": no buffer " + std::to_string(bv.buffer));
    }
    const std::vector<unsigned char>& data = m_.buffers[bv.buffer].data;
    if (!view_in_buffer(bv, data)) fail(field, bvname + " lies outside " + idx("buffers", bv.buffer));
    v.stride = bv.byteStride != 0 ? bv.byteStride : element;
    if (v.stride < element) fail(field, bvname + " has a byteStride smaller than an element");
    if (v.count > 0) {
      if (a.byteOffset > bv.byteLength || (v.count - 1) > (bv.byteLength - a.byteOffset) / v.stride ||
          a.byteOffset + (v.count - 1) * v.stride + element > bv.byteLength) {
        fail(field, name + " lies outside " + bvname);
      }
    }
    v.data = data.data() + bv.byteOffset + a.byteOffset;
    return v;
  }

  void add_mesh(int mi, const Matrix4& world) {
    const tinygltf::Mesh& mesh = m_.meshes[mi];
    for (size_t pi = 0; pi < mesh.primitives.size(); ++pi) {
      add_primitive(mesh.primitives[pi], idx("meshes", mi) + "." + idx("primitives", pi), world);
    }
  }

  void add_primitive(const tinygltf::Primitive& p, const std::string& field, const Matrix4& world) {
    const int mode = p.mode < 0 ? TINYGLTF_MODE_TRIANGLES : p.mode;
    if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
        mode != TINYGLTF_MODE_TRIANGLE_FAN) {
      if (mode < 0 || mode > TINYGLTF_MODE_TRIANGLE_FAN) fail(field + ".mode", "unknown mode " + std::to_string(mode));
      if (skipped_primitives_++ == 0) first_skipped_ = field + ".mode";
      return;
    }
    const auto pos_it = p.attributes.find("POSITION");
    if (pos_it == p.attributes.end()) fail(field + ".attributes.POSITION", "missing");
    const std::string pos_field = field + ".attributes.POSITION";
    const AccessorView pos = view(pos_it->second, pos_field, TINYGLTF_TYPE_VEC3);
    if (pos.component_type != TINYGLTF_COMPONENT_TYPE_FLOAT) fail(pos_field, "must be float");
    const size_t n = pos.count;
    if (n == 0) fail(pos_field, "no vertex");
    if (out_.positions.size() + n > std::numeric_limits<uint32_t>::max()) fail(pos_field, "too many vertices");

    // Indices first, so that nothing is appended when they are bad.
    std::vector<uint32_t> tri;
    std::vector<uint32_t> idxs;
    if (p.indices >= 0) {
      const std::string ifield = field + ".indices";
      const AccessorView iv = view(p.indices, ifield, TINYGLTF_TYPE_SCALAR);
      if (iv.component_type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
          iv.component_type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
          iv.component_type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
        fail(ifield, "must be unsigned byte, short or int");
      }
      idxs.resize(iv.count);
      for (size_t k = 0; k < iv.count; ++k) {
        const uint64_t i = iv.index(k);
        if (i >= n) {
          fail(ifield, "index " + std::to_string(i) + " at element " + std::to_string(k) +
                           " is out of range (" + std::to_string(n) + " vertices)");
        }
        idxs[k] = static_cast<uint32_t>(i);
      }
    } else {
      idxs.resize(n);
      for (size_t k = 0; k < n; ++k) idxs[k] = static_cast<uint32_t>(k);
    }
    const std::string count_field = p.indices >= 0 ? field + ".indices" : pos_field;
    if (mode == TINYGLTF_MODE_TRIANGLES) {
      if (idxs.size() % 3 != 0) fail(count_field, "count " + std::to_string(idxs.size()) + " is not a multiple of 3");
      tri = std::move(idxs);
    } else {
      if (idxs.size() < 3) fail(count_field, "fewer than 3 vertices in a strip or fan");
      for (size_t k = 2; k < idxs.size(); ++k) {
        if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
          if (k % 2 == 0) {
            tri.insert(tri.end(), {idxs[k - 2], idxs[k - 1], idxs[k]});
          } else {
            tri.insert(tri.end(), {idxs[k - 1], idxs[k - 2], idxs[k]});
          }
        } else {
          tri.insert(tri.end(), {idxs[0], idxs[k - 1], idxs[k]});
        }
      }
    }

    std::vector<Eigen::Vector3f> positions(n);
    const bool identity = world.isIdentity(0.0);
    for (size_t k = 0; k < n; ++k) {
      const Eigen::Vector3d q(pos.component(k, 0), pos.component(k, 1), pos.component(k, 2));
      if (!q.allFinite()) fail(pos_field, "element " + std::to_string(k) + " is not finite");
      if (identity) {
        positions[k] = q.cast<float>();
      } else {
        const Eigen::Vector3d w = world.topLeftCorner<3, 3>() * q + world.topRightCorner<3, 1>();
        positions[k] = w.cast<float>();
        if (!positions[k].allFinite()) fail(pos_field, "element " + std::to_string(k) + " is not finite once transformed");
      }
    }

    std::vector<Eigen::Vector2f> uvs;
    const auto uv_it = p.attributes.find("TEXCOORD_0");
    if (uv_it != p.attributes.end()) {
      const std::string uv_field = field + ".attributes.TEXCOORD_0";
      const AccessorView uv = view(uv_it->second, uv_field, TINYGLTF_TYPE_VEC2);
      const bool ok_type = uv.component_type == TINYGLTF_COMPONENT_TYPE_FLOAT ||
                           (uv.normalized && (uv.component_type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
                                              uv.component_type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT));
      if (!ok_type) fail(uv_field, "must be float, or normalized unsigned byte or short");
      if (uv.count != n) {
        fail(uv_field, "has " + std::to_string(uv.count) + " elements but POSITION has " + std::to_string(n));
      }
      uvs.resize(n);
      for (size_t k = 0; k < n; ++k) {
        uvs[k] = Eigen::Vector2f(static_cast<float>(uv.component(k, 0)), static_cast<float>(uv.component(k, 1)));
        if (!uvs[k].allFinite()) fail(uv_field, "element " + std::to_string(k) + " is not finite");
      }
    }

    if (p.material >= 0 && static_cast<size_t>(p.material) >= m_.materials.size()) {
      fail(field + ".material", "no material " + std::to_string(p.material));
    }

    // Append.
    const uint32_t base = static_cast<uint32_t>(out_.positions.size());
    const bool flip = !identity && world.topLeftCorner<3, 3>().determinant() < 0.0;
    out_.positions.insert(out_.positions.end(), positions.begin(), positions.end());
    if (!uvs.empty()) {
      if (!any_uvs_) out_.uvs.assign(base, Eigen::Vector2f::Zero());
      any_uvs_ = true;
      out_.uvs.insert(out_.uvs.end(), uvs.begin(), uvs.end());
    } else if (any_uvs_) {
      out_.uvs.resize(out_.positions.size(), Eigen::Vector2f::Zero());
    }
    for (size_t k = 0; k < tri.size(); k += 3) {
      out_.indices.push_back(base + tri[k]);
      out_.indices.push_back(base + tri[k + (flip ? 2 : 1)]);
      out_.indices.push_back(base + tri[k + (flip ? 1 : 2)]);
    }
    if (!tri.empty() && p.material >= 0) {
      if (first_material_ < 0) first_material_ = p.material;
      if (textured_material_ < 0 &&
          m_.materials[p.material].pbrMetallicRoughness.baseColorTexture.index >= 0) {
        textured_material_ = p.material;
      }
    }
  }

  void finish_material() {
    const int mat = textured_material_ >= 0 ? textured_material_ : first_material_;
    out_.base_albedo = 1.0f;  // glTF default material: white
    if (mat < 0) return;
    const std::string field = idx("materials", mat) + ".pbrMetallicRoughness";
    const tinygltf::PbrMetallicRoughness& pbr = m_.materials[mat].pbrMetallicRoughness;
    const std::vector<double>& f = pbr.baseColorFactor;
    if (f.size() != 4) fail(field + ".baseColorFactor", "needs 4 numbers");
    for (const double x : f) {
      if (!std::isfinite(x) || x < 0.0 || x > 1.0) fail(field + ".baseColorFactor", "numbers must be in [0, 1]");
    }
    out_.base_albedo = (f[0] == f[1] && f[1] == f[2])
                           ? static_cast<float>(f[0])
                           : static_cast<float>(0.2126 * f[0] + 0.7152 * f[1] + 0.0722 * f[2]);
    const int ti = pbr.baseColorTexture.index;
    if (ti < 0 || !any_uvs_) return;
    const std::string tfield = field + ".baseColorTexture.index";
    if (static_cast<size_t>(ti) >= m_.textures.size()) fail(tfield, "no texture " + std::to_string(ti));
    const int src = m_.textures[ti].source;
    if (src < 0 || static_cast<size_t>(src) >= m_.images.size()) {
      fail(idx("textures", ti) + ".source", "no image " + std::to_string(src));
    }
    const tinygltf::Image& im = m_.images[src];
    const std::string ifield = idx("images", src);
    const int bytes = im.bits / 8;
    if (im.width <= 0 || im.height <= 0 || im.component < 1 || im.component > 4 || (im.bits != 8 && im.bits != 16) ||
        im.image.size() != static_cast<size_t>(im.width) * im.height * im.component * bytes) {
      fail(ifield, "the image was not decoded (8- or 16-bit PNG or JPEG expected)");
    }
    Texture& t = out_.texture;
    t.width = im.width;
    t.height = im.height;
    t.albedo.resize(static_cast<size_t>(im.width) * im.height);
    auto channel = [&](size_t px, int c) -> float {
      const size_t o = (px * im.component + c) * bytes;
      if (bytes == 1) return srgb8_to_linear(im.image[o]);
      uint16_t v;
      std::memcpy(&v, &im.image[o], 2);
      return static_cast<float>(srgb_to_linear(v / 65535.0));
    };
    for (size_t px = 0; px < t.albedo.size(); ++px) {
      if (im.component < 3) {
        t.albedo[px] = channel(px, 0);
      } else {
        const float r = channel(px, 0), g = channel(px, 1), b = channel(px, 2);
        t.albedo[px] = (r == g && g == b) ? r : static_cast<float>(0.2126 * r + 0.7152 * g + 0.0722 * b);
      }
    }
  }

  const tinygltf::Model& m_;
  std::string src_;
  Mesh out_;
  bool any_uvs_ = false;
  int skipped_primitives_ = 0;
  std::string first_skipped_;
  std::vector<bool> visited_;
  int first_material_ = -1, textured_material_ = -1;
};

// tinygltf's own image loader (channels preserved), once an image's bufferView is known to lie
// inside its buffer; `model` is the model being loaded.
bool checked_image_loader(tinygltf::Image* image, const int index, std::string* err, std::string* warn, int width,
                          int height, const unsigned char* bytes, int size, void* model) {
  if (image->bufferView >= 0) {
    const auto* m = static_cast<const tinygltf::Model*>(model);
    const tinygltf::BufferView& bv = m->bufferViews.at(static_cast<size_t>(image->bufferView));
    if (!view_in_buffer(bv, m->buffers.at(static_cast<size_t>(bv.buffer)).data)) {
      if (err) {
        *err += idx("images", static_cast<size_t>(index)) + ": " + idx("bufferViews", static_cast<size_t>(image->bufferView)) +
                " lies outside " + idx("buffers", static_cast<size_t>(bv.buffer)) + "\n";
      }
      return false;
    }
  }
  // A PNG whose first IDAT chunk is empty makes stb_image 2.27 (through tinygltf) copy zero bytes
  // into a null buffer, undefined behaviour that UBSan reports (found by the gltf fuzzer). The
  // chunks are walked first and such a file refused; truncated chunks are left to stb_image,
  // which checks its bounds.
  static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (size >= 8 && std::equal(kPng, kPng + 8, bytes)) {
    for (long pos = 8; pos + 8 <= size;) {
      const unsigned long len = (static_cast<unsigned long>(bytes[pos]) << 24) | (static_cast<unsigned long>(bytes[pos + 1]) << 16) |
                                (static_cast<unsigned long>(bytes[pos + 2]) << 8) | bytes[pos + 3];
      const std::string type(reinterpret_cast<const char*>(bytes + pos + 4), 4);
      if (type == "IDAT") {
        if (len == 0) {
          if (err) *err += idx("images", static_cast<size_t>(index)) + ": its PNG's first IDAT chunk is empty\n";
          return false;
        }
        break;  // the image data begins: stb_image reads the rest
      }
      if (type == "IEND") break;
      pos += 12 + static_cast<long>(len);
    }
  }
  tinygltf::LoadImageDataOption option;
  option.preserve_channels = true;
  return tinygltf::LoadImageData(image, index, err, warn, width, height, bytes, size, &option);
}

std::string first_line(const std::string& s) {
  std::string out = s.substr(0, s.find('\n'));
  while (!out.empty() && (out.back() == '\r' || out.back() == ' ')) out.pop_back();
  return out.empty() ? "unknown error" : out;
}

}  // namespace

Mesh load_gltf(const std::filesystem::path& path) {
  const std::string src = path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw InputError(src, 0, "", "no such file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(src, 0, "", "cannot open the file");
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw InputError(src, 0, "", "cannot read the file");
  std::filesystem::path base = path.parent_path();
  if (base.empty()) base = ".";
  return parse_gltf(bytes, src, base);
}

Mesh parse_gltf(const std::string& bytes, const std::string& src, const std::filesystem::path& base) {
  if (bytes.size() >= std::numeric_limits<uint32_t>::max()) throw InputError(src, 0, "", "larger than 4 GiB");
  if (bytes.empty()) throw InputError(src, 0, "", "empty file, not glTF");

  tinygltf::Model model;
  tinygltf::TinyGLTF gltf;
  // tinygltf 2.7 hands an image's bufferView to stb_image without checking it against its buffer
  // (a heap over-read, found by `make fuzz`): the bounds are checked here first. The model's
  // buffers and bufferViews are read before its images.
  gltf.SetImageLoader(checked_image_loader, &model);
  std::string err, warn;
  const bool binary = bytes.compare(0, 4, "glTF") == 0;
  bool ok = false;
  try {
    if (binary) {
      ok = gltf.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                     static_cast<unsigned int>(bytes.size()), base.string());
    } else {
      ok = gltf.LoadASCIIFromString(&model, &err, &warn, bytes.data(), static_cast<unsigned int>(bytes.size()),
                                    base.string());
    }
  } catch (const std::exception& e) {
    throw InputError(src, 0, "", std::string("not a readable glTF file: ") + e.what());
  }
  if (!ok) {
    throw InputError(src, 0, "", std::string(binary ? "not a valid .glb file: " : "not a valid glTF file: ") +
                                     first_line(err));
  }
  return Loader(model, src).run();
}

// ---------------------------------------------------------------------------------------------
// Writing

namespace {

void append_bytes(std::string& bin, const void* p, size_t n) {
  bin.append(static_cast<const char*>(p), n);
}
void pad4(std::string& s, char c) {
  while (s.size() % 4 != 0) s.push_back(c);
}
void put_u32(std::string& s, uint32_t v) {
  const unsigned char b[4] = {static_cast<unsigned char>(v), static_cast<unsigned char>(v >> 8),
                              static_cast<unsigned char>(v >> 16), static_cast<unsigned char>(v >> 24)};
  s.append(reinterpret_cast<const char*>(b), 4);
}
void png_sink(void* context, void* data, int size) {
  static_cast<std::string*>(context)->append(static_cast<const char*>(data), static_cast<size_t>(size));
}

}  // namespace

GlbBuilder::GlbBuilder() {
  doc_ = nlohmann::json::object();
  doc_["asset"] = {{"version", "2.0"}, {"generator", "mastsim"}};
}

size_t GlbBuilder::add_view(const void* data, size_t bytes, int target) {
  pad4(bin_, '\0');
  nlohmann::json v = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes}};
  if (target != 0) v["target"] = target;
  append_bytes(bin_, data, bytes);
  views_.push_back(v);
  return views_.size() - 1;
}

size_t GlbBuilder::add_vec3(const std::vector<Eigen::Vector3f>& values, bool with_bounds) {
  if (values.empty()) throw std::invalid_argument("glb: an empty accessor");
  std::vector<float> flat(3 * values.size());
  Eigen::Vector3f lo = values[0], hi = values[0];
  for (size_t k = 0; k < values.size(); ++k) {
    if (!values[k].allFinite()) throw std::invalid_argument("glb: a non-finite vector");
    lo = lo.cwiseMin(values[k]);
    hi = hi.cwiseMax(values[k]);
    for (int c = 0; c < 3; ++c) flat[3 * k + static_cast<size_t>(c)] = values[k][c];
  }
  const size_t view = add_view(flat.data(), flat.size() * 4, 34962);
  nlohmann::json a = {{"bufferView", view}, {"componentType", 5126}, {"count", values.size()}, {"type", "VEC3"}};
  if (with_bounds) {
    a["min"] = nlohmann::json::array({lo.x(), lo.y(), lo.z()});
    a["max"] = nlohmann::json::array({hi.x(), hi.y(), hi.z()});
  }
  accessors_.push_back(a);
  return accessors_.size() - 1;
}

size_t GlbBuilder::add_vec2(const std::vector<Eigen::Vector2f>& values) {
  if (values.empty()) throw std::invalid_argument("glb: an empty accessor");
  std::vector<float> flat(2 * values.size());
  for (size_t k = 0; k < values.size(); ++k) {
    if (!values[k].allFinite()) throw std::invalid_argument("glb: a non-finite vector");
    flat[2 * k] = values[k].x();
    flat[2 * k + 1] = values[k].y();
  }
  const size_t view = add_view(flat.data(), flat.size() * 4, 34962);
  accessors_.push_back({{"bufferView", view}, {"componentType", 5126}, {"count", values.size()}, {"type", "VEC2"}});
  return accessors_.size() - 1;
}

size_t GlbBuilder::add_indices(const std::vector<uint32_t>& indices) {
  if (indices.empty()) throw std::invalid_argument("glb: an empty accessor");
  size_t view;
  int type;
  if (*std::max_element(indices.begin(), indices.end()) < 65536) {
    const std::vector<uint16_t> small(indices.begin(), indices.end());
    view = add_view(small.data(), small.size() * 2, 34963);
    type = 5123;
  } else {
    view = add_view(indices.data(), indices.size() * 4, 34963);
    type = 5125;
  }
  accessors_.push_back({{"bufferView", view}, {"componentType", type}, {"count", indices.size()}, {"type", "SCALAR"}});
  return accessors_.size() - 1;
}

size_t GlbBuilder::add_grey_texture(int width, int height, const std::vector<float>& albedo, bool repeat, const std::string& name) {
  if (width <= 0 || height <= 0 || albedo.size() != static_cast<size_t>(width) * static_cast<size_t>(height)) {
    throw std::invalid_argument("glb: texture size mismatch");
  }
  std::vector<unsigned char> grey(albedo.size());
  for (size_t k = 0; k < grey.size(); ++k) grey[k] = linear_to_srgb8(albedo[k]);
  std::string png;
  if (stbi_write_png_to_func(png_sink, &png, width, height, 1, grey.data(), width) == 0) {
    throw std::runtime_error("glb: PNG encoding failed");
  }
  const size_t view = add_view(png.data(), png.size(), 0);
  auto append = [&](const char* key, nlohmann::json value) {
    if (!doc_.contains(key)) doc_[key] = nlohmann::json::array();
    doc_[key].push_back(std::move(value));
    return doc_[key].size() - 1;
  };
  nlohmann::json image = {{"bufferView", view}, {"mimeType", "image/png"}};
  if (!name.empty()) image["name"] = name;
  const size_t image_index = append("images", image);
  const int wrap = repeat ? 10497 : 33071;
  const size_t sampler = append("samplers", {{"magFilter", 9729}, {"minFilter", 9729}, {"wrapS", wrap}, {"wrapT", wrap}});
  return append("textures", {{"sampler", sampler}, {"source", image_index}});
}

std::string GlbBuilder::finish() {
  pad4(bin_, '\0');
  doc_["bufferViews"] = views_;
  doc_["accessors"] = accessors_;
  doc_["buffers"] = nlohmann::json::array({{{"byteLength", bin_.size()}}});
  std::string text = doc_.dump();
  pad4(text, ' ');
  std::string out;
  out.reserve(28 + text.size() + bin_.size());
  out += "glTF";
  put_u32(out, 2);
  put_u32(out, static_cast<uint32_t>(12 + 8 + text.size() + 8 + bin_.size()));
  put_u32(out, static_cast<uint32_t>(text.size()));
  put_u32(out, 0x4E4F534A);  // JSON
  out += text;
  put_u32(out, static_cast<uint32_t>(bin_.size()));
  put_u32(out, 0x004E4942);  // BIN
  out += bin_;
  return out;
}

std::string encode_glb(const Mesh& mesh) {
  const size_t n = mesh.positions.size();
  if (mesh.indices.empty() || mesh.indices.size() % 3 != 0) {
    throw std::invalid_argument("encode_glb: the mesh has no triangles or an index count not a multiple of 3");
  }
  if (n == 0 || n > std::numeric_limits<uint32_t>::max()) throw std::invalid_argument("encode_glb: bad vertex count");
  for (const uint32_t i : mesh.indices) {
    if (i >= n) throw std::invalid_argument("encode_glb: index out of range");
  }
  if (!mesh.uvs.empty() && mesh.uvs.size() != n) throw std::invalid_argument("encode_glb: uv count differs from positions");
  const Texture& tex = mesh.texture;
  const bool textured = tex.width > 0 && tex.height > 0 && !mesh.uvs.empty();
  if (textured && tex.albedo.size() != static_cast<size_t>(tex.width) * tex.height) {
    throw std::invalid_argument("encode_glb: texture size mismatch");
  }
  if (!std::isfinite(mesh.base_albedo)) throw std::invalid_argument("encode_glb: base_albedo is not finite");
  for (const Eigen::Vector3f& p : mesh.positions) {
    if (!p.allFinite()) throw std::invalid_argument("encode_glb: non-finite position");
  }
  for (const Eigen::Vector2f& uv : mesh.uvs) {
    if (!uv.allFinite()) throw std::invalid_argument("encode_glb: non-finite uv");
  }
  // Area-weighted vertex normals.
  std::vector<Eigen::Vector3d> acc(n, Eigen::Vector3d::Zero());
  for (size_t k = 0; k < mesh.indices.size(); k += 3) {
    const uint32_t a = mesh.indices[k], b = mesh.indices[k + 1], c = mesh.indices[k + 2];
    const Eigen::Vector3d pa = mesh.positions[a].cast<double>();
    const Eigen::Vector3d cr = (mesh.positions[b].cast<double>() - pa).cross(mesh.positions[c].cast<double>() - pa);
    acc[a] += cr;
    acc[b] += cr;
    acc[c] += cr;
  }
  std::vector<Eigen::Vector3f> normals(n);
  for (size_t k = 0; k < n; ++k) {
    const double len = acc[k].norm();
    normals[k] = len > 0.0 ? (acc[k] / len).cast<float>() : Eigen::Vector3f(0, 0, -1);
  }

  using nlohmann::json;
  GlbBuilder glb;
  json attributes = {{"POSITION", glb.add_vec3(mesh.positions, true)}, {"NORMAL", glb.add_vec3(normals, false)}};
  if (!mesh.uvs.empty()) attributes["TEXCOORD_0"] = glb.add_vec2(mesh.uvs);
  const size_t idx_acc = glb.add_indices(mesh.indices);

  const double b = mesh.base_albedo;
  json pbr = json::object();
  pbr["baseColorFactor"] = json::array({b, b, b, 1.0});
  pbr["metallicFactor"] = 0.0;
  pbr["roughnessFactor"] = 1.0;
  if (textured) pbr["baseColorTexture"] = {{"index", glb.add_grey_texture(tex.width, tex.height, tex.albedo, true, "")}};
  json primitive = {{"attributes", attributes}, {"indices", idx_acc}, {"material", 0}, {"mode", 4}};
  json& doc = glb.doc();
  doc["scene"] = 0;
  doc["scenes"] = json::array({{{"nodes", json::array({0})}}});
  doc["nodes"] = json::array({{{"mesh", 0}}});
  doc["meshes"] = json::array({{{"primitives", json::array({primitive})}}});
  doc["materials"] = json::array({{{"pbrMetallicRoughness", pbr}}});
  return glb.finish();
}

void write_glb(const Mesh& mesh, const std::filesystem::path& path) { write_file_atomic(path, encode_glb(mesh)); }

}  // namespace mastsim::scenes
