#pragma once
// Internal to python/: what the binding sources of the `mastsim` module share.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace mastsim::python {

namespace py = pybind11;

// A C-contiguous float64 view of any array-like (ints and non-contiguous arrays are converted).
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// Checks that `a` has at least one dimension and that its last one is `last`; throws ValueError
// ("<what>: expected an array of shape (N, <last>), got shape (...)") otherwise. Returns the number
// of rows (the product of the other dimensions).
py::ssize_t rows_of(const DoubleArray& a, py::ssize_t last, const char* what);

// a.shape[:-1] + tail.
std::vector<py::ssize_t> leading_shape(const DoubleArray& a, std::initializer_list<py::ssize_t> tail);

// A JSON document (a report) as Python objects: dicts, lists, numbers, strings, None.
py::object to_python(const nlohmann::json& j);

void bind_camera(py::module_& m);
void bind_scene(py::module_& m);
void bind_handoff(py::module_& m);
void bind_dataset(py::module_& m);
void bind_workflow(py::module_& m);

}  // namespace mastsim::python
