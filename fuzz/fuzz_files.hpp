#pragma once
// Several files in one fuzz input, for the readers of folders (datasets, calibration folders,
// handoff datasets) and of glTF with its buffers. A line "@@@ <relative path>" starts a file,
// which runs to the next such line; the bytes before the first one are the target's main file.
// Paths are kept inside the folder: up to 4 parts of [A-Za-z0-9._-], none "." or ".."; a file
// with another path is dropped. At most 32 files.
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace mastsim::fuzz {

// (relative path, contents) in input order; the main file first, as `main_name`, when the input
// starts with bytes before any "@@@ " line.
std::vector<std::pair<std::string, std::string>> split_files(std::string_view input, const std::string& main_name);

// One empty folder per process (in /dev/shm when there is one), emptied again for each input.
class Scratch {
 public:
  Scratch();
  ~Scratch();
  // Empties the folder and writes `files` into it.
  void write(const std::vector<std::pair<std::string, std::string>>& files);
  const std::filesystem::path& dir() const { return dir_; }

 private:
  std::filesystem::path dir_;
};

}  // namespace mastsim::fuzz
