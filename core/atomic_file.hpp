#pragma once
// Nothing is ever half-written: files are written to a temporary name in the same folder and
// renamed into place, so a reader sees either the old file or the whole new one.
#include <filesystem>
#include <string_view>

namespace mastsim {

// Writes `contents` to `path` atomically. Throws std::runtime_error (with the path) on failure
// and leaves no temporary file behind.
void write_file_atomic(const std::filesystem::path& path, std::string_view contents);

// A temporary file of an atomic write, named ".<target>.tmp.XXXXXX[.ext]" in the target's folder
// (write_file_atomic, and io's image writers); one is left only when the process was killed.
bool is_atomic_temporary(const std::filesystem::path& path);
// Removes every such leftover under `dir` (recursively); returns how many. Only for a folder no
// other process is writing into.
int remove_atomic_temporaries(const std::filesystem::path& dir);

}  // namespace mastsim
