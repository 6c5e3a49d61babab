#pragma once
// Which Embree kernels the renderer runs, and how wide its ray packets are.
//
// Embree picks the best instruction set the CPU has (SSE4.2, AVX, AVX2 or AVX-512) and runs
// different kernels on each. The environment variable MASTSIM_EMBREE_ISA forces one of them
// (sse2, sse4.2, avx, avx2, avx512) through Embree's `isa=` device setting, so that an AVX-512
// machine can run, and test, the kernels an AVX2-only user runs. A name Embree does not know, or
// an ISA this CPU cannot run, is refused (Embree itself would silently fall back to SSE2).
#include <embree3/rtcore.h>

#include <string>
#include <vector>

namespace mastsim::render {

// The ISA names accepted, lowest first.
const std::vector<std::string>& embree_isa_names();

// The subset of embree_isa_names() this CPU can run.
std::vector<std::string> cpu_embree_isas();

// The ISA forced by MASTSIM_EMBREE_ISA, or "" for Embree's own choice. Throws InputError naming
// the variable for an unknown name or one this CPU cannot run.
std::string forced_embree_isa();

// A new Embree device with the forced ISA (if any). Throws std::runtime_error if Embree fails.
RTCDevice new_embree_device();

// The packet width whose kernels are native on this device: 16 (AVX-512), 8 (AVX, AVX2) or 4.
int native_packet_width(RTCDevice device);

}  // namespace mastsim::render
