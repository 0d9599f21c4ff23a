// A sparse D#V x D#V matrix with the sparsity pattern of a mesh, computed once, so that each
// re-assembly only writes values (no allocation, no search).
#pragma once

#include "core/mesh.hpp"

#include <Eigen/SparseCore>

#include <vector>

namespace actspline {

template <int D> class SystemMatrix {
public:
  using ElementMat = typename Simplex<D>::ElementMat;
  /// The pattern holds the element blocks and, for each (i, j) in `couplings`, the D x D blocks
  /// (i, j) and (j, i): extra vertex pairs coupled through the splines (W^T H B).
  explicit SystemMatrix(const Mesh<D>& mesh,
                        const std::vector<std::pair<int, int>>& couplings = {});

  void set_zero();
  /// A += scale * K_e, scattered to the element's degrees of freedom.
  void add_element(int e, const ElementMat& Ke, double scale);
  /// A += diag(d) for a vector of size D#V.
  void add_diagonal(const Eigen::VectorXd& d);
  /// A(j, j) block += scale * B, the D x D block of vertex j (force fields' Jacobians).
  void add_vertex_block(int j, const typename Simplex<D>::Mat& B, double scale);
  /// Value index of entry (row, col); the entry must be in the pattern.
  int index(int row, int col) const;
  /// A.valuePtr()[slot] += v, for slots from index().
  void add_at(int slot, double v) { A_.valuePtr()[slot] += v; }
  /// Removes fixed degrees of freedom from the unknowns: their rows and columns become those of
  /// the identity, so the solution there is whatever the right-hand side holds (zero).
  void eliminate(const std::vector<char>& fixed);
  const Eigen::SparseMatrix<double>& matrix() const { return A_; }

private:
  Eigen::SparseMatrix<double> A_;
  std::vector<int> slot_;   // per element, n_dofs^2 value indices (column-major in the element)
  std::vector<int> diag_;   // value index of each diagonal entry
  std::vector<int> vblock_; // per vertex, D*D value indices of its diagonal block (column-major)
};

extern template class SystemMatrix<2>;
extern template class SystemMatrix<3>;

} // namespace actspline
