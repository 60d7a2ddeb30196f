#include "ctcs/capability/evaluator.hpp"

#include <atomic>
#include <memory>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/multibody/joint/joint-free-flyer.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include "ctcs/common/parallel.hpp"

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
  RowSource rows;           // of `problem`'s build
  RowMask mask;             // idem
  Eigen::VectorXd a_t;      // scratch of retarget
  lp::LpResult result;
  // Warm starts. T1 starts from the previous candidate's T1 basis (same shape, new data).
  // Every directional LP of a phase starts from that phase's T1 vertex, t = 0 (feasible for
  // all of them): the wrench LPs from T1's basis itself, the reach and mobility LPs from
  // its image in their shape (map_static_basis), made once per shape and phase.
  lp::Basis t1_prev;           // the last optimal T1 basis, any candidate (empty: none yet)
  lp::Basis t1;                // this phase's optimal T1 basis, t at its lower bound
  RowSource t1_rows;           // its row sources
  std::array<lp::Basis, 3> start;     // per shape: this phase's start basis
  std::array<bool, 3> have_start{false, false, false};
};

/// L = cᵀx − Σ_r y_r (A_r x − b_r), the active bound of row r chosen by the sign of its dual
/// (y > 0: lower, y < 0: upper): the LP's Lagrangian at a fixed primal–dual pair. With a_t,
/// the Lagrangian of an LP that shares P's rows and differs only in its t column (the last
/// column), which is a_t instead of P's.
double lagrangian(const lp::LpProblem& P, const Eigen::VectorXd& x, const Eigen::VectorXd& y,
                  const Eigen::VectorXd* a_t = nullptr) {
  const int t = P.num_col() - 1;
  double L = P.c.dot(x);
  for (int r = 0; r < P.num_row(); ++r) {
    const double yr = y[r];
    if (yr == 0.0) continue;
    const double bound = yr > 0 ? P.row_lo[r] : P.row_hi[r];
    const double ax = a_t ? P.A.row(r).head(t).dot(x.head(t)) + (*a_t)[r] * x[t]
                          : P.A.row(r).dot(x);
    L -= yr * (ax - bound);
  }
  return L;
}

}  // namespace

Evaluator::Evaluator(const std::string& urdf_path, const LpLimits& limits)
    : limits_(limits), lps_stick_(lp_set(false)), lps_walk_(lp_set(true)) {
  pinocchio::urdf::buildModel(urdf_path, pinocchio::JointModelFreeFlyer(), model_);
  WholeBodyLp probe(model_, limits_);  // validates the model (frames, joints)
}

BatchResult Evaluator::evaluate(const BatchRequest& req) const { return evaluate_impl(req, nullptr); }

BatchResult Evaluator::evaluate_impl(const BatchRequest& req, const OnOptimal* on_optimal) const {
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
  out.phase1_iterations.assign(total, 0);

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
        // Shape of the LP assembled in w.problem for this candidate and phase (-1: none). T1
        // and the wrench LPs share every row and column but t's, and so do the reach LPs:
        // each of those after the first of its shape is retargeted, not rebuilt.
        int built = -1;
        w.have_start.fill(false);
        for (int l = 0; l < out.num_lps; ++l) {
          const LpSpec& spec = specs[l];
          const size_t idx = (static_cast<size_t>(i) * out.num_phases + p) * out.num_lps + l;
          if (l > 0 && (req.screen_only ||
                        out.status[(static_cast<size_t>(i) * out.num_phases + p) * out.num_lps] !=
                            static_cast<std::int8_t>(EvalStatus::kOptimal)))
            break;
          const int sh = static_cast<int>(spec.shape());
          if (built == sh && spec.kind != LpKind::kMobility) {
            if (!w.wb.retarget(w.kin, req.task, spec, w.rows, w.problem, w.a_t)) {
              out.status[idx] = static_cast<std::int8_t>(EvalStatus::kInvalidData);
              continue;
            }
          } else {
            built = -1;
            w.mask = RowMask{};
            const AssemblyStatus as =
                w.wb.build(w.kin, req.task, sup, stance, trot, spec, w.mask, w.problem, &w.rows);
            if (as != AssemblyStatus::kOk) {
              out.status[idx] = static_cast<std::int8_t>(EvalStatus::kInfeasibleAtAssembly);
              continue;
            }
            if (!lp::validate(w.problem.view()).empty()) {
              out.status[idx] = static_cast<std::int8_t>(EvalStatus::kInvalidData);
              continue;
            }
            built = sh;
          }
          const int n = w.problem.num_col(), m = w.problem.num_row();
          const lp::Basis* warm = nullptr;
          if (l == 0) {
            if (static_cast<int>(w.t1_prev.col_status.size()) == n &&
                static_cast<int>(w.t1_prev.row_status.size()) == m)
              warm = &w.t1_prev;
          } else {
            if (!w.have_start[sh]) {  // T1 was optimal: its vertex starts this shape
              map_static_basis(w.t1_rows, w.t1, w.rows, w.problem, w.start[sh]);
              w.have_start[sh] = true;
            }
            warm = &w.start[sh];
          }
          w.solver.solve(w.problem.view(), warm, w.result);
          ++my_solves;
          const double t = w.result.x.size() ? w.result.x[n - 1] : 0.0;
          const double tmax = w.wb.t_max(req.task, spec);
          const EvalStatus st = from_lp(w.result, t, tmax, spec.kind != LpKind::kFeasibility);
          out.status[idx] = static_cast<std::int8_t>(st);
          out.value[idx] = (st == EvalStatus::kOptimal || st == EvalStatus::kCapped) ? t : 0.0;
          out.margin[idx] = w.result.margin;
          out.iterations[idx] = w.result.iterations;
          out.phase1_iterations[idx] = w.result.phase1_iterations;
          if (on_optimal && l > 0 && st == EvalStatus::kOptimal)
            (*on_optimal)(i, p, l, w.mask, w.result, w.problem);
          if (l == 0 && w.result.status == lp::LpStatus::kOptimal) {
            w.t1_prev = w.result.basis;
            w.t1 = w.result.basis;
            w.t1.col_status[n - 1] = lp::BasisStatus::kLower;  // t = 0, free to grow
            w.t1_rows = w.rows;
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
  pair.primal_margin = r.primal_margin;
  pair.dual_margin = r.dual_margin;
  pair.basis = r.basis;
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
  Eigen::VectorXd grad(model_.nv);
  Eigen::VectorXd dq = Eigen::VectorXd::Zero(model_.nv), qp(model_.nq), qm(model_.nq);
  for (int k = 0; k < model_.nv; ++k) {
    dq.setZero();
    dq[k] = h;
    pinocchio::integrate(model_, q, dq, qp);
    pinocchio::integrate(model_, q, -dq, qm);
    wb.prepare(qp, support.robot_point, trot, kin);
    wb.build(kin, task, support, stance, trot, spec, mask, prob);
    const double Lp = lagrangian(prob, pair.x, pair.y);
    wb.prepare(qm, support.robot_point, trot, kin);
    wb.build(kin, task, support, stance, trot, spec, mask, prob);
    const double Lm = lagrangian(prob, pair.x, pair.y);
    // The LP minimises −t + ε‖·‖₁: the reserve moves opposite to the value.
    grad[k] = -(Lp - Lm) / (2.0 * h);
  }
  return grad;
}

Evaluator::GradientResult Evaluator::gradients(
    const BatchRequest& req,
    const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>& Y, int n_theta,
    double h) const {
  const int N = static_cast<int>(req.q.rows()), nv = model_.nv;
  if (Y.rows() != N || Y.cols() != nv * n_theta)
    throw std::invalid_argument("gradients: Y must be (N, nv * n_theta)");
  if (!Y.allFinite()) throw std::invalid_argument("gradients: Y has NaN or inf");
  GradientResult out;
  out.n_theta = n_theta;
  // One exact evaluation (statuses, values) that also keeps the optimal pair of every
  // optimal directional LP and its Lagrangian at q (the problem just solved).
  struct Item {
    int p, l;
    unsigned stance;
    bool trot;
    RowMask mask;
    Eigen::VectorXd x, y;
    double L0;  ///< Lagrangian at q
  };
  std::vector<std::vector<Item>> items_of(N);  // one writer per candidate (its worker)
  const OnOptimal keep = [&](int i, int p, int l, const RowMask& mask, const lp::LpResult& r,
                             const lp::LpProblem& prob) {
    const unsigned stance = req.phases[p];
    items_of[i].push_back(Item{p, l, stance, popcount4(stance) < 4, mask, r.x, r.y,
                               lagrangian(prob, r.x, r.y)});
  };
  out.exact = evaluate_impl(req, &keep);  // validates the request
  const int P = out.exact.num_phases, L = out.exact.num_lps;
  out.grad.assign(static_cast<size_t>(N) * P * L * n_theta, 0.0);
  const auto& specs = lps(req.task.walking);
  bool any_trot = false;
  for (unsigned s : req.phases) any_trot = any_trot || popcount4(s) < 4;

  // LPs of one phase and shape (wrench, reach) share their assembled rows except the t
  // column, so at each perturbed q one build per (phase, shape) serves them all: the others'
  // t columns come from t_column (RowSource). Mobility LPs are built one by one.
  struct GradState {
    GradState(const pinocchio::Model& m, const LpLimits& l) : wb(m, l) {}
    WholeBodyLp wb;
    Kinematics kin;
  };
  common::parallel_for_with_state(
      N, req.threads, [&] { return std::make_unique<GradState>(model_, limits_); },
               [&](int i, GradState& st) {
    WholeBodyLp& wb = st.wb;
    Kinematics& kin = st.kin;
    const Eigen::VectorXd q = req.q.row(i).transpose();
    const SupportData& sup = req.supports[i];
    std::vector<Item>& items = items_of[i];
    const size_t n_items = items.size();
    // Lead of each item: the first earlier item of the same phase and shape (wrench, reach)
    // with the same frozen row set.
    std::vector<int> lead(n_items, -1);
    for (size_t j = 0; j < n_items; ++j) {
      const LpShape sh = specs[items[j].l].shape();
      if (sh == LpShape::kMobility) continue;
      for (size_t a = 0; a < j; ++a)
        if (lead[a] < 0 && items[a].p == items[j].p && specs[items[a].l].shape() == sh &&
            items[a].mask.position_rows == items[j].mask.position_rows) {
          lead[j] = static_cast<int>(a);
          break;
        }
    }
    std::vector<lp::LpProblem> prob(n_items);
    std::vector<RowSource> rows(n_items);
    Eigen::VectorXd dq(nv), qp(model_.nq), a_t;
    std::vector<double> Lp(n_items);
    for (int k = 0; k < n_theta; ++k) {
      for (int a = 0; a < nv; ++a) dq[a] = Y(i, a * n_theta + k);
      const double scale = std::max(1.0, dq.norm());
      const double hk = h / scale;
      pinocchio::integrate(model_, q, hk * dq, qp);
      wb.prepare(qp, sup.robot_point, any_trot, kin);
      for (size_t j = 0; j < n_items; ++j) {
        auto& it = items[j];
        if (lead[j] < 0) {
          wb.build(kin, req.task, sup, it.stance, it.trot, specs[it.l], it.mask, prob[j], &rows[j]);
          Lp[j] = lagrangian(prob[j], it.x, it.y);
        } else {
          const int a = lead[j];
          wb.t_column(kin, req.task, specs[it.l], rows[a], a_t);
          Lp[j] = lagrangian(prob[a], it.x, it.y, &a_t);
        }
      }
      for (size_t j = 0; j < n_items; ++j) {
        const auto& it = items[j];
        const size_t g = ((static_cast<size_t>(i) * P + it.p) * L + it.l) * n_theta + k;
        out.grad[g] = -(Lp[j] - it.L0) / hk;
      }
    }
  });
  return out;
}

std::vector<double> Evaluator::support_jacobians(
    const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>& q,
    const std::vector<int>& robot_point, int threads) const {
  const int N = static_cast<int>(q.rows()), nv = model_.nv;
  if (q.cols() != model_.nq || static_cast<int>(robot_point.size()) != N)
    throw std::invalid_argument("support_jacobians: q (N, nq) and robot_point (N,)");
  std::vector<double> out(static_cast<size_t>(N) * 3 * nv);
  common::parallel_for_with_state(
      N, threads, [&] { return std::make_unique<WholeBodyLp>(model_, limits_); },
               [&](int i, WholeBodyLp& wb) {
    const Eigen::Matrix<double, 3, Eigen::Dynamic> J = wb.support_jacobian(q.row(i).transpose(),
                                                                         robot_point[i]);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < nv; ++c) out[(static_cast<size_t>(i) * 3 + r) * nv + c] = J(r, c);
  });
  return out;
}

}  // namespace ctcs::capability
