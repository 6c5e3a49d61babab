#pragma once
// Internal to io/: the function table the OpenImageIO module (io/oiio/) exports.
#include "io/image_io.hpp"

namespace mastsim::io::detail {

inline constexpr int kImageIoApiVersion = 1;

struct ImageIoApi {
  int version;
  void (*write_png)(const std::filesystem::path&, int, int, const uint16_t*, int, const Metadata&);
  void (*write_tiff)(const std::filesystem::path&, int, int, const uint16_t*, int, const Metadata&);
  void (*write_exr_float)(const std::filesystem::path&, int, int, const float*, const Metadata&);
  void (*write_ids_png)(const std::filesystem::path&, int, int, const uint16_t*, const Metadata&);
  ImageU16 (*read_image_u16)(const std::filesystem::path&, int);
  ImageF32 (*read_exr_float)(const std::filesystem::path&);
};

}  // namespace mastsim::io::detail
