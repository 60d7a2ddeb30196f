// ctcs._core.lp: thin bindings of the dense LP kernel (cpp/include/ctcs/lp/dense_lp.hpp).
// Numpy in, numpy out; inputs are validated here (ValueError), solves run without the GIL.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include "ctcs/lp/dense_lp.hpp"

namespace py = pybind11;

namespace ctcs::bindings {

namespace {

using namespace ctcs::lp;
using DArray = py::array_t<double, py::array::c_style | py::array::forcecast>;
using I8Array = py::array_t<std::int8_t, py::array::c_style | py::array::forcecast>;

py::array_t<double> to_numpy(const Eigen::VectorXd& v) {
  py::array_t<double> a(v.size());
  if (v.size()) std::memcpy(a.mutable_data(), v.data(), sizeof(double) * v.size());
  return a;
}

py::array_t<std::int8_t> to_numpy(const std::vector<BasisStatus>& v) {
  py::array_t<std::int8_t> a(static_cast<py::ssize_t>(v.size()));
  for (std::size_t i = 0; i < v.size(); ++i) a.mutable_data()[i] = static_cast<std::int8_t>(v[i]);
  return a;
}

void require(bool ok, const char* msg) {
  if (!ok) throw py::value_error(msg);
}
void require(bool ok, const std::string& msg) {
  if (!ok) throw py::value_error(msg);
}

bool all_finite(const double* a, py::ssize_t count) {
  bool ok = true;
  for (py::ssize_t e = 0; e < count; ++e) ok &= std::isfinite(a[e]);
  return ok;
}

void check_shape(const DArray& a, const char* name, std::initializer_list<py::ssize_t> shape) {
  bool ok = a.ndim() == static_cast<py::ssize_t>(shape.size());
  py::ssize_t d = 0;
  for (auto s : shape) ok = ok && a.shape(d++) == s;
  if (ok) return;
  std::string want = "(";
  for (auto s : shape) want += std::to_string(s) + ",";
  want += ")";
  std::string got = "(";
  for (py::ssize_t k = 0; k < a.ndim(); ++k) got += std::to_string(a.shape(k)) + ",";
  got += ")";
  throw py::value_error(std::string(name) + " must have shape " + want + ", got " + got);
}

Basis basis_from_arrays(const I8Array& col, const I8Array& row, int n, int m) {
  require(col.ndim() == 1 && col.shape(0) == n,
          "basis col_status must have shape (" + std::to_string(n) + ",)");
  require(row.ndim() == 1 && row.shape(0) == m,
          "basis row_status must have shape (" + std::to_string(m) + ",)");
  Basis b;
  b.col_status.resize(n);
  b.row_status.resize(m);
  for (int j = 0; j < n; ++j) {
    const std::int8_t s = col.data()[j];
    require(s >= 0 && s <= 3, "basis col_status values must be in 0..3 (HiGHS numbering)");
    b.col_status[j] = static_cast<BasisStatus>(s);
  }
  for (int i = 0; i < m; ++i) {
    const std::int8_t s = row.data()[i];
    require(s >= 0 && s <= 3, "basis row_status values must be in 0..3 (HiGHS numbering)");
    b.row_status[i] = static_cast<BasisStatus>(s);
  }
  return b;
}

bool basis_from_object(const py::object& obj, int n, int m, Basis& out) {
  if (obj.is_none()) return false;
  if (py::isinstance<Basis>(obj)) {
    out = obj.cast<Basis>();
    require(out.col_status.size() == static_cast<std::size_t>(n) &&
                out.row_status.size() == static_cast<std::size_t>(m),
            "basis has the wrong sizes for this LP");
    return true;
  }
  if (py::isinstance<LpResult>(obj)) return basis_from_object(py::cast(obj.cast<const LpResult&>().basis), n, m, out);
  py::sequence seq = obj.cast<py::sequence>();
  require(seq.size() == 2, "basis must be an LpBasis, an LpResult or a (col_status, row_status) pair");
  out = basis_from_arrays(seq[0].cast<I8Array>(), seq[1].cast<I8Array>(), n, m);
  return true;
}

struct Inputs {
  DArray c, A, row_lo, row_hi, col_lo, col_hi;
  int n = 0, m = 0;
  LpView view() const {
    LpView v;
    v.n = n;
    v.m = m;
    v.c = c.data();
    v.A = A.data();
    v.row_lo = row_lo.data();
    v.row_hi = row_hi.data();
    v.col_lo = col_lo.data();
    v.col_hi = col_hi.data();
    return v;
  }
};

Inputs make_inputs(DArray c, DArray A, DArray row_lo, DArray row_hi, DArray col_lo, DArray col_hi) {
  require(c.ndim() == 1, "c must be 1-D (n,)");
  require(A.ndim() == 2, "A must be 2-D (m, n)");
  Inputs in{c, A, row_lo, row_hi, col_lo, col_hi, static_cast<int>(c.shape(0)),
            static_cast<int>(A.shape(0))};
  check_shape(A, "A", {in.m, in.n});
  check_shape(row_lo, "row_lo", {in.m});
  check_shape(row_hi, "row_hi", {in.m});
  check_shape(col_lo, "col_lo", {in.n});
  check_shape(col_hi, "col_hi", {in.n});
  const std::string err = validate(in.view());
  require(err.empty(), err);
  return in;
}

LpResult run(Solver& solver, const Inputs& in, const py::object& basis) {
  Basis warm;
  const bool has = basis_from_object(basis, in.n, in.m, warm);
  LpResult res;
  {
    py::gil_scoped_release release;
    solver.solve(in.view(), has ? &warm : nullptr, res);
  }
  return res;
}

struct BatchResult {
  py::array status, objective, x, row_activity, y, z, col_status, row_status, iterations, margin;
};

}  // namespace

void bind_lp(py::module_& m) {
  auto lp = m.def_submodule("lp", "Dense LP kernel: min c^T x, row_lo <= A x <= row_hi, col_lo <= x <= col_hi");

  lp.attr("STATUS_NAMES") = py::make_tuple("optimal", "infeasible", "unbounded", "iteration_limit");
  lp.attr("BASIS_LOWER") = 0;
  lp.attr("BASIS_BASIC") = 1;
  lp.attr("BASIS_UPPER") = 2;
  lp.attr("BASIS_ZERO") = 3;

  py::class_<LpSettings>(lp, "LpSettings", "Solver tolerances and limits (defaults in dense_lp.hpp)")
      .def(py::init<>())
      .def_readwrite("primal_tol", &LpSettings::primal_tol)
      .def_readwrite("dual_tol", &LpSettings::dual_tol)
      .def_readwrite("phase1_dual_tol", &LpSettings::phase1_dual_tol)
      .def_readwrite("pivot_tol", &LpSettings::pivot_tol)
      .def_readwrite("max_iterations", &LpSettings::max_iterations)
      .def_readwrite("refactor_interval", &LpSettings::refactor_interval)
      .def_readwrite("degenerate_before_bland", &LpSettings::degenerate_before_bland)
      .def_readwrite("max_warm_swaps", &LpSettings::max_warm_swaps)
      .def_readwrite("crash", &LpSettings::crash)
      .def_readwrite("portable_kernels", &LpSettings::portable_kernels)
      .def_readwrite("lazy_rows_min_rows", &LpSettings::lazy_rows_min_rows);

  py::class_<Basis>(lp, "LpBasis", "Basis statuses, HiGHS numbering: 0 lower, 1 basic, 2 upper, 3 zero")
      .def(py::init([](I8Array col, I8Array row) {
             return basis_from_arrays(col, row, static_cast<int>(col.ndim() == 1 ? col.shape(0) : -1),
                                      static_cast<int>(row.ndim() == 1 ? row.shape(0) : -1));
           }),
           py::arg("col_status"), py::arg("row_status"))
      .def_property_readonly("col_status", [](const Basis& b) { return to_numpy(b.col_status); })
      .def_property_readonly("row_status", [](const Basis& b) { return to_numpy(b.row_status); });

  py::class_<LpResult>(lp, "LpResult", "Result of one LP solve (sign convention: c - A^T y - z = 0)")
      .def_property_readonly("status", [](const LpResult& r) { return to_string(r.status); })
      .def_readonly("objective", &LpResult::objective)
      .def_property_readonly("x", [](const LpResult& r) { return to_numpy(r.x); })
      .def_property_readonly("row_activity", [](const LpResult& r) { return to_numpy(r.row_activity); })
      .def_property_readonly("y", [](const LpResult& r) { return to_numpy(r.y); })
      .def_property_readonly("z", [](const LpResult& r) { return to_numpy(r.z); })
      .def_property_readonly("ray", [](const LpResult& r) { return to_numpy(r.ray); })
      .def_readonly("basis", &LpResult::basis)
      .def_property_readonly("col_status", [](const LpResult& r) { return to_numpy(r.basis.col_status); })
      .def_property_readonly("row_status", [](const LpResult& r) { return to_numpy(r.basis.row_status); })
      .def_readonly("iterations", &LpResult::iterations)
      .def_readonly("phase1_iterations", &LpResult::phase1_iterations)
      .def_readonly("margin", &LpResult::margin)
      .def_readonly("primal_margin", &LpResult::primal_margin)
      .def_readonly("dual_margin", &LpResult::dual_margin)
      .def_readonly("primal_infeasibility", &LpResult::primal_infeasibility)
      .def_readonly("dual_infeasibility", &LpResult::dual_infeasibility)
      .def_readonly("refactorizations", &LpResult::refactorizations)
      .def_readonly("warm_started", &LpResult::warm_started)
      .def("ok", &LpResult::ok)
      .def("__repr__", [](const LpResult& r) {
        return "LpResult(status='" + std::string(to_string(r.status)) +
               "', objective=" + std::to_string(r.objective) +
               ", iterations=" + std::to_string(r.iterations) + ", margin=" + std::to_string(r.margin) + ")";
      });

  py::class_<Solver>(lp, "Solver", "Reusable workspace; keeps its factorisation between warm-started solves")
      .def(py::init<int, int, const LpSettings&>(), py::arg("max_n"), py::arg("max_m"),
           py::arg("settings") = LpSettings{})
      .def_property_readonly("max_n", &Solver::max_n)
      .def_property_readonly("max_m", &Solver::max_m)
      .def_property_readonly("kernel_name", &Solver::kernel_name)
      .def("reset_cache", &Solver::reset_cache)
      .def(
          "solve",
          [](Solver& s, DArray c, DArray A, DArray rl, DArray rh, DArray cl, DArray ch, py::object basis) {
            Inputs in = make_inputs(c, A, rl, rh, cl, ch);
            require(in.n <= s.max_n() && in.m <= s.max_m(), "LP larger than the Solver's capacity");
            return run(s, in, basis);
          },
          py::arg("c"), py::arg("A"), py::arg("row_lo"), py::arg("row_hi"), py::arg("col_lo"),
          py::arg("col_hi"), py::arg("basis") = py::none());

  lp.def(
      "solve",
      [](DArray c, DArray A, DArray rl, DArray rh, DArray cl, DArray ch, py::object basis,
         const LpSettings* settings) {
        Inputs in = make_inputs(c, A, rl, rh, cl, ch);
        Solver s(in.n, in.m, settings ? *settings : LpSettings{});
        return run(s, in, basis);
      },
      py::arg("c"), py::arg("A"), py::arg("row_lo"), py::arg("row_hi"), py::arg("col_lo"),
      py::arg("col_hi"), py::arg("basis") = py::none(), py::arg("settings") = py::none(),
      "Solve min c^T x s.t. row_lo <= A x <= row_hi, col_lo <= x <= col_hi.\n"
      "c: (n,), A: (m, n), row_lo/row_hi: (m,), col_lo/col_hi: (n,); +-inf bounds allowed.\n"
      "basis: optional warm start (LpBasis, LpResult, or (col_status, row_status) int arrays).");

  py::class_<BatchResult>(lp, "BatchResult", "Stacked results, indexed [problem, solve]; solve 0 is the base LP")
      .def_readonly("status", &BatchResult::status, "(P, S) int8 codes into STATUS_NAMES")
      .def_readonly("objective", &BatchResult::objective)
      .def_readonly("x", &BatchResult::x)
      .def_readonly("row_activity", &BatchResult::row_activity)
      .def_readonly("y", &BatchResult::y)
      .def_readonly("z", &BatchResult::z)
      .def_readonly("col_status", &BatchResult::col_status)
      .def_readonly("row_status", &BatchResult::row_status)
      .def_readonly("iterations", &BatchResult::iterations)
      .def_readonly("margin", &BatchResult::margin)
      .def("status_names", [](const BatchResult& r) {
        static const char* names[] = {"optimal", "infeasible", "unbounded", "iteration_limit"};
        auto s = r.status.cast<py::array_t<std::int8_t>>();
        py::list out;
        for (py::ssize_t i = 0; i < s.size(); ++i) out.append(names[s.data()[i]]);
        return out;
      });

  lp.def(
      "solve_batch",
      [](DArray c, DArray A, DArray rl, DArray rh, DArray cl, DArray ch, py::object variant_c,
         int variant_col, py::object variant_col_values, const std::string& warm_start, int threads,
         const LpSettings* settings, bool solutions) {
        require(A.ndim() == 3, "A must be 3-D (P, m, n)");
        const int P = static_cast<int>(A.shape(0)), m = static_cast<int>(A.shape(1)),
                  n = static_cast<int>(A.shape(2));
        check_shape(c, "c", {P, n});
        check_shape(rl, "row_lo", {P, m});
        check_shape(rh, "row_hi", {P, m});
        check_shape(cl, "col_lo", {P, n});
        check_shape(ch, "col_hi", {P, n});
        WarmStart warm;
        if (warm_start == "previous") warm = WarmStart::kPrevious;
        else if (warm_start == "base") warm = WarmStart::kBase;
        else if (warm_start == "none") warm = WarmStart::kNone;
        else throw py::value_error("warm_start must be 'previous', 'base' or 'none'");
        require(threads >= 1, "threads must be >= 1");
        int V = 0;
        DArray vc, vcol;
        const bool has_vc = !variant_c.is_none(), has_vcol = !variant_col_values.is_none();
        if (has_vc) {
          vc = variant_c.cast<DArray>();
          require(vc.ndim() == 3, "variant_c must be 3-D (P, V, n)");
          V = static_cast<int>(vc.shape(1));
          check_shape(vc, "variant_c", {P, V, n});
        }
        if (has_vcol) {
          vcol = variant_col_values.cast<DArray>();
          require(vcol.ndim() == 3, "variant_col_values must be 3-D (P, V, m)");
          if (!has_vc) V = static_cast<int>(vcol.shape(1));
          check_shape(vcol, "variant_col_values", {P, V, m});
          require(variant_col >= 0 && variant_col < n, "variant_col must index a column of A");
          require(all_finite(vcol.data(), vcol.size()), "variant_col_values must be finite");
        } else {
          require(variant_col == -1, "variant_col given without variant_col_values");
        }
        if (has_vc) require(all_finite(vc.data(), vc.size()), "variant_c must be finite");
        for (int p = 0; p < P; ++p) {
          LpView v;
          v.n = n;
          v.m = m;
          v.c = c.data() + static_cast<long>(p) * n;
          v.A = A.data() + static_cast<long>(p) * m * n;
          v.row_lo = rl.data() + static_cast<long>(p) * m;
          v.row_hi = rh.data() + static_cast<long>(p) * m;
          v.col_lo = cl.data() + static_cast<long>(p) * n;
          v.col_hi = ch.data() + static_cast<long>(p) * n;
          const std::string err = validate(v);
          if (!err.empty()) throw py::value_error("problem " + std::to_string(p) + ": " + err);
        }
        const int S = 1 + V;
        BatchResult r;
        // without solutions the per-solve arrays are empty (0 along the last axis)
        const int ns = solutions ? n : 0, ms = solutions ? m : 0;
        py::array_t<std::int8_t> status({P, S}), col_status({P, S, ns}), row_status({P, S, ms});
        py::array_t<double> obj({P, S}), x({P, S, ns}), act({P, S, ms}), y({P, S, ms}), z({P, S, ns}),
            margin({P, S});
        py::array_t<std::int32_t> iters({P, S});
        BatchInput in;
        in.num_problems = P;
        in.n = n;
        in.m = m;
        in.c = c.data();
        in.A = A.data();
        in.row_lo = rl.data();
        in.row_hi = rh.data();
        in.col_lo = cl.data();
        in.col_hi = ch.data();
        in.num_variants = V;
        in.variant_c = has_vc ? vc.data() : nullptr;
        in.variant_col = has_vcol ? variant_col : -1;
        in.variant_col_values = has_vcol ? vcol.data() : nullptr;
        BatchOutput out;
        out.status = status.mutable_data();
        out.objective = obj.mutable_data();
        if (solutions) {
          out.x = x.mutable_data();
          out.row_activity = act.mutable_data();
          out.y = y.mutable_data();
          out.z = z.mutable_data();
          out.col_status = col_status.mutable_data();
          out.row_status = row_status.mutable_data();
        }
        out.iterations = iters.mutable_data();
        out.margin = margin.mutable_data();
        const LpSettings st = settings ? *settings : LpSettings{};
        {
          py::gil_scoped_release release;
          solve_batch(in, out, st, warm, threads);
        }
        r.status = status;
        r.objective = obj;
        r.x = x;
        r.row_activity = act;
        r.y = y;
        r.z = z;
        r.col_status = col_status;
        r.row_status = row_status;
        r.iterations = iters;
        r.margin = margin;
        return r;
      },
      py::arg("c"), py::arg("A"), py::arg("row_lo"), py::arg("row_hi"), py::arg("col_lo"),
      py::arg("col_hi"), py::arg("variant_c") = py::none(), py::arg("variant_col") = -1,
      py::arg("variant_col_values") = py::none(), py::arg("warm_start") = "previous",
      py::arg("threads") = 2, py::arg("settings") = py::none(), py::arg("solutions") = true,
      "Solve P LPs of identical shape (A: (P, m, n), c/col bounds (P, n), row bounds (P, m)), each\n"
      "followed by V variants: objective variant_c[p, v] (P, V, n) and/or column `variant_col` of A\n"
      "replaced by variant_col_values[p, v] (P, V, m). Variants are warm-started from the previous\n"
      "solve ('previous'), from the base LP ('base') or cold ('none'). std::threads, GIL released.\n"
      "solutions=False returns only status, objective, iterations and margin (the per-solve arrays\n"
      "x, row_activity, y, z, col_status, row_status then have a last axis of length 0).");
}

}  // namespace ctcs::bindings
