// The simulation loop of Figure 2: bind once, then per step
//   p, v_p = B x, B v          f = spline_forces(p, v_p, alpha(t))          (stage b)
//   F_act  = W^T f                                                          (stage c)
//   x, v   = integrate(M, C, k, F_ext + F_act)                              (stage d)
// Each stage is timed on its own; what a scene does not need is skipped and listed.
#pragma once

#include "core/activation.hpp"
#include "core/binding.hpp"
#include "core/elasticity.hpp"
#include "core/force_field.hpp"
#include "core/spline.hpp"
#include "core/spline_forces.hpp"
#include "core/system_matrix.hpp"

#include <Eigen/SparseCholesky>
#include <Eigen/SparseLU>

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace actspline {

enum class Integrator {
  SymplecticEuler, ///< explicit: v += h M^-1 f(x, v); x += h v
  ImplicitEuler,   ///< linearised backward Euler, Newton steps on request
  Static,          ///< quasi-static: each step solves the equilibrium at the step's activation
};

/// The integrator's name as scenes spell it.
constexpr const char* name(Integrator i) {
  switch (i) {
  case Integrator::SymplecticEuler:
    return "symplectic-euler";
  case Integrator::ImplicitEuler:
    return "implicit-euler";
  case Integrator::Static:
    return "static";
  }
  return "?";
}

/// One spline as the scene gives it: its rest spline points and how it acts.
template <int D> struct SplineSpec {
  std::string name = "spline";
  typename Simplex<D>::Points points; ///< D x (n+1) spline points at rest
  /// The control points the spline points were sampled from (eq. 1), kept for the figures'
  /// control polygon; may be empty (then no polygon is drawn).
  std::vector<typename Simplex<D>::Vec> control;
  BindOptions bind;
  /// Resolution-independent moduli (k_i = kappa / l0_i, c_i = eta / l0_i) unless raw is set.
  double kappa = 1000; ///< [N]
  double eta = 0;      ///< [N s]
  bool raw = false;    ///< use k and c per segment as given
  double k = 0;        ///< [N/m], when raw
  double c = 0;        ///< [N s/m], when raw
  Activation activation;
  /// What an inactive spline does (alpha = 1 on every segment and eta = 0, this step). `Spring`
  /// is eq. 4 as written: the spring still resists length changes. `Off`: a relaxed muscle that
  /// exerts no force; its force, transfer and matrix work is skipped for that step.
  enum class Inactive { Spring, Off } inactive = Inactive::Spring;
};

template <int D> struct SimulationSpec {
  Material material;
  std::vector<SplineSpec<D>> splines;
  std::vector<int> pinned;           ///< vertices held at their rest position
  typename Simplex<D>::Points loads; ///< D x #V nodal forces [N] (empty: none)
  typename Simplex<D>::Vec gravity = Simplex<D>::Vec::Zero(); ///< [m/s^2]
  Integrator integrator = Integrator::ImplicitEuler;
  double dt = 1e-3;               ///< [s]
  int newton_iterations = 1;      ///< implicit Euler: Newton steps per time step
  double newton_tolerance = 1e-8; ///< relative residual at which Newton stops early
  /// Implicit Euler: backtrack every Newton step (the first included) on the residual norm
  /// |M (v1 - v) - h f(x + h v1, v1)|, halving it up to 7 times until the norm decreases. Costs
  /// one force evaluation per trial (and one more per step); off: the plain steps.
  bool newton_line_search = false;
  int static_iterations = 50; ///< static: Newton steps at most per solve
  /// Implicit Euler: include the spline springs in the system matrix through W^T H B (stable for
  /// stiff splines; the matrix then changes every step). Static solves always include them.
  bool implicit_splines = true;
  /// Which operators carry the spline springs into the matrix: `Exact` is W^T H B (the true
  /// Jacobian; it couples every pair of neighbourhood vertices, so wide neighbourhoods make the
  /// factorisation expensive); `Local` is E^T H E with E the containing elements' barycentric
  /// operator: symmetric and as sparse as the mesh, it approximates only the Jacobian (the forces
  /// stay exact), so Newton converges linearly instead of quadratically where W != E.
  /// Applies to implicit Euler; static solves always use the exact Jacobian.
  enum class SplineJacobian { Exact, Local } spline_jacobian = SplineJacobian::Local;
  /// Energy guard: the run stops when total_energy() (kinetic + elastic + spline, plus what the
  /// force fields hold) exceeds this bound [J]. 0: automatic, 1000 x (initial energy + the most
  /// the splines can store at their activation, sum k_i/2 ((1 - alpha_i) l0_i)^2, + the work of
  /// loads and gravity over one body size). The initial energy is the largest total energy seen
  /// at construction, at add_force_field() and at set_state().
  /// < 0: off. Checked every `guard_every` steps.
  double energy_limit = 0;
  int guard_every = 10;
};

/// Names of the timed stages, in the order they run.
enum Stage { kActivation, kSplineForces, kTransfer, kExternal, kIntegrate, kGuard, kStageCount };
inline constexpr std::array<const char*, kStageCount> kStageNames = {
    "activation", "spline_forces", "transfer", "external", "integrate", "guard"};

/// A run that went numerically wrong: a non-finite state, or one that diverges (a vertex more
/// than 100 body sizes from rest). Inverted elements alone are not an error (the co-rotational
/// model recovers from inversion); metrics report how many there are.
struct NumericalError : Error {
  using Error::Error;
};

template <int D> class Simulation {
public:
  using S = Simplex<D>;
  using Vec = typename S::Vec;
  using Points = typename S::Points;

  /// Binds every spline (stage a). Throws Error on a bad spline or parameters.
  Simulation(std::shared_ptr<const Mesh<D>> mesh, SimulationSpec<D> spec);

  /// Advances one time step dt. Throws NumericalError (state left at the last good step).
  void step();

  // --- State (read-only snapshots for render and metrics) ---
  const Mesh<D>& mesh() const { return *mesh_; }
  const SimulationSpec<D>& spec() const { return spec_; }
  const Elasticity<D>& elasticity() const { return elastic_; }
  const Points& x() const { return x_; }
  const Points& v() const { return v_; }
  double time() const { return t_; }
  long steps() const { return steps_; }
  void set_state(const Points& x, const Points& v);
  /// Replaces spline s's contraction factors (one value, or one per segment) until the next
  /// call: for controllers that compute alpha outside the scene's activation. The spline's
  /// activation becomes `Kind::External` (no longer evaluated in time).
  void set_alpha(int s, const Eigen::VectorXd& alpha);

  /// Adds a force field (ground friction, a rigid world) evaluated in every step from now on.
  void add_force_field(std::shared_ptr<ForceField<D>> field);
  const std::vector<std::shared_ptr<ForceField<D>>>& force_fields() const { return fields_; }

  struct SplineState {
    std::string name;
    Binding<D> binding;
    SegmentCoefficients coef;
    Activation activation;
    Eigen::VectorXd s_mid;    ///< arc length of each segment's mid-point at rest [m]
    Eigen::VectorXd alpha;    ///< current contraction factors
    Points p, vp, f;          ///< spline points, their velocities and forces (last computed)
    std::vector<Vec> control; ///< control points (SplineSpec::control)
    bool damped = false;
    bool off_when_inactive = false; ///< SplineSpec::Inactive::Off
    bool active = true;             ///< false: off this step (forces zero, stages skipped)
    long inactive_steps = 0;        ///< steps in which it was off
  };
  const std::vector<SplineState>& splines() const { return splines_; }
  /// Spline-point positions p = B x of spline s for the current state.
  Points spline_points(int s) const;
  /// Total spline force transferred to the vertices, F_act = W^T f (D x #V), of the forces the
  /// last step computed.
  Points activation_forces() const;
  /// Spline s evaluated at the current state and time without changing anything: its points
  /// p = B x, forces f (eqs. 4-6; zero when it is off while inactive) and alpha(t) (for an
  /// external activation, what the controller set last).
  void current_spline_forces(int s, Points& p, Points& f, Eigen::VectorXd& alpha) const;

  // --- Metrics ---
  double kinetic_energy() const;
  double elastic_energy() const { return elastic_.energy(x_); }
  double spline_energy() const;
  /// kinetic + elastic + spline energy, plus what the force fields hold (ForceField::energy):
  /// what the energy guard checks [J].
  double total_energy() const;
  Vec linear_momentum() const;
  /// z-component in 2D (size 1), vector in 3D (size 3), about the origin.
  Eigen::VectorXd angular_momentum() const;
  double max_displacement() const;
  /// Elements with det F <= 0 in the current state.
  int inverted_elements() const;
  double spline_length(int s) const;

  // --- Cost accounting ---
  struct Timing {
    std::array<double, kStageCount> seconds{}; ///< accumulated wall time per stage
    std::array<long, kStageCount> calls{};
    long factorizations = 0; ///< numeric factorisations of the implicit matrix
    long solves = 0;         ///< linear solves
    long newton_iterations = 0;
    long guard_checks = 0; ///< energy evaluations of the guard
  };
  const Timing& timing() const { return timing_; }
  /// (stage or work, reason) pairs for what this scene does not need.
  std::vector<std::pair<std::string, std::string>> skipped() const;

private:
  void compute_spline_forces(const Points& x, const Points& v, double t, Points& Fact);
  void total_force(const Points& x, const Points& v, double t, Points& F);
  /// A = mass_scale M + elastic_scale K(x) [+ spline_k W^T H B + spline_c W^T C_s B].
  /// ... + field_k K_fields + field_c C_fields (the force fields' vertex blocks of this step).
  void assemble(const Points& x, double mass_scale, double elastic_scale, double spline_k,
                double spline_c, bool with_splines, double field_k, double field_c);
  void build_spline_slots();
  /// F -= scale (spline stiffness of the matrix) v, consistent with assemble().
  void add_spline_stiffness_product(const Points& x, const Points& v, double scale,
                                    Points& F) const;
  /// (left, right) operators of the spline Jacobian left^T H right, per spline_jacobian.
  std::pair<const RowOperator<D>&, const RowOperator<D>&>
  jacobian_operators(const SplineState& s) const;
  void factorize();
  void step_symplectic();
  void step_implicit();
  void step_static();
  void check(const char* stage, const Points& x_good) const;
  void check_energy();
  double energy_limit() const;
  [[noreturn]] void fail(const std::string& what, const Points& x_diag) const;
  typename ForceField<D>::StepInfo step_info(bool implicit) const;
  void add_field_stiffness_product(const Points& v, double scale, Points& F) const;
  void flatten_solve(const Points& rhs, Points& out);

  std::shared_ptr<const Mesh<D>> mesh_;
  SimulationSpec<D> spec_;
  Elasticity<D> elastic_;
  std::vector<SplineState> splines_;
  Points x_, v_, loads_, gravity_force_;
  std::vector<char> pinned_vertex_, fixed_dof_;
  Eigen::VectorXd mass_dof_;
  double t_ = 0;
  long steps_ = 0;
  bool damping_ = false;      // Rayleigh damping present
  bool has_external_ = false; // loads or gravity

  // Implicit solver state.
  std::unique_ptr<SystemMatrix<D>> A_;
  // Per spline and segment: the (coefficient, first value slot) pairs of W^T H B, see assemble.
  struct SplineSlots {
    std::vector<int> offset{0}; // entries of segment i: offset[i] .. offset[i+1]
    std::vector<double> coef;   // 0.5 w_rj b_ck (+1 if r == c else -1)
    std::vector<int> slot;      // D*D slots of block (j,k), then D*D of block (k,j)
  };
  std::vector<SplineSlots> spline_slots_;
  // Held by pointer: Eigen's solvers are not movable, and a Simulation is.
  std::unique_ptr<Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>>> ldlt_ =
      std::make_unique<Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>>>();
  std::unique_ptr<Eigen::SparseLU<Eigen::SparseMatrix<double>>> lu_ =
      std::make_unique<Eigen::SparseLU<Eigen::SparseMatrix<double>>>();
  bool use_lu_ = false; // unsymmetric matrix (a spline with W != B in the matrix)
  bool pattern_analyzed_ = false, factor_valid_ = false;
  bool factor_plain_ = false; // the factor is of M + hC + h^2 K alone (reusable)
  double factor_dt_ = 0;
  Timing timing_;

  std::vector<std::shared_ptr<ForceField<D>>> fields_;
  std::vector<typename S::Mat> field_K_, field_C_; // per-vertex Jacobian blocks of the fields
  bool field_jacobians_ = false;                   // some field has blocks this step
  Points x_good_, v_good_; // the state at the start of the current step (restored on failure)
  // Energy guard: the state at the last passed check (what a failed run keeps) and the bound.
  Points x_checked_, v_checked_;
  double t_checked_ = 0;
  long steps_checked_ = 0;
  double energy0_ = 0, capacity_max_ = 0, work_scale_ = 0;
};

extern template class Simulation<2>;
extern template class Simulation<3>;

} // namespace actspline
