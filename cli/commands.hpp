#pragma once
#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>

namespace mastsim::cli {

// Adds every subcommand to `app`; the chosen one stores its handler in `run`.
void register_commands(CLI::App& app, std::function<int()>& run);

// An optional path flag: empty text means not given.
inline std::optional<std::filesystem::path> optional_path(const std::string& s) {
  return s.empty() ? std::nullopt : std::optional<std::filesystem::path>(s);
}

void register_cmod(CLI::App& app, std::function<int()>& run);
void register_render(CLI::App& app, std::function<int()>& run);
void register_rig(CLI::App& app, std::function<int()>& run);
void register_dataset(CLI::App& app, std::function<int()>& run);
void register_point(CLI::App& app, std::function<int()>& run);
void register_handoff(CLI::App& app, std::function<int()>& run);
void register_calibrate(CLI::App& app, std::function<int()>& run);
void register_approach(CLI::App& app, std::function<int()>& run);

}  // namespace mastsim::cli
