// ctcs._core: the one compiled module. Each area binds itself in its own file
// (cpp/bindings/<area>.cpp) through a bind_<area>(module) function declared here.
#include <pybind11/pybind11.h>

namespace py = pybind11;

namespace ctcs::bindings {
void bind_model(py::module_& m);
void bind_nlp(py::module_& m);
void bind_lp(py::module_& m);
void bind_candidates(py::module_& m);
void bind_capability(py::module_& m);
void bind_mpc(py::module_& m);
void bind_grouping(py::module_& m);
}  // namespace ctcs::bindings

PYBIND11_MODULE(_core, m) {
  m.doc() = "ctcs compiled core: Pinocchio dynamics, Ipopt NLPs, the LP kernel, the grouping";
  ctcs::bindings::bind_model(m);
  ctcs::bindings::bind_nlp(m);
  ctcs::bindings::bind_lp(m);
  ctcs::bindings::bind_candidates(m);
  ctcs::bindings::bind_capability(m);
  ctcs::bindings::bind_mpc(m);
  ctcs::bindings::bind_grouping(m);
}
