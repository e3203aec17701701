// The Python module `panopticvdb`: exceptions, version, threads, and the bound classes.
#include <pybind11/pybind11.h>
#include <tbb/global_control.h>

#include <memory>

#include "io/error.h"
#include "python/bindings.h"

namespace py = pybind11;

namespace {
std::unique_ptr<tbb::global_control> thread_limit;  // set_threads()
}

PYBIND11_MODULE(panopticvdb, m) {
  m.doc() = "PanopticVDB: online panoptic 3D reconstruction (OpenVDB), from Python";
  m.attr("__version__") = PVDB_VERSION;
  // The CLI's one-line messages: a missing file or folder is FileNotFoundError, other bad input
  // ValueError (std::invalid_argument maps to ValueError by pybind11's own rule).
  py::register_exception_translator([](std::exception_ptr error) {
    try {
      if (error) std::rethrow_exception(error);
    } catch (const pvdb::MissingInputError& e) {
      PyErr_SetString(PyExc_FileNotFoundError, e.what());
    } catch (const pvdb::InputError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  m.def(
      "set_threads",
      [](int threads) {
        if (threads < 0) throw py::value_error("threads must be >= 0 (0 = all cores)");
        thread_limit.reset();
        if (threads > 0)
          thread_limit = std::make_unique<tbb::global_control>(
              tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
      },
      py::arg("threads"), "Worker threads for integration and meshing (0 = all cores)");
  pvdb::python::bind_mapper(m);
  pvdb::python::bind_sequence(m);
  pvdb::python::bind_evaluate(m);
}
