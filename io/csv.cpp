#include "io/csv.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>

#include "core/error.hpp"
#include "io/json.hpp"

namespace mastsim::io {

void read_csv(const std::filesystem::path& p, const std::vector<std::string>& header,
              const std::function<void(int, const std::vector<std::string>&)>& row, bool allow_extra) {
  std::istringstream in(read_text_file(p, p.filename().string()));
  std::string line;
  int n = 0;
  size_t columns = header.size();
  auto split = [](const std::string& s) {
    std::vector<std::string> out;
    std::string cur;
    for (char c : s) {
      if (c == ',') {
        out.push_back(cur);
        cur.clear();
      } else if (c != '\r') {
        cur += c;
      }
    }
    out.push_back(cur);
    return out;
  };
  while (std::getline(in, line)) {
    ++n;
    const auto f = split(line);
    if (n == 1) {
      const bool prefix = allow_extra && f.size() >= header.size() && std::equal(header.begin(), header.end(), f.begin());
      if (f != header && !prefix) {
        std::string h;
        for (const auto& x : header) h += (h.empty() ? "" : ",") + x;
        throw InputError(p.string(), 1, "header", "expected '" + h + "'" + (allow_extra ? " (then any further columns)" : ""));
      }
      columns = f.size();
      continue;
    }
    if (line.empty() || line == "\r") continue;
    if (f.size() != columns) {
      throw InputError(p.string(), n, "columns", "expected " + std::to_string(columns) + " fields, found " +
                                                     std::to_string(f.size()));
    }
    row(n, f);
  }
  if (n == 0) throw InputError(p.string(), 1, "header", "file is empty");
}

double csv_double(const std::filesystem::path& p, int line, const std::string& field, const std::string& s) {
  size_t used = 0;
  double v = 0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != s.size() || !std::isfinite(v)) throw InputError(p.string(), line, field, "'" + s + "' is not a finite number");
  return v;
}

std::string csv_number(double x) {
  char buf[40];
  for (int digits = 1; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, x);
    if (std::strtod(buf, nullptr) == x) return buf;
  }
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

}  // namespace mastsim::io
