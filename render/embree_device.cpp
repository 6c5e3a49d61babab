#include "render/embree_device.hpp"

#include <algorithm>
#include <cstdlib>
#include <stdexcept>

#include "core/error.hpp"

namespace mastsim::render {
namespace {

constexpr const char* kIsaVariable = "MASTSIM_EMBREE_ISA";

// Whether this CPU can run Embree's kernels for `isa`: the features each of Embree's ISA targets
// is compiled for (Embree's common/sys/sysinfo.h), checked through the compiler's cpuid helpers.
bool cpu_runs(const std::string& isa) {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (isa == "sse2") return __builtin_cpu_supports("sse2");
  if (isa == "sse4.2") return __builtin_cpu_supports("sse4.2") && __builtin_cpu_supports("popcnt");
  if (isa == "avx") return cpu_runs("sse4.2") && __builtin_cpu_supports("avx");
  if (isa == "avx2") {
    return cpu_runs("avx") && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
           __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2");
  }
  if (isa == "avx512") {
    return cpu_runs("avx2") && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
           __builtin_cpu_supports("avx512cd") && __builtin_cpu_supports("avx512bw") &&
           __builtin_cpu_supports("avx512vl");
  }
#else
  (void)isa;
#endif
  return false;
}

void check_device(RTCDevice device, const std::string& config) {
  if (!device) {
    throw std::runtime_error("Embree: cannot create a device (configuration \"" + config + "\", error " +
                             std::to_string(static_cast<int>(rtcGetDeviceError(nullptr))) + ")");
  }
}

}  // namespace

const std::vector<std::string>& embree_isa_names() {
  static const std::vector<std::string> names = {"sse2", "sse4.2", "avx", "avx2", "avx512"};
  return names;
}

std::vector<std::string> cpu_embree_isas() {
  std::vector<std::string> out;
  for (const std::string& isa : embree_isa_names()) {
    if (cpu_runs(isa)) out.push_back(isa);
  }
  return out;
}

std::string forced_embree_isa() {
  const char* value = std::getenv(kIsaVariable);
  if (!value || !*value) return "";
  const std::string isa(value);
  const auto& names = embree_isa_names();
  if (std::find(names.begin(), names.end(), isa) == names.end()) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
    throw InputError(kIsaVariable, 0, "", "unknown ISA \"" + isa + "\" (one of " + list + ")");
  }
  if (!cpu_runs(isa)) throw InputError(kIsaVariable, 0, "", "this CPU cannot run Embree's " + isa + " kernels");
  return isa;
}

RTCDevice new_embree_device() {
  const std::string isa = forced_embree_isa();
  // Embree builds its BVH on TBB, which is also what renders. `isa=` selects both the traversal
  // and the builder kernels.
  const std::string config = isa.empty() ? "" : "isa=" + isa;
  RTCDevice device = rtcNewDevice(config.empty() ? nullptr : config.c_str());
  check_device(device, config);
  return device;
}

int native_packet_width(RTCDevice device) {
  if (rtcGetDeviceProperty(device, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED)) return 16;
  if (rtcGetDeviceProperty(device, RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED)) return 8;
  return 4;
}

}  // namespace mastsim::render
