#pragma once
// Long jobs show progress: a one-line bar on stderr, drawn only when stderr is a terminal.
#include <chrono>
#include <functional>
#include <string>

namespace mastsim::harness {

// progress_bar(label)(fraction) redraws the bar; empty when stderr is not a terminal.
std::function<void(double)> progress_bar(const std::string& label);

inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace mastsim::harness
