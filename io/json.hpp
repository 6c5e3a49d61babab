#pragma once
// JSON files with errors that name the field: a JSON value with its path (JsonNode), parsing with
// the line of a syntax error, reading a file, and the project's JSON forms of vectors and rigid
// transforms. Used by every reader of scene, plan, dataset, truth and calibration files.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "core/error.hpp"
#include "geometry/rigid.hpp"

namespace mastsim::io {

using json = nlohmann::json;
using geometry::Vec3d;

// A JSON value with its path, for errors that name the field.
class JsonNode {
 public:
  JsonNode(const json& j, std::string path, const std::string& source) : j_(j), path_(std::move(path)), source_(source) {}

  [[noreturn]] void fail(const std::string& msg) const { throw InputError(source_, 0, path_, msg); }
  const std::string& path() const { return path_; }
  const json& raw() const { return j_; }
  bool has(const char* key) const { return j_.contains(key); }

  JsonNode at(const char* key) const {
    if (!j_.contains(key)) JsonNode(j_, join(key), source_).fail("missing");
    return JsonNode(j_.at(key), join(key), source_);
  }
  JsonNode at(size_t i) const { return JsonNode(j_.at(i), path_ + "[" + std::to_string(i) + "]", source_); }
  size_t size() const { return j_.size(); }

  void require_object() const {
    if (!j_.is_object()) fail("must be an object");
  }
  void require_array() const {
    if (!j_.is_array()) fail("must be an array");
  }
  // Rejects keys other than `allowed`, so that a misspelt field is an error, not a silent default.
  void allow_only(std::initializer_list<const char*> allowed) const {
    require_object();
    for (auto it = j_.begin(); it != j_.end(); ++it) {
      bool ok = false;
      for (const char* a : allowed) ok = ok || it.key() == a;
      if (!ok) JsonNode(it.value(), join(it.key().c_str()), source_).fail("unknown field");
    }
  }

  double number() const {
    if (!j_.is_number()) fail("must be a number");
    const double x = j_.get<double>();
    if (!std::isfinite(x)) fail("must be finite");
    return x;
  }
  double number(const char* key, double def, double lo = -std::numeric_limits<double>::infinity(),
                double hi = std::numeric_limits<double>::infinity(), bool exclusive_lo = false) const {
    if (!has(key)) return def;
    const JsonNode n = at(key);
    const double x = n.number();
    if (x < lo || x > hi || (exclusive_lo && x == lo)) {
      std::ostringstream msg;
      msg << "must be " << (exclusive_lo ? "greater than " : "at least ") << lo;
      if (std::isfinite(hi)) msg << " and at most " << hi;
      n.fail(msg.str());
    }
    return x;
  }
  double positive(const char* key, double def) const { return number(key, def, 0, std::numeric_limits<double>::infinity(), true); }
  int integer(const char* key, int def, int lo, int hi) const {
    if (!has(key)) return def;
    const JsonNode n = at(key);
    return n.integer(lo, hi);
  }
  uint64_t seed(const char* key, uint64_t def) const {
    if (!has(key)) return def;
    const JsonNode n = at(key);
    if (!n.j_.is_number_unsigned()) n.fail("must be a non-negative integer");
    return n.j_.get<uint64_t>();
  }
  std::string string(const char* key, const std::string& def) const {
    if (!has(key)) return def;
    const JsonNode n = at(key);
    if (!n.j_.is_string()) n.fail("must be a string");
    return n.j_.get<std::string>();
  }
  bool boolean(const char* key, bool def) const {
    if (!has(key)) return def;
    const JsonNode n = at(key);
    if (!n.j_.is_boolean()) n.fail("must be true or false");
    return n.j_.get<bool>();
  }
  Vec3d vec3() const {
    if (!j_.is_array() || j_.size() != 3) fail("must be an array of 3 numbers");
    return {at(size_t{0}).number(), at(size_t{1}).number(), at(size_t{2}).number()};
  }
  Vec3d vec3(const char* key, const Vec3d& def) const { return has(key) ? at(key).vec3() : def; }

  // Required values (the node itself): typed, with the same messages.
  double positive() const {
    const double x = number();
    if (!(x > 0)) fail("must be greater than 0");
    return x;
  }
  int integer(int lo, int hi) const {
    if (!j_.is_number_integer()) fail("must be an integer");
    // Above the largest long long only as an unsigned: out of range, not wrapped around.
    const bool huge = j_.is_number_unsigned() && j_.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<long long>::max());
    const long long v = huge ? std::numeric_limits<long long>::max() : j_.get<long long>();
    if (v < lo || v > hi) fail("must be from " + std::to_string(lo) + " to " + std::to_string(hi));
    return static_cast<int>(v);
  }
  std::string string() const {
    if (!j_.is_string() || j_.get<std::string>().empty()) fail("must be a non-empty string");
    return j_.get<std::string>();
  }
  // A rigid transform written as {"rotation": 3x3 rows, "translation": [x, y, z]}.
  geometry::Rigid3 rigid() const {
    const JsonNode r = at("rotation");
    if (!r.raw().is_array() || r.size() != 3) r.fail("must be 3 rows of 3 numbers");
    geometry::Rigid3 t;
    for (size_t i = 0; i < 3; ++i) t.rotation.row(static_cast<int>(i)) = r.at(i).vec3().transpose();
    t.translation = at("translation").vec3();
    return t;
  }

 private:
  std::string join(const char* key) const { return path_.empty() ? key : path_ + "." + key; }
  const json& j_;
  std::string path_;
  const std::string& source_;
};


// A name that is safe as a file name (plan item ids, camera names: images/<item>/<camera>.png):
// non-empty, of letters, digits, '_' and '-'.
inline bool plain_name(const std::string& s) {
  return !s.empty() && s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-") == std::string::npos;
}

// Parses JSON text; a syntax error becomes InputError(source, line, "json", ...).
inline json parse_json(const std::string& text, const std::string& source) {
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    const size_t byte = std::min<size_t>(e.byte, text.size());
    const int line = 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(byte > 0 ? byte - 1 : 0), '\n'));
    const std::string what = e.what();
    const auto pos = what.find("syntax error");
    throw InputError(source, line, "json", pos == std::string::npos ? what : what.substr(pos));
  } catch (const json::out_of_range& e) {
    // "number overflow parsing '1e999'": a number beyond a double's range. The line is the
    // first one holding that number.
    const std::string what = e.what();
    const size_t q = what.find('\''), q2 = what.rfind('\'');
    const std::string token = q != std::string::npos && q2 > q ? what.substr(q + 1, q2 - q - 1) : std::string();
    const size_t at = token.empty() ? std::string::npos : text.find(token);
    const int line = at == std::string::npos ? 0 : 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(at), '\n'));
    throw InputError(source, line, "json", token.empty() ? what : "'" + token + "' is out of range for a double");
  }
}

// The bytes of a file; InputError(path, 0, field, ...) when it cannot be read.
std::string read_text_file(const std::filesystem::path& path, const std::string& field);
// A JSON file, parsed with parse_json (errors name the file and line).
json read_json_file(const std::filesystem::path& path);

// [x, y, z] and {"rotation": rows, "translation": [x, y, z]} (JsonNode::rigid reads it back).
json vec_json(const Vec3d& v);
json rigid_json(const geometry::Rigid3& t);

}  // namespace mastsim::io
