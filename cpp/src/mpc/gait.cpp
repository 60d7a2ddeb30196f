// Contact schedule and status names (no Pinocchio: a light translation unit).
#include <cmath>

#include "ctcs/mpc/types.hpp"

namespace ctcs::mpc {

namespace {
double frac(double x) { return x - std::floor(x); }
}  // namespace

StanceMask GaitSchedule::stance(double t_s) const {
  if (kind == GaitKind::kStand) return {true, true, true, true};
  const double phase = frac((t_s - t0_s) / period_s);
  const bool first = phase < 0.5;  // FL + RR in stance
  // Tree order FL, FR, RL, RR.
  return {first, !first, !first, first};
}

double GaitSchedule::half_phase(double t_s) const {
  if (kind == GaitKind::kStand) return 0.0;
  return frac(2.0 * (t_s - t0_s) / period_s);
}

double GaitSchedule::half_start(double t_s) const {
  if (kind == GaitKind::kStand) return t_s;
  const double half = 0.5 * period_s;
  return t0_s + std::floor((t_s - t0_s) / half) * half;
}

const char* to_string(PlanStatus s) {
  switch (s) {
    case PlanStatus::kHold: return "hold";
    case PlanStatus::kSolved: return "solved";
    case PlanStatus::kAcceptable: return "acceptable";
    case PlanStatus::kDeadlineMissed: return "deadline_missed";
    case PlanStatus::kFailed: return "failed";
  }
  return "failed";
}

const char* to_string(TrackerStatus s) {
  switch (s) {
    case TrackerStatus::kNoPlan: return "no_plan";
    case TrackerStatus::kOptimal: return "optimal";
    case TrackerStatus::kInfeasibleClipped: return "infeasible_clipped";
  }
  return "no_plan";
}

}  // namespace ctcs::mpc
