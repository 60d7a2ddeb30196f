// Complete-linkage (farthest-neighbour) agglomerative clustering cut at a maximum diameter:
// CTCS's grouping (SPEC §6 step 2, docs/selection.md).
//
// Exact: the flat clusters are those of the full complete-linkage dendrogram cut at height
// max_diameter, i.e. scipy's fcluster(linkage(pdist(X), "complete"), max_diameter,
// "distance"); two points share a cluster iff they were merged at a height <= max_diameter,
// and every cluster's diameter (largest pairwise distance) is <= max_diameter.
//
// Algorithm: nearest-neighbour chain on the full n x n distance matrix (complete linkage is
// reducible, so merging reciprocal nearest neighbours in chain order gives the same
// dendrogram as the greedy closest-pair order), Lance–Williams update d(a∪b, k) =
// max(d(a, k), d(b, k)). A reciprocal pair farther apart than max_diameter is frozen instead
// of merged: each of the two is then farther than max_diameter from every other cluster, and
// complete-linkage distances only grow, so neither takes part in another merge below the cut.
// The matrix is held in float (rounding is monotone and commutes with max, so every decision
// with a unique float minimum is the double decision; ties in float and the cut's boundary
// are decided by distances recomputed in double from the points). When half the clusters
// are gone the matrix is compacted in place. Time O(n² k + n²), memory n² floats (100 MB at
// n = 5000), allocated per call (per worker in the batch).
#pragma once

#include <vector>

namespace ctcs::grouping {

/// Rows of one point set: X (n, k) row-major, Euclidean distance.
struct PointSet {
  const double* X = nullptr;
  int n = 0;
  int k = 0;
};

/// Flat clusters of the rows of `points` cut at `max_diameter` (same units as X, >= 0):
/// labels (n,) in [0, clusters), numbered in order of each cluster's smallest row index.
/// Throws std::invalid_argument on non-finite or too large coordinates, std::bad_alloc when
/// the n x n matrix does not fit in memory.
std::vector<int> complete_linkage_cut(const PointSet& points, double max_diameter);

/// complete_linkage_cut of several independent point sets (e.g. one per surface) on up to
/// `threads` std::threads, one set per thread at a time, the largest first.
std::vector<std::vector<int>> complete_linkage_cut_many(const std::vector<PointSet>& sets,
                                                        double max_diameter, int threads);

}  // namespace ctcs::grouping
