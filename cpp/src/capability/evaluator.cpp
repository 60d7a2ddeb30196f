#include "ctcs/capability/evaluator.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/multibody/joint/joint-free-flyer.hpp>
#include <pinocchio/parsers/urdf.hpp>

namespace ctcs::capability {

namespace {

int popcount4(unsigned s) {
  int c = 0;
  for (int i = 0; i < 4; ++i) c += (s >> i) & 1u;
  return c;
}

EvalStatus from_lp(const lp::LpResult& r, double t, double t_max, bool directional) {
  switch (r.status) {
    case lp::LpStatus::kOptimal:
      if (directional && t >= t_max - 1e-9 * (1.0 + t_max)) return EvalStatus::kCapped;
      return EvalStatus::kOptimal;
    case lp::LpStatus::kInfeasible: return EvalStatus::kInfeasible;
    case lp::LpStatus::kUnbounded: return EvalStatus::kUnbounded;
    case lp::LpStatus::kIterationLimit: return EvalStatus::kIterationLimit;
  }
  return EvalStatus::kIterationLimit;
}

/// Per-thread scratch: assembler, solver, kinematics, one warm basis per LP shape.
struct Worker {
  Worker(const pinocchio::Model& model, const LpLimits& limits)
      : wb(model, limits), solver(96, 200) {}
  WholeBodyLp wb;
  lp::Solver solver;
  Kinematics kin;
  lp::LpProblem problem;
  lp::LpResult result;
  std::array<lp::Basis, 3> basis;
  std::array<bool, 3> have_basis{false, false, false};
  std::array<int, 3> basis_n{0, 0, 0}, basis_m{0, 0, 0};
};

}  // namespace

Evaluator::Evaluator(const std::string& urdf_path, const LpLimits& limits)
    : limits_(limits), lps_stick_(lp_set(false)), lps_walk_(lp_set(true)) {
  pinocchio::urdf::buildModel(urdf_path, pinocchio::JointModelFreeFlyer(), model_);
  WholeBodyLp probe(model_, limits_);  // validates the model (frames, joints)
}

BatchResult Evaluator::evaluate(const BatchRequest& req) const {
  const int N = static_cast<int>(req.q.rows());
  if (req.q.cols() != model_.nq) throw std::invalid_argument("evaluate: q must be (N, nq)");
  if (static_cast<int>(req.supports.size()) != N)
    throw std::invalid_argument("evaluate: one support per candidate");
  if (req.phases.empty()) throw std::invalid_argument("evaluate: no stance phase");
  for (unsigned s : req.phases)
    if (s == 0 || s > 15) throw std::invalid_argument("evaluate: bad stance mask");
  if (!req.q.allFinite()) throw std::invalid_argument("evaluate: q has NaN or inf");
  const auto& specs = lps(req.task.walking);
  BatchResult out;
  out.num_candidates = N;
  out.num_phases = static_cast<int>(req.phases.size());
  out.num_lps = static_cast<int>(specs.size());
  const size_t total = static_cast<size_t>(N) * out.num_phases * out.num_lps;
  out.status.assign(total, static_cast<std::int8_t>(EvalStatus::kNotEvaluated));
  out.value.assign(total, 0.0);
  out.margin.assign(total, 0.0);
  out.iterations.assign(total, 0);

  bool any_trot = false;
  for (unsigned s : req.phases) any_trot = any_trot || popcount4(s) < 4;
  std::atomic<int> next{0};
  std::atomic<long long> solves{0};
  const auto t0 = std::chrono::steady_clock::now();
  auto run = [&]() {
    Worker w(model_, limits_);
    long long my_solves = 0;
    for (int i = next++; i < N; i = next++) {
      const Eigen::VectorXd q = req.q.row(i).transpose();
      const SupportData& sup = req.supports[i];
      w.wb.prepare(q, sup.robot_point, any_trot, w.kin);
      for (int p = 0; p < out.num_phases; ++p) {
        const unsigned stance = req.phases[p];
        const bool trot = popcount4(stance) < 4;
        for (int l = 0; l < out.num_lps; ++l) {
          const LpSpec& spec = specs[l];
          const size_t idx = (static_cast<size_t>(i) * out.num_phases + p) * out.num_lps + l;
          if (l > 0 && (req.screen_only ||
                        out.status[(static_cast<size_t>(i) * out.num_phases + p) * out.num_lps] !=
                            static_cast<std::int8_t>(EvalStatus::kOptimal)))
            break;
          RowMask mask;
          const AssemblyStatus as =
              w.wb.build(w.kin, req.task, sup, stance, trot, spec, mask, w.problem);
          if (as != AssemblyStatus::kOk) {
            out.status[idx] = static_cast<std::int8_t>(EvalStatus::kInfeasibleAtAssembly);
            continue;
          }
          const int sh = static_cast<int>(spec.shape());
          const int n = w.problem.num_col(), m = w.problem.num_row();
          const lp::Basis* warm =
              w.have_basis[sh] && w.basis_n[sh] == n && w.basis_m[sh] == m ? &w.basis[sh] : nullptr;
          w.solver.solve(w.problem.view(), warm, w.result);
          ++my_solves;
          const double t = w.result.x.size() ? w.result.x[n - 1] : 0.0;
          const double tmax = w.wb.t_max(req.task, spec);
          const EvalStatus st = from_lp(w.result, t, tmax, spec.kind != LpKind::kFeasibility);
          out.status[idx] = static_cast<std::int8_t>(st);
          out.value[idx] = (st == EvalStatus::kOptimal || st == EvalStatus::kCapped) ? t : 0.0;
          out.margin[idx] = w.result.margin;
          out.iterations[idx] = w.result.iterations;
          if (w.result.status == lp::LpStatus::kOptimal) {
            w.basis[sh] = w.result.basis;
            w.have_basis[sh] = true;
            w.basis_n[sh] = n;
            w.basis_m[sh] = m;
            // T1's basis seeds the wrench LPs (same shape).
          }
        }
      }
    }
    solves += my_solves;
  };
  const int threads = std::max(1, std::min(req.threads, N));
  if (threads == 1) {
    run();
  } else {
    std::vector<std::thread> pool;
    for (int k = 0; k < threads; ++k) pool.emplace_back(run);
    for (auto& th : pool) th.join();
  }
  out.lp_solves = solves;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

LpPair Evaluator::solve_one(const Eigen::VectorXd& q, const SupportData& support,
                            const TaskData& task, unsigned stance, const LpSpec& spec) const {
  Worker w(model_, limits_);
  const bool trot = popcount4(stance) < 4;
  w.wb.prepare(q, support.robot_point, trot, w.kin);
  RowMask mask;
  LpPair pair;
  if (w.wb.build(w.kin, task, support, stance, trot, spec, mask, pair.problem) !=
      AssemblyStatus::kOk) {
    pair.status = EvalStatus::kInfeasibleAtAssembly;
    return pair;
  }
  const lp::LpResult& r = w.solver.solve(pair.problem.view());
  const int n = pair.problem.num_col();
  const double t = r.x.size() ? r.x[n - 1] : 0.0;
  pair.status = from_lp(r, t, w.wb.t_max(task, spec), spec.kind != LpKind::kFeasibility);
  pair.value = t;
  pair.margin = r.margin;
  pair.x = r.x;
  pair.y = r.y;
  pair.z = r.z;
  return pair;
}

Eigen::VectorXd Evaluator::dreserve_dq(const Eigen::VectorXd& q, const SupportData& support,
                                       const TaskData& task, unsigned stance, const LpSpec& spec,
                                       const LpPair& pair, double h) const {
  if (pair.status != EvalStatus::kOptimal)
    throw std::invalid_argument("dreserve_dq: needs an optimal (uncapped) LP");
  WholeBodyLp wb(model_, limits_);
  Kinematics kin;
  const bool trot = popcount4(stance) < 4;
  RowMask mask;
  lp::LpProblem prob;
  wb.prepare(q, support.robot_point, trot, kin);
  wb.build(kin, task, support, stance, trot, spec, mask, prob);
  if (prob.num_col() != pair.x.size() || prob.num_row() != pair.y.size())
    throw std::invalid_argument("dreserve_dq: pair does not match the LP");
  // Active row bound per row, chosen by the sign of its dual (y > 0: lower, y < 0: upper).
  auto lagrangian = [&](const lp::LpProblem& P) {
    double L = P.c.dot(pair.x);
    for (int r = 0; r < P.num_row(); ++r) {
      const double y = pair.y[r];
      if (y == 0.0) continue;
      const double bound = y > 0 ? P.row_lo[r] : P.row_hi[r];
      L -= y * (P.A.row(r).dot(pair.x) - bound);
    }
    return L;
  };
  Eigen::VectorXd grad(model_.nv);
  Eigen::VectorXd dq = Eigen::VectorXd::Zero(model_.nv), qp(model_.nq), qm(model_.nq);
  for (int k = 0; k < model_.nv; ++k) {
    dq.setZero();
    dq[k] = h;
    pinocchio::integrate(model_, q, dq, qp);
    pinocchio::integrate(model_, q, -dq, qm);
    wb.prepare(qp, support.robot_point, trot, kin);
    wb.build(kin, task, support, stance, trot, spec, mask, prob);
    const double Lp = lagrangian(prob);
    wb.prepare(qm, support.robot_point, trot, kin);
    wb.build(kin, task, support, stance, trot, spec, mask, prob);
    const double Lm = lagrangian(prob);
    // The LP minimises −t + ε‖·‖₁: the reserve moves opposite to the value.
    grad[k] = -(Lp - Lm) / (2.0 * h);
  }
  return grad;
}

}  // namespace ctcs::capability
