// The settings structs hold no values of their own (types.hpp): before an Mpc or a Tracker
// uses one, every number must have been set from the configuration. Pinocchio-free.
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "ctcs/mpc/types.hpp"

namespace ctcs::mpc {

namespace {

using Named = std::vector<std::pair<const char*, double>>;
using NamedInt = std::vector<std::pair<const char*, int>>;

void require_set(const char* type, const Named& x, const NamedInt& n,
                 const std::array<std::string, kNumFeet>& feet, const std::string& ee) {
  for (const auto& [name, v] : x)
    if (!std::isfinite(v))
      throw std::invalid_argument(std::string(type) + "." + name +
                                  " is not set (NaN or infinite); its value lives in configs/controller.yaml");
  for (const auto& [name, v] : n)
    if (v == kUnsetInt)
      throw std::invalid_argument(std::string(type) + "." + name +
                                  " is not set; its value lives in configs/controller.yaml");
  for (const auto& f : feet)
    if (f.empty())
      throw std::invalid_argument(std::string(type) +
                                  ".foot_frames: four frame names needed (configs/robot/assembly.yaml)");
  if (ee.empty())
    throw std::invalid_argument(std::string(type) + ".ee_frame: empty (configs/robot/assembly.yaml)");
}

}  // namespace

void require_configured(const MpcSettings& s) {
  require_set("MpcSettings",
              {{"dt_s", s.dt_s},
               {"w_base_position_per_m2", s.w_base_position_per_m2},
               {"w_base_orientation_per_rad2", s.w_base_orientation_per_rad2},
               {"w_leg_joint_per_rad2", s.w_leg_joint_per_rad2},
               {"w_arm_joint_per_rad2", s.w_arm_joint_per_rad2},
               {"terminal_weight_factor", s.terminal_weight_factor},
               {"w_com_velocity_per_mps2", s.w_com_velocity_per_mps2},
               {"w_base_angular_velocity_per_radps2", s.w_base_angular_velocity_per_radps2},
               {"w_joint_velocity_per_radps2", s.w_joint_velocity_per_radps2},
               {"w_ee_position_per_m2", s.w_ee_position_per_m2},
               {"w_ee_force_per_N2", s.w_ee_force_per_N2},
               {"w_ee_moment_per_Nm2", s.w_ee_moment_per_Nm2},
               {"w_foot_force_per_N2", s.w_foot_force_per_N2},
               {"w_support_force_per_N2", s.w_support_force_per_N2},
               {"mu_ground", s.mu_ground},
               {"foot_force_min_N", s.foot_force_min_N},
               {"foot_force_max_N", s.foot_force_max_N},
               {"support_force_max_N", s.support_force_max_N},
               {"support_force_min_N", s.support_force_min_N},
               {"support_gap_time_constant_s", s.support_gap_time_constant_s},
               {"foot_ground_height_m", s.foot_ground_height_m},
               {"ee_wrench_max", s.ee_wrench_max},
               {"torque_limit_fraction", s.torque_limit_fraction},
               {"ipopt_tol", s.ipopt_tol},
               {"ipopt_constr_viol_tol_N", s.ipopt_constr_viol_tol_N},
               {"ipopt_acceptable_tol", s.ipopt_acceptable_tol},
               {"ipopt_acceptable_constr_viol_tol_N", s.ipopt_acceptable_constr_viol_tol_N},
               {"ipopt_mu_init_cold", s.ipopt_mu_init_cold},
               {"ipopt_mu_init_warm", s.ipopt_mu_init_warm},
               {"ipopt_warm_start_push", s.ipopt_warm_start_push}},
              {{"horizon_knots", s.horizon_knots},
               {"ipopt_acceptable_iter", s.ipopt_acceptable_iter},
               {"ipopt_max_iter", s.ipopt_max_iter},
               {"ipopt_mumps_pivot_order", s.ipopt_mumps_pivot_order},
               {"ipopt_print_level", s.ipopt_print_level}},
              s.foot_frames, s.ee_frame);
}

void require_configured(const TrackerSettings& s) {
  require_set("TrackerSettings",
              {{"leg_kp_Nm_per_rad", s.leg_kp_Nm_per_rad},
               {"leg_kd_Nms_per_rad", s.leg_kd_Nms_per_rad},
               {"swing_kp_Nm_per_rad", s.swing_kp_Nm_per_rad},
               {"swing_kd_Nms_per_rad", s.swing_kd_Nms_per_rad},
               {"arm_kp_Nm_per_rad", s.arm_kp_Nm_per_rad},
               {"arm_kd_Nms_per_rad", s.arm_kd_Nms_per_rad},
               {"base_kp_per_s2", s.base_kp_per_s2},
               {"base_kd_per_s", s.base_kd_per_s},
               {"joint_kp_per_s2", s.joint_kp_per_s2},
               {"joint_kd_per_s", s.joint_kd_per_s},
               {"swing_kp_per_s2", s.swing_kp_per_s2},
               {"swing_kd_per_s", s.swing_kd_per_s},
               {"ee_kp_per_s2", s.ee_kp_per_s2},
               {"ee_kd_per_s", s.ee_kd_per_s},
               {"contact_kd_per_s", s.contact_kd_per_s},
               {"support_gap_kp_per_s2", s.support_gap_kp_per_s2},
               {"support_normal_force_min_N", s.support_normal_force_min_N},
               {"w_base_acceleration", s.w_base_acceleration},
               {"w_joint_acceleration", s.w_joint_acceleration},
               {"w_arm_acceleration", s.w_arm_acceleration},
               {"w_swing_acceleration", s.w_swing_acceleration},
               {"w_force_per_N2", s.w_force_per_N2},
               {"w_torque_per_Nm2", s.w_torque_per_Nm2},
               {"mu_ground", s.mu_ground},
               {"foot_force_min_N", s.foot_force_min_N},
               {"foot_force_max_N", s.foot_force_max_N},
               {"support_force_max_N", s.support_force_max_N},
               {"torque_limit_fraction", s.torque_limit_fraction},
               {"foot_ground_height_m", s.foot_ground_height_m},
               {"swing_height_m", s.swing_height_m},
               {"step_length_max_m", s.step_length_max_m},
               {"qp_eps_abs", s.qp_eps_abs}},
              {{"qp_max_iter", s.qp_max_iter}}, s.foot_frames, s.ee_frame);
}

}  // namespace ctcs::mpc
