#include "core/linear_solver.hpp"

#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseLU>

#include <cholmod.h>
#include <dlfcn.h>
#include <omp.h>

#include <cmath>
#include <stdexcept>

namespace actspline {

struct LinearSolver::Impl {
  // CHOLMOD: views of Eigen's arrays (no copies), the factor and reusable solve workspace.
  cholmod_common common;
  cholmod_factor* L = nullptr;
  cholmod_dense *X = nullptr, *Y = nullptr, *E = nullptr;
  size_t y_rows = 0; // rows of the Y we allocated for simplicial solves (0: none)
  bool started = false;
  // Eigen's solvers.
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Upper> ldlt;
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  Eigen::VectorXd tmp, d; // an Eigen LDL^T solve's permuted solution; the factor's D
  bool analysed = false;

  ~Impl() {
    if (!started) return;
    if (L) cholmod_free_factor(&L, &common);
    if (X) cholmod_free_dense(&X, &common);
    if (Y) cholmod_free_dense(&Y, &common);
    if (E) cholmod_free_dense(&E, &common);
    cholmod_finish(&common);
  }
  void start() {
    if (started) return;
    cholmod_start(&common);
    // Supernodal where the factor is dense enough to pay, at CHOLMOD's own switch of 40 flops
    // per entry of L: at 7,050 tets (143 per entry) the supernodal factorisation measured 3.2x
    // faster than the simplicial one (bench perf3d with the switch set by hand to 40 and to 1e9:
    // 1.56 against 4.99 ms of factorisation per step, OpenMP off as below); at 2,000 tets (about
    // 40 per entry) the two were within noise.
    common.supernodal = CHOLMOD_AUTO;
    common.supernodal_switch = 40;
    common.print = 0;
    common.error_handler = nullptr;
    started = true;
  }
  static cholmod_sparse view(const Eigen::SparseMatrix<double>& A) {
    cholmod_sparse s{};
    s.nrow = size_t(A.rows());
    s.ncol = size_t(A.cols());
    s.nzmax = size_t(A.nonZeros());
    s.p = const_cast<int*>(A.outerIndexPtr());
    s.i = const_cast<int*>(A.innerIndexPtr());
    s.x = const_cast<double*>(A.valuePtr());
    s.stype = 1; // upper triangle
    s.itype = CHOLMOD_INT;
    s.xtype = CHOLMOD_REAL;
    s.dtype = CHOLMOD_DOUBLE;
    s.sorted = 1;
    s.packed = 1;
    return s;
  }
};

LinearSolver::LinearSolver(Kind kind) : kind_(kind), impl_(std::make_unique<Impl>()) {}
LinearSolver::~LinearSolver() = default;
LinearSolver::LinearSolver(LinearSolver&&) noexcept = default;
LinearSolver& LinearSolver::operator=(LinearSolver&&) noexcept = default;

bool LinearSolver::factorize(const Eigen::SparseMatrix<double>& A) {
  Impl& m = *impl_;
  factored_ = false;
  switch (kind_) {
  case Kind::Cholmod: {
    m.start();
    cholmod_sparse s = Impl::view(A);
    if (!m.L) m.L = cholmod_analyze(&s, &m.common);
    if (!m.L) return false;
    // CHOLMOD's supernodal factorisation (SuiteSparse 5) opens OpenMP regions of a fixed four
    // threads for small copy loops; on this 2-core machine they cost more than the whole
    // factorisation (33 ms against 15 ms at 7,050 tets, measured). The BLAS does the real work
    // in its own threads, so OpenMP is switched off for the call.
    const int levels = omp_get_max_active_levels();
    omp_set_max_active_levels(0);
    const int ok = cholmod_factorize(&s, m.L, &m.common);
    omp_set_max_active_levels(levels);
    factored_ = ok && m.common.status == CHOLMOD_OK && m.L->minor == m.L->n;
    if (factored_ && !m.L->is_super && !m.L->is_ll) {
      // The simplicial factor is L D L^T, and CHOLMOD stops there only at an exact zero pivot:
      // an indefinite matrix factorises (without pivoting). Positive definite means D > 0; D_jj
      // is the first entry of column j (Davis, CHOLMOD user guide, cholmod_factor).
      const int* p = static_cast<const int*>(m.L->p);
      const double* x = static_cast<const double*>(m.L->x);
      for (size_t j = 0; j < m.L->n && factored_; ++j) factored_ = x[p[j]] > 0;
    }
    break;
  }
  case Kind::EigenLDLT:
    if (!m.analysed) m.ldlt.analyzePattern(A), m.analysed = true;
    m.ldlt.factorize(A);
    factored_ = m.ldlt.info() == Eigen::Success;
    if (factored_) m.d = m.ldlt.vectorD();
    factored_ = factored_ && (m.d.array() > 0).all(); // (LDL^T of an indefinite A succeeds)
    break;
  case Kind::LU:
    if (!m.analysed) m.lu.analyzePattern(A), m.analysed = true;
    m.lu.factorize(A);
    factored_ = m.lu.info() == Eigen::Success;
    break;
  }
  return factored_;
}

void LinearSolver::solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
  Impl& m = *impl_;
  x.resize(b.size());
  switch (kind_) {
  case Kind::Cholmod: {
    cholmod_dense B{};
    B.nrow = size_t(b.size());
    B.ncol = 1;
    B.nzmax = size_t(b.size());
    B.d = size_t(b.size());
    B.x = const_cast<double*>(b.data());
    B.xtype = CHOLMOD_REAL;
    B.dtype = CHOLMOD_DOUBLE;
    // cholmod_solve2 keeps X, Y and E between calls, but reallocates one whose header does not
    // have the size it asks for. Its simplicial solve (SuiteSparse 5) asks for Y of 4 x n
    // (right-hand sides four at a time) and then shrinks Y's header to the columns it used
    // (1 x n): the next call would free Y and allocate it again. So Y is ours: 4 x n, its
    // header restored before every call (the storage stays 4 n doubles). The supernodal solve
    // keeps Y at n x 1 and E at 1 x maxesize, which need no help. tests/test_alloc.cpp checks
    // that no solve allocates.
    const size_t n = size_t(b.size());
    if (!m.L->is_super) {
      if (!m.Y || m.y_rows == 0) {
        if (m.Y) cholmod_free_dense(&m.Y, &m.common);
        m.y_rows = 4;
        m.Y = cholmod_allocate_dense(m.y_rows, n, m.y_rows, CHOLMOD_REAL, &m.common);
        if (!m.Y) throw std::runtime_error("CHOLMOD solve: out of memory");
      }
      m.Y->nrow = m.y_rows, m.Y->ncol = n, m.Y->d = m.y_rows, m.Y->nzmax = m.y_rows * n;
    } else if (m.y_rows != 0) {
      cholmod_free_dense(&m.Y, &m.common); // a supernodal factor: CHOLMOD's own Y
      m.y_rows = 0;
    }
    if (!cholmod_solve2(CHOLMOD_A, m.L, &B, nullptr, &m.X, nullptr, &m.Y, &m.E, &m.common))
      throw std::runtime_error("CHOLMOD solve failed");
    const double* xs = static_cast<const double*>(m.X->x);
    for (Eigen::Index i = 0; i < b.size(); ++i) x[i] = xs[i];
    break;
  }
  case Kind::EigenLDLT: {
    // SimplicialLDLT::solve without its allocations (Eigen allocates two vectors in it, one of
    // them the mask of its final in-place permutation): x = P b, the unit lower solve, D^-1,
    // the unit upper (L^T) solve, x = P^-1 y, in the same operations and order as Eigen's
    // sparse triangular solves (so the same result to the bit).
    const auto& f = m.ldlt;
    const auto& L = f.matrixL().nestedExpression(); // column-major, unit diagonal not stored
    const int n = int(b.size());
    const int* outer = L.outerIndexPtr();
    const int* inner = L.innerIndexPtr();
    const double* val = L.valuePtr();
    const int* P = f.permutationP().size() > 0 ? f.permutationP().indices().data() : nullptr;
    auto& y = m.tmp;
    y.resize(n);
    for (int i = 0; i < n; ++i) y[P ? P[i] : i] = b[i];
    for (int j = 0; j < n; ++j) { // L y = y, by columns
      const double t = y[j];
      if (t == 0) continue;
      int k = outer[j];
      while (k < outer[j + 1] && inner[k] < j) ++k;
      if (k < outer[j + 1] && inner[k] == j) ++k;
      for (; k < outer[j + 1]; ++k) y[inner[k]] -= t * val[k];
    }
    const auto& d = m.d; // f.vectorD() returns a copy: kept from the factorisation
    for (int i = 0; i < n; ++i) y[i] = (1.0 / d[i]) * y[i];
    for (int i = n - 1; i >= 0; --i) { // L^T y = y: row i of L^T is column i of L
      double t = y[i];
      int k = outer[i];
      while (k < outer[i + 1] && inner[k] < i) ++k;
      if (k < outer[i + 1] && inner[k] == i) ++k;
      for (; k < outer[i + 1]; ++k) t -= val[k] * y[inner[k]];
      y[i] = t;
    }
    for (int i = 0; i < n; ++i) x[i] = y[P ? P[i] : i]; // x = P^-1 y
    break;
  }
  case Kind::LU:
    x = m.lu.solve(b);
    break;
  }
}

namespace {

// Column c's entries [k, end) of a matrix with one triangle stored, sorted: its diagonal entry,
// where it has one, is the last (upper) or the first (lower). Returns it (0 without one) and
// leaves [k, end) to the off-diagonal entries, so that the products' loops need no branch.
inline double take_diagonal(const int* inner, const double* v, int c, int& k, int& end) {
  if (end > k && inner[end - 1] == c) return v[--end];
  if (end > k && inner[k] == c) return v[k++];
  return 0.0;
}

} // namespace

void LinearSolver::symmetric_product(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& x,
                                     Eigen::VectorXd& y) {
  y.setZero(A.rows());
  const int* outer = A.outerIndexPtr();
  const int* inner = A.innerIndexPtr();
  const double* v = A.valuePtr();
  for (int c = 0; c < A.cols(); ++c) {
    const double xc = x[c];
    int k = outer[c], end = outer[c + 1];
    double yc = take_diagonal(inner, v, c, k, end) * xc;
    for (; k < end; ++k) {
      const int r = inner[k];
      y[r] += v[k] * xc;
      yc += v[k] * x[r];
    }
    y[c] += yc;
  }
}

LinearSolver::CgResult LinearSolver::pcg(const Eigen::SparseMatrix<double>& A,
                                         const Eigen::VectorXd& b, Eigen::VectorXd& x, double rtol,
                                         int max_iterations, const Warp* warp,
                                         const Groups* groups) {
  auto precondition = [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) {
    if (!warp) return solve(r, z);
    w_ = r;
    warp->apply(w_, true);
    solve(w_, z);
    warp->apply(z, false);
  };
  CgResult res;
  const double bn = b.norm();
  if (!(bn > 0)) {
    x.setZero(b.size());
    res.converged = true;
    return res;
  }
  if (groups && groups->count > 0)
    product_and_coarse_matrix(A, x, q_, *groups);
  else
    symmetric_product(A, x, q_);
  r_ = b - q_;
  double rn = r_.norm();
  precondition(r_, z_);
  p_ = z_;
  double rz = r_.dot(z_);
  while (rn > rtol * bn && res.iterations < max_iterations) {
    symmetric_product(A, p_, q_);
    const double pq = p_.dot(q_);
    if (!(pq > 0)) break; // not positive definite along p: leave it to a factorisation
    const double a = rz / pq;
    x += a * p_;
    r_ -= a * q_;
    rn = r_.norm();
    ++res.iterations;
    if (rn <= rtol * bn) break;
    precondition(r_, z_);
    const double rz1 = r_.dot(z_);
    p_ = z_ + (rz1 / rz) * p_;
    rz = rz1;
  }
  res.residual = rn / bn;
  res.converged = rn <= rtol * bn;
  if (res.converged && groups) coarse_correction(*groups, x);
  return res;
}

void LinearSolver::Groups::update() {
  periodic = count == 2 || count == 3;
  for (int i = 0; periodic && i < int(of.size()); ++i) periodic = of[size_t(i)] == i % count;
}

namespace {

// product_and_coarse_matrix for periodic groups (row r in group r % K): the sums by group are K
// registers, each entry added to its own with a select (no indexed store, so no chain of
// store-to-load forwarding through memory from one entry to the next).
template <int K>
void periodic_product_and_coarse(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& x,
                                 Eigen::VectorXd& y, Eigen::Matrix<double, 6, 6>& G) {
  const int* outer = A.outerIndexPtr();
  const int* inner = A.innerIndexPtr();
  const double* v = A.valuePtr();
  for (int c = 0; c < A.cols(); ++c) {
    const double xc = x[c];
    double sum[K] = {};
    int q = outer[c], end = outer[c + 1];
    const double diag = take_diagonal(inner, v, c, q, end);
    double yc = diag * xc;
    double total = 0;
    for (; q < end; ++q) {
      const int r = inner[q];
      y[r] += v[q] * xc;
      yc += v[q] * x[r];
      total += v[q];
      const unsigned m = unsigned(r) % K;
      for (int i = 1; i < K; ++i) sum[i] += m == unsigned(i) ? v[q] : 0.0;
    }
    sum[0] = total;
    for (int i = 1; i < K; ++i) sum[0] -= sum[i];
    y[c] += yc;
    const int gc = c % K;
    G(gc, gc) += diag;
    for (int i = 0; i < K; ++i) G(i, gc) += sum[i], G(gc, i) += sum[i];
  }
}

} // namespace

void LinearSolver::product_and_coarse_matrix(const Eigen::SparseMatrix<double>& A,
                                             const Eigen::VectorXd& x, Eigen::VectorXd& y,
                                             const Groups& groups) {
  // symmetric_product's loop, with each column's off-diagonal entries also summed by their
  // rows' group (s[g + 1]; s[0] collects the rows in no group), then added to the column's
  // group in both triangles: no branch and no long chain of additions per entry.
  const int* g = groups.of.data();
  const int k = groups.count;
  coarse_G_.setZero();
  y.setZero(A.rows());
  if (groups.periodic && k == 2) return periodic_product_and_coarse<2>(A, x, y, coarse_G_);
  if (groups.periodic && k == 3) return periodic_product_and_coarse<3>(A, x, y, coarse_G_);
  const int* outer = A.outerIndexPtr();
  const int* inner = A.innerIndexPtr();
  const double* v = A.valuePtr();
  for (int c = 0; c < A.cols(); ++c) {
    const double xc = x[c];
    double sum[7] = {0, 0, 0, 0, 0, 0, 0};
    int q = outer[c], end = outer[c + 1];
    const double diag = take_diagonal(inner, v, c, q, end);
    double yc = diag * xc;
    for (; q < end; ++q) {
      const int r = inner[q];
      y[r] += v[q] * xc;
      yc += v[q] * x[r];
      sum[g[r] + 1] += v[q];
    }
    y[c] += yc;
    if (const int gc = g[c]; gc >= 0) {
      coarse_G_(gc, gc) += diag;
      for (int i = 0; i < k; ++i) coarse_G_(i, gc) += sum[i + 1], coarse_G_(gc, i) += sum[i + 1];
    }
  }
}

void LinearSolver::coarse_correction(const Groups& groups, Eigen::VectorXd& x) {
  // Galerkin on the coarse space of the group indicators 1_g: x += sum_g c_g 1_g with
  // (1_g^T A 1_h) c = 1_g^T r, so that the residual is orthogonal to every 1_g afterwards. The
  // A-norm error can only decrease (a projection onto a subspace); r is CG's recursive residual.
  const int k = groups.count;
  if (k == 0) return;
  const int* g = groups.of.data();
  using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>; // no heap
  using SmallVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;
  const Small G = coarse_G_.topLeftCorner(k, k); // from pcg's first product with A
  SmallVec s = SmallVec::Zero(k);
  for (int c = 0; c < int(x.size()); ++c)
    if (g[c] >= 0) s[g[c]] += r_[c];
  const SmallVec cg = G.ldlt().solve(s);
  for (int i = 0; i < int(x.size()); ++i)
    if (g[i] >= 0) x[i] += cg[g[i]];
}

double LinearSolver::factor_cost_in_iterations(const Eigen::SparseMatrix<double>& A) const {
  double flops = 0, lnz = 0;
  if (kind_ == Kind::Cholmod) {
    flops = impl_->common.fl, lnz = impl_->common.lnz;
  } else if (kind_ == Kind::EigenLDLT) {
    // Column j of L with c_j entries costs about c_j^2 multiply-adds.
    const auto& L = impl_->ldlt.matrixL().nestedExpression();
    for (int j = 0; j < L.outerSize(); ++j) {
      const double cj = L.outerIndexPtr()[j + 1] - L.outerIndexPtr()[j];
      flops += cj * cj, lnz += cj;
    }
  } else {
    return 1e300; // LU: never replaced by CG
  }
  return flops / (4 * (lnz + double(A.nonZeros())) + 1);
}

void LinearSolver::set_blas_threads(int n) {
  if (n <= 0) return;
  // OpenBLAS exports openblas_set_num_threads; the reference BLAS has no threads to set.
  using Fn = void (*)(int);
  if (auto f = reinterpret_cast<Fn>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) f(n);
}

} // namespace actspline
