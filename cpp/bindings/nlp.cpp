#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "ctcs/nlp/dense_nlp.hpp"

namespace py = pybind11;

namespace ctcs::bindings {

void bind_nlp(py::module_& m) {
  auto nlp = m.def_submodule("nlp", "Ipopt-backed NLP front end");
  py::class_<ctcs::nlp::NlpResult>(nlp, "NlpResult")
      .def_property_readonly("status",
                             [](const ctcs::nlp::NlpResult& r) { return ctcs::nlp::to_string(r.status); })
      .def_readonly("x", &ctcs::nlp::NlpResult::x)
      .def_readonly("lam", &ctcs::nlp::NlpResult::lambda)
      .def_readonly("objective", &ctcs::nlp::NlpResult::objective)
      .def_readonly("iterations", &ctcs::nlp::NlpResult::iterations)
      .def("ok", &ctcs::nlp::NlpResult::ok);
  nlp.def(
      "solve_hs071",
      [](bool exact_hessian) {
        auto p = ctcs::nlp::hs071();
        if (!exact_hessian) p.hess_lagrangian = nullptr;
        py::gil_scoped_release release;
        return ctcs::nlp::solve(p);
      },
      py::arg("exact_hessian") = true,
      "Solve Hock–Schittkowski 71 with Ipopt (self-check of the Ipopt link)");
}

}  // namespace ctcs::bindings
