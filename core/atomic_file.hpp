#pragma once
// Nothing is ever half-written: files are written to a temporary name in the same folder and
// renamed into place, so a reader sees either the old file or the whole new one.
#include <filesystem>
#include <string_view>

namespace mastsim {

// Writes `contents` to `path` atomically. Throws std::runtime_error (with the path) on failure
// and leaves no temporary file behind.
void write_file_atomic(const std::filesystem::path& path, std::string_view contents);

}  // namespace mastsim
