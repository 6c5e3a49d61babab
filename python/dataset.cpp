// mastsim.read_dataset: a dataset as a solver sees it (io/dataset_reader.hpp, docs/dataset.md):
// everything outside truth/, with its images as numpy arrays.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <algorithm>
#include <cstring>

#include "core/error.hpp"
#include "io/dataset_reader.hpp"
#include "io/image_io.hpp"
#include "python/bindings.hpp"

namespace mastsim::python {
namespace {

const io::DatasetItem& item_of(const io::Dataset& d, const std::string& id) {
  for (const auto& it : d.items) {
    if (it.id == id) return it;
  }
  throw InputError(d.dir.string(), 0, "item", "no item '" + id + "' in the dataset");
}

py::dict camera_dict(const io::DatasetCamera& c) {
  py::dict out;
  out["name"] = c.name;
  out["mount"] = c.mount == rover::Mount::masthead ? "masthead" : "body";
  out["kind"] = camera::kind_name(c.kind);
  out["width"] = c.width;
  out["height"] = c.height;
  if (c.kind == camera::ModelKind::cahvore) {
    out["cahvore_type"] = c.cahvore_type;
    out["cahvore_parameter"] = c.cahvore_parameter;
  }
  return out;
}

py::dict item_dict(const io::DatasetItem& it) {
  py::dict out;
  out["id"] = it.id;
  out["cameras"] = it.cameras;
  out["pan"] = it.pan;
  out["tilt"] = it.tilt;
  out["repointed"] = it.repointed;
  out["repoint_pan"] = it.repoint_pan;
  out["repoint_tilt"] = it.repoint_tilt;
  out["survey"] = it.survey;
  py::list shots;
  for (const auto& s : it.shots) {
    py::dict d;
    d["target"] = s.target;
    d["kind"] = s.kind;
    d["xyz_in_station"] = s.xyz_in_station;
    shots.append(d);
  }
  out["shots"] = shots;
  py::list boards;
  for (const auto& b : it.boards) {
    py::dict d;
    d["name"] = b.name;
    d["tag_id"] = b.tag_id;
    d["rows"] = b.rows;
    d["cols"] = b.cols;
    d["spacing_m"] = b.spacing;
    d["dot_diameter_m"] = b.dot_diameter;
    d["margin_m"] = b.margin;
    d["tag_size_m"] = b.tag_size;
    py::dict tapes;
    for (const auto& [id, p] : b.tapes_in_board) tapes[py::str(id)] = p;
    d["tapes_in_board_m"] = tapes;
    boards.append(d);
  }
  out["boards"] = boards;
  return out;
}

py::array_t<uint16_t> read_image(const std::filesystem::path& path) {
  io::ImageU16 im;
  {
    py::gil_scoped_release release;
    im = io::read_image_u16(path, 1);
  }
  py::array_t<uint16_t> a({static_cast<py::ssize_t>(im.height), static_cast<py::ssize_t>(im.width)});
  if (!im.data.empty()) std::memcpy(a.mutable_data(), im.data.data(), im.data.size() * sizeof(uint16_t));
  return a;
}

}  // namespace

void bind_dataset(py::module_& mod) {
  py::class_<io::Dataset> cls(mod, "Dataset", R"doc(
A dataset as a solver reads it (docs/dataset.md): rig.json's cameras, prisms and instruments, each
item's record (cameras, joint readings, total-station shots, board drawings), and the images.
Never its truth/ folder. Read one with mastsim.read_dataset(folder).)doc");
  cls.def_property_readonly("dir", [](const io::Dataset& d) { return d.dir; });
  cls.def_readonly("plan", &io::Dataset::plan);
  cls.def_readonly("seed", &io::Dataset::seed);
  cls.def_readonly("noise", &io::Dataset::noise);
  cls.def_readonly("profile", &io::Dataset::profile);
  cls.def_property_readonly("cameras", [](const io::Dataset& d) {
    py::list l;
    for (const auto& c : d.cameras) l.append(camera_dict(c));
    return l;
  }, "list of dicts: name, mount, kind, width, height (and CAHVORE type and parameter)");
  cls.def_property_readonly("prisms_cad", [](const io::Dataset& d) {
    py::array_t<double> a({static_cast<py::ssize_t>(d.prisms_cad.size()), py::ssize_t{3}});
    auto m = a.mutable_unchecked<2>();
    for (size_t i = 0; i < d.prisms_cad.size(); ++i) {
      for (int k = 0; k < 3; ++k) m(static_cast<py::ssize_t>(i), k) = d.prisms_cad[i][k];
    }
    return a;
  }, "(N, 3) prism centres, rover frame (CAD)");
  cls.def_readonly("station_noise_m", &io::Dataset::station_noise_m);
  cls.def_property_readonly("joints", [](const io::Dataset& d) {
    py::dict j;
    j["pan_resolution"] = d.pan_resolution;
    j["tilt_resolution"] = d.tilt_resolution;
    j["pan_noise"] = d.pan_noise;
    j["tilt_noise"] = d.tilt_noise;
    j["pan_limits"] = py::make_tuple(d.pan_min, d.pan_max);
    j["tilt_limits"] = py::make_tuple(d.tilt_min, d.tilt_max);
    return j;
  }, "the encoders (resolution and noise, radians) and joint limits");
  cls.def_property_readonly("items", [](const io::Dataset& d) {
    py::list l;
    for (const auto& it : d.items) l.append(item_dict(it));
    return l;
  }, "list of dicts: id, cameras, pan, tilt (encoder readings), repointed, repoint_pan, repoint_tilt, "
     "survey, shots (target, kind, xyz_in_station), boards (the drawings)");
  cls.def("image_path", [](const io::Dataset& d, const std::string& item, const std::string& camera) {
    return d.image_path(item_of(d, item), camera);
  }, py::arg("item"), py::arg("camera"));
  cls.def("image", [](const io::Dataset& d, const std::string& item, const std::string& camera) {
    const io::DatasetItem& it = item_of(d, item);
    if (std::find(it.cameras.begin(), it.cameras.end(), camera) == it.cameras.end()) {
      throw InputError(d.dir.string(), 0, "camera", "item '" + item + "' has no image of '" + camera + "'");
    }
    return read_image(d.image_path(it, camera));
  }, py::arg("item"), py::arg("camera"), "An item's image of a camera: (H, W) uint16 DN, as written.");
  cls.def_property_readonly("has_truth", &io::Dataset::has_truth);
  cls.def("__repr__", [](const io::Dataset& d) {
    return "<mastsim.Dataset " + d.dir.string() + ": plan " + d.plan + ", " + std::to_string(d.items.size()) + " items>";
  });

  mod.def("read_dataset", [](const std::filesystem::path& dir) {
    py::gil_scoped_release release;
    return io::read_dataset(dir);
  }, py::arg("dir"), "Reads and checks a finished dataset folder; mastsim.InputError names the file, line and "
                     "field of anything malformed or missing.");
  mod.def("read_image", &read_image, py::arg("path"),
          "An 8- or 16-bit one-channel image (PNG, TIFF) as (H, W) uint16, values unscaled.");
}

}  // namespace mastsim::python
