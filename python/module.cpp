// The `mastsim` Python module (docs/python.md): a top-level consumer of the libraries, like cli/.
#include <pybind11/pybind11.h>

#include "core/error.hpp"
#include "core/version.hpp"
#include "python/bindings.hpp"

PYBIND11_MODULE(mastsim, m) {
  namespace py = pybind11;
  m.doc() = "mastsim: JPL camera models (CAHV, CAHVOR, CAHVORE) over numpy arrays, the rig and rendered views. "
            "See docs/python.md.";
  m.attr("__version__") = mastsim::kVersion;

  // mastsim::InputError -> mastsim.InputError, a ValueError whose str() is the one-line message
  // the CLI prints after "mastsim: " (source[:line][: field]: message), with the parts as
  // attributes source, line (0 when not line-oriented) and field.
  // Never destroyed: a static py::object would be released after the interpreter is gone.
  static auto* input_error = new py::exception<mastsim::InputError>(m, "InputError", PyExc_ValueError);
  input_error->doc() =
      "Bad input (a malformed model file, a bad argument): str() is the CLI's one-line message; "
      "attributes source, line (1-based, 0 when not line-oriented) and field.";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const mastsim::InputError& e) {
      py::object err = py::handle(input_error->ptr())(e.what());
      err.attr("source") = e.source();
      err.attr("line") = e.line();
      err.attr("field") = e.field();
      PyErr_SetObject(input_error->ptr(), err.ptr());
    }
  });
  // std::invalid_argument (a model without image size given to linearize, coincident centres given
  // to rectify) becomes ValueError and std::runtime_error (a file that cannot be written)
  // RuntimeError, by pybind11's own translation, with the same message.

  mastsim::python::bind_camera(m);
  mastsim::python::bind_scene(m);
  mastsim::python::bind_handoff(m);
  mastsim::python::bind_dataset(m);
  mastsim::python::bind_workflow(m);
}
