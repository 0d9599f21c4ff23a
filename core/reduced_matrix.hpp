// The matrix of an implicit or static solve over the reduced unknowns (core/unknowns.hpp),
// A_r = P^T A P, assembled directly: its sparsity pattern and the value index (slot) of every
// contribution are computed once, so that each re-assembly only adds numbers (no allocation, no
// search).
//
// Storage. Symmetric matrices (every solve but one) keep only the upper triangle (what CHOLMOD
// factorises without transposing it first), which a symmetric product also uses; the exact spline
// Jacobian W^T H B with W != B is unsymmetric and keeps both (solved by LU).
//
// Contributions come as element matrices (packed lower D x D blocks, (a, b) with a >= b), vertex
// blocks (masses, force fields), pair terms (the spline springs' W^T H B couples vertex j with
// vertex k) and the bones' rigid mass (dense over the joint rates). An element whose vertices
// are all free or fixed is scattered with precomputed slots; one that touches a movable bone is
// first reduced with P (its bone vertices' rows are the joint twists at the current pose).
#pragma once

#include "core/unknowns.hpp"

#include <Eigen/SparseCore>

#include <array>
#include <vector>

namespace actspline {

template <int D> class ReducedMatrix {
public:
  using Mat = typename Simplex<D>::Mat;
  using Points = typename Simplex<D>::Points;
  static constexpr int NB = Simplex<D>::n_blocks;
  using Blocks = typename Simplex<D>::Blocks;
  static constexpr int block(int a, int b) { return Simplex<D>::block(a, b); }
  enum class Storage { Upper, Full };

  /// `elements`: the elements that contribute (others are skipped: all fixed, or rigid in a
  /// bone). `pairs`: the vertex pairs (j, k) of the pair terms, in the order add_pair() numbers
  /// them.
  ReducedMatrix(const Unknowns<D>& unknowns, const Mesh<D>& mesh, std::vector<int> elements,
                Storage storage, const std::vector<std::pair<int, int>>& pairs = {});

  void set_zero();
  /// A_r += scale P_e^T K_e P_e for the k-th listed element (x: current positions, for bones).
  void add_element(int k, const Blocks& K, double scale, const Points& x);
  /// Pair term k (vertices j, k of the constructor's pairs): Upper storage adds M to block (j, k)
  /// and M^T to block (k, j) (a symmetric contribution); Full storage adds 2 M to block (j, k).
  void add_pair(int k, const Mat& M, const Points& x);
  /// A group of pair terms that share one symmetric M (a spline segment's springs): entries
  /// (pair[e], coef[e]) for e in [begin, end). Between free vertices every slot the group
  /// writes receives one entry of M times a constant, so those are merged by slot once, here;
  /// the others (a bone or fixed vertex) go through add_pair. Returns the group's id.
  int make_group(const std::vector<int>& pair, const std::vector<double>& coef, int begin, int end);
  /// Adds coef[e] times pair term pair[e] with M for every entry of group g: the same sum as
  /// add_pair() entry by entry (M symmetric), in fewer operations.
  void add_group(int g, const Mat& M, const Points& x);
  /// Vertex block: A_r += P_j^T M P_j (M symmetric).
  void add_vertex(int j, const Mat& M, const Points& x);
  /// A_r(joints, joints) += J (n_joint x n_joint, symmetric).
  void add_joints(const Eigen::MatrixXd& J);
  /// Adds what add_vertex() collected for bone vertices. Call once after the contributions.
  void finish();

  const Eigen::SparseMatrix<double>& matrix() const { return A_; }
  Storage storage() const { return storage_; }
  const std::vector<int>& elements() const { return elements_; }
  int size() const { return int(A_.rows()); }
  /// Value index of (r, c) (for Upper, r <= c); the entry must be in the pattern.
  int slot(int r, int c) const;

private:
  void reduce_rows(int j, const Points& x, Eigen::Matrix<double, D, Eigen::Dynamic>& P) const;

  const Unknowns<D>* u_;
  const Mesh<D>* mesh_;
  std::vector<int> elements_;
  Storage storage_;
  Eigen::SparseMatrix<double> A_;
  int nj_ = 0, jo_ = 0;
  // Elements without movable bone vertices: per element NB * D * D slots (-1: a fixed dof, or
  // the mirrored half of a diagonal block in Upper storage); Full storage has the transposed
  // slots in slot_t_.
  std::vector<int> slot_, slot_t_;
  // Elements with movable bone vertices: their free unknowns then all joint rates.
  std::vector<int> mixed_of_;  // per listed element: index into mixed_, or -1
  std::vector<int> mixed_off_; // reduced index list of mixed element i: [off[i], off[i+1])
  std::vector<int> mixed_dofs_;
  std::vector<int> mixed_slot_; // m x m per mixed element (row-major, -1: skipped)
  std::vector<int> mixed_slot_off_;
  // Pair terms.
  std::vector<std::pair<int, int>> pairs_;
  std::vector<int> pair_slot_off_, pair_slot_;
  // Groups of pair terms: merged free entries (slot, index of M's entry, coefficient) in
  // [group_off_[g], group_off_[g+1]), the others (pair, coefficient) in
  // [group_rest_off_[g], group_rest_off_[g+1]).
  std::vector<int> group_off_{0}, group_slot_, group_m_;
  std::vector<double> group_coef_;
  std::vector<int> group_rest_off_{0}, group_rest_pair_;
  std::vector<double> group_rest_coef_;
  // Free vertices' diagonal blocks (D x D, column-major; -1 for the mirrored half in Upper).
  std::vector<int> vslot_;
  // Joint-joint block (n_joint x n_joint, column-major) and what bone vertices add to it.
  std::vector<int> jslot_;
  Eigen::MatrixXd joint_acc_;
  // Scratch for reductions (sized once: no allocation while assembling).
  mutable Eigen::Matrix<double, D, Eigen::Dynamic> G_;
  std::array<Eigen::Matrix<double, D, Eigen::Dynamic>, D + 1> Gv_;
  Eigen::MatrixXd Se_;
};

extern template class ReducedMatrix<2>;
extern template class ReducedMatrix<3>;

} // namespace actspline
