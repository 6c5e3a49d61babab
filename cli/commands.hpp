#pragma once
#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>

#include "rover/error_profile.hpp"

namespace mastsim::cli {

// Adds every subcommand to `app`; the chosen one stores its handler in `run`.
void register_commands(CLI::App& app, std::function<int()>& run);

// An optional path flag: empty text means not given.
inline std::optional<std::filesystem::path> optional_path(const std::string& s) {
  return s.empty() ? std::nullopt : std::optional<std::filesystem::path>(s);
}

// --noise: off, default, rocky8, or rocky8 with some of its sources (rover/error_profile.hpp).
inline CLI::Validator noise_profile() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        try {
          rover::make_error_profile(s, 0);
          return "";
        } catch (const std::invalid_argument& e) {
          return e.what();
        }
      },
      "off|default|rocky8[:only=S,..|:without=S,..]");
}

void register_cmod(CLI::App& app, std::function<int()>& run);
void register_render(CLI::App& app, std::function<int()>& run);
void register_rig(CLI::App& app, std::function<int()>& run);
void register_dataset(CLI::App& app, std::function<int()>& run);
void register_point(CLI::App& app, std::function<int()>& run);
void register_handoff(CLI::App& app, std::function<int()>& run);
void register_calibrate(CLI::App& app, std::function<int()>& run);
void register_approach(CLI::App& app, std::function<int()>& run);
void register_budget(CLI::App& app, std::function<int()>& run);

}  // namespace mastsim::cli
