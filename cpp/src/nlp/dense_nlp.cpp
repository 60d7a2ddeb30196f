#include "ctcs/nlp/dense_nlp.hpp"
#include "ctcs/nlp/ipopt_lock.hpp"

#include <stdexcept>

#include <coin/IpIpoptApplication.hpp>
#include <coin/IpSolveStatistics.hpp>
#include <coin/IpTNLP.hpp>

namespace ctcs::nlp {

std::mutex& ipopt_mutex() {
  static std::mutex m;
  return m;
}

const char* to_string(NlpStatus s) {
  switch (s) {
    case NlpStatus::kSolved: return "solved";
    case NlpStatus::kAcceptable: return "acceptable";
    case NlpStatus::kInfeasible: return "infeasible";
    case NlpStatus::kIterationLimit: return "iteration_limit";
    case NlpStatus::kTimeLimit: return "time_limit";
    case NlpStatus::kError: return "error";
  }
  return "error";
}

namespace {

using Ipopt::Index;
using Ipopt::Number;

class DenseTnlp : public Ipopt::TNLP {
 public:
  DenseTnlp(const DenseNlp& p, NlpResult& out)
      : p_(p), out_(out), x_(p.n), tmp_n_(p.n), tmp_m_(p.m), jac_(p.m, p.n), hess_(p.n, p.n),
        lam_(p.m) {}

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac, Index& nnz_h,
                    IndexStyleEnum& style) override {
    n = p_.n;
    m = p_.m;
    nnz_jac = p_.n * p_.m;
    nnz_h = p_.n * (p_.n + 1) / 2;
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Index n, Number* xl, Number* xu, Index m, Number* gl,
                       Number* gu) override {
    for (Index i = 0; i < n; ++i) { xl[i] = p_.x_l[i]; xu[i] = p_.x_u[i]; }
    for (Index j = 0; j < m; ++j) { gl[j] = p_.g_l[j]; gu[j] = p_.g_u[j]; }
    return true;
  }
  bool get_starting_point(Index n, bool init_x, Number* x, bool, Number*, Number*, Index, bool,
                          Number*) override {
    if (init_x) for (Index i = 0; i < n; ++i) x[i] = p_.x0[i];
    return true;
  }
  bool eval_f(Index n, const Number* x, bool, Number& f) override {
    load(n, x);
    f = p_.f(x_);
    return true;
  }
  bool eval_grad_f(Index n, const Number* x, bool, Number* gf) override {
    load(n, x);
    p_.grad_f(x_, tmp_n_);
    for (Index i = 0; i < n; ++i) gf[i] = tmp_n_[i];
    return true;
  }
  bool eval_g(Index n, const Number* x, bool, Index m, Number* g) override {
    load(n, x);
    p_.g(x_, tmp_m_);
    for (Index j = 0; j < m; ++j) g[j] = tmp_m_[j];
    return true;
  }
  bool eval_jac_g(Index n, const Number* x, bool, Index m, Index, Index* irow, Index* jcol,
                  Number* values) override {
    if (values == nullptr) {
      Index k = 0;
      for (Index j = 0; j < m; ++j)
        for (Index i = 0; i < n; ++i) { irow[k] = j; jcol[k] = i; ++k; }
      return true;
    }
    load(n, x);
    p_.jac_g(x_, jac_);
    Index k = 0;
    for (Index j = 0; j < m; ++j)
      for (Index i = 0; i < n; ++i) values[k++] = jac_(j, i);
    return true;
  }
  bool eval_h(Index n, const Number* x, bool, Number sigma, Index m, const Number* lambda, bool,
              Index, Index* irow, Index* jcol, Number* values) override {
    if (!p_.hess_lagrangian) return false;
    if (values == nullptr) {
      Index k = 0;
      for (Index r = 0; r < n; ++r)
        for (Index c = 0; c <= r; ++c) { irow[k] = r; jcol[k] = c; ++k; }
      return true;
    }
    load(n, x);
    for (Index j = 0; j < m; ++j) lam_[j] = lambda[j];
    p_.hess_lagrangian(x_, sigma, lam_, hess_);
    Index k = 0;
    for (Index r = 0; r < n; ++r)
      for (Index c = 0; c <= r; ++c) values[k++] = hess_(r, c);
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn status, Index n, const Number* x, const Number* zl,
                         const Number* zu, Index m, const Number*, const Number* lambda,
                         Number obj, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    out_.x = Eigen::Map<const Eigen::VectorXd>(x, n);
    out_.z_l = Eigen::Map<const Eigen::VectorXd>(zl, n);
    out_.z_u = Eigen::Map<const Eigen::VectorXd>(zu, n);
    out_.lambda = Eigen::Map<const Eigen::VectorXd>(lambda, m);
    out_.objective = obj;
    switch (status) {
      case Ipopt::SUCCESS: out_.status = NlpStatus::kSolved; break;
      case Ipopt::STOP_AT_ACCEPTABLE_POINT: out_.status = NlpStatus::kAcceptable; break;
      case Ipopt::LOCAL_INFEASIBILITY: out_.status = NlpStatus::kInfeasible; break;
      case Ipopt::MAXITER_EXCEEDED: out_.status = NlpStatus::kIterationLimit; break;
      case Ipopt::CPUTIME_EXCEEDED: out_.status = NlpStatus::kTimeLimit; break;
      default: out_.status = NlpStatus::kError; break;
    }
  }

 private:
  void load(Index n, const Number* x) { for (Index i = 0; i < n; ++i) x_[i] = x[i]; }

  const DenseNlp& p_;
  NlpResult& out_;
  Eigen::VectorXd x_, tmp_n_, tmp_m_;
  Eigen::MatrixXd jac_, hess_;
  Eigen::VectorXd lam_;
};

void validate(const DenseNlp& p) {
  if (p.n <= 0 || p.m < 0) throw std::invalid_argument("NLP: n must be > 0 and m >= 0");
  if (!p.f || !p.grad_f || (p.m > 0 && (!p.g || !p.jac_g)))
    throw std::invalid_argument("NLP: missing callback");
  if (p.x_l.size() != p.n || p.x_u.size() != p.n || p.x0.size() != p.n)
    throw std::invalid_argument("NLP: x bounds / x0 must have size n");
  if (p.g_l.size() != p.m || p.g_u.size() != p.m)
    throw std::invalid_argument("NLP: g bounds must have size m");
  if (!p.x0.allFinite()) throw std::invalid_argument("NLP: x0 has NaN or inf");
  if ((p.x_l.array() > p.x_u.array()).any() || (p.g_l.array() > p.g_u.array()).any())
    throw std::invalid_argument("NLP: a lower bound exceeds its upper bound");
}

}  // namespace

NlpResult solve(const DenseNlp& problem, const IpoptSettings& settings) {
  validate(problem);
  NlpResult result;
  Ipopt::SmartPtr<Ipopt::TNLP> tnlp = new DenseTnlp(problem, result);
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  app->Options()->SetStringValue("sb", "yes");
  app->Options()->SetIntegerValue("print_level", settings.print_level);
  app->Options()->SetNumericValue("tol", settings.tol);
  app->Options()->SetIntegerValue("max_iter", settings.max_iter);
  app->Options()->SetNumericValue("max_cpu_time", settings.max_cpu_time_s);
  if (!problem.hess_lagrangian)
    app->Options()->SetStringValue("hessian_approximation", "limited-memory");
  if (app->Initialize() != Ipopt::Solve_Succeeded) throw std::runtime_error("Ipopt init failed");
  Ipopt::ApplicationReturnStatus rc;
  {
    std::lock_guard<std::mutex> lock(ipopt_mutex());
    rc = app->OptimizeTNLP(tnlp);
  }
  if (rc == Ipopt::Infeasible_Problem_Detected) result.status = NlpStatus::kInfeasible;
  Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = app->Statistics();
  result.iterations = Ipopt::IsValid(stats) ? stats->IterationCount() : -1;
  return result;
}

DenseNlp hs071() {
  DenseNlp p;
  p.n = 4;
  p.m = 2;
  p.f = [](const Eigen::VectorXd& x) { return x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]; };
  p.grad_f = [](const Eigen::VectorXd& x, Eigen::VectorXd& g) {
    g.resize(4);
    g[0] = x[0] * x[3] + x[3] * (x[0] + x[1] + x[2]);
    g[1] = x[0] * x[3];
    g[2] = x[0] * x[3] + 1.0;
    g[3] = x[0] * (x[0] + x[1] + x[2]);
  };
  p.g = [](const Eigen::VectorXd& x, Eigen::VectorXd& g) {
    g.resize(2);
    g[0] = x[0] * x[1] * x[2] * x[3];
    g[1] = x.squaredNorm();
  };
  p.jac_g = [](const Eigen::VectorXd& x, Eigen::MatrixXd& J) {
    J.resize(2, 4);
    J << x[1] * x[2] * x[3], x[0] * x[2] * x[3], x[0] * x[1] * x[3], x[0] * x[1] * x[2],
        2 * x[0], 2 * x[1], 2 * x[2], 2 * x[3];
  };
  p.hess_lagrangian = [](const Eigen::VectorXd& x, double s, const Eigen::VectorXd& l,
                         Eigen::MatrixXd& H) {
    H.setZero(4, 4);
    H(0, 0) = s * 2 * x[3] + l[1] * 2;
    H(1, 0) = s * x[3] + l[0] * x[2] * x[3];
    H(1, 1) = l[1] * 2;
    H(2, 0) = s * x[3] + l[0] * x[1] * x[3];
    H(2, 1) = l[0] * x[0] * x[3];
    H(2, 2) = l[1] * 2;
    H(3, 0) = s * (2 * x[0] + x[1] + x[2]) + l[0] * x[1] * x[2];
    H(3, 1) = s * x[0] + l[0] * x[0] * x[2];
    H(3, 2) = s * x[0] + l[0] * x[0] * x[1];
    H(3, 3) = l[1] * 2;
    H = H.selfadjointView<Eigen::Lower>();
  };
  p.x_l = Eigen::VectorXd::Constant(4, 1.0);
  p.x_u = Eigen::VectorXd::Constant(4, 5.0);
  p.g_l = Eigen::Vector2d(25.0, 40.0);
  p.g_u = Eigen::Vector2d(2e19, 40.0);
  p.x0 = Eigen::Vector4d(1.0, 5.0, 5.0, 1.0);
  return p;
}

}  // namespace ctcs::nlp
