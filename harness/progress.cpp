#include "harness/progress.hpp"

#include <unistd.h>

#include <cstdio>

namespace mastsim::harness {

std::function<void(double)> progress_bar(const std::string& label) {
  if (!::isatty(STDERR_FILENO)) return {};
  return [label](double fraction) {
    const int width = 30, filled = static_cast<int>(fraction * width + 0.5);
    std::fprintf(stderr, "\r%s [%s%s] %3d%%", label.c_str(), std::string(static_cast<size_t>(filled), '#').c_str(),
                 std::string(static_cast<size_t>(width - filled), ' ').c_str(), static_cast<int>(fraction * 100 + 0.5));
    if (fraction >= 1) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  };
}

}  // namespace mastsim::harness
