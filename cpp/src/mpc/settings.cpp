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

#define CTCS_FIELD(name) CTCS_NAMED(s, name)

void require_configured(const MpcSettings& s) {
  require_set("MpcSettings",
              {CTCS_FIELD(dt_s),
               CTCS_FIELD(w_base_position_per_m2),
               CTCS_FIELD(w_base_orientation_per_rad2),
               CTCS_FIELD(w_leg_joint_per_rad2),
               CTCS_FIELD(w_arm_joint_per_rad2),
               CTCS_FIELD(terminal_weight_factor),
               CTCS_FIELD(w_com_velocity_per_mps2),
               CTCS_FIELD(w_base_angular_velocity_per_radps2),
               CTCS_FIELD(w_joint_velocity_per_radps2),
               CTCS_FIELD(w_ee_position_per_m2),
               CTCS_FIELD(w_ee_force_per_N2),
               CTCS_FIELD(w_ee_moment_per_Nm2),
               CTCS_FIELD(w_foot_force_per_N2),
               CTCS_FIELD(w_support_force_per_N2),
               CTCS_FIELD(mu_ground),
               CTCS_FIELD(foot_force_min_N),
               CTCS_FIELD(foot_force_max_N),
               CTCS_FIELD(support_force_max_N),
               CTCS_FIELD(support_force_min_N),
               CTCS_FIELD(support_gap_time_constant_s),
               CTCS_FIELD(foot_ground_height_m),
               CTCS_FIELD(ee_wrench_max),
               CTCS_FIELD(torque_limit_fraction),
               CTCS_FIELD(ipopt_tol),
               CTCS_FIELD(ipopt_constr_viol_tol_N),
               CTCS_FIELD(ipopt_acceptable_tol),
               CTCS_FIELD(ipopt_acceptable_constr_viol_tol_N),
               CTCS_FIELD(ipopt_mu_init_cold),
               CTCS_FIELD(ipopt_mu_init_warm),
               CTCS_FIELD(ipopt_warm_start_push)},
              {CTCS_FIELD(horizon_knots),
               CTCS_FIELD(ipopt_acceptable_iter),
               CTCS_FIELD(ipopt_max_iter),
               CTCS_FIELD(ipopt_mumps_pivot_order),
               CTCS_FIELD(ipopt_print_level)},
              s.foot_frames, s.ee_frame);
}

void require_configured(const TrackerSettings& s) {
  require_set("TrackerSettings",
              {CTCS_FIELD(leg_kp_Nm_per_rad),
               CTCS_FIELD(leg_kd_Nms_per_rad),
               CTCS_FIELD(swing_kp_Nm_per_rad),
               CTCS_FIELD(swing_kd_Nms_per_rad),
               CTCS_FIELD(arm_kp_Nm_per_rad),
               CTCS_FIELD(arm_kd_Nms_per_rad),
               CTCS_FIELD(base_kp_per_s2),
               CTCS_FIELD(base_kd_per_s),
               CTCS_FIELD(joint_kp_per_s2),
               CTCS_FIELD(joint_kd_per_s),
               CTCS_FIELD(swing_kp_per_s2),
               CTCS_FIELD(swing_kd_per_s),
               CTCS_FIELD(ee_kp_per_s2),
               CTCS_FIELD(ee_kd_per_s),
               CTCS_FIELD(ee_base_accel_observer_time_constant_s),
               CTCS_FIELD(contact_kd_per_s),
               CTCS_FIELD(support_gap_kp_per_s2),
               CTCS_FIELD(support_normal_force_min_N),
               CTCS_FIELD(w_base_acceleration),
               CTCS_FIELD(w_joint_acceleration),
               CTCS_FIELD(w_arm_acceleration),
               CTCS_FIELD(w_swing_acceleration),
               CTCS_FIELD(w_force_per_N2),
               CTCS_FIELD(w_torque_per_Nm2),
               CTCS_FIELD(mu_ground),
               CTCS_FIELD(foot_force_min_N),
               CTCS_FIELD(foot_force_max_N),
               CTCS_FIELD(support_force_max_N),
               CTCS_FIELD(torque_limit_fraction),
               CTCS_FIELD(foot_ground_height_m),
               CTCS_FIELD(swing_height_m),
               CTCS_FIELD(step_length_max_m),
               CTCS_FIELD(qp_eps_abs)},
              {CTCS_FIELD(qp_max_iter)}, s.foot_frames, s.ee_frame);
}

#undef CTCS_FIELD

}  // namespace ctcs::mpc
