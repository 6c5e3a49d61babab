// mastsim.CameraModel and the camera-model functions: read and write JPL files, project and
// unproject over numpy arrays (with Jacobians), move, linearise, rectify.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>
#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>

#include "camera/model_file.hpp"
#include "camera/move.hpp"
#include "camera/warp.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "python/bindings.hpp"

namespace mastsim::python {
namespace {

using camera::CameraModel;
using camera::Vec2d;
using camera::Vec3d;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// Rows per task: below this many the loop runs on the calling thread (a task costs about a
// microsecond to start; 16 384 CAHVOR points take about 0.2 ms).
constexpr py::ssize_t kGrain = 16384;

// fn(begin, end) over [0, n), split across TBB's threads when there is enough work. Every row is
// computed independently, so the results do not depend on the split.
template <class Fn>
void for_rows(py::ssize_t n, const Fn& fn) {
  if (n <= kGrain) {
    fn(py::ssize_t{0}, n);
    return;
  }
  tbb::parallel_for(tbb::blocked_range<py::ssize_t>(0, n, kGrain),
                    [&](const tbb::blocked_range<py::ssize_t>& r) { fn(r.begin(), r.end()); });
}

// Projects rows [begin, end): q (2 per row), optional jac (6 per row, row-major 2x3) and mask.
// A row without an image point (or with a non-finite one, as `mastsim cmod project` prints
// "nan nan" for it) gets NaN everywhere and mask false.
template <class Model>
void project_rows(const Model& model, const double* p, double* q, double* jac, bool* mask,
                  py::ssize_t begin, py::ssize_t end) {
  Eigen::Matrix<double, 2, 3> j;
  for (py::ssize_t i = begin; i < end; ++i) {
    const Vec3d point(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
    const auto r = camera::project(model, point, jac ? &j : nullptr);
    const bool ok = r && std::isfinite(r->x()) && std::isfinite(r->y());
    if (ok) {
      q[2 * i] = r->x();
      q[2 * i + 1] = r->y();
    } else {
      q[2 * i] = q[2 * i + 1] = kNan;
    }
    if (jac) {
      for (int a = 0; a < 2; ++a) {
        for (int b = 0; b < 3; ++b) jac[6 * i + 3 * a + b] = ok ? j(a, b) : kNan;
      }
    }
    if (mask) mask[i] = ok;
  }
}

py::object project(const CameraModel& m, const DoubleArray& points, bool jacobian,
                   bool return_mask) {
  const py::ssize_t n = rows_of(points, 3, "points");
  py::array_t<double> uv(leading_shape(points, {2}));
  py::array_t<double> jac;
  py::array_t<bool> mask;
  if (jacobian) jac = py::array_t<double>(leading_shape(points, {2, 3}));
  if (return_mask) mask = py::array_t<bool>(leading_shape(points, {}));
  const double* p = points.data();
  double* q = uv.mutable_data();
  double* jp = jacobian ? jac.mutable_data() : nullptr;
  bool* mp = return_mask ? mask.mutable_data() : nullptr;
  {
    py::gil_scoped_release release;
    std::visit(
        [&](const auto& model) {
          for_rows(n, [&](py::ssize_t b, py::ssize_t e) { project_rows(model, p, q, jp, mp, b, e); });
        },
        m.params);
  }
  if (!jacobian && !return_mask) return uv;
  py::list out;
  out.append(uv);
  if (jacobian) out.append(jac);
  if (return_mask) out.append(mask);
  return py::tuple(out);
}

py::object unproject(const CameraModel& m, const DoubleArray& pixels, bool return_mask) {
  const py::ssize_t n = rows_of(pixels, 2, "pixels");
  py::array_t<double> origins(leading_shape(pixels, {3}));
  py::array_t<double> directions(leading_shape(pixels, {3}));
  py::array_t<bool> mask;
  if (return_mask) mask = py::array_t<bool>(leading_shape(pixels, {}));
  const double* q = pixels.data();
  double* o = origins.mutable_data();
  double* d = directions.mutable_data();
  bool* mp = return_mask ? mask.mutable_data() : nullptr;
  {
    py::gil_scoped_release release;
    std::visit(
        [&](const auto& model) {
          for_rows(n, [&](py::ssize_t b, py::ssize_t e) {
            for (py::ssize_t i = b; i < e; ++i) {
              const auto r = camera::unproject(model, Vec2d(q[2 * i], q[2 * i + 1]));
              const bool ok = r && r->origin.allFinite() && r->direction.allFinite();
              for (int k = 0; k < 3; ++k) {
                o[3 * i + k] = ok ? r->origin[k] : kNan;
                d[3 * i + k] = ok ? r->direction[k] : kNan;
              }
              if (mp) mp[i] = ok;
            }
          });
        },
        m.params);
  }
  if (return_mask) return py::make_tuple(origins, directions, mask);
  return py::make_tuple(origins, directions);
}

// The rotation of a move: a scalar-first quaternion (w, x, y, z), normalised as
// `mastsim cmod move --rotation` does, or a 3x3 rotation matrix.
geometry::Mat3d rotation_arg(const DoubleArray& rotation) {
  geometry::Mat3d r;
  if (rotation.ndim() == 1 && rotation.shape(0) == 4) {
    const double* w = rotation.data();
    if (!geometry::rotation_from_quaternion_wxyz(w[0], w[1], w[2], w[3], r)) {
      throw InputError("rotation", 0, "w x y z", "not a finite non-zero quaternion");
    }
    return r;
  }
  if (rotation.ndim() == 2 && rotation.shape(0) == 3 && rotation.shape(1) == 3) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) r(i, j) = rotation.at(i, j);
    }
    // Orthonormal to 1e-9: a matrix from a quaternion or Rodrigues vector in double precision is
    // orthonormal to ~1e-15; anything looser is not a rotation.
    if (!r.allFinite() || !(((r * r.transpose()) - geometry::Mat3d::Identity()).norm() < 1e-9) ||
        !(r.determinant() > 0)) {
      throw InputError("rotation", 0, "matrix", "not a rotation matrix (orthonormal, det +1)");
    }
    return r;
  }
  throw InputError("rotation", 0, "", "expected a quaternion (w, x, y, z) or a 3x3 rotation matrix");
}

CameraModel move(const CameraModel& m, const DoubleArray& rotation, const DoubleArray& translation) {
  geometry::Rigid3 t;
  t.rotation = rotation_arg(rotation);
  if (translation.ndim() != 1 || translation.shape(0) != 3) {
    throw InputError("translation", 0, "x y z", "expected 3 numbers");
  }
  for (int i = 0; i < 3; ++i) {
    t.translation[i] = translation.data()[i];
    if (!std::isfinite(t.translation[i])) throw InputError("translation", 0, "x y z", "not finite");
  }
  return camera::move_model(m, t);
}

camera::WarpOptions warp_options(int width, int height, bool max_fov) {
  if (width < 0 || height < 0) throw InputError("width/height", 0, "", "must not be negative");
  camera::WarpOptions o;
  o.min_fov = !max_fov;
  o.out_width = width;
  o.out_height = height;
  return o;
}

// model.linearize and mastsim.linearize (as `mastsim cmod linearize`), the GIL released.
CameraModel linearize_model(const CameraModel& m, int width, int height, bool max_fov) {
  const auto o = warp_options(width, height, max_fov);
  py::gil_scoped_release release;
  return camera::linearize(m, o);
}

std::optional<Vec3d> vector_or_none(const CameraModel& m, char which) {
  return std::visit(
      [&](const auto& p) -> std::optional<Vec3d> {
        if constexpr (requires { p.o; }) {
          if (which == 'o') return p.o;
          if (which == 'r') return p.r;
        }
        if constexpr (requires { p.e; }) {
          if (which == 'e') return p.e;
        }
        return std::nullopt;
      },
      m.params);
}

std::string repr(const CameraModel& m) {
  std::ostringstream s;
  s << "<mastsim.CameraModel " << camera::kind_name(m.kind());
  if (const auto* e = std::get_if<camera::Cahvore<double>>(&m.params)) s << " type " << e->type;
  if (m.has_size()) s << " " << m.width << "x" << m.height;
  s << ">";
  return s.str();
}

Vec3d vec3_arg(const DoubleArray& a, const char* name) {
  if (a.ndim() != 1 || a.shape(0) != 3) throw InputError(name, 0, "", "expected 3 numbers");
  const Vec3d v(a.data()[0], a.data()[1], a.data()[2]);
  if (!v.allFinite()) throw InputError(name, 0, "", "not finite");
  return v;
}

// A model from its vectors: CAHV with c, a, h, v; CAHVOR adds o, r; CAHVORE adds e (and the
// CAHVORE type 1, 2 or 3 with its parameter). The model is checked as the file reader checks
// one, by writing it out and reading it back, so the same rules apply.
CameraModel from_vectors(const DoubleArray& c, const DoubleArray& a, const DoubleArray& h,
                         const DoubleArray& v, const std::optional<DoubleArray>& o,
                         const std::optional<DoubleArray>& r, const std::optional<DoubleArray>& e,
                         int cahvore_type, double parameter, int width, int height) {
  CameraModel m;
  m.width = width;
  m.height = height;
  if (width < 0 || height < 0 || (width == 0) != (height == 0)) {
    throw InputError("width/height", 0, "", "both positive, or both 0 for no image size");
  }
  if (!o && !r && !e) {
    m.params = camera::Cahv<double>{vec3_arg(c, "c"), vec3_arg(a, "a"), vec3_arg(h, "h"), vec3_arg(v, "v")};
  } else if (o && r && !e) {
    m.params = camera::Cahvor<double>{vec3_arg(c, "c"), vec3_arg(a, "a"), vec3_arg(h, "h"),
                                      vec3_arg(v, "v"), vec3_arg(*o, "o"), vec3_arg(*r, "r")};
  } else if (o && r && e) {
    if (cahvore_type < 1 || cahvore_type > 3) throw InputError("cahvore_type", 0, "", "must be 1, 2 or 3");
    m.params = camera::Cahvore<double>{vec3_arg(c, "c"), vec3_arg(a, "a"), vec3_arg(h, "h"),
                                       vec3_arg(v, "v"), vec3_arg(*o, "o"), vec3_arg(*r, "r"),
                                       vec3_arg(*e, "e"), cahvore_type, parameter};
  } else {
    throw InputError("CameraModel", 0, "", "give c, a, h, v (CAHV), with o, r (CAHVOR), with o, r, e (CAHVORE)");
  }
  return camera::parse_model(camera::format_model(m), "CameraModel(...)");
}

// mastsim.set_threads(n): at most n threads for the array loops (0: TBB's default, every core).
std::unique_ptr<tbb::global_control> g_threads;

void set_threads(int n) {
  if (n < 0) throw InputError("threads", 0, "", "must be 0 (every core) or positive");
  g_threads.reset();
  if (n > 0) g_threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, n);
}

}  // namespace

void bind_camera(py::module_& mod) {
  mod.def("set_threads", &set_threads, py::arg("n"),
          "At most n threads for project/unproject over large arrays (0: every core, the default). "
          "Results do not depend on it.");
  mod.def("threads", [] {
    return static_cast<int>(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  }, "The number of threads the array loops may use.");
  py::class_<CameraModel> cls(mod, "CameraModel", R"doc(
A JPL camera model: CAHV, CAHVOR or CAHVORE, with its image size and optional covariances.

Read one with mastsim.read_model(path) or mastsim.parse_model(text), or build one from its
vectors: CameraModel(c, a, h, v[, o, r[, e, cahvore_type, parameter]], width=0, height=0).
Models are immutable: move(), linearize() and subframe() return new ones.)doc");
  cls.def(py::init(&from_vectors), py::arg("c"), py::arg("a"), py::arg("h"), py::arg("v"),
          py::arg("o") = py::none(), py::arg("r") = py::none(), py::arg("e") = py::none(),
          py::arg("cahvore_type") = 1, py::arg("parameter") = 0.0, py::arg("width") = 0,
          py::arg("height") = 0);
  cls.def_property_readonly("kind", [](const CameraModel& m) { return camera::kind_name(m.kind()); },
                            "'CAHV', 'CAHVOR' or 'CAHVORE'");
  cls.def_readonly("width", &CameraModel::width, "pixels; 0 when the file gave no Dimensions");
  cls.def_readonly("height", &CameraModel::height);
  cls.def_property_readonly("num_params", &CameraModel::num_params, "12, 18 or 21");
  cls.def_property_readonly("c", [](const CameraModel& m) { return Vec3d(m.c()); });
  cls.def_property_readonly("a", [](const CameraModel& m) { return Vec3d(m.a()); });
  cls.def_property_readonly("h", [](const CameraModel& m) { return Vec3d(m.h()); });
  cls.def_property_readonly("v", [](const CameraModel& m) { return Vec3d(m.v()); });
  cls.def_property_readonly("o", [](const CameraModel& m) { return vector_or_none(m, 'o'); }, "None for CAHV");
  cls.def_property_readonly("r", [](const CameraModel& m) { return vector_or_none(m, 'r'); }, "None for CAHV");
  cls.def_property_readonly("e", [](const CameraModel& m) { return vector_or_none(m, 'e'); }, "None unless CAHVORE");
  cls.def_property_readonly(
      "cahvore_type",
      [](const CameraModel& m) -> std::optional<int> {
        if (const auto* e = std::get_if<camera::Cahvore<double>>(&m.params)) return e->type;
        return std::nullopt;
      },
      "1 perspective, 2 fish-eye, 3 general; None unless CAHVORE");
  cls.def_property_readonly(
      "linearity",
      [](const CameraModel& m) -> std::optional<double> {
        if (const auto* e = std::get_if<camera::Cahvore<double>>(&m.params)) return e->linearity();
        return std::nullopt;
      },
      "the CAHVORE linearity L (1, 0 or the type-3 parameter); None unless CAHVORE");
  cls.def_property_readonly("covariance", [](const CameraModel& m) { return m.covariance; },
                            "the S matrix (parameters in file order) or None");
  cls.def_property_readonly("image_centre", [](const CameraModel& m) { return m.image_centre(); },
                            "((W-1)/2, (H-1)/2), pixel-centre convention");
  cls.def("project", &project, py::arg("points"), py::arg("jacobian") = false,
          py::arg("return_mask") = false, R"doc(
Projects points given in the model's frame: points (..., 3) -> uv (..., 2), float64.

A row without an image point (behind the camera, outside the model's domain, a failed Newton
solve, or a NaN input) is NaN in every output. With jacobian=True a (..., 2, 3) array of
d(uv)/d(point) follows uv; with return_mask=True a boolean (...,) array, True where the row has an
image point, comes last. So: uv; (uv, J); (uv, mask); (uv, J, mask).
The loop runs in C++ without the GIL.)doc");
  cls.def("unproject", &unproject, py::arg("pixels"), py::arg("return_mask") = false, R"doc(
Unprojects pixels (..., 2) -> (origins (..., 3), directions (..., 3)): each pixel's ray in the
model's frame, with a unit direction. Rows without a ray are NaN; with return_mask=True a boolean
mask follows. For CAHVORE with E != 0 the origin moves with the pixel (non-central model).)doc");
  cls.def("move", &move, py::arg("rotation"), py::arg("translation"), R"doc(
The model in another frame, x_new = R x_old + t (as `mastsim cmod move`): rotation is a
scalar-first quaternion (w, x, y, z), normalised, or a 3x3 rotation matrix; translation (3,).)doc");
  cls.def(
      "linearize", &linearize_model,
      py::arg("width") = 0, py::arg("height") = 0, py::arg("max_fov") = false, R"doc(
A CAHV model with this model's centre and image plane (as `mastsim cmod linearize`): by default
every output pixel sees through the input image; max_fov=True covers every input pixel. width and
height 0 keep the input's size.)doc");
  cls.def("subframe", &camera::subframe, py::arg("x0"), py::arg("y0"), py::arg("width"),
          py::arg("height"),
          "The model of a subframe: pixel (x, y) of the result is pixel (x0 + x, y0 + y) of this one.");
  cls.def(
      "format",
      [](const CameraModel& m, const std::string& comment, bool mrcal22) {
        return camera::format_model(m, {comment, mrcal22});
      },
      py::arg("comment") = "", py::arg("mrcal22") = false,
      "The model as JPL text (what write_model writes).");
  cls.def_property_readonly("extension", &camera::model_extension, "'.cahv', '.cahvor' or '.cahvore'");
  cls.def("__repr__", &repr);
  cls.def(py::pickle([](const CameraModel& m) { return camera::format_model(m); },
                     [](const std::string& text) { return camera::parse_model(text, "pickle"); }));

  mod.def("read_model", &camera::read_model_file, py::arg("path"),
          "Reads a JPL model file (.cahv, .cahvor, .cahvore); mastsim.InputError names the file, "
          "line and field of anything malformed.");
  mod.def("parse_model", &camera::parse_model, py::arg("text"), py::arg("source") = "<string>",
          "Parses JPL model text; `source` names it in errors.");
  mod.def(
      "write_model",
      [](const CameraModel& m, const std::filesystem::path& path, const std::string& comment,
         bool mrcal22) { write_file_atomic(path, camera::format_model(m, {comment, mrcal22})); },
      py::arg("model"), py::arg("path"), py::arg("comment") = "", py::arg("mrcal22") = false,
      "Writes a model file atomically, numbers in the shortest form that reads back exactly. "
      "mrcal22=True writes CAHVORE types 1 and 2 as CAHVORE3 so that mrcal 2.2 reads them.");
  mod.def("move_model", &move, py::arg("model"), py::arg("rotation"), py::arg("translation"),
          "model.move(rotation, translation)");
  mod.def(
      "linearize", &linearize_model,
      py::arg("model"), py::arg("width") = 0, py::arg("height") = 0, py::arg("max_fov") = false,
      "model.linearize(...)");
  mod.def(
      "rectify",
      [](const CameraModel& l, const CameraModel& r, int width, int height, bool max_fov) {
        const auto o = warp_options(width, height, max_fov);
        py::gil_scoped_release release;
        return camera::rectify(l, r, o);
      },
      py::arg("left"), py::arg("right"), py::arg("width") = 0, py::arg("height") = 0,
      py::arg("max_fov") = false, R"doc(
Rectifies a stereo pair (as `mastsim cmod rectify`): two CAHV models sharing A, H and V, each with
its input's centre, so that epipolar lines are image rows. Returns (left, right).)doc");
}

py::ssize_t rows_of(const DoubleArray& a, py::ssize_t last, const char* what) {
  if (a.ndim() < 1 || a.shape(a.ndim() - 1) != last) {
    std::string shape = "(";
    for (py::ssize_t i = 0; i < a.ndim(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape(i));
    shape += a.ndim() == 1 ? ",)" : ")";
    throw py::value_error(std::string(what) + ": expected an array of shape (N, " +
                          std::to_string(last) + "), got shape " + shape);
  }
  return a.size() / last;
}

std::vector<py::ssize_t> leading_shape(const DoubleArray& a, std::initializer_list<py::ssize_t> tail) {
  std::vector<py::ssize_t> s(a.shape(), a.shape() + a.ndim() - 1);
  s.insert(s.end(), tail);
  return s;
}

}  // namespace mastsim::python
