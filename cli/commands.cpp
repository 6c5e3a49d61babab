#include "cli/commands.hpp"

namespace mastsim::cli {

void register_commands(CLI::App& app, std::function<int()>& run) {
  register_cmod(app, run);
  register_render(app, run);
  register_rig(app, run);
  register_dataset(app, run);
  register_point(app, run);
  register_handoff(app, run);
  register_calibrate(app, run);
  register_approach(app, run);
  register_budget(app, run);
  register_scene(app, run);
}

}  // namespace mastsim::cli
