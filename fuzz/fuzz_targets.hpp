#pragma once
// The bodies of the libFuzzer targets (docs/fuzzing.md): one per parser or reader. The fuzz
// executables (fuzz/fuzz_main.cpp, clang with -fsanitize=fuzzer,address,undefined, `make fuzz`)
// and the regression replay of `make test` (tests/fuzz/) run the same code.
//
// Each takes one input and says what became of it: accepted, or refused cleanly (an InputError
// whose message is one line naming the input's file: what the CLI prints before exiting 2), or
// declined: not run, because it is valid but too costly to be worth fuzzing (a scene whose
// terrain has more than kMaxFuzzTerrainCells cells a side, or with more than
// kMaxFuzzGeneratedRocks generated rocks; libFuzzer then leaves it out of the corpus). Anything
// else is a finding: another exception escapes (the CLI would exit 1, naming nothing), or an
// accepted input breaks a promise of its reader (a NaN, an ambiguous feature id, a model that does
// not read back) and the target aborts with "mastsim fuzz finding: ...".
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace mastsim::fuzz {

enum class Outcome { accepted, refused, declined };

inline constexpr double kMaxFuzzTerrainCells = 64;
inline constexpr int kMaxFuzzGeneratedRocks = 1;

Outcome model_file(const uint8_t* data, size_t size);   // a JPL model file (camera/model_file)
Outcome scene_json(const uint8_t* data, size_t size);   // a scene file (scenes/scene)
Outcome plan_json(const uint8_t* data, size_t size);    // a plan file over the default scene (scenes/plan)
// The targets below take several files in one input (fuzz_files.hpp).
Outcome gltf(const uint8_t* data, size_t size);         // a .glb or .gltf with its buffers and images
Outcome dataset(const uint8_t* data, size_t size);      // a dataset folder (io/dataset_reader)
Outcome calibration(const uint8_t* data, size_t size);  // a calibration folder (calib/calibration_files)
Outcome handoff_csv(const uint8_t* data, size_t size);  // a handoff dataset's CSVs and prediction CSVs

struct Target {
  const char* name;
  Outcome (*run)(const uint8_t* data, size_t size);
};
// Every target, by the name of its folder in fuzz/corpus/ and tests/data/fuzz-regressions/.
const std::vector<Target>& targets();

}  // namespace mastsim::fuzz
