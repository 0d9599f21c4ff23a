#include "core/system_matrix.hpp"

namespace actspline {

template <int D>
SystemMatrix<D>::SystemMatrix(const Mesh<D>& mesh,
                              const std::vector<std::pair<int, int>>& couplings) {
  constexpr int nd = Simplex<D>::n_dofs;
  const int n = D * mesh.n_vertices();
  const auto& T = mesh.elements();
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(size_t(mesh.n_elements()) * nd * nd);
  auto dof = [&](int e, int a) { return D * T(a / D, e) + a % D; };
  for (int e = 0; e < mesh.n_elements(); ++e)
    for (int a = 0; a < nd; ++a)
      for (int b = 0; b < nd; ++b) t.emplace_back(dof(e, a), dof(e, b), 1.0);
  for (auto [i, j] : couplings)
    for (int a = 0; a < D; ++a)
      for (int b = 0; b < D; ++b) {
        t.emplace_back(D * i + a, D * j + b, 1.0);
        t.emplace_back(D * j + b, D * i + a, 1.0);
      }
  A_.resize(n, n);
  A_.setFromTriplets(t.begin(), t.end());
  A_.makeCompressed();
  auto index_of = [&](int r, int c) { return index(r, c); };
  slot_.resize(size_t(mesh.n_elements()) * nd * nd);
  for (int e = 0; e < mesh.n_elements(); ++e)
    for (int b = 0; b < nd; ++b)
      for (int a = 0; a < nd; ++a)
        slot_[(size_t(e) * nd + b) * nd + a] = index_of(dof(e, a), dof(e, b));
  diag_.resize(n);
  for (int i = 0; i < n; ++i) diag_[i] = index_of(i, i);
  vblock_.resize(size_t(n) * D);
  for (int j = 0; j < mesh.n_vertices(); ++j)
    for (int b = 0; b < D; ++b)
      for (int a = 0; a < D; ++a)
        vblock_[(size_t(j) * D + b) * D + a] = index_of(D * j + a, D * j + b);
}

template <int D>
void SystemMatrix<D>::add_vertex_block(int j, const typename Simplex<D>::Mat& B, double scale) {
  double* v = A_.valuePtr();
  const int* s = &vblock_[size_t(j) * D * D];
  for (int b = 0; b < D; ++b)
    for (int a = 0; a < D; ++a) v[s[b * D + a]] += scale * B(a, b);
}

template <int D> int SystemMatrix<D>::index(int r, int c) const {
  const int* outer = A_.outerIndexPtr();
  const int* inner = A_.innerIndexPtr();
  const int* it = std::lower_bound(inner + outer[c], inner + outer[c + 1], r);
  return int(it - inner);
}

template <int D> void SystemMatrix<D>::set_zero() {
  std::fill(A_.valuePtr(), A_.valuePtr() + A_.nonZeros(), 0.0);
}

template <int D> void SystemMatrix<D>::add_element(int e, const ElementMat& Ke, double scale) {
  constexpr int nd = Simplex<D>::n_dofs;
  double* v = A_.valuePtr();
  const int* s = &slot_[size_t(e) * nd * nd];
  for (int b = 0; b < nd; ++b)
    for (int a = 0; a < nd; ++a) v[s[b * nd + a]] += scale * Ke(a, b);
}

template <int D> void SystemMatrix<D>::add_diagonal(const Eigen::VectorXd& d) {
  double* v = A_.valuePtr();
  for (int i = 0; i < int(diag_.size()); ++i) v[diag_[i]] += d[i];
}

template <int D> void SystemMatrix<D>::eliminate(const std::vector<char>& fixed) {
  for (int c = 0; c < A_.outerSize(); ++c)
    for (Eigen::SparseMatrix<double>::InnerIterator it(A_, c); it; ++it)
      if (fixed[it.row()] || fixed[c]) it.valueRef() = it.row() == c ? 1.0 : 0.0;
}

template class SystemMatrix<2>;
template class SystemMatrix<3>;

} // namespace actspline
