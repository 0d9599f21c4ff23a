// Eq. 7, the force-equivalence principle, as two sparse operators (Figure 2c and 2d):
//   positions and velocities of the spline points   p = B x,  v_p = B v
//   forces on the mesh                              F_act = W^T f
// Row i of an operator lists spline point i's neighbourhood N_i and its weights; the rows sum to
// 1, so the neighbourhood as a whole receives exactly f_i (total force is preserved) and, because
// sum_i f_i = 0, the spline adds no net force to the body. core/binding.cpp chooses the
// neighbourhoods and weights (the transfer schemes); this file applies them.
#pragma once

#include "core/simplex.hpp"

#include <Eigen/SparseCore>

#include <vector>

namespace actspline {

/// A sparse row operator with rows that sum to 1: row i lists (vertex, weight) pairs.
/// It maps vertex fields to spline-point fields (apply) and forces back (add_transpose).
template <int D> struct RowOperator {
  using Points = typename Simplex<D>::Points;
  std::vector<int> offset{0}; ///< row i is entries offset[i] .. offset[i+1]
  std::vector<int> vertex;
  std::vector<double> weight;

  int rows() const { return int(offset.size()) - 1; }
  /// out.col(i) = sum_j w_ij X.col(j). out: D x rows.
  void apply(const Points& X, Points& out) const;
  /// apply to two fields in one pass over the operator (positions and velocities).
  void apply_pair(const Points& X, Points& out_x, const Points& V, Points& out_v) const;
  /// F.col(j) += sum_i w_ij f.col(i). F: D x #V.
  void add_transpose(const Points& f, Points& F) const;
  /// The scalar (rows x n_vertices) matrix; act on each coordinate separately.
  Eigen::SparseMatrix<double, Eigen::RowMajor> matrix(int n_vertices) const;
};

/// The operators of one bound spline (made by bind(), core/binding.hpp).
template <int D> struct TransferOperators {
  using Points = typename Simplex<D>::Points;
  RowOperator<D> B;           ///< positions and velocities: p = B x
  RowOperator<D> E;           ///< the containing elements' barycentric operator
  RowOperator<D> W;           ///< forces: F_act = W^T f
  bool same_operator = false; ///< B and W hold the same entries (set by bind())

  /// The spline moves with the mesh (Figure 2d): p = B x.
  void positions(const Points& x, Points& p) const { B.apply(x, p); }
  /// p = B x and v_p = B v in one pass over B.
  void positions(const Points& x, Points& p, const Points& v, Points& vp) const {
    B.apply_pair(x, p, v, vp);
  }
  /// Eq. 7 (Figure 2c): F += W^T f. When W = B (barycentric, consistent) the operator B that
  /// positions() just read is still in cache: reading W's identical copy would fetch the same
  /// weights again.
  void add_forces(const Points& f, Points& F) const { (same_operator ? B : W).add_transpose(f, F); }
};

extern template struct RowOperator<2>;
extern template struct RowOperator<3>;

} // namespace actspline
