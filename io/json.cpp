#include "io/json.hpp"

#include <fstream>

namespace mastsim::io {

std::string read_text_file(const std::filesystem::path& path, const std::string& field) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), 0, field, "cannot be read (missing?)");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json read_json_file(const std::filesystem::path& path) {
  return parse_json(read_text_file(path, path.filename().string()), path.string());
}

json vec_json(const Vec3d& v) { return {v.x(), v.y(), v.z()}; }

json rigid_json(const geometry::Rigid3& t) {
  json r = json::array();
  for (int i = 0; i < 3; ++i) r.push_back({t.rotation(i, 0), t.rotation(i, 1), t.rotation(i, 2)});
  return {{"rotation", r}, {"translation", vec_json(t.translation)}};
}

}  // namespace mastsim::io
