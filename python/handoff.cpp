// The geometric handoff (handoff/handoff.hpp, docs/handoff.md) over numpy arrays: triangulate
// targets from the current pair's image points, and predict their pixels in the next pair.
#include <pybind11/stl.h>

#include <algorithm>
#include <limits>

#include "core/error.hpp"
#include "handoff/handoff.hpp"
#include "python/bindings.hpp"

namespace mastsim::python {
namespace {

using camera::CameraModel;
using camera::Vec2d;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

enum class Method { midpoint, optimal };

Method method_arg(const std::string& name) {
  if (name == "midpoint") return Method::midpoint;
  if (name == "optimal") return Method::optimal;
  throw InputError("method", 0, "", "'" + name + "' is not midpoint or optimal");
}

py::dict triangulate(const CameraModel& left, const CameraModel& right, const DoubleArray& pl,
                     const DoubleArray& pr, const std::string& method_name, double sigma_px) {
  const Method method = method_arg(method_name);
  if (!(sigma_px > 0) || !std::isfinite(sigma_px)) throw InputError("sigma_px", 0, "", "must be positive and finite");
  const py::ssize_t n = rows_of(pl, 2, "left_pixels");
  rows_of(pr, 2, "right_pixels");
  if (pl.ndim() != pr.ndim() || !std::equal(pl.shape(), pl.shape() + pl.ndim(), pr.shape())) {
    throw py::value_error("left_pixels and right_pixels must have the same shape");
  }
  py::array_t<double> points(leading_shape(pl, {3})), cov(leading_shape(pl, {3, 3}));
  py::array_t<double> gap(leading_shape(pl, {})), rms(leading_shape(pl, {}));
  py::array_t<bool> ok(leading_shape(pl, {}));
  std::vector<std::string> reasons(static_cast<size_t>(n));
  {
    const double *a = pl.data(), *b = pr.data();
    double *pp = points.mutable_data(), *cp = cov.mutable_data(), *gp = gap.mutable_data(), *rp = rms.mutable_data();
    bool* op = ok.mutable_data();
    py::gil_scoped_release release;
    for (py::ssize_t i = 0; i < n; ++i) {
      const Vec2d ql(a[2 * i], a[2 * i + 1]), qr(b[2 * i], b[2 * i + 1]);
      handoff::Triangulation t;
      if (!ql.allFinite() || !qr.allFinite()) {
        t.reason = "an image point is not finite";
      } else if (method == Method::midpoint) {
        t = handoff::triangulate_midpoint(left, right, ql, qr);
      } else {
        t = handoff::triangulate_optimal(left, right, ql, qr, sigma_px);
      }
      op[i] = t.ok;
      reasons[static_cast<size_t>(i)] = t.reason;
      for (int k = 0; k < 3; ++k) pp[3 * i + k] = t.ok ? t.point[k] : kNan;
      for (int k = 0; k < 9; ++k) cp[9 * i + k] = t.ok && method == Method::optimal ? t.covariance(k / 3, k % 3) : kNan;
      gp[i] = t.ok ? t.gap_m : kNan;
      rp[i] = t.ok && method == Method::optimal ? t.rms_px : kNan;
    }
  }
  py::dict out;
  out["points"] = points;
  out["covariance"] = cov;
  out["gap_m"] = gap;
  out["rms_px"] = rms;
  out["ok"] = ok;
  out["reason"] = reasons;
  return out;
}

}  // namespace

void bind_handoff(py::module_& mod) {
  mod.def("triangulate", &triangulate, py::arg("left"), py::arg("right"), py::arg("left_pixels"),
          py::arg("right_pixels"), py::arg("method") = "optimal", py::arg("sigma_px") = 0.5, R"doc(
Triangulates targets from their image points in a stereo pair (models in one frame, e.g. the
rover's), as the geometric handoff does (docs/handoff.md): method "midpoint" (the midpoint of the
rays' common normal) or "optimal" (the point minimising the reprojection error in both images,
Gauss-Newton from the midpoint, with its covariance for isotropic image noise sigma_px).
left_pixels and right_pixels (N, 2). Returns a dict: points (N, 3), covariance (N, 3, 3; optimal
only), gap_m (the rays' distance), rms_px (optimal only), ok (N,), reason (list of str; empty when
ok). Rows that fail are NaN. The GIL is released. Projecting the points through the next pair's
models (CameraModel.project) completes the geometric handoff.)doc");
}

}  // namespace mastsim::python
