// ctcs._core.candidates: the batch realizer q(θ) and its sensitivity Y = D_θ q
// (cpp/include/ctcs/candidates/realizer.hpp). Numpy in, numpy out; inputs are validated
// here (ValueError) and the batches run on std::threads without the GIL.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "ctcs/candidates/realizer.hpp"
#include "ctcs/model/robot_model.hpp"

namespace py = pybind11;

namespace ctcs::bindings {

namespace {

using namespace ctcs::candidates;
using DArray = py::array_t<double, py::array::c_style | py::array::forcecast>;
using IArray = py::array_t<std::int32_t, py::array::c_style | py::array::forcecast>;

void require(bool ok, const std::string& msg) {
  if (!ok) throw py::value_error(msg);
}

int check_batch(const DArray& theta, const IArray& surface) {
  require(theta.ndim() == 2 && theta.shape(1) == kThetaSize,
          "theta must have shape (N, " + std::to_string(kThetaSize) + ")");
  const int n = static_cast<int>(theta.shape(0));
  require(surface.ndim() == 1 && surface.shape(0) == n,
          "surface_index must have shape (N,) with N = " + std::to_string(n));
  const double* t = theta.data();
  for (py::ssize_t i = 0; i < theta.size(); ++i)
    require(std::isfinite(t[i]), "theta contains NaN or inf (row " +
                                     std::to_string(i / kThetaSize) + ")");
  return n;
}

/// q (N, nq), finite → N.
int check_configurations(const DArray& q, int nq) {
  require(q.ndim() == 2 && q.shape(1) == nq, "q must have shape (N, " + std::to_string(nq) + ")");
  const double* d = q.data();
  for (py::ssize_t i = 0; i < q.size(); ++i)
    require(std::isfinite(d[i]), "q contains NaN or inf (row " + std::to_string(i / nq) + ")");
  return static_cast<int>(q.shape(0));
}

}  // namespace

void bind_candidates(py::module_& m) {
  auto c = m.def_submodule("candidates",
                           "Candidate realization q(θ) and sensitivity Y = D_θ q (SPEC §4)");
  c.attr("THETA_SIZE") = kThetaSize;
  py::tuple names(kNumReasons);
  for (int i = 0; i < kNumReasons; ++i) names[i] = kReasonNames[i];
  c.attr("REASON_NAMES") = names;

  py::enum_<SecondAnchor>(c, "SecondAnchor",
                          "What θ_second positions along the second tangent t2")
      .value("BASE", SecondAnchor::kBase)
      .value("CONTACT_POINT", SecondAnchor::kContactPoint);

  py::class_<SurfaceSpec>(c, "SurfaceSpec", "A surface as the realizer needs it (world, SI)")
      .def(py::init<>())
      .def_readwrite("name", &SurfaceSpec::name)
      .def_readwrite("normal", &SurfaceSpec::normal, "n_Π (3,), unit, toward the robot")
      .def_readwrite("tangent1", &SurfaceSpec::tangent1, "t1 (3,) (world x)")
      .def_readwrite("tangent2", &SurfaceSpec::tangent2, "t2 = n × t1 (3,)")
      .def_readwrite("point_m", &SurfaceSpec::point_m, "p_Π (3,) [m]")
      .def_readwrite("polygon_m", &SurfaceSpec::polygon_m, "A_Π (k, 3) [m]")
      .def_readwrite("robot_point", &SurfaceSpec::robot_point, "plate_face or plate_edge")
      .def_readwrite("stance_point_m", &SurfaceSpec::stance_point_m, "support-frame origin [m]")
      .def_readwrite("ee_target_m", &SurfaceSpec::ee_target_m, "p_e^d in the world (3,) [m]")
      .def_readwrite("along_anchor_m", &SurfaceSpec::along_anchor_m,
                     "nominal base coordinate along t1 [m]")
      .def_readwrite("second_anchor_m", &SurfaceSpec::second_anchor_m,
                     "nominal t2-coordinate of the base or of the contact point [m]")
      .def_readwrite("second_anchor_of", &SurfaceSpec::second_anchor_of)
      .def_readwrite("walking", &SurfaceSpec::walking)
      .def_readwrite("base_velocity_mps", &SurfaceSpec::base_velocity_mps, "v_b^d (3,) [m/s]")
      .def_readwrite("walk_duration_s", &SurfaceSpec::walk_duration_s, "T of C2 [s]");

  py::class_<ArmIkSettings>(c, "ArmIkSettings", "Arm IK tolerances (defaults in arm_ik.hpp)")
      .def(py::init<>())
      .def_readwrite("tol_m", &ArmIkSettings::tol_m)
      .def_readwrite("polish_tol_m", &ArmIkSettings::polish_tol_m)
      .def_readwrite("max_iter", &ArmIkSettings::max_iter)
      .def_readwrite("newton_switch_m", &ArmIkSettings::newton_switch_m)
      .def_readwrite("max_step_rad", &ArmIkSettings::max_step_rad)
      .def_readwrite("min_singular_value", &ArmIkSettings::min_singular_value)
      .def_readwrite("min_reduced_curvature", &ArmIkSettings::min_reduced_curvature);

  py::class_<RealizerSettings>(c, "RealizerSettings",
                               "Filter parameters and tolerances (defaults in realizer.hpp)")
      .def(py::init<>())
      .def_readwrite("foot_radius_m", &RealizerSettings::foot_radius_m)
      .def_readwrite("leg_extension_max", &RealizerSettings::leg_extension_max)
      .def_readwrite("arm_limit_margin_rad", &RealizerSettings::arm_limit_margin_rad)
      .def_readwrite("clearance_m", &RealizerSettings::clearance_m,
                     "least separation of a link box from a scene solid [m]")
      .def_readwrite("c1_tol_m", &RealizerSettings::c1_tol_m)
      .def_readwrite("tangent_tol", &RealizerSettings::tangent_tol)
      .def_readwrite("check_tol_m", &RealizerSettings::check_tol_m)
      .def_readwrite("arm", &RealizerSettings::arm);

  py::class_<LinkBoxSpec>(c, "LinkBoxSpec", "A link box fixed in a model frame (clearance.hpp)")
      .def(py::init<>())
      .def_readwrite("frame", &LinkBoxSpec::frame)
      .def_readwrite("centre_m", &LinkBoxSpec::centre_m, "centre in the frame (3,) [m]")
      .def_readwrite("axes", &LinkBoxSpec::axes, "axes in the frame (3, 3), columns, a rotation")
      .def_readwrite("half_extents_m", &LinkBoxSpec::half_extents_m, "(3,) [m]");
  py::class_<SolidSpec>(c, "SolidSpec", "A scene solid: a world axis-aligned box (clearance.hpp)")
      .def(py::init<>())
      .def_readwrite("name", &SolidSpec::name)
      .def_readwrite("lower_m", &SolidSpec::lower_m, "(3,) [m]")
      .def_readwrite("upper_m", &SolidSpec::upper_m, "(3,) [m]");
  py::class_<ClearanceSpec>(c, "ClearanceSpec", "Link boxes and scene solids of the clearance filter")
      .def(py::init<>())
      .def_readwrite("links", &ClearanceSpec::links)
      .def_readwrite("solids", &ClearanceSpec::solids);
  c.def(
      "box_separation_m",
      [](const Eigen::Vector3d& centre, const Eigen::Matrix3d& axes, const Eigen::Vector3d& half,
         const Eigen::Vector3d& lower, const Eigen::Vector3d& upper) {
        return box_separation_m(centre, axes, half, lower, upper);
      },
      py::arg("centre_m"), py::arg("axes"), py::arg("half_extents_m"), py::arg("lower_m"),
      py::arg("upper_m"),
      "separation [m] of an oriented box (world centre, axes columns, half extents) from the "
      "axis-aligned box [lower, upper]: > 0 disjoint (a lower bound of the distance), else "
      "minus the least overlap along the 15 separating axes");

  py::class_<Realizer>(c, "Realizer",
                       "Batch realization q(θ) and sensitivity on the composite robot; const "
                       "after construction, safe to call from several Python threads")
      .def(py::init([](const std::string& urdf_path, const Eigen::VectorXd& q_nominal,
                       std::vector<SurfaceSpec> surfaces, const RealizerSettings& settings,
                       std::vector<std::string> foot_frames, const std::string& ee_frame,
                       const ClearanceSpec& clearance) {
             ctcs::model::RobotModel robot(urdf_path);
             FrameNames frames;
             frames.feet = std::move(foot_frames);
             frames.ee = ee_frame;
             try {
               return new Realizer(robot.model(), q_nominal, std::move(surfaces), settings,
                                   frames, clearance);
             } catch (const std::invalid_argument& e) {
               throw py::value_error(e.what());
             }
           }),
           py::arg("urdf_path"), py::arg("q_nominal"), py::arg("surfaces"), py::arg("settings"),
           py::arg("foot_frames"), py::arg("ee_frame"), py::arg("clearance"),
           "urdf_path: composite URDF (free-flyer root); q_nominal (nq,): the nominal stand; "
           "foot_frames: FL, FR, RL, RR; clearance: link boxes and scene solids")
      .def_property_readonly("num_surfaces", &Realizer::num_surfaces)
      .def_property_readonly("nq", [](const Realizer& r) { return r.model().nq; })
      .def_property_readonly("nv", [](const Realizer& r) { return r.model().nv; })
      .def_property_readonly("nominal_foot_offsets_m", &Realizer::nominal_foot_offsets_m,
                             "(4, 2) nominal foothold offsets from the base (xy) [m]")
      .def("contact_offset_m", &Realizer::contact_offset_m, py::arg("surface"),
           "contact point r_c of a surface in the base frame (3,) [m]")
      .def(
          "realize",
          [](const Realizer& r, DArray theta, IArray surface, int threads, bool complete) {
            const int n = check_batch(theta, surface);
            require(threads >= 1, "threads must be >= 1");
            py::array_t<double> q({n, r.model().nq});
            py::array_t<std::uint8_t> reason(n);
            py::array_t<std::int32_t> iters(n);
            py::array_t<double> resid(n);
            {
              py::gil_scoped_release release;
              r.realize_batch(theta.data(), surface.data(), n, q.mutable_data(),
                              reason.mutable_data(), iters.mutable_data(), resid.mutable_data(),
                              threads, complete);
            }
            return py::make_tuple(q, reason, iters, resid);
          },
          py::arg("theta"), py::arg("surface_index"), py::arg("threads") = 2,
          py::arg("complete") = false,
          "theta (N, 19), surface_index (N,) → (q (N, nq), reason (N,) uint8 into REASON_NAMES, "
          "arm_iterations (N,), arm_residual_m (N,)). complete: solve every solvable equation "
          "even past a failing filter (else stop at the first failure)")
      .def(
          "check",
          [](const Realizer& r, DArray q, IArray surface, int threads) {
            const int n = check_configurations(q, r.model().nq);
            require(surface.ndim() == 1 && surface.shape(0) == n,
                    "surface_index must have shape (N,) with N = " + std::to_string(n));
            require(threads >= 1, "threads must be >= 1");
            py::array_t<std::uint8_t> reason(n);
            {
              py::gil_scoped_release release;
              r.check_batch(q.data(), surface.data(), n, reason.mutable_data(), threads);
            }
            return reason;
          },
          py::arg("q"), py::arg("surface_index"), py::arg("threads") = 2,
          "q (N, nq) given configurations, surface_index (N,) → reason (N,) uint8 into "
          "REASON_NAMES (0: q is a candidate on that surface; Realizer::check)")
      .def(
          "link_clearance",
          [](const Realizer& r, DArray q, int threads) {
            const int n = check_configurations(q, r.model().nq);
            require(threads >= 1, "threads must be >= 1");
            py::array_t<double> out(n);
            {
              py::gil_scoped_release release;
              r.link_clearance_batch(q.data(), n, out.mutable_data(), threads);
            }
            return out;
          },
          py::arg("q"), py::arg("threads") = 2,
          "q (N, nq) → (N,) least separation [m] of a link box from a scene solid (+inf "
          "without either; negative: the least overlap)")
      .def(
          "sensitivity",
          [](const Realizer& r, DArray theta, IArray surface, int threads) {
            const int n = check_batch(theta, surface);
            require(threads >= 1, "threads must be >= 1");
            py::array_t<double> Y({n, r.model().nv, kThetaSize});
            py::array_t<double> q({n, r.model().nq});
            py::array_t<std::uint8_t> reason(n);
            {
              py::gil_scoped_release release;
              r.sensitivity_batch(theta.data(), surface.data(), n, q.mutable_data(),
                                  reason.mutable_data(), Y.mutable_data(), threads);
            }
            return py::make_tuple(Y, q, reason);
          },
          py::arg("theta"), py::arg("surface_index"), py::arg("threads") = 2,
          "theta (N, 19), surface_index (N,) → (Y (N, nv, 19), q (N, nq), reason (N,)); Y is "
          "NaN where the realization equations have no solution");
}

}  // namespace ctcs::bindings
