// The CLI's workflows from Python, with the same files and messages: writing datasets
// (`mastsim dataset`), camera and mast calibrations and reading calibration folders (`mastsim
// calibrate`), handoff predictions written in the benchmark's format and scored (`mastsim handoff
// score`). Each returns what the CLI's report.json holds, as Python objects.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "calib/calibration_files.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "harness/calibration.hpp"
#include "harness/dataset.hpp"
#include "harness/handoff_score.hpp"
#include "python/bindings.hpp"
#include "rover/error_profile.hpp"

namespace mastsim::python {
namespace {

namespace fs = std::filesystem;

py::array_t<double> matrix4(const geometry::Rigid3& t) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = t.rotation;
  m.topRightCorner<3, 1>() = t.translation;
  return py::cast(m);
}

py::dict make_dataset(const fs::path& out, const std::string& plan, const std::optional<fs::path>& scene, uint64_t seed,
                      const std::string& noise, int spp, const std::string& clicks, int threads) {
  harness::DatasetRequest r;
  r.out = out;
  r.plan = plan;
  r.scene = scene;
  r.seed = seed;
  r.noise = noise != "off";
  r.profile = noise == "off" ? "default" : noise;
  // The CLI's --noise check, with its message.
  try {
    rover::make_error_profile(noise, 0);
  } catch (const std::invalid_argument& e) {
    throw InputError("noise", 0, "", e.what());
  }
  r.spp = spp;
  r.clicks = clicks;
  r.threads = threads;
  harness::DatasetSummary s;
  {
    py::gil_scoped_release release;
    s = harness::generate_dataset(r);
  }
  py::dict d;
  d["items"] = s.items;
  d["written"] = s.written;
  d["images"] = s.images;
  d["finished"] = s.finished;
  d["seconds"] = s.seconds;
  return d;
}

py::object calibrate_cameras(const fs::path& dataset, const fs::path& out, const std::optional<std::string>& camera,
                             bool peer, bool budget, int threads) {
  harness::CalibrateCamerasRequest r;
  r.dataset = dataset;
  r.out = out;
  r.camera = camera;
  r.peer = peer;
  r.budget = budget;
  r.threads = threads;
  nlohmann::json report;
  {
    py::gil_scoped_release release;
    report = harness::calibrate_cameras(r);
  }
  return to_python(report);
}

py::object calibrate_mast(const fs::path& dataset, const fs::path& cameras, const fs::path& out, int params, bool backlash,
                          int threads, const std::string& body_cameras) {
  if (params != 6 && params != 4) throw InputError("params", 0, "", "must be 6 or 4");
  if (body_cameras != "placed" && body_cameras != "own-frame") throw InputError("body_cameras", 0, body_cameras, "must be 'placed' or 'own-frame'");
  harness::CalibrateMastRequest r;
  r.dataset = dataset;
  r.cameras = cameras;
  r.out = out;
  r.params = params;
  r.backlash = backlash;
  r.place_body_cameras = body_cameras == "placed";
  r.threads = threads;
  nlohmann::json report;
  {
    py::gil_scoped_release release;
    report = harness::calibrate_mast(r);
  }
  return to_python(report);
}

py::dict read_calibration(const fs::path& dir) {
  std::vector<calib::CalibratedCamera> cams;
  std::optional<calib::CalibratedMast> mast;
  {
    py::gil_scoped_release release;
    cams = calib::read_camera_calibration(dir);
    std::error_code ec;
    if (fs::is_regular_file(dir / "mast.json", ec)) mast = calib::read_mast_calibration(dir);
  }
  py::dict out;
  py::dict cameras;
  for (const auto& c : cams) {
    py::dict d;
    d["mount"] = c.mount == rover::Mount::masthead ? "masthead" : "body";
    d["model_in_rover"] = c.model_in_rover;
    d["pan"] = c.pan;
    d["tilt"] = c.tilt;
    d["rover_from_station"] = matrix4(c.rover_from_station);
    py::dict cross;
    for (const auto& [other, cov] : c.cross_covariance) cross[py::str(other)] = cov;
    d["cross_covariance"] = cross;
    cameras[py::str(c.name)] = d;
  }
  out["cameras"] = cameras;
  if (mast) {
    py::dict m;
    m["translation"] = mast->mast.translation;
    m["rotation"] = mast->mast.rotation;
    m["pan_offset"] = mast->mast.pan_offset;
    m["tilt_offset"] = mast->mast.tilt_offset;
    m["params"] = mast->params;
    m["covariance"] = Eigen::MatrixXd(mast->covariance);
    m["pan_backlash"] = mast->pan_backlash;
    py::dict models;
    for (const auto& [name, model] : mast->model_in_masthead) models[py::str(name)] = model;
    m["model_in_masthead"] = models;
    py::dict body;
    for (const auto& [name, model] : mast->body_in_rover) body[py::str(name)] = model;
    m["body_in_rover"] = body;
    out["mast"] = m;
  } else {
    out["mast"] = py::none();
  }
  return out;
}

// A CSV field: a number with 17 significant digits, empty for NaN (the benchmark's "no value").
std::string field(double x) {
  if (!std::isfinite(x)) return "";
  std::ostringstream s;
  s.precision(17);
  s << x;
  return s.str();
}

// The prediction file of a method (harness/handoff_score.hpp's format), checked against the
// dataset with the scorer's own reader before it is put in place.
size_t write_predictions(const fs::path& path, const std::vector<std::string>& target, const std::vector<std::string>& camera,
                         const DoubleArray& u, const DoubleArray& v, const std::vector<std::string>& status,
                         const std::optional<DoubleArray>& score, const std::optional<DoubleArray>& time_us,
                         const std::optional<fs::path>& dataset) {
  const size_t n = target.size();
  auto check_len = [&](size_t m, const char* what) {
    if (m != n) throw py::value_error(std::string(what) + ": " + std::to_string(m) + " values for " + std::to_string(n) + " targets");
  };
  check_len(camera.size(), "camera");
  check_len(static_cast<size_t>(u.size()), "u");
  check_len(static_cast<size_t>(v.size()), "v");
  check_len(status.size(), "status");
  if (score) check_len(static_cast<size_t>(score->size()), "score");
  if (time_us) check_len(static_cast<size_t>(time_us->size()), "time_us");
  if (path.extension() != ".csv") throw InputError(path.string(), 0, "", "a prediction file's name must end in .csv (its stem is the method's name)");
  std::string text = "target,camera,u,v,status,score,time_us\n";
  for (size_t i = 0; i < n; ++i) {
    for (const std::string* s : {&target[i], &camera[i], &status[i]}) {
      if (s->find_first_of(",\n\r") != std::string::npos) {
        throw InputError(path.string(), static_cast<int>(i + 2), "", "'" + *s + "' holds a comma or a line break");
      }
    }
    const double nan = std::nan("");
    text += target[i] + "," + camera[i] + "," + field(u.data()[i]) + "," + field(v.data()[i]) + "," + status[i] + "," +
            field(score ? score->data()[i] : nan) + "," + field(time_us ? time_us->data()[i] : nan) + "\n";
  }
  py::gil_scoped_release release;
  if (dataset) {
    // The scorer reads the file by its stem: check a copy of that name in a scratch folder of its
    // own (mkdtemp: calls from two Python threads do not share one).
    std::string tmpl = (fs::temp_directory_path() / "mastsim-predictions-XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) throw std::runtime_error("cannot make a scratch folder in " + fs::temp_directory_path().string());
    const fs::path scratch = tmpl;
    const fs::path copy = scratch / path.filename();
    struct Cleanup {
      fs::path dir;
      ~Cleanup() {
        std::error_code ec;
        fs::remove_all(dir, ec);
      }
    } cleanup{scratch};
    write_file_atomic(copy, text);
    try {
      harness::check_handoff_inputs(*dataset, {copy});
    } catch (const InputError& e) {
      // The same message, naming the file the caller asked for.
      throw InputError(e.source() == copy.string() ? path.string() : e.source(), e.line(), e.field(), e.message());
    }
  }
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  write_file_atomic(path, text);
  return n;
}

py::object score(const fs::path& dataset, const std::vector<fs::path>& predictions, const fs::path& out) {
  nlohmann::json report;
  {
    py::gil_scoped_release release;
    report = harness::score_handoff(dataset, predictions, out);
  }
  return to_python(report);
}

}  // namespace

py::object to_python(const nlohmann::json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

void bind_workflow(py::module_& mod) {
  mod.def("make_dataset", &make_dataset, py::arg("out"), py::arg("plan"), py::arg("scene") = py::none(), py::arg("seed") = 1,
          py::arg("noise") = "default", py::arg("spp") = 0, py::arg("clicks") = "integer", py::arg("threads") = 0, R"doc(
Renders a dataset into the folder `out`, as `mastsim dataset` does (docs/dataset.md): plan a
built-in plan name (camera-cal, mast-cal, handoff, ...) or a plan file; scene a scene file (None:
the embedded default); noise "off", "default" or "rocky8" (with its :only=/:without= forms). The
same arguments give the same bytes as the CLI. Returns a dict: items, written, images, finished,
seconds. The GIL is released.)doc");
  mod.def("calibrate_cameras", &calibrate_cameras, py::arg("dataset"), py::arg("out"), py::arg("camera") = py::none(),
          py::arg("peer") = true, py::arg("budget") = true, py::arg("threads") = 0, R"doc(
Calibrates the cameras of a camera-cal dataset into the folder `out`, as `mastsim calibrate
cameras` (docs/calibration.md); returns its report (cameras_report.json) as Python objects.)doc");
  mod.def("calibrate_mast", &calibrate_mast, py::arg("dataset"), py::arg("cameras"), py::arg("out"), py::arg("params") = 6,
          py::arg("backlash") = false, py::arg("threads") = 0, py::arg("body_cameras") = "placed", R"doc(
Calibrates the mast from a mast-cal dataset and a camera calibration folder into `out`, as
`mastsim calibrate mast` (params 6 or 4; backlash: `--joints backlash`; body_cameras: placed or
own-frame, `--body-cameras`); returns its report (mast_report.json).)doc");
  mod.def("read_calibration", &read_calibration, py::arg("folder"), R"doc(
A calibration folder (docs/calibration.md): {"cameras": {name: {mount, model_in_rover (CameraModel),
pan, tilt, rover_from_station (4, 4), cross_covariance {other: (n, m)}}}, "mast": None, or {translation,
rotation, pan_offset, tilt_offset, params, covariance (6, 6), pan_backlash, model_in_masthead
{name: CameraModel}}}. Raises InputError as the CLI's --cal does.)doc");
  mod.def("write_handoff_predictions", &write_predictions, py::arg("path"), py::arg("target"), py::arg("camera"),
          py::arg("u"), py::arg("v"), py::arg("status"), py::arg("score") = py::none(), py::arg("time_us") = py::none(),
          py::arg("dataset") = py::none(), R"doc(
Writes a method's predictions for the handoff benchmark (docs/handoff.md): path <method>.csv, and
per row target and camera (str), u, v (pixels; NaN for none), status ("ok" or a word naming the
failure), score and time_us (optional; NaN for none). With dataset, the rows are first checked by
the scorer's own reader against that dataset (unknown targets or cameras, duplicates, ok without
u, v), and a refusal raises InputError, leaving no file. Returns the number of rows.)doc");
  mod.def("score_handoff", &score, py::arg("dataset"), py::arg("predictions"), py::arg("out"), R"doc(
Scores prediction files against a handoff dataset's truth into the folder `out`, as `mastsim
handoff score` (report.json, summary.md, PNGs); returns the report.)doc");
}

}  // namespace mastsim::python
