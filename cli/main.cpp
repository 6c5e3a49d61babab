// mastsim: one binary, one subcommand table; handlers stay thin and call the harness.
#include <CLI/CLI.hpp>
#include <glog/logging.h>
#include <malloc.h>
#include <filesystem>
#include <functional>
#include <iostream>

#include "cli/commands.hpp"
#include "core/error.hpp"
#include "core/version.hpp"
#include "render/embree_device.hpp"

int main(int argc, char** argv) {
  // The solvers make many short-lived buffers of 0.1-1 MB (image crops, pyramids, stereo
  // patches). glibc serves such sizes with mmap and returns them on free, so every use page-
  // faults its memory anew (67 000 faults in a handoff benchmark run). Keeping them in the heap
  // (mmap only from 32 MB, glibc's maximum; trim beyond 256 MB free) reuses the pages: 28 000
  // faults, and the handoff refinement and OpenCV's matchTemplate alike about 7 % faster.
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  // Ceres logs through glog: keep its warnings (a trial step that left a point without an image,
  // which the solver handles) off the user's terminal, and never write log files.
  FLAGS_logtostderr = true;
  FLAGS_minloglevel = google::GLOG_ERROR;
  google::InitGoogleLogging(argv[0]);
  CLI::App app{
      "mastsim: a synthetic-image test harness for rover mast cameras.\n"
      "Example:\n  mastsim cmod info camera.cahvor\n  echo '0 0 5' | mastsim cmod project camera.cahvor",
      "mastsim"};
  app.set_version_flag("--version", std::string("mastsim ") + mastsim::kVersion);
  app.require_subcommand(1);
  std::function<int()> run;
  mastsim::cli::register_commands(app, run);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "mastsim: " << e.what() << " (see --help)\n";
    return 2;
  }
  try {
    // A bad MASTSIM_EMBREE_ISA is refused before any command writes anything.
    mastsim::render::forced_embree_isa();
    return run ? run() : 2;
  } catch (const mastsim::InputError& e) {
    std::cerr << "mastsim: " << e.what() << "\n";
    return 2;
  } catch (const std::invalid_argument& e) {
    std::cerr << "mastsim: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "mastsim: error: " << e.what() << "\n";
    return 1;
  }
}
