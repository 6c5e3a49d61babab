// io/image_io.hpp, forwarded to the OpenImageIO module, which is loaded on first use: a process
// that never reads or writes an image (`mastsim cmod …`) does not pay for OpenImageIO's ~260
// dependent shared libraries (about 0.45 s of start-up on this machine).
#include <dlfcn.h>
#include <unistd.h>

#include <filesystem>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "io/image_io_api.hpp"

namespace mastsim::io {
namespace {

// The directories the dynamic loader searches for the program's own dependencies: LD_LIBRARY_PATH,
// its run path, the system's. Asked of the loader (RTLD_DI_SERINFO), not taken from dlopen's
// caller: under AddressSanitizer, dlopen is called from the sanitizer's runtime, whose empty run
// path would hide the program's (google/sanitizers#1219).
std::vector<std::filesystem::path> program_search_path() {
  std::vector<std::filesystem::path> out;
  void* self = ::dlopen(nullptr, RTLD_NOW);
  if (!self) return out;
  Dl_serinfo size;
  if (::dlinfo(self, RTLD_DI_SERINFOSIZE, &size) == 0 && size.dls_size >= sizeof(Dl_serinfo)) {
    std::vector<unsigned char> buffer(size.dls_size);
    auto* info = reinterpret_cast<Dl_serinfo*>(buffer.data());
    *info = size;  // dls_size and dls_cnt, as RTLD_DI_SERINFO requires
    if (::dlinfo(self, RTLD_DI_SERINFO, info) == 0)
      for (unsigned k = 0; k < info->dls_cnt; ++k) out.emplace_back(info->dls_serpath[k].dls_name);
  }
  ::dlclose(self);
  return out;
}

// The folder of the shared object that holds this code, when it is not the executable: the Python
// extension (python/), which a wheel installs with the module beside it (setup.py).
std::optional<std::filesystem::path> own_object_dir() {
  Dl_info info;
  if (::dladdr(reinterpret_cast<void*>(&own_object_dir), &info) == 0 || !info.dli_fname) return std::nullopt;
  const std::filesystem::path p(info.dli_fname);
  if (!p.is_absolute()) return std::nullopt;  // the main program ("" or its argv[0])
  return p.parent_path();
}

// Beside the executable first (a copied build), in <prefix>/lib/mastsim for <prefix>/bin/mastsim
// (the installed `mastsim` binary, any prefix), beside the shared object holding this code (an
// installed Python wheel), then on the program's search path, to which mastsimConfig.cmake adds
// <prefix>/lib/mastsim for a user's program linking the installed package; then by bare name;
// last, where this build tree put it.
std::vector<std::string> candidates() {
  std::vector<std::string> out;
  char exe[4096];
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n > 0) {
    exe[n] = 0;
    const std::filesystem::path dir = std::filesystem::path(exe).parent_path();
    out.push_back((dir / "libmastsim_oiio.so").string());
    out.push_back((dir.parent_path() / "libmastsim_oiio.so").string());
    out.push_back((dir.parent_path() / MASTSIM_OIIO_MODULE_DIR / "libmastsim_oiio.so").string());
  }
  if (const auto dir = own_object_dir()) out.push_back((*dir / "libmastsim_oiio.so").string());
  for (const std::filesystem::path& dir : program_search_path()) {
    std::error_code ec;
    if (std::filesystem::is_regular_file(dir / "libmastsim_oiio.so", ec)) out.push_back((dir / "libmastsim_oiio.so").string());
  }
  out.push_back("libmastsim_oiio.so");
  out.push_back(MASTSIM_OIIO_MODULE);
  return out;
}

const detail::ImageIoApi& api() {
  static const detail::ImageIoApi* table = nullptr;
  static std::once_flag once;
  static std::string error;
  std::call_once(once, [] {
    for (const std::string& path : candidates()) {
      void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (!handle) {
        if (error.empty()) error = ::dlerror();
        continue;
      }
      using Entry = const detail::ImageIoApi* (*)();
      auto entry = reinterpret_cast<Entry>(::dlsym(handle, "mastsim_image_io_api"));
      if (entry && entry()->version == detail::kImageIoApiVersion) {
        table = entry();
        return;
      }
      error = path + ": not a mastsim image-I/O module of this version";
    }
  });
  if (!table) throw std::runtime_error("cannot load the OpenImageIO module libmastsim_oiio.so: " + error);
  return *table;
}

}  // namespace

void write_png(const std::filesystem::path& path, int width, int height, const uint16_t* dn, int bits, const Metadata& metadata) {
  api().write_png(path, width, height, dn, bits, metadata);
}
void write_tiff(const std::filesystem::path& path, int width, int height, const uint16_t* dn, int bits, const Metadata& metadata) {
  api().write_tiff(path, width, height, dn, bits, metadata);
}
void write_exr_float(const std::filesystem::path& path, int width, int height, const float* data, const Metadata& metadata) {
  api().write_exr_float(path, width, height, data, metadata);
}
void write_ids_png(const std::filesystem::path& path, int width, int height, const uint16_t* ids, const Metadata& metadata) {
  api().write_ids_png(path, width, height, ids, metadata);
}
ImageU16 read_image_u16(const std::filesystem::path& path, int expected_channels) {
  return api().read_image_u16(path, expected_channels);
}
ImageF32 read_exr_float(const std::filesystem::path& path) { return api().read_exr_float(path); }

}  // namespace mastsim::io
