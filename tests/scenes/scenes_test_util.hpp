#pragma once
// Helpers for the scenes tests: private temporary folders, file I/O, base64, and a small builder
// of glTF documents whose buffer is a data URI (or an external file).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace mastsim::scenes::testing {

// A fresh folder for the running test, removed by the destructor.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("mastsim_scenes_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" +
             std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

inline std::string read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline void write_bytes(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out << bytes;
}

inline std::string base64(const std::string& in) {
  static const char* a = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = (uint32_t(uint8_t(in[i])) << 16) | (uint32_t(uint8_t(in[i + 1])) << 8) | uint8_t(in[i + 2]);
    out += {a[v >> 18], a[(v >> 12) & 63], a[(v >> 6) & 63], a[v & 63]};
  }
  if (i + 1 == in.size()) {
    const uint32_t v = uint32_t(uint8_t(in[i])) << 16;
    out += {a[v >> 18], a[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == in.size()) {
    const uint32_t v = (uint32_t(uint8_t(in[i])) << 16) | (uint32_t(uint8_t(in[i + 1])) << 8);
    out += {a[v >> 18], a[(v >> 12) & 63], a[(v >> 6) & 63], '='};
  }
  return out;
}

// A glTF document with one buffer. Tests add views/accessors/meshes and then patch `doc`.
struct GltfBuilder {
  nlohmann::json doc = {{"asset", {{"version", "2.0"}}}};
  std::string bin;

  template <class T>
  int add_view(const std::vector<T>& data) {
    while (bin.size() % 4 != 0) bin.push_back('\0');
    nlohmann::json v = {{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", data.size() * sizeof(T)}};
    bin.append(reinterpret_cast<const char*>(data.data()), data.size() * sizeof(T));
    doc["bufferViews"].push_back(v);
    return static_cast<int>(doc["bufferViews"].size()) - 1;
  }
  int add_accessor(int view, int component_type, size_t count, const char* type) {
    doc["accessors"].push_back({{"bufferView", view}, {"componentType", component_type}, {"count", count}, {"type", type}});
    return static_cast<int>(doc["accessors"].size()) - 1;
  }
  int positions(const std::vector<float>& xyz) { return add_accessor(add_view(xyz), 5126, xyz.size() / 3, "VEC3"); }
  int texcoords(const std::vector<float>& uv) { return add_accessor(add_view(uv), 5126, uv.size() / 2, "VEC2"); }
  int indices16(const std::vector<uint16_t>& i) { return add_accessor(add_view(i), 5123, i.size(), "SCALAR"); }
  // Adds a mesh with one primitive; returns the mesh index.
  int mesh(nlohmann::json primitive) {
    doc["meshes"].push_back({{"primitives", nlohmann::json::array({primitive})}});
    return static_cast<int>(doc["meshes"].size()) - 1;
  }
  // The document with the buffer as a data URI (external_bin empty) or as a file name.
  std::string text(const std::string& external_bin = "") {
    nlohmann::json d = doc;
    const std::string uri =
        external_bin.empty() ? "data:application/octet-stream;base64," + base64(bin) : external_bin;
    d["buffers"] = nlohmann::json::array({{{"byteLength", bin.size()}, {"uri", uri}}});
    return d.dump(1);
  }
};

// One unit right triangle in the z = 0 plane, counter-clockwise seen from +z.
inline const std::vector<float> kTriangle = {0, 0, 0, 1, 0, 0, 0, 1, 0};

}  // namespace mastsim::scenes::testing
