#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "ctcs/model/robot_model.hpp"

namespace py = pybind11;

namespace ctcs::bindings {

void bind_model(py::module_& m) {
  using ctcs::model::JacobianFrame;
  using ctcs::model::RobotModel;
  py::enum_<JacobianFrame>(m, "JacobianFrame")
      .value("LOCAL", JacobianFrame::kLocal)
      .value("WORLD", JacobianFrame::kWorld)
      .value("LOCAL_WORLD_ALIGNED", JacobianFrame::kLocalWorldAligned);
  py::class_<RobotModel>(m, "RobotModel",
                         "Composite robot on Pinocchio C++ (free-flyer root); "
                         "not thread safe (one scratch Data)")
      .def(py::init<const std::string&>(), py::arg("urdf_path"))
      .def_property_readonly("nq", &RobotModel::nq)
      .def_property_readonly("nv", &RobotModel::nv)
      .def("total_mass", &RobotModel::total_mass, "Total mass [kg]")
      .def("joint_names", &RobotModel::joint_names)
      .def("frame_names", &RobotModel::frame_names)
      .def("body_masses", &RobotModel::body_masses, "[(body frame name, mass [kg])]")
      .def("gravity", &RobotModel::gravity, py::arg("q"),
           "Generalized gravity g(q) (nv,) [N, N·m]; q: (nq,)")
      .def("frame_jacobian", &RobotModel::frame_jacobian, py::arg("q"), py::arg("frame"),
           py::arg("reference") = JacobianFrame::kLocalWorldAligned,
           "Frame Jacobian (6, nv): linear rows then angular rows")
      .def("frame_placement", &RobotModel::frame_placement, py::arg("q"), py::arg("frame"),
           "World placement (4, 4) [m]")
      .def("mass_matrix", &RobotModel::mass_matrix, py::arg("q"), "M(q) (nv, nv)");
}

}  // namespace ctcs::bindings
