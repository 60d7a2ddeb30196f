#include <pybind11/pybind11.h>

namespace py = pybind11;

namespace ctcs::bindings {

void bind_capability(py::module_& m) { m.def_submodule("capability"); }

}  // namespace ctcs::bindings
