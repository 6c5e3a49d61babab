// One libFuzzer executable per target: fuzz_<target>, built with -DMASTSIM_FUZZ_TARGET=<target>
// (fuzz/CMakeLists.txt).
#include "fuzz/fuzz_targets.hpp"

// A declined input returns -1: libFuzzer leaves it out of the corpus.
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return mastsim::fuzz::MASTSIM_FUZZ_TARGET(data, size) == mastsim::fuzz::Outcome::declined ? -1 : 0;
}
