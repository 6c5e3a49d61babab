#pragma once
// The JPL text camera-model format (cmod_stdio), as JPL tools, PDS products and mrcal write it.
// See docs/model-format.md for what is accepted and what is written.
#include <filesystem>
#include <string>
#include <string_view>

#include "camera/camera_model.hpp"

namespace mastsim::camera {

// Parses model text; `source` names it in errors. Throws mastsim::InputError naming the source,
// line and field for anything malformed.
CameraModel parse_model(std::string_view text, const std::string& source);

// Reads and parses a model file (InputError when it cannot be read or is malformed).
CameraModel read_model_file(const std::filesystem::path& path);

struct FormatOptions {
  std::string comment;  // written as '# ...' lines at the top (one per line of the text)
  // Write CAHVORE types 1 and 2 as the equivalent "CAHVORE3,<L> = general" (L = 1 or 0), which
  // mrcal 2.2 also reads; JPL's reader gives the same projections either way.
  bool cahvore_as_general = false;
};

// Model text that JPL's cmod reader and mrcal both read: Model, Dimensions, C A H V [O R [E]],
// S when a covariance is present, then Hs/Hc/Vs/Vc/Theta. Numbers are written in the shortest
// form that reads back to the same double, so write -> read is exact.
std::string format_model(const CameraModel& m, const FormatOptions& options = {});

// The file extension for a model's kind: ".cahv", ".cahvor" or ".cahvore".
std::string model_extension(const CameraModel& m);

}  // namespace mastsim::camera
