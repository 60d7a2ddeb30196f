#include "ctcs/candidates/clearance.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

namespace ctcs::candidates {

double box_separation_m(const Eigen::Vector3d& c, const Eigen::Matrix3d& R,
                        const Eigen::Vector3d& e, const Eigen::Vector3d& lo,
                        const Eigen::Vector3d& hi) {
  const Eigen::Vector3d cb = 0.5 * (lo + hi), eb = 0.5 * (hi - lo);
  const Eigen::Vector3d d = cb - c;
  double best = -std::numeric_limits<double>::infinity();
  auto axis = [&](const Eigen::Vector3d& L) {  // L unit
    const double ra = e[0] * std::abs(R.col(0).dot(L)) + e[1] * std::abs(R.col(1).dot(L)) +
                      e[2] * std::abs(R.col(2).dot(L));
    const double rb = eb.dot(L.cwiseAbs());
    best = std::max(best, std::abs(d.dot(L)) - ra - rb);
  };
  for (int i = 0; i < 3; ++i) axis(R.col(i));
  for (int j = 0; j < 3; ++j) axis(Eigen::Vector3d::Unit(j));
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const Eigen::Vector3d L = R.col(i).cross(Eigen::Vector3d::Unit(j));
      const double n = L.norm();
      if (n > 1e-9) axis(L / n);  // parallel edges: covered by the face axes
    }
  return best;
}

}  // namespace ctcs::candidates
