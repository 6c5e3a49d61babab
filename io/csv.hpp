#pragma once
// The CSV files of datasets and benchmarks (docs/dataset.md, docs/handoff.md): a header line,
// comma-separated fields, no quoting. Any malformed piece throws InputError naming the file, the
// line and the field.
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace mastsim::io {

// Calls row(line, fields) for every non-empty line after the header. The header must be exactly
// `header`, or, with allow_extra, start with it (later columns are passed on too).
void read_csv(const std::filesystem::path& path, const std::vector<std::string>& header,
              const std::function<void(int line, const std::vector<std::string>& fields)>& row, bool allow_extra = false);

// A finite number, or InputError(path, line, field).
double csv_double(const std::filesystem::path& path, int line, const std::string& field, const std::string& text);

// Shortest text that reads back to the same double ("%.17g" when nothing shorter does).
std::string csv_number(double x);

}  // namespace mastsim::io
