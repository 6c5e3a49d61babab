#include "fuzz/fuzz_files.hpp"

#include <fstream>
#include <stdexcept>
#include <unistd.h>

namespace mastsim::fuzz {
namespace fs = std::filesystem;

namespace {

bool safe_path(std::string_view p) {
  if (p.empty() || p.size() > 128) return false;
  int parts = 0;
  size_t start = 0;
  while (true) {
    const size_t slash = p.find('/', start);
    const std::string_view part = p.substr(start, slash == std::string_view::npos ? std::string_view::npos : slash - start);
    if (part.empty() || part == "." || part == ".." || ++parts > 4) return false;
    for (const char c : part) {
      const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
      if (!ok) return false;
    }
    if (slash == std::string_view::npos) return true;
    start = slash + 1;
  }
}

}  // namespace

std::vector<std::pair<std::string, std::string>> split_files(std::string_view in, const std::string& main_name) {
  constexpr std::string_view kMark = "@@@ ";
  // The marker lines: "@@@ " at the start of the input or of a line.
  std::vector<size_t> marks;
  for (size_t p = in.find(kMark); p != std::string_view::npos; p = in.find(kMark, p + 1)) {
    if (p == 0 || in[p - 1] == '\n') marks.push_back(p);
  }
  std::vector<std::pair<std::string, std::string>> out;
  const size_t first = marks.empty() ? in.size() : marks.front();
  if (first > 0) out.emplace_back(main_name, std::string(in.substr(0, first)));
  for (size_t k = 0; k < marks.size() && out.size() < 32; ++k) {
    const size_t end = k + 1 < marks.size() ? marks[k + 1] : in.size();
    const std::string_view chunk = in.substr(marks[k] + kMark.size(), end - marks[k] - kMark.size());
    const size_t nl = chunk.find('\n');
    const std::string_view name = chunk.substr(0, nl);
    if (safe_path(name)) out.emplace_back(std::string(name), nl == std::string_view::npos ? std::string() : std::string(chunk.substr(nl + 1)));
  }
  return out;
}

Scratch::Scratch() {
  std::error_code ec;
  const fs::path base = fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
  dir_ = base / ("mastsim-fuzz-" + std::to_string(::getpid()));
  fs::remove_all(dir_, ec);
  fs::create_directories(dir_);
}

Scratch::~Scratch() {
  std::error_code ec;
  fs::remove_all(dir_, ec);
}

void Scratch::write(const std::vector<std::pair<std::string, std::string>>& files) {
  for (const auto& e : fs::directory_iterator(dir_)) fs::remove_all(e.path());
  for (const auto& [rel, text] : files) {
    const fs::path p = dir_ / rel;
    std::error_code ec;
    fs::create_directories(p.parent_path(), ec);
    if (ec || fs::is_directory(p, ec)) continue;  // "a" and "a/b" in one input: the first one wins
    std::ofstream out(p, std::ios::binary);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    if (!out) throw std::runtime_error("fuzz scratch: cannot write " + p.string());
  }
}

}  // namespace mastsim::fuzz
