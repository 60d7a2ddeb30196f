// ctcs._core.grouping: complete-linkage groups cut at a maximum diameter
// (cpp/include/ctcs/grouping/complete_linkage.hpp). Numpy in, int32 labels out; the
// clustering runs without the GIL.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <string>
#include <vector>

#include "ctcs/grouping/complete_linkage.hpp"

namespace py = pybind11;

namespace ctcs::bindings {

namespace {

using DArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

grouping::PointSet point_set(const DArray& X, const std::string& what) {
  if (X.ndim() != 2) throw py::value_error(what + " must have shape (n, k)");
  return {X.data(), static_cast<int>(X.shape(0)), static_cast<int>(X.shape(1))};
}

py::array_t<std::int32_t> to_array(const std::vector<int>& labels) {
  py::array_t<std::int32_t> out(static_cast<py::ssize_t>(labels.size()));
  auto* p = out.mutable_data();
  for (std::size_t i = 0; i < labels.size(); ++i) p[i] = labels[i];
  return out;
}

}  // namespace

void bind_grouping(py::module_& m) {
  auto g = m.def_submodule(
      "grouping", "Complete-linkage clustering cut at a maximum diameter (SPEC §6 step 2)");
  g.def(
      "complete_linkage_cut",
      [](DArray X, double max_diameter) {
        const auto P = point_set(X, "X");
        std::vector<int> labels;
        {
          py::gil_scoped_release release;
          labels = grouping::complete_linkage_cut(P, max_diameter);  // std::invalid_argument → ValueError
        }
        return to_array(labels);
      },
      py::arg("X"), py::arg("max_diameter"),
      "X (n, k), Euclidean → labels (n,) int32: the flat clusters of complete linkage cut at "
      "max_diameter (scipy's fcluster(linkage(pdist(X), 'complete'), max_diameter, "
      "'distance')), numbered by each cluster's smallest row index");
  g.def(
      "complete_linkage_cut_many",
      [](const std::vector<DArray>& Xs, double max_diameter, int threads) {
        if (threads < 1) throw py::value_error("threads must be >= 1");
        std::vector<grouping::PointSet> sets;
        sets.reserve(Xs.size());
        for (std::size_t i = 0; i < Xs.size(); ++i)
          sets.push_back(point_set(Xs[i], "Xs[" + std::to_string(i) + "]"));
        std::vector<std::vector<int>> labels;
        {
          py::gil_scoped_release release;
          labels = grouping::complete_linkage_cut_many(sets, max_diameter, threads);  // std::invalid_argument → ValueError
        }
        py::list out;
        for (const auto& l : labels) out.append(to_array(l));
        return out;
      },
      py::arg("Xs"), py::arg("max_diameter"), py::arg("threads") = 2,
      "complete_linkage_cut of each array of Xs (independent point sets, e.g. one per "
      "surface), on up to `threads` threads → list of labels");
}

}  // namespace ctcs::bindings
