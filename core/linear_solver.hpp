// Linear solves of the implicit and static steps: a sparse factorisation, and conjugate gradients
// preconditioned by the last factorisation, so that a matrix that changes a little from step to
// step (co-rotational and Neo-Hookean bodies) need not be factorised every step.
//
// Symmetric positive definite matrices (upper triangle stored) are factorised by CHOLMOD's
// supernodal Cholesky (SuiteSparse, with the BLAS the machine provides; measured against Eigen's
// simplicial LDL^T in `actspline bench --only perf3d`, which stays available as `eigen-ldlt`).
// Unsymmetric matrices (the exact spline Jacobian W^T H B with W != B) go to Eigen's sparse LU.
// The symbolic analysis (fill-reducing ordering, elimination tree) is done once per pattern.
#pragma once

#include <Eigen/SparseCore>

#include <memory>
#include <string>
#include <vector>

namespace actspline {

class LinearSolver {
public:
  enum class Kind {
    Cholmod,   ///< supernodal Cholesky (CHOLMOD), symmetric positive definite, upper triangle
    EigenLDLT, ///< Eigen's simplicial LDL^T, symmetric, upper triangle
    LU,        ///< Eigen's sparse LU, any square matrix, full storage
  };
  explicit LinearSolver(Kind kind = Kind::Cholmod);
  ~LinearSolver();
  LinearSolver(LinearSolver&&) noexcept;
  LinearSolver& operator=(LinearSolver&&) noexcept;

  Kind kind() const { return kind_; }
  /// Factorises A (analysing its pattern on the first call). False if A is not positive definite
  /// (Cholesky) or singular (LU).
  bool factorize(const Eigen::SparseMatrix<double>& A);
  bool has_factor() const { return factored_; }
  /// x = A_f^-1 b with the last factor A_f.
  void solve(const Eigen::VectorXd& b, Eigen::VectorXd& x);

  struct CgResult {
    int iterations = 0;
    bool converged = false;
    double residual = 0; ///< final |b - A x| / |b|
  };
  /// A change of variables around the factor: the preconditioner is Q A_f^-1 Q^T with
  /// Q = blocks of 3 x 3 (or 2 x 2) rotations; apply(v, transpose) replaces v by Q v or Q^T v.
  /// Any invertible Q keeps the preconditioner symmetric positive definite.
  struct Warp {
    virtual ~Warp() = default;
    virtual void apply(Eigen::VectorXd& v, bool transpose) const = 0;
  };
  /// A partition of some unknowns into at most 6 groups (`of[i]` in [0, count), or -1): the
  /// coarse space of their indicator vectors. For a body's velocities, the groups are the
  /// directions x, y (, z) of the free vertices: the indicators are rigid translations.
  struct Groups {
    std::vector<int> of;
    int count = 0;
    /// of[i] == i % count for every i (every unknown a vertex's, D to a vertex): the product
    /// then finds a row's group from its index, with no table and no memory-carried sums.
    bool periodic = false;
    /// Sets `periodic` from `of` and `count` (call after filling them).
    void update();
  };
  /// Conjugate gradients on A x = b (A symmetric, one triangle stored) preconditioned by the
  /// last factor (through `warp` when given); x is the initial guess and the result. Stops when
  /// |b - A x| <= rtol |b| or after max_iterations. With `groups`, a converged solve ends with a
  /// Galerkin correction on the groups' indicators, after which 1_g^T (b - A x) = 0 for every
  /// group (to CG's recursive residual): with rigid translations, the solve then keeps a free
  /// body's linear momentum to round-off whatever rtol is.
  CgResult pcg(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& b, Eigen::VectorXd& x,
               double rtol, int max_iterations, const Warp* warp = nullptr,
               const Groups* groups = nullptr);

  /// y = A x for A symmetric with one triangle stored (either).
  static void symmetric_product(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& x,
                                Eigen::VectorXd& y);

  /// The cost of the last factorisation in units of one CG iteration with it (two triangular
  /// solves and a product with A): flops of the factorisation over 4 (nnz(L) + nnz(A)).
  double factor_cost_in_iterations(const Eigen::SparseMatrix<double>& A) const;

  /// Threads the BLAS may use in CHOLMOD's supernodal kernels (OpenBLAS; 0: leave as is).
  static void set_blas_threads(int n);

private:
  /// G = (1_g^T A 1_h) for the groups, and y = A x, in one pass over A.
  void product_and_coarse_matrix(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& x,
                                 Eigen::VectorXd& y, const Groups& groups);
  void coarse_correction(const Groups& groups, Eigen::VectorXd& x);
  struct Impl;
  Kind kind_;
  std::unique_ptr<Impl> impl_;
  bool factored_ = false;
  Eigen::VectorXd r_, z_, p_, q_, w_;    // CG work vectors
  Eigen::Matrix<double, 6, 6> coarse_G_; // the groups' coarse matrix (top-left count x count)
};

/// The solver's name as scenes spell it.
constexpr const char* name(LinearSolver::Kind k) {
  return k == LinearSolver::Kind::Cholmod     ? "cholmod"
         : k == LinearSolver::Kind::EigenLDLT ? "eigen-ldlt"
                                              : "lu";
}

} // namespace actspline
