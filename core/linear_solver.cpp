#include "core/linear_solver.hpp"

#include <Eigen/SparseCholesky>
#include <Eigen/SparseLU>

#include <cholmod.h>
#include <dlfcn.h>

#include <cmath>
#include <stdexcept>

namespace actspline {

struct LinearSolver::Impl {
  // CHOLMOD: views of Eigen's arrays (no copies), the factor and reusable solve workspace.
  cholmod_common common;
  cholmod_factor* L = nullptr;
  cholmod_dense *X = nullptr, *Y = nullptr, *E = nullptr;
  bool started = false;
  // Eigen's solvers.
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Upper> ldlt;
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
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
    // Supernodal where the factor is dense enough to pay: CHOLMOD's own switch is 40 flops per
    // entry of L; on a 7000-tet body (80 per entry) the simplicial factorisation still measured
    // 1.6x faster, at 56,000 tets the supernodal one 6x faster (bench perf3d).
    common.supernodal = CHOLMOD_AUTO;
    common.supernodal_switch = 150;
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
    const int ok = cholmod_factorize(&s, m.L, &m.common);
    factored_ = ok && m.common.status == CHOLMOD_OK && m.L->minor == m.L->n;
    break;
  }
  case Kind::EigenLDLT:
    if (!m.analysed) m.ldlt.analyzePattern(A), m.analysed = true;
    m.ldlt.factorize(A);
    factored_ = m.ldlt.info() == Eigen::Success;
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
    // cholmod_solve2 keeps X, Y and E between calls: no allocation after the first solve.
    if (!cholmod_solve2(CHOLMOD_A, m.L, &B, nullptr, &m.X, nullptr, &m.Y, &m.E, &m.common))
      throw std::runtime_error("CHOLMOD solve failed");
    const double* xs = static_cast<const double*>(m.X->x);
    for (Eigen::Index i = 0; i < b.size(); ++i) x[i] = xs[i];
    break;
  }
  case Kind::EigenLDLT:
    x = m.ldlt.solve(b);
    break;
  case Kind::LU:
    x = m.lu.solve(b);
    break;
  }
}

void LinearSolver::symmetric_product(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& x,
                                     Eigen::VectorXd& y) {
  y.setZero(A.rows());
  const int* outer = A.outerIndexPtr();
  const int* inner = A.innerIndexPtr();
  const double* v = A.valuePtr();
  for (int c = 0; c < A.cols(); ++c) {
    const double xc = x[c];
    double yc = 0;
    for (int k = outer[c]; k < outer[c + 1]; ++k) {
      const int r = inner[k];
      y[r] += v[k] * xc;
      if (r != c) yc += v[k] * x[r];
    }
    y[c] += yc;
  }
}

LinearSolver::CgResult LinearSolver::pcg(const Eigen::SparseMatrix<double>& A,
                                         const Eigen::VectorXd& b, Eigen::VectorXd& x, double rtol,
                                         int max_iterations, const Warp* warp) {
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
  return res;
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
