#pragma once
// The parts of the Python module `panopticvdb`, each adding its classes and functions.
#include <pybind11/pybind11.h>

namespace pvdb::python {

void bind_mapper(pybind11::module_& m);    // Intrinsics, Mapper, Mesh
void bind_sequence(pybind11::module_& m);  // Sequence, Frame
void bind_evaluate(pybind11::module_& m);  // evaluate()

}  // namespace pvdb::python
