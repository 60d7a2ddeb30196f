#include <pybind11/pybind11.h>

namespace py = pybind11;

namespace ctcs::bindings {

void bind_candidates(py::module_& m) { m.def_submodule("candidates"); }

}  // namespace ctcs::bindings
