#pragma once
// Image files through OpenImageIO (kept out of this header: include cost stays low).
//
// Formats (all single channel, row-major, row 0 at the top, pixel (0,0) = centre of the top-left
// pixel, docs/conventions.md):
//  - Sensor images (DN): PNG or TIFF holding the raw digital numbers, never rescaled.
//      bits == 8        -> 8-bit PNG (write_png) / 16-bit TIFF (write_tiff, always 16-bit).
//      bits == 12 or 16 -> 16-bit PNG / TIFF whose sample values are the DN themselves, so a 12-bit
//                          image has values in [0, 4095] and looks dark in a viewer.
//    The DN bit depth is stored as the string attribute "mastsim:bits" (a PNG tEXt chunk; a TIFF
//    "mastsim:bits=N" line in ImageDescription) and read_image_u16() returns it. Files without it
//    report their container depth (8 or 16).
//  - Depth (write_exr_float): one-channel float32 OpenEXR ("Y"), metres along the ray (or whatever
//    the caller stores). A pixel with no hit holds +infinity (kNoHitDepth); NaN is allowed and kept
//    bit-exact but is not the no-hit marker.
//  - Object ids (write_ids_png): one-channel 16-bit PNG of raw ids (0 = conventionally "none").
//
// Every writer is atomic: it writes a temporary file ".<name>.tmp.XXXXXX.<ext>" in the target's
// folder and renames it into place; on failure the temporary is removed and std::runtime_error is
// thrown naming the path and OpenImageIO's error. Output bytes are a pure function of the inputs
// (no timestamps, no software version: OpenImageIO's "Software"/"DateTime" are not written unless
// the caller passes them in `metadata`), so writing the same image twice gives identical files.
//
// Readers raise InputError(path, 0, field, message) when the file is missing, corrupt, of the
// wrong type or has an unexpected channel count.
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace mastsim::io {

// Optional string metadata (name, value), written as PNG tEXt chunks / EXR string attributes /
// TIFF tags OpenImageIO knows (e.g. "Software", "ImageDescription", "Artist"; others are dropped
// for TIFF). Typical: {"pixel_convention", "..."}, {"Software", "mastsim 0.1.0"}.
using Metadata = std::vector<std::pair<std::string, std::string>>;

inline constexpr float kNoHitDepth = std::numeric_limits<float>::infinity();

// dn: width*height values, each < 2^bits; bits in {8, 12, 16}. Throws std::invalid_argument for
// bad sizes/bits or a value above 2^bits - 1.
void write_png(const std::filesystem::path& path, int width, int height, const uint16_t* dn,
               int bits, const Metadata& metadata = {});
// Always a 16-bit TIFF (zip compression) of the raw DN; "mastsim:bits" in ImageDescription.
void write_tiff(const std::filesystem::path& path, int width, int height, const uint16_t* dn,
                int bits, const Metadata& metadata = {});
// One float32 channel named "Y", zip compression, any values (incl. +inf = no hit, NaN).
void write_exr_float(const std::filesystem::path& path, int width, int height, const float* data,
                     const Metadata& metadata = {});
// Object / triangle ids: 16-bit one-channel PNG, values stored unchanged.
void write_ids_png(const std::filesystem::path& path, int width, int height, const uint16_t* ids,
                   const Metadata& metadata = {});

struct ImageU16 {
  int width = 0, height = 0, channels = 0;
  int bits = 0;                // "mastsim:bits" if present, else the container depth (8 or 16)
  std::vector<uint16_t> data;  // width*height*channels, interleaved; raw values (8-bit not scaled)
  Metadata metadata;           // the file's string attributes
};
// Reads an 8- or 16-bit integer image (PNG, TIFF, ...) without rescaling. expected_channels: the
// required channel count (0 = any). Float or 32-bit images are rejected.
ImageU16 read_image_u16(const std::filesystem::path& path, int expected_channels = 1);

struct ImageF32 {
  int width = 0, height = 0;
  std::vector<float> data;  // width*height
  Metadata metadata;
};
// Reads a one-channel float image (EXR), values unchanged (half is widened).
ImageF32 read_exr_float(const std::filesystem::path& path);

}  // namespace mastsim::io
