#include "harness/cmod_tools.hpp"

#include <charconv>
#include <cmath>
#include <istream>
#include <ostream>
#include <vector>

#include "camera/internal.hpp"
#include "core/error.hpp"

namespace mastsim::harness {
namespace {

// Parses exactly `n` numbers from a line; false on anything else.
bool parse_numbers(const std::string& line, int n, double* out) {
  const char* p = line.data();
  const char* end = p + line.size();
  int count = 0;
  while (true) {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\r' || *p == ',')) ++p;
    if (p == end) break;
    if (count == n) return false;
    if (*p == '+') ++p;
    const auto r = std::from_chars(p, end, out[count]);
    if (r.ec != std::errc() || !std::isfinite(out[count])) return false;
    p = r.ptr;
    if (p < end && !(*p == ' ' || *p == '\t' || *p == '\r' || *p == ',')) return false;
    ++count;
  }
  return count == n;
}

bool skip(const std::string& line) {
  const auto b = line.find_first_not_of(" \t\r");
  return b == std::string::npos || line[b] == '#';
}

template <int N, class Fn>
void stream_lines(std::istream& in, std::ostream& out, const char* expected, Fn&& fn) {
  std::string line;
  int line_no = 0;
  std::string buffer;
  while (std::getline(in, line)) {
    ++line_no;
    if (skip(line)) continue;
    double v[N];
    if (!parse_numbers(line, N, v)) {
      out << buffer << std::flush;
      throw InputError("stdin", line_no, expected,
                       "expected " + std::to_string(N) + " finite numbers, got '" +
                           line.substr(0, 80) + "'");
    }
    fn(v, buffer);
    if (buffer.size() > (1 << 16)) {
      out << buffer;
      buffer.clear();
    }
  }
  out << buffer << std::flush;
}

void append(std::string& buf, double x) {
  char s[40];
  const int n = std::isfinite(x) ? std::snprintf(s, sizeof s, "%.17g", x)
                                 : std::snprintf(s, sizeof s, "nan");
  buf.append(s, static_cast<size_t>(n));
}

}  // namespace

void cmod_project(const camera::CameraModel& m, std::istream& in, std::ostream& out) {
  stream_lines<3>(in, out, "x y z", [&](const double* v, std::string& buf) {
    const auto q = camera::project(m, camera::Vec3d(v[0], v[1], v[2]));
    if (q && std::isfinite(q->x()) && std::isfinite(q->y())) {
      append(buf, q->x());
      buf += ' ';
      append(buf, q->y());
      buf += '\n';
    } else {
      buf += "nan nan\n";
    }
  });
}

void cmod_unproject(const camera::CameraModel& m, std::istream& in, std::ostream& out) {
  stream_lines<2>(in, out, "u v", [&](const double* v, std::string& buf) {
    const auto r = camera::unproject(m, camera::Vec2d(v[0], v[1]));
    if (r) {
      for (int i = 0; i < 3; ++i) {
        append(buf, r->origin[i]);
        buf += ' ';
      }
      for (int i = 0; i < 3; ++i) {
        append(buf, r->direction[i]);
        buf += i < 2 ? ' ' : '\n';
      }
    } else {
      buf += "nan nan nan nan nan nan\n";
    }
  });
}

std::pair<double, double> field_of_view(const camera::CameraModel& m) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (!m.has_size()) return {nan, nan};
  const camera::Vec2d c = m.image_centre();
  const auto mid = camera::unproject(m, c);
  auto angle_to = [&](double x, double y) {
    const auto r = camera::unproject(m, camera::Vec2d(x, y));
    if (!r || !mid) return nan;
    return std::atan2(r->direction.cross(mid->direction).norm(), r->direction.dot(mid->direction));
  };
  const double w = m.width - 0.5, h = m.height - 0.5;
  return {angle_to(-0.5, c.y()) + angle_to(w, c.y()), angle_to(c.x(), -0.5) + angle_to(c.x(), h)};
}

nlohmann::json cmod_info(const camera::CameraModel& m) {
  const camera::InternalParams ip = camera::internal_params(m.a(), m.h(), m.v());
  const auto [hfov, vfov] = field_of_view(m);
  auto finite_or_null = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  nlohmann::json j = {
      {"kind", camera::kind_name(m.kind())},
      {"width", m.width},
      {"height", m.height},
      {"hs", ip.hs},
      {"hc", ip.hc},
      {"vs", ip.vs},
      {"vc", ip.vc},
      {"theta", ip.theta},
      {"theta_deg", ip.theta * 180 / camera::kPi},
      {"hfov", finite_or_null(hfov)},
      {"vfov", finite_or_null(vfov)},
      {"hfov_deg", finite_or_null(hfov * 180 / camera::kPi)},
      {"vfov_deg", finite_or_null(vfov * 180 / camera::kPi)},
      {"pixel_convention", camera::kPixelConvention},
  };
  if (m.kind() == camera::ModelKind::cahvore) {
    const auto& e = std::get<camera::Cahvore<double>>(m.params);
    j["cahvore_type"] = e.type;
    j["linearity"] = e.linearity();
  }
  return j;
}

}  // namespace mastsim::harness
