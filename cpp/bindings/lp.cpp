// LP kernel bindings (filled in by the LP kernel work).
#include <pybind11/pybind11.h>

namespace py = pybind11;

namespace ctcs::bindings {

void bind_lp(py::module_& m) { m.def_submodule("lp", "Dense LP kernel"); }

}  // namespace ctcs::bindings
