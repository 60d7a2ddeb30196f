// ctcs._core.mpc: the controller (SPEC §7) — Mpc (10 Hz, Ipopt) and Tracker (500 Hz, proxsuite).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "ctcs/mpc/mpc.hpp"
#include "ctcs/mpc/tracker.hpp"

namespace py = pybind11;

namespace ctcs::bindings {

namespace {

using namespace ctcs::mpc;

template <class T>
py::dict as_dict(const T& obj, const py::object& cls_obj) {
  py::dict d;
  py::object o = py::cast(obj);
  for (auto item : cls_obj.attr("__dict__").cast<py::dict>()) {
    const std::string name = py::str(item.first);
    if (name.rfind("_", 0) == 0) continue;
    if (py::isinstance<py::function>(item.second)) continue;
    d[name.c_str()] = o.attr(name.c_str());
  }
  return d;
}

}  // namespace

void bind_mpc(py::module_& m) {
  auto mm = m.def_submodule("mpc", "Whole-body MPC (Ipopt) and 500 Hz tracking layer (proxsuite)");

  py::enum_<GaitKind>(mm, "GaitKind")
      .value("STAND", GaitKind::kStand)
      .value("TROT", GaitKind::kTrot);
  py::class_<GaitSchedule>(mm, "GaitSchedule",
                           "Contact schedule: stand (four feet) or diagonal trot (FL+RR during the "
                           "first half period from t0_s, then FR+RL)")
      .def(py::init<>())
      .def(py::init([](GaitKind kind, double period_s, double t0_s) {
             GaitSchedule g;
             g.kind = kind;
             g.period_s = period_s;
             g.t0_s = t0_s;
             return g;
           }),
           py::arg("kind"), py::arg("period_s") = 0.5, py::arg("t0_s") = 0.0)
      .def_readwrite("kind", &GaitSchedule::kind)
      .def_readwrite("period_s", &GaitSchedule::period_s)
      .def_readwrite("t0_s", &GaitSchedule::t0_s)
      .def("stance", [](const GaitSchedule& g, double t) { return g.stance(t); }, py::arg("t_s"),
           "Stance flags (FL, FR, RL, RR) at time t_s [s]")
      .def("half_start", &GaitSchedule::half_start, py::arg("t_s"),
           "Start [s] of the half period (one diagonal's stance) that contains t_s [s]; t_s itself "
           "when standing");

  py::enum_<SupportMode>(mm, "SupportMode")
      .value("NONE", SupportMode::kNone)
      .value("STICKING", SupportMode::kSticking)
      .value("SLIDING", SupportMode::kSliding);
  py::class_<SupportContact>(mm, "SupportContact")
      .def(py::init<>())
      .def_readwrite("mode", &SupportContact::mode)
      .def_readwrite("frame", &SupportContact::frame)
      .def_readwrite("normal", &SupportContact::normal, "unit normal toward the robot (3,)")
      .def_readwrite("mu_static", &SupportContact::mu_static)
      .def_readwrite("mu_kinetic", &SupportContact::mu_kinetic)
      .def_readwrite("point_m", &SupportContact::point_m,
                     "a point of the surface plane, world (3,) [m]; NaN: unknown (distance held)");

  py::class_<Reference>(mm, "Reference")
      .def(py::init<>())
      .def_readwrite("q_ref", &Reference::q_ref, "target configuration (nq,)")
      .def_readwrite("t_ref_s", &Reference::t_ref_s, "time at which q_ref and ee_position_m hold [s]")
      .def_readwrite("base_velocity_mps", &Reference::base_velocity_mps, "v_b^d, world (3,) [m/s]")
      .def_readwrite("ee_position_m", &Reference::ee_position_m, "p_e^d at t_ref_s, world (3,) [m]")
      .def_readwrite("ee_wrench", &Reference::ee_wrench, "w_e^d applied TO the EE, world (6,) [N, N·m]")
      .def_readwrite("gait", &Reference::gait)
      .def_readwrite("support", &Reference::support)
      .def("base_position_at", &Reference::base_position_at, py::arg("t_s"),
           "base position target at t_s [s]: q_ref's moved at base_velocity_mps from t_ref_s (3,) [m]")
      .def("ee_position_at", &Reference::ee_position_at, py::arg("t_s"),
           "end-effector target at t_s [s]: ee_position_m moved with the base (3,) [m]");

  py::class_<MpcSettings> ms(mm, "MpcSettings", "MPC settings (configs/controller.yaml, section mpc)");
  ms.def(py::init<>())
      .def_readwrite("foot_frames", &MpcSettings::foot_frames)
      .def_readwrite("ee_frame", &MpcSettings::ee_frame)
      .def_readwrite("horizon_knots", &MpcSettings::horizon_knots)
      .def_readwrite("dt_s", &MpcSettings::dt_s)
      .def_readwrite("w_base_position_per_m2", &MpcSettings::w_base_position_per_m2)
      .def_readwrite("w_base_orientation_per_rad2", &MpcSettings::w_base_orientation_per_rad2)
      .def_readwrite("w_leg_joint_per_rad2", &MpcSettings::w_leg_joint_per_rad2)
      .def_readwrite("w_arm_joint_per_rad2", &MpcSettings::w_arm_joint_per_rad2)
      .def_readwrite("terminal_weight_factor", &MpcSettings::terminal_weight_factor)
      .def_readwrite("w_com_velocity_per_mps2", &MpcSettings::w_com_velocity_per_mps2)
      .def_readwrite("w_base_angular_velocity_per_radps2", &MpcSettings::w_base_angular_velocity_per_radps2)
      .def_readwrite("w_joint_velocity_per_radps2", &MpcSettings::w_joint_velocity_per_radps2)
      .def_readwrite("w_ee_position_per_m2", &MpcSettings::w_ee_position_per_m2)
      .def_readwrite("w_ee_force_per_N2", &MpcSettings::w_ee_force_per_N2)
      .def_readwrite("w_ee_moment_per_Nm2", &MpcSettings::w_ee_moment_per_Nm2)
      .def_readwrite("w_foot_force_per_N2", &MpcSettings::w_foot_force_per_N2)
      .def_readwrite("w_support_force_per_N2", &MpcSettings::w_support_force_per_N2)
      .def_readwrite("support_gap_time_constant_s", &MpcSettings::support_gap_time_constant_s)
      .def_readwrite("support_force_min_N", &MpcSettings::support_force_min_N)
      .def_readwrite("mu_ground", &MpcSettings::mu_ground)
      .def_readwrite("foot_force_min_N", &MpcSettings::foot_force_min_N)
      .def_readwrite("foot_force_max_N", &MpcSettings::foot_force_max_N)
      .def_readwrite("support_force_max_N", &MpcSettings::support_force_max_N)
      .def_readwrite("foot_ground_height_m", &MpcSettings::foot_ground_height_m)
      .def_readwrite("ee_wrench_max", &MpcSettings::ee_wrench_max)
      .def_readwrite("torque_limit_fraction", &MpcSettings::torque_limit_fraction)
      .def_readwrite("ipopt_tol", &MpcSettings::ipopt_tol)
      .def_readwrite("ipopt_constr_viol_tol_N", &MpcSettings::ipopt_constr_viol_tol_N)
      .def_readwrite("ipopt_acceptable_tol", &MpcSettings::ipopt_acceptable_tol)
      .def_readwrite("ipopt_acceptable_constr_viol_tol_N", &MpcSettings::ipopt_acceptable_constr_viol_tol_N)
      .def_readwrite("ipopt_acceptable_iter", &MpcSettings::ipopt_acceptable_iter)
      .def_readwrite("ipopt_max_iter", &MpcSettings::ipopt_max_iter)
      .def_readwrite("ipopt_mu_init_cold", &MpcSettings::ipopt_mu_init_cold)
      .def_readwrite("ipopt_mu_init_warm", &MpcSettings::ipopt_mu_init_warm)
      .def_readwrite("ipopt_warm_start_push", &MpcSettings::ipopt_warm_start_push)
      .def_readwrite("warm_start_duals", &MpcSettings::warm_start_duals)
      .def_readwrite("ipopt_cold_retry", &MpcSettings::ipopt_cold_retry)
      .def_readwrite("ipopt_mumps_pivot_order", &MpcSettings::ipopt_mumps_pivot_order)
      .def_readwrite("ipopt_mumps_scaling", &MpcSettings::ipopt_mumps_scaling)
      .def_readwrite("ipopt_print_level", &MpcSettings::ipopt_print_level);
  ms.def("as_dict", [ms](const MpcSettings& s) { return as_dict(s, ms); });

  py::enum_<PlanStatus>(mm, "PlanStatus")
      .value("HOLD", PlanStatus::kHold)
      .value("SOLVED", PlanStatus::kSolved)
      .value("ACCEPTABLE", PlanStatus::kAcceptable)
      .value("DEADLINE_MISSED", PlanStatus::kDeadlineMissed)
      .value("FAILED", PlanStatus::kFailed);
  py::class_<Plan>(mm, "Plan", "An MPC plan: N + 1 knots of (q, v), N intervals of torques and forces")
      .def(py::init<>())
      .def_property_readonly("status", [](const Plan& p) { return std::string(to_string(p.status)); })
      .def_readonly("status_code", &Plan::status)
      .def_readonly("solve_index", &Plan::solve_index)
      .def_readonly("t0_s", &Plan::t0_s)
      .def_readonly("dt_s", &Plan::dt_s)
      .def_readonly("q", &Plan::q, "(N+1, nq)")
      .def_readonly("v", &Plan::v, "(N+1, nv)")
      .def_readonly("u", &Plan::u, "(N, 19) quasi-static joint torques [N·m]")
      .def_readonly("foot_forces", &Plan::foot_forces, "(N, 12) world forces on FL, FR, RL, RR [N]")
      .def_readonly("foot_friction_use", &Plan::foot_friction_use,
                    "share of its friction pyramid interval 0 asks of its most-used stance foot")
      .def_readonly("support_force", &Plan::support_force, "(N, 3) world force on the plate point [N]")
      .def_readonly("ee_wrench", &Plan::ee_wrench, "(N, 6) wrench applied TO the EE [N, N·m]")
      .def_readonly("stance", &Plan::stance, "(N+1, 4) stance flags FL, FR, RL, RR")
      .def_readonly("solve_time_s", &Plan::solve_time_s)
      .def_readonly("iterations", &Plan::iterations)
      .def_readonly("objective", &Plan::objective)
      .def_readonly("constraint_violation", &Plan::constraint_violation)
      .def_property_readonly("knots", &Plan::knots)
      .def_property_readonly("fresh", &Plan::fresh, "True if this call produced the arrays");

  py::class_<Mpc>(mm, "Mpc", "Receding-horizon whole-body MPC (centroidal dynamics + full kinematics, Ipopt)")
      // URDF parsing and the NLP set-up take ~15 ms: without the GIL, so that building a new
      // controller on a handler thread does not stall a 500 Hz loop in the same process
      .def(py::init<const std::string&, const MpcSettings&>(), py::arg("urdf_path"), py::arg("settings"),
           py::call_guard<py::gil_scoped_release>())
      .def("set_observation", &Mpc::set_observation, py::arg("t_s"), py::arg("q"), py::arg("v"),
           "t_s [s]; q (nq,) unit quaternion x y z w; v (nv,)")
      .def("set_reference", &Mpc::set_reference, py::arg("reference"))
      .def("solve", &Mpc::solve, py::arg("deadline_s") = std::numeric_limits<double>::infinity(),
           py::call_guard<py::gil_scoped_release>(),
           "Solve from the last observation within deadline_s [s] of wall clock (inf: none); "
           "a missed deadline or a failure keeps the previous plan")
      .def_property_readonly("plan", [](const Mpc& mpc) { return mpc.plan(); }, "copy of the current (last accepted) plan")
      .def_property_readonly("settings", [](const Mpc& mpc) { return mpc.settings(); })
      .def_property_readonly("nq", &Mpc::nq)
      .def_property_readonly("nv", &Mpc::nv)
      .def_property_readonly("total_mass_kg", &Mpc::total_mass_kg)
      .def_property_readonly("solves", &Mpc::solves)
      .def_property_readonly("deadline_misses", &Mpc::deadline_misses)
      .def_property_readonly("failures", &Mpc::failures)
      .def_property_readonly("cold_retries", &Mpc::cold_retries,
                             "solves whose warm start failed and that were run again cold")
      .def_property_readonly("last_solver_status", &Mpc::last_solver_status,
                             "Ipopt's return of the latest solve (e.g. maxiter_exceeded, local_infeasibility)")
      .def_property_readonly("nlp_size", &Mpc::nlp_size, "(variables, constraint rows)")
      .def("reset_warm_start", &Mpc::reset_warm_start)
      .def("derivative_check", &Mpc::derivative_check, py::arg("h") = 1e-6, py::arg("seed") = 0u,
           "(max |J − J_fd|, max |∇f − ∇f_fd|) at a randomly perturbed start point");

  py::class_<TrackerSettings> ts(mm, "TrackerSettings", "Tracking-layer settings (configs/controller.yaml, tracker)");
  ts.def(py::init<>())
      .def_readwrite("foot_frames", &TrackerSettings::foot_frames)
      .def_readwrite("ee_frame", &TrackerSettings::ee_frame)
      .def_readwrite("leg_kp_Nm_per_rad", &TrackerSettings::leg_kp_Nm_per_rad)
      .def_readwrite("leg_kd_Nms_per_rad", &TrackerSettings::leg_kd_Nms_per_rad)
      .def_readwrite("swing_kp_Nm_per_rad", &TrackerSettings::swing_kp_Nm_per_rad)
      .def_readwrite("swing_kd_Nms_per_rad", &TrackerSettings::swing_kd_Nms_per_rad)
      .def_readwrite("arm_kp_Nm_per_rad", &TrackerSettings::arm_kp_Nm_per_rad)
      .def_readwrite("arm_kd_Nms_per_rad", &TrackerSettings::arm_kd_Nms_per_rad)
      .def_readwrite("base_kp_per_s2", &TrackerSettings::base_kp_per_s2)
      .def_readwrite("base_kd_per_s", &TrackerSettings::base_kd_per_s)
      .def_readwrite("joint_kp_per_s2", &TrackerSettings::joint_kp_per_s2)
      .def_readwrite("joint_kd_per_s", &TrackerSettings::joint_kd_per_s)
      .def_readwrite("swing_kp_per_s2", &TrackerSettings::swing_kp_per_s2)
      .def_readwrite("swing_kd_per_s", &TrackerSettings::swing_kd_per_s)
      .def_readwrite("ee_world_feedback", &TrackerSettings::ee_world_feedback)
      .def_readwrite("ee_kp_per_s2", &TrackerSettings::ee_kp_per_s2)
      .def_readwrite("ee_kd_per_s", &TrackerSettings::ee_kd_per_s)
      .def_readwrite("contact_kd_per_s", &TrackerSettings::contact_kd_per_s)
      .def_readwrite("support_gap_kp_per_s2", &TrackerSettings::support_gap_kp_per_s2)
      .def_readwrite("support_normal_force_control", &TrackerSettings::support_normal_force_control)
      .def_readwrite("support_normal_force_min_N", &TrackerSettings::support_normal_force_min_N)
      .def_readwrite("smooth_feedforward", &TrackerSettings::smooth_feedforward)
      .def_readwrite("swing_target_from_plan", &TrackerSettings::swing_target_from_plan)
      .def_readwrite("ee_base_accel_observer_time_constant_s",
                     &TrackerSettings::ee_base_accel_observer_time_constant_s)
      .def_readwrite("w_base_acceleration", &TrackerSettings::w_base_acceleration)
      .def_readwrite("w_joint_acceleration", &TrackerSettings::w_joint_acceleration)
      .def_readwrite("w_arm_acceleration", &TrackerSettings::w_arm_acceleration)
      .def_readwrite("w_swing_acceleration", &TrackerSettings::w_swing_acceleration)
      .def_readwrite("w_force_per_N2", &TrackerSettings::w_force_per_N2)
      .def_readwrite("w_torque_per_Nm2", &TrackerSettings::w_torque_per_Nm2)
      .def_readwrite("mu_ground", &TrackerSettings::mu_ground)
      .def_readwrite("foot_force_min_N", &TrackerSettings::foot_force_min_N)
      .def_readwrite("foot_force_max_N", &TrackerSettings::foot_force_max_N)
      .def_readwrite("support_force_max_N", &TrackerSettings::support_force_max_N)
      .def_readwrite("torque_limit_fraction", &TrackerSettings::torque_limit_fraction)
      .def_readwrite("foot_ground_height_m", &TrackerSettings::foot_ground_height_m)
      .def_readwrite("swing_height_m", &TrackerSettings::swing_height_m)
      .def_readwrite("step_length_max_m", &TrackerSettings::step_length_max_m)
      .def_readwrite("qp_eps_abs", &TrackerSettings::qp_eps_abs)
      .def_readwrite("qp_max_iter", &TrackerSettings::qp_max_iter);
  ts.def("as_dict", [ts](const TrackerSettings& s) { return as_dict(s, ts); });

  py::enum_<TrackerStatus>(mm, "TrackerStatus")
      .value("NO_PLAN", TrackerStatus::kNoPlan)
      .value("OPTIMAL", TrackerStatus::kOptimal)
      .value("INFEASIBLE_CLIPPED", TrackerStatus::kInfeasibleClipped);
  py::class_<MotorCommand>(mm, "MotorCommand",
                           "Per-motor command (19, tree order): τ = tau_ff + kp (q_des − q) + kd (qd_des − q̇)")
      .def(py::init<>())
      .def_readonly("q_des", &MotorCommand::q_des)
      .def_readonly("qd_des", &MotorCommand::qd_des)
      .def_readonly("kp", &MotorCommand::kp)
      .def_readonly("kd", &MotorCommand::kd)
      .def_readonly("tau_ff", &MotorCommand::tau_ff)
      .def_property_readonly("status", [](const MotorCommand& c) { return std::string(to_string(c.status)); })
      .def_readonly("stance", &MotorCommand::stance)
      .def_readonly("qp_iterations", &MotorCommand::qp_iterations)
      .def_readonly("qp_time_s", &MotorCommand::qp_time_s);

  py::class_<TrackingQpReport>(mm, "TrackingQpReport",
                               "The last tracking QP: variables z = (a (nv), f (12), λ (3), τ (19)) and residuals")
      .def_readonly("a", &TrackingQpReport::a)
      .def_readonly("foot_forces", &TrackingQpReport::foot_forces)
      .def_readonly("support_force", &TrackingQpReport::support_force)
      .def_readonly("tau", &TrackingQpReport::tau)
      .def_readonly("ee_wrench", &TrackingQpReport::ee_wrench)
      .def_readonly("a_des", &TrackingQpReport::a_des)
      .def_readonly("base_accel_correction", &TrackingQpReport::base_accel_correction)
      .def_readonly("dynamics_residual", &TrackingQpReport::dynamics_residual)
      .def_readonly("contact_residual", &TrackingQpReport::contact_residual)
      .def_readonly("friction_violation", &TrackingQpReport::friction_violation)
      .def_readonly("torque_violation", &TrackingQpReport::torque_violation)
      .def_readonly("qp_status", &TrackingQpReport::qp_status);

  py::class_<Tracker>(mm, "Tracker", "500 Hz tracking layer: plan interpolation, swing trajectories, whole-body QP")
      .def(py::init<const std::string&, const TrackerSettings&>(), py::arg("urdf_path"), py::arg("settings"),
           py::call_guard<py::gil_scoped_release>())
      .def("set_reference", &Tracker::set_reference, py::arg("reference"))
      .def("set_plan", &Tracker::set_plan, py::arg("plan"))
      .def("update", &Tracker::update, py::arg("t_s"), py::arg("q"), py::arg("v"),
           py::call_guard<py::gil_scoped_release>(),
           "One tick: (t_s [s], q (nq,), v (nv,)) -> MotorCommand")
      .def_property_readonly("last_qp", [](const Tracker& t) { return t.last_qp(); })
      .def("swing_foot_target", &Tracker::swing_foot_target, py::arg("foot"), py::arg("t_s"),
           "(position (3,), velocity (3,), acceleration (3,)) of a swing foot's reference [m, m/s, m/s²]")
      .def_property_readonly("has_plan", &Tracker::has_plan);
}

}  // namespace ctcs::bindings
