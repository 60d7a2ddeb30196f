// Bindings of the exact capability evaluation (cpp/include/ctcs/capability/).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "ctcs/capability/evaluator.hpp"

namespace py = pybind11;

namespace ctcs::bindings {

namespace {

using capability::LpKind;
using capability::LpLimits;
using capability::LpSpec;
using capability::SupportData;
using capability::TaskData;

template <typename T>
py::array_t<T> as_array(std::vector<T>&& v, std::vector<py::ssize_t> shape) {
  auto* heap = new std::vector<T>(std::move(v));
  py::capsule owner(heap, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>(shape, heap->data(), owner);
}

TaskData make_task(bool walking, const Eigen::VectorXd& wrench, const Eigen::Vector3d& v_b,
                   const Eigen::Matrix3d& R_T, double ell_w_m, double tau_s) {
  if (wrench.size() != 6) throw std::invalid_argument("ee_wrench must have 6 entries");
  if (!wrench.allFinite() || !v_b.allFinite() || !R_T.allFinite())
    throw std::invalid_argument("task contains NaN or inf");
  if (!(ell_w_m > 0) || !(tau_s > 0)) throw std::invalid_argument("ell_w_m and tau_s must be > 0");
  if (walking && v_b.norm() == 0.0) throw std::invalid_argument("walking needs a base velocity");
  TaskData t;
  t.walking = walking;
  t.ee_wrench = wrench;
  t.base_velocity = v_b;
  t.R_T = R_T;
  t.ell_w_m = ell_w_m;
  t.tau_s = tau_s;
  return t;
}

std::vector<SupportData> make_supports(
    const Eigen::Ref<const Eigen::VectorXi>& robot_point,
    const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>& normal,
    const Eigen::Ref<const Eigen::VectorXd>& mu_s, const Eigen::Ref<const Eigen::VectorXd>& mu_k,
    const Eigen::Ref<const Eigen::Matrix<bool, Eigen::Dynamic, 1>>& present) {
  const auto N = robot_point.size();
  if (normal.rows() != N || mu_s.size() != N || mu_k.size() != N || present.size() != N)
    throw std::invalid_argument("support arrays must all have N rows");
  std::vector<SupportData> out(N);
  for (Eigen::Index i = 0; i < N; ++i) {
    if (robot_point[i] < 0 || robot_point[i] > 1)
      throw std::invalid_argument("robot_point must be 0 (plate_face) or 1 (plate_edge)");
    out[i].present = present[i];
    out[i].robot_point = robot_point[i];
    out[i].normal = normal.row(i).transpose();
    if (std::abs(out[i].normal.norm() - 1.0) > 1e-9)
      throw std::invalid_argument("support normals must be unit vectors");
    out[i].mu_static = mu_s[i];
    out[i].mu_kinetic = mu_k[i];
  }
  return out;
}

LpSpec make_spec(int kind, int axis, int sign) {
  if (kind < 0 || kind > 3) throw std::invalid_argument("kind must be 0..3");
  if (sign != 1 && sign != -1) throw std::invalid_argument("sign must be ±1");
  LpSpec s{static_cast<LpKind>(kind), axis, sign};
  const int max_axis = s.kind == LpKind::kWrench ? 5 : s.kind == LpKind::kReach ? 2 : 0;
  if (axis < 0 || axis > max_axis) throw std::invalid_argument("axis out of range for kind");
  return s;
}

}  // namespace

void bind_capability(py::module_& m) {
  auto cap = m.def_submodule("capability", "Whole-body LPs and their exact evaluation (SPEC §5)");

  py::class_<LpLimits>(cap, "LpLimits")
      .def(py::init<>())
      .def_readwrite("ground_mu", &LpLimits::ground_mu)
      .def_readwrite("foot_force_min_N", &LpLimits::foot_force_min_N)
      .def_readwrite("foot_force_max_N", &LpLimits::foot_force_max_N)
      .def_readwrite("support_force_max_N", &LpLimits::support_force_max_N)
      .def_readwrite("base_lin_accel_max_mps2", &LpLimits::base_lin_accel_max_mps2)
      .def_readwrite("base_ang_accel_max_radps2", &LpLimits::base_ang_accel_max_radps2)
      .def_readwrite("epsilon_per_N", &LpLimits::epsilon_per_N)
      .def_readwrite("epsilon_velocity", &LpLimits::epsilon_velocity)
      .def_readwrite("epsilon_accel", &LpLimits::epsilon_accel)
      .def_readwrite("rhs_perturbation_N", &LpLimits::rhs_perturbation_N)
      .def_readwrite("t_max_wrench_N", &LpLimits::t_max_wrench_N)
      .def_readwrite("t_max_reach_m", &LpLimits::t_max_reach_m)
      .def_readwrite("t_max_mobility_mps", &LpLimits::t_max_mobility_mps);

  py::class_<capability::Evaluator>(cap, "Evaluator")
      .def(py::init<const std::string&, const LpLimits&>(), py::arg("urdf_path"), py::arg("limits"))
      .def(
          "lp_specs",
          [](const capability::Evaluator& e, bool walking) {
            std::vector<std::tuple<int, int, int>> out;
            for (const auto& s : e.lps(walking))
              out.emplace_back(static_cast<int>(s.kind), s.axis, s.sign);
            return out;
          },
          py::arg("walking"), "[(kind, axis, sign)] in evaluation order; kind 0 T1, 1 wrench, 2 reach, 3 mobility")
      .def(
          "evaluate",
          [](const capability::Evaluator& e,
             const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>& q,
             const Eigen::Ref<const Eigen::VectorXi>& robot_point,
             const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>& normal,
             const Eigen::Ref<const Eigen::VectorXd>& mu_s, const Eigen::Ref<const Eigen::VectorXd>& mu_k,
             const Eigen::Ref<const Eigen::Matrix<bool, Eigen::Dynamic, 1>>& present, bool walking,
             const Eigen::VectorXd& wrench, const Eigen::Vector3d& v_b, const Eigen::Matrix3d& R_T,
             double ell_w_m, double tau_s, const std::vector<unsigned>& phases, bool screen_only,
             int threads) {
            capability::BatchRequest req;
            req.q = q;
            req.supports = make_supports(robot_point, normal, mu_s, mu_k, present);
            req.task = make_task(walking, wrench, v_b, R_T, ell_w_m, tau_s);
            req.phases = phases;
            req.screen_only = screen_only;
            req.threads = threads;
            capability::BatchResult r;
            {
              py::gil_scoped_release release;
              r = e.evaluate(req);
            }
            const std::vector<py::ssize_t> shape{r.num_candidates, r.num_phases, r.num_lps};
            py::dict d;
            d["status"] = as_array(std::move(r.status), shape);
            d["value"] = as_array(std::move(r.value), shape);
            d["margin"] = as_array(std::move(r.margin), shape);
            d["iterations"] = as_array(std::move(r.iterations), shape);
            d["phase1_iterations"] = as_array(std::move(r.phase1_iterations), shape);
            d["lp_solves"] = r.lp_solves;
            d["seconds"] = r.seconds;
            return d;
          },
          py::arg("q"), py::arg("robot_point"), py::arg("normal"), py::arg("mu_static"),
          py::arg("mu_kinetic"), py::arg("present"), py::arg("walking"), py::arg("ee_wrench"),
          py::arg("base_velocity"), py::arg("R_T"), py::arg("ell_w_m"), py::arg("tau_s"),
          py::arg("phases"), py::arg("screen_only") = false, py::arg("threads") = 2,
          "Exact evaluation of N candidates: arrays (N, phases, LPs) of status, reserve t, margin, "
          "iterations, phase-1 iterations (GIL released, multi-threaded)")
      .def(
          "gradients",
          [](const capability::Evaluator& e,
             const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>& q,
             const Eigen::Ref<const Eigen::VectorXi>& robot_point,
             const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>& normal,
             const Eigen::Ref<const Eigen::VectorXd>& mu_s, const Eigen::Ref<const Eigen::VectorXd>& mu_k,
             const Eigen::Ref<const Eigen::Matrix<bool, Eigen::Dynamic, 1>>& present, bool walking,
             const Eigen::VectorXd& wrench, const Eigen::Vector3d& v_b, const Eigen::Matrix3d& R_T,
             double ell_w_m, double tau_s, const std::vector<unsigned>& phases,
             const py::array_t<double, py::array::c_style | py::array::forcecast>& Y, int threads) {
            if (Y.ndim() != 3 || Y.shape(0) != q.rows() || Y.shape(1) != e.model().nv)
              throw std::invalid_argument("Y must have shape (N, nv, n_theta)");
            const int N = static_cast<int>(Y.shape(0)), nv = static_cast<int>(Y.shape(1)),
                      nt = static_cast<int>(Y.shape(2));
            Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> Ym =
                Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
                    Y.data(), N, nv * nt);
            capability::BatchRequest req;
            req.q = q;
            req.supports = make_supports(robot_point, normal, mu_s, mu_k, present);
            req.task = make_task(walking, wrench, v_b, R_T, ell_w_m, tau_s);
            req.phases = phases;
            req.threads = threads;
            capability::Evaluator::GradientResult r;
            {
              py::gil_scoped_release release;
              r = e.gradients(req, Ym, nt);
            }
            const py::ssize_t P = r.exact.num_phases, L = r.exact.num_lps;
            const std::vector<py::ssize_t> shape{N, P, L};
            py::dict d;
            d["status"] = as_array(std::move(r.exact.status), shape);
            d["value"] = as_array(std::move(r.exact.value), shape);
            d["margin"] = as_array(std::move(r.exact.margin), shape);
            d["iterations"] = as_array(std::move(r.exact.iterations), shape);
            d["grad"] = as_array(std::move(r.grad), {N, P, L, nt});
            d["lp_solves"] = r.exact.lp_solves;
            return d;
          },
          py::arg("q"), py::arg("robot_point"), py::arg("normal"), py::arg("mu_static"),
          py::arg("mu_kinetic"), py::arg("present"), py::arg("walking"), py::arg("ee_wrench"),
          py::arg("base_velocity"), py::arg("R_T"), py::arg("ell_w_m"), py::arg("tau_s"),
          py::arg("phases"), py::arg("Y"), py::arg("threads") = 2,
          "Exact evaluation plus d(reserve)/dθ (N, P, L, nθ) along the columns of Y (N, nv, nθ)")
      .def(
          "support_jacobians",
          [](const capability::Evaluator& e,
             const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>& q,
             const std::vector<int>& robot_point, int threads) {
            std::vector<double> J;
            {
              py::gil_scoped_release release;
              J = e.support_jacobians(q, robot_point, threads);
            }
            return as_array(std::move(J), {q.rows(), 3, e.model().nv});
          },
          py::arg("q"), py::arg("robot_point"), py::arg("threads") = 2,
          "Support-point Jacobians (N, 3, nv), LOCAL_WORLD_ALIGNED")
      .def(
          "solve_one",
          [](const capability::Evaluator& e, const Eigen::VectorXd& q, int robot_point,
             const Eigen::Vector3d& normal, double mu_s, double mu_k, bool present, bool walking,
             const Eigen::VectorXd& wrench, const Eigen::Vector3d& v_b, const Eigen::Matrix3d& R_T,
             double ell_w_m, double tau_s, unsigned stance, int kind, int axis, int sign) {
            SupportData s;
            s.present = present;
            s.robot_point = robot_point;
            s.normal = normal;
            if (!normal.allFinite() || std::abs(normal.norm() - 1.0) > 1e-9)
              throw std::invalid_argument("support normal must be a unit vector");
            if (robot_point < 0 || robot_point > 1)
              throw std::invalid_argument("robot_point must be 0 (plate_face) or 1 (plate_edge)");
            s.mu_static = mu_s;
            s.mu_kinetic = mu_k;
            const auto task = make_task(walking, wrench, v_b, R_T, ell_w_m, tau_s);
            const auto pair = e.solve_one(q, s, task, stance, make_spec(kind, axis, sign));
            const auto grad = pair.status == capability::EvalStatus::kOptimal
                                  ? e.dreserve_dq(q, s, task, stance, make_spec(kind, axis, sign), pair)
                                  : Eigen::VectorXd();
            py::dict d;
            d["status"] = static_cast<int>(pair.status);
            d["value"] = pair.value;
            d["margin"] = pair.margin;
            d["primal_margin"] = pair.primal_margin;
            d["dual_margin"] = pair.dual_margin;
            std::vector<int> cs, rs;
            for (auto b : pair.basis.col_status) cs.push_back(static_cast<int>(b));
            for (auto b : pair.basis.row_status) rs.push_back(static_cast<int>(b));
            d["col_status"] = cs;
            d["row_status"] = rs;
            d["x"] = pair.x;
            d["y"] = pair.y;
            d["z"] = pair.z;
            d["c"] = pair.problem.c;
            d["A"] = Eigen::MatrixXd(pair.problem.A);
            d["row_lo"] = pair.problem.row_lo;
            d["row_hi"] = pair.problem.row_hi;
            d["col_lo"] = pair.problem.col_lo;
            d["col_hi"] = pair.problem.col_hi;
            d["dreserve_dq"] = grad;
            return d;
          },
          py::arg("q"), py::arg("robot_point"), py::arg("normal"), py::arg("mu_static"),
          py::arg("mu_kinetic"), py::arg("present"), py::arg("walking"), py::arg("ee_wrench"),
          py::arg("base_velocity"), py::arg("R_T"), py::arg("ell_w_m"), py::arg("tau_s"),
          py::arg("stance"), py::arg("kind"), py::arg("axis"), py::arg("sign"),
          "One LP: its data, primal–dual pair and d(reserve)/dq (nv,) (empty unless optimal)");
}

}  // namespace ctcs::bindings
