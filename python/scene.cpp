// mastsim.Scene: a scene's rig (a camera's true model at any pan, tilt and rover pose) and its
// rendered views as numpy arrays with the truth of every feature (testing::Renderer underneath).
#include <pybind11/eigen.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>

#include "camera/move.hpp"
#include "core/error.hpp"
#include "harness/pointing_experiment.hpp"
#include "harness/rig_tools.hpp"
#include "pointing/pointing.hpp"
#include "harness/render_job.hpp"
#include "python/bindings.hpp"
#include "testing/view.hpp"

namespace mastsim::python {
namespace {

using camera::CameraModel;

struct Scene {
  std::shared_ptr<testing::Renderer> renderer;
};

Scene make_scene(const std::optional<std::filesystem::path>& path) {
  py::gil_scoped_release release;  // parsing a scene file and its procedural assets
  return {path ? std::make_shared<testing::Renderer>(*path) : std::make_shared<testing::Renderer>()};
}

template <class T>
py::array_t<T> image_array(const std::vector<T>& v, int width, int height) {
  py::array_t<T> a({static_cast<py::ssize_t>(height), static_cast<py::ssize_t>(width)});
  if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(T));
  return a;
}

// The truth of every feature as a numpy structured array, one row a feature: id, kind, xyz (site
// frame), normal, projects, uv (NaN where it does not project), in_frame, visible.
py::object truth_array(const std::vector<render::FeatureTruth>& truth) {
  py::module_ np = py::module_::import("numpy");
  size_t id_len = 1, kind_len = 1;
  for (const auto& t : truth) {
    id_len = std::max(id_len, t.feature.id.size());
    kind_len = std::max(kind_len, t.feature.kind.size());
  }
  py::list fields;
  fields.append(py::make_tuple("id", "U" + std::to_string(id_len)));
  fields.append(py::make_tuple("kind", "U" + std::to_string(kind_len)));
  fields.append(py::make_tuple("xyz", "f8", py::make_tuple(3)));
  fields.append(py::make_tuple("normal", "f8", py::make_tuple(3)));
  fields.append(py::make_tuple("projects", "?"));
  fields.append(py::make_tuple("uv", "f8", py::make_tuple(2)));
  fields.append(py::make_tuple("in_frame", "?"));
  fields.append(py::make_tuple("visible", "?"));
  py::object out = np.attr("zeros")(truth.size(), np.attr("dtype")(fields));
  const auto n = static_cast<py::ssize_t>(truth.size());
  py::array_t<double> xyz({n, py::ssize_t{3}}), normal({n, py::ssize_t{3}}), uv({n, py::ssize_t{2}});
  py::array_t<bool> projects(n), in_frame(n), visible(n);
  py::list ids, kinds;
  auto x = xyz.mutable_unchecked<2>();
  auto nm = normal.mutable_unchecked<2>();
  auto q = uv.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < n; ++i) {
    const auto& t = truth[static_cast<size_t>(i)];
    ids.append(t.feature.id);
    kinds.append(t.feature.kind);
    for (int k = 0; k < 3; ++k) {
      x(i, k) = t.feature.xyz[k];
      nm(i, k) = t.feature.normal[k];
    }
    for (int k = 0; k < 2; ++k) q(i, k) = t.projects ? t.uv[k] : std::numeric_limits<double>::quiet_NaN();
    projects.mutable_data()[i] = t.projects;
    in_frame.mutable_data()[i] = t.in_frame;
    visible.mutable_data()[i] = t.visible;
  }
  if (n > 0) {
    out[py::str("id")] = ids;
    out[py::str("kind")] = kinds;
    out[py::str("xyz")] = xyz;
    out[py::str("normal")] = normal;
    out[py::str("projects")] = projects;
    out[py::str("uv")] = uv;
    out[py::str("in_frame")] = in_frame;
    out[py::str("visible")] = visible;
  }
  return out;
}

harness::ModelFrame frame_arg(const std::string& name) {
  const auto f = harness::model_frame_from_name(name);
  if (!f) throw InputError("frame", 0, "", "'" + name + "' is not site, rover or masthead");
  return *f;
}

void check_angle(double a, const char* name) {
  if (!std::isfinite(a)) throw InputError(name, 0, "", "not a finite angle");
}

CameraModel model(const Scene& s, const std::string& camera, double pan, double tilt, const std::string& frame,
                  const std::optional<std::pair<DoubleArray, DoubleArray>>& site_from_rover) {
  check_angle(pan, "pan");
  check_angle(tilt, "tilt");
  const scenes::Scene& scene = s.renderer->scene();
  if (!site_from_rover) return harness::rig_model(scene, camera, pan, tilt, frame_arg(frame));
  if (frame != "site") {
    throw InputError("site_from_rover", 0, "", "a rover pose places the model in the site frame: frame must be 'site'");
  }
  const CameraModel in_rover = harness::rig_model(scene, camera, pan, tilt, harness::ModelFrame::rover);
  const py::module_ mod = py::module_::import("mastsim");
  return mod.attr("move_model")(in_rover, site_from_rover->first, site_from_rover->second).cast<CameraModel>();
}

py::dict render_view(const Scene& s, const std::string& camera, double pan, double tilt,
                     const std::optional<std::tuple<int, int, int, int>>& window, int spp, uint64_t seed,
                     uint64_t item, bool noise) {
  check_angle(pan, "pan");
  check_angle(tilt, "tilt");
  if (spp < 1) throw InputError("spp", 0, "", "must be at least 1");
  testing::ViewSpec spec;
  spec.camera = camera;
  spec.pan = pan;
  spec.tilt = tilt;
  spec.spp = spp;
  spec.seed = seed;
  spec.item = item;
  spec.noise = noise;
  if (window) {
    const auto [x0, y0, w, h] = *window;
    spec.window = testing::Window{x0, y0, w, h};
  }
  testing::View v;
  {
    py::gil_scoped_release release;
    v = s.renderer->render(spec);
  }
  const render::Frame& f = v.frame;
  py::dict out;
  out["image"] = image_array(f.image.dn, f.width, f.height);
  out["depth"] = image_array(f.depth, f.width, f.height);
  out["ids"] = image_array(f.ids, f.width, f.height);
  out["radiance"] = image_array(f.radiance, f.width, f.height);
  out["bits"] = f.image.bits;
  out["exposure"] = f.exposure;
  out["model"] = v.model;
  out["full_model"] = v.full_model;
  out["truth"] = truth_array(v.truth);
  return out;
}

// Scene.point: the closed-form pointing solve (pointing/pointing.hpp) for each target, with the
// scene's true rig and joint limits, as `mastsim point solve` (whose InputErrors it shares, with
// the argument names for the flags).
py::dict point(const Scene& s, const std::string& camera, const DoubleArray& targets,
               const std::optional<std::pair<double, double>>& aim_pixel, const std::pair<double, double>& current) {
  const scenes::Scene& scene = s.renderer->scene();
  const rover::Rig& rig = scene.rover.rig;
  const CameraModel& m = harness::pointing_camera(rig, camera, "camera").model;
  if (!std::isfinite(current.first) || !std::isfinite(current.second)) {
    throw InputError("current", 0, "", "not finite joint angles");
  }
  const camera::Vec2d aim =
      harness::aim_pixel(m, aim_pixel ? std::optional<camera::Vec2d>(camera::Vec2d(aim_pixel->first, aim_pixel->second)) : std::nullopt,
                         "aim_pixel");
  // The aim ray once for every target (for CAHVORE an unprojection is a Newton solve).
  const std::optional<pointing::AimRay> aim_ray = pointing::aim_ray(m, aim);
  const py::ssize_t n = rows_of(targets, 3, "targets");
  const std::vector<py::ssize_t> shape = leading_shape(targets, {});
  py::array_t<double> pan(shape), tilt(shape), range(shape), residual(shape);
  py::array_t<bool> ok(shape);
  std::vector<std::string> failures(static_cast<size_t>(n)), reasons(static_cast<size_t>(n));
  {
    const double* t = targets.data();
    double *pp = pan.mutable_data(), *tp = tilt.mutable_data(), *rp = range.mutable_data(), *ep = residual.mutable_data();
    bool* op = ok.mutable_data();
    const pointing::Joints from{current.first, current.second};
    const double nan = std::numeric_limits<double>::quiet_NaN();
    py::gil_scoped_release release;
    for (py::ssize_t i = 0; i < n; ++i) {
      const geometry::Vec3d target(t[3 * i], t[3 * i + 1], t[3 * i + 2]);
      const auto k = static_cast<size_t>(i);
      if (!target.allFinite()) {
        op[i] = false;
        pp[i] = tp[i] = rp[i] = ep[i] = nan;
        failures[k] = "not_finite";
        reasons[k] = "the target is not a finite point";
        continue;
      }
      const pointing::Result r = aim_ray ? pointing::solve(rig.mast, m, *aim_ray, target, scene.rover.joints, from)
                                         : pointing::solve(rig.mast, m, aim, target, scene.rover.joints, from);
      op[i] = r.ok();
      failures[k] = pointing::failure_name(r.failure);
      reasons[k] = r.reason;
      if (r.ok()) {
        const pointing::Solution& b = r.best();
        pp[i] = b.pan;
        tp[i] = b.tilt;
        rp[i] = b.range_m;
        ep[i] = b.residual_px;
      } else {
        pp[i] = tp[i] = rp[i] = ep[i] = nan;
      }
    }
  }
  py::dict out;
  out["pan"] = pan;
  out["tilt"] = tilt;
  out["range_m"] = range;
  out["residual_px"] = residual;
  out["ok"] = ok;
  out["failure"] = failures;
  out["reason"] = reasons;
  out["aim_pixel"] = aim;
  return out;
}

}  // namespace

void bind_scene(py::module_& mod) {
  py::class_<Scene> cls(mod, "Scene", R"doc(
A scene (docs/scene.md) with its rover and rig: Scene() is the embedded default scene,
Scene(path) a scene file. model() gives a camera's true model at any pan, tilt and rover pose;
render() a view as numpy arrays with the truth of every feature.)doc");
  cls.def(py::init(&make_scene), py::arg("path") = py::none());
  cls.def_property_readonly(
      "cameras",
      [](const Scene& s) {
        std::vector<std::string> names;
        for (const auto& c : s.renderer->scene().rover.rig.cameras) names.push_back(c.name);
        return names;
      },
      "the rig's camera names");
  cls.def_property_readonly(
      "site_from_rover",
      [](const Scene& s) {
        const geometry::Rigid3& t = s.renderer->scene().rover.site_from_rover;
        return py::make_tuple(t.rotation, t.translation);
      },
      "the scene's rover pose: (R (3, 3), t (3,)), x_site = R x_rover + t");
  cls.def(
      "features",
      [](const Scene& s) {
        std::vector<render::FeatureTruth> all;
        for (const auto& f : scenes::scene_features(s.renderer->scene())) all.push_back({f});
        return truth_array(all);
      },
      "Every feature of the scene (the truth array's fields; xyz and normal in the site frame; "
      "projects, in_frame, visible False and uv NaN: no camera).");
  cls.def("model", &model, py::arg("camera"), py::arg("pan") = 0.0, py::arg("tilt") = 0.0,
          py::arg("frame") = "site", py::arg("site_from_rover") = py::none(), R"doc(
A camera's true model at mast joint angles pan and tilt (radians; as `mastsim rig model`): in the
site frame (default; the model `mastsim render` renders through), the rover frame, or the masthead
frame (mast cameras only; pan and tilt ignored). site_from_rover=(rotation, translation) puts the
rover at another pose instead of the scene's: rotation a quaternion (w, x, y, z) or 3x3 matrix.)doc");
  cls.def("point", &point, py::arg("camera"), py::arg("targets"), py::arg("aim_pixel") = py::none(),
          py::arg("current") = std::pair<double, double>{0.0, 0.0}, R"doc(
The mast pan and tilt that put each target (rover frame, metres; (N, 3) or (3,)) exactly on a mast
camera's aim pixel (default: the image centre), as `mastsim point solve`: closed form, the solution
in front of the camera, within the joint limits and nearest the current joints (pan, tilt). Returns
a dict of arrays over the targets: pan, tilt (radians; NaN where unreachable), range_m,
residual_px, ok; lists failure (a word: none, too_close, out_of_limits, ...) and reason (the
sentence the CLI prints after "cannot be reached: "); and aim_pixel. The GIL is released.)doc");
  cls.def(
      "export",
      [](const Scene& s, const std::filesystem::path& out, double pan, double tilt, double texel, double terrain_texel,
         int supersample) {
        render::ExportOptions o;
        o.pan = pan;
        o.tilt = tilt;
        o.texel_m = texel;
        o.terrain_texel_m = terrain_texel;
        o.supersample = supersample;
        nlohmann::json summary;
        {
          py::gil_scoped_release release;
          summary = harness::export_scene(s.renderer->scene(), o, out, "out");
        }
        return to_python(summary);
      },
      py::arg("out"), py::arg("pan") = 0.0, py::arg("tilt") = 0.0, py::arg("texel") = 0.001, py::arg("terrain_texel") = 0.01,
      py::arg("supersample") = 4, R"doc(
Writes the scene as one glTF 2.0 binary, as `mastsim scene export` (docs/render.md, "Export to
glTF"): the renderer's triangles, baked textures, the sun, and every rig camera at pan/tilt as a
pinhole approximation. Returns the summary the CLI prints (bytes, objects, triangles, cameras,
textures). The GIL is released.)doc");
  cls.def("render", &render_view, py::arg("camera") = "navcam_left", py::arg("pan") = 0.0,
          py::arg("tilt") = 0.0, py::arg("window") = py::none(), py::arg("spp") = 4, py::arg("seed") = 1,
          py::arg("item") = 0, py::arg("noise") = true, R"doc(
Renders a view (the GIL released): the camera's full frame, or window=(x0, y0, width, height) of it.
Returns a dict: image (H, W) uint16 DN of `bits` bits, depth (H, W) float32 metres (inf: sky),
ids (H, W) uint16 object ids (0: sky), radiance (H, W) float32, exposure, model (the exact
site-frame model of this image, the window's), full_model, and truth: a structured array of every
scene feature (id, kind, xyz, normal, projects, uv, in_frame, visible), uv NaN where it does not
project. The same scene, arguments and seed give the same bytes on any machine and thread count.)doc");
}

}  // namespace mastsim::python
