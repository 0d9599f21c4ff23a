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
#include "core/linear_solver.hpp"
#include "core/reduced_matrix.hpp"
#include "core/skeleton.hpp"
#include "core/spline.hpp"
#include "core/spline_forces.hpp"
#include "core/unknowns.hpp"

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
  /// Second-order backward differentiation (BDF2): x1 = (4 x0 - x_-1)/3 + (2h/3) v1 and
  /// v1 = (4 v0 - v_-1)/3 + (2h/3) M^-1 f(x1, v1); the first step (and the first after
  /// set_state) is one backward-Euler step. The same Newton solve as implicit Euler, with h
  /// replaced by 2h/3 and (x0, v0) by the extrapolations (4 x0 - x_-1)/3, (4 v0 - v_-1)/3.
  BDF2,
};

/// Implicit Euler or BDF2: a Newton solve on M (v1 - v) - h' f(x + h' v1, v1) = 0 per step.
constexpr bool implicit_dynamics(Integrator i) {
  return i == Integrator::ImplicitEuler || i == Integrator::BDF2;
}

/// The integrator's name as scenes spell it.
constexpr const char* name(Integrator i) {
  switch (i) {
  case Integrator::SymplecticEuler:
    return "symplectic-euler";
  case Integrator::ImplicitEuler:
    return "implicit-euler";
  case Integrator::Static:
    return "static";
  case Integrator::BDF2:
    return "bdf2";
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
  int newton_iterations = 1;      ///< implicit Euler and BDF2: Newton steps per step
  double newton_tolerance = 1e-8; ///< relative residual at which Newton stops early
  /// Implicit Euler and BDF2: backtrack every Newton step (the first included) on the residual norm
  /// |M (v1 - v) - h f(x + h v1, v1)|, halving it up to 7 times until the norm decreases. Costs
  /// one force evaluation per trial (and one more per step); off: the plain steps.
  bool newton_line_search = false;
  int static_iterations = 50; ///< static: Newton steps at most per solve
  /// Static: load stepping. The first static step applies the external loads and gravity in n
  /// equal increments, each solved from the last one's state (n Newton solves of up to
  /// static_iterations steps each; converged when the last, full one converges). 0, automatic:
  /// the full load at once, and where that does not converge or its matrix fails to factorise,
  /// again from the start in 2, 4 and then 8 increments, until one converges; all tries
  /// together take at most 4 x static_iterations Newton steps. Without loads and gravity there
  /// is nothing to step; later steps start at the first one's state under the same loads.
  int load_steps = 0;
  /// The co-rotational stiffness in the matrix of implicit and static solves (core/
  /// elasticity.hpp): unset, exact for static solves (Newton converges quadratically) and
  /// warped for implicit steps (cheaper per step; one Newton step rarely needs more). With
  /// `Exact`, static solves try the true Hessian (the Neo-Hookean one too) before its
  /// projection; in implicit steps Rayleigh's b_K K is then the projected exact K as well.
  /// Ignored by symplectic Euler.
  std::optional<Tangent> tangent;
  /// Implicit Euler and BDF2: include the spline springs in the system matrix through W^T H B
  /// (stable for stiff splines; the matrix then changes every step). Static solves always include
  /// them.
  bool implicit_splines = true;
  /// Which operators carry the spline springs into the matrix: `Exact` is W^T H B (the true
  /// Jacobian; it couples every pair of neighbourhood vertices, so wide neighbourhoods make the
  /// factorisation expensive); `Local` is E^T H E with E the containing elements' barycentric
  /// operator: symmetric and as sparse as the mesh, it approximates only the Jacobian (the forces
  /// stay exact), so Newton converges linearly instead of quadratically where W != E.
  /// Applies to implicit Euler and BDF2; static solves always use the exact Jacobian.
  enum class SplineJacobian { Exact, Local } spline_jacobian = SplineJacobian::Local;
  /// Energy guard: the run stops when total_energy() (kinetic + elastic + spline, plus what the
  /// force fields hold) exceeds this bound [J]. 0: automatic, 1000 x (initial energy + the most
  /// the splines can store at their activation, sum k_i/2 ((1 - alpha_i) l0_i)^2, + the work of
  /// loads and gravity over one body size), plus a floor: the body's elastic energy at a uniform
  /// strain of 1e-3 (E 1e-6 V / 2), so that a passive body at rest is never a failure. The
  /// initial energy is the largest total energy seen at construction, at add_force_field() and
  /// at set_state().
  /// < 0: off. Checked every `guard_every` steps.
  double energy_limit = 0;
  int guard_every = 10;
  /// Rigid bones on joints (core/skeleton.hpp); their vertices follow the joints.
  std::vector<BoneSpec<D>> bones;
  /// The sparse factorisation of implicit and static solves.
  LinearSolver::Kind solver = LinearSolver::Kind::Cholmod;
  /// When the implicit matrix changes (co-rotational, Neo-Hookean, spline springs, force-field
  /// blocks): `Always` factorises it for every solve (exact); `Adaptive` solves it by conjugate
  /// gradients preconditioned by the last factorisation and factorises afresh only when that
  /// took more than `cg_refactor` iterations or did not converge (the matrix has drifted).
  /// Static solves always factorise.
  enum class Refactor { Always, Adaptive } refactor = Refactor::Adaptive;
  double cg_tolerance = 1e-4; ///< relative residual |b - A x| / |b| at which CG stops
  int cg_refactor = 30;       ///< CG iterations above which the next solve refactorises
  int cg_max_iterations = 40; ///< CG gives up (and the solve factorises) after this many
  /// Threads of the element loops (OpenMP). The factorisation and the solves run on one thread
  /// (see set_threads in simulation.cpp). Results do not depend on it: every sum is formed in
  /// the same order.
  int threads = 1;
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
  /// Lumped vertex masses [kg]: the elasticity's, less a bone's own elements (whose mass is in
  /// the bone's rigid body, Skeleton::mass).
  const Eigen::VectorXd& masses() const { return mass_; }
  const Points& x() const { return x_; }
  /// The reduced matrix of the last implicit or static step (nullptr before the first): what the
  /// solver factorised or solved by CG.
  const Eigen::SparseMatrix<double>* system_matrix() const { return A_ ? &A_->matrix() : nullptr; }
  const Points& v() const { return v_; }
  double time() const { return t_; }
  long steps() const { return steps_; }
  /// Sets positions and velocities. With a skeleton, the bones keep their state
  /// (set_skeleton_state) and the entries of their vertices are replaced by the bones' motion.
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

  // --- Skeleton ---
  /// Null when the scene has no bones.
  const Skeleton<D>* skeleton() const { return skeleton_.get(); }
  /// Each bone's velocity: lin is its centre of mass's, ang its angular velocity (world).
  const std::vector<typename Skeleton<D>::Twist>& bone_velocities() const { return bone_vel_; }
  /// Sets the joints' coordinates and the bones' velocities (v_com, omega), and moves the bone
  /// vertices accordingly.
  void set_skeleton_state(const typename Skeleton<D>::State& q,
                          const std::vector<typename Skeleton<D>::Twist>& velocities);
  /// Elements the elastic pass visits (all but those with every vertex fixed and, for rotation
  /// invariant materials, those inside one bone).
  const std::vector<int>& active_elements() const { return active_; }

  // --- Metrics ---
  /// Of the vertices' lumped masses and of the bones' rigid bodies.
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
    long guard_checks = 0;  ///< energy evaluations of the guard
    long cg_solves = 0;     ///< solves by CG with a factor of an earlier matrix
    long cg_iterations = 0; ///< their iterations in total
    long cg_failures = 0;   ///< CG solves that needed a fresh factorisation instead
    long limit_solves = 0;  ///< extra solves for active joint limits
    /// Within the integrate stage: the element passes (forces, rotations, stiffness and its
    /// scatter), the rest of the assembly (masses, spline springs, fields, bones), the
    /// factorisations and the solves (direct and CG) [s].
    double elements_s = 0, assembly_s = 0, factor_s = 0, solve_s = 0;
  };
  const Timing& timing() const { return timing_; }
  /// How the last Newton solve of a step ended (static solves, and implicit steps with more
  /// than one Newton iteration): converged means the residual fell below newton_tolerance times
  /// the forces' scale before the iteration cap.
  struct SolveStatus {
    bool converged = true;
    int iterations = 0;
    double residual = 0; ///< relative to the forces' scale
    /// The residual's round-off floor, relative like residual: static solves eps |diag A| |x|
    /// over the free unknowns, iterated implicit steps eps |h K_ii |x_i| + m_i |v_i|| (forces
    /// computed from absolute positions cannot be more exact).
    double floor = 0;
    /// Converged at the floor: newton_tolerance asked for less than the floor, and the residual
    /// reached the floor instead (as exact as double precision allows at these positions).
    bool at_floor = false;
    /// Static solves with the exact tangent: Newton steps that used the per-element projected
    /// Hessian because the true one was not positive definite or did not descend.
    int projected = 0;
    /// Static solves: the load increments of the solve that counted (1: the full load at once),
    /// and the Newton steps of the attempts before it that did not converge (automatic load
    /// stepping).
    int load_steps = 1;
    int discarded_iterations = 0;
  };
  const SolveStatus& last_solve() const { return last_solve_; }
  /// (stage or work, reason) pairs for what this scene does not need.
  std::vector<std::pair<std::string, std::string>> skipped() const;

private:
  using Twist = typename Skeleton<D>::Twist;
  void compute_spline_forces(const Points& x, const Points& v, double t, Points& Fact);
  /// F = f(x, v) at time t: loads, gravity, splines, fields, elasticity (and, with `rayleigh`,
  /// Rayleigh damping). With `pass`, the elastic pass also hands each element's stiffness to
  /// the matrix (scaled by k_scale).
  void total_force(const Points& x, const Points& v, double t, Points& F, bool rayleigh = true,
                   double k_scale = 0);
  /// A_r = P^T (mass_scale M + elastic_scale K(x) [+ spline_k K_s + spline_c C_s] + field_k
  /// K_f + field_c C_f) P + mass_scale M_rigid. With elastic_scale != 0 the elastic stiffness
  /// comes from total_force(..., k_scale) (one element pass), not from here.
  void assemble_rest(const Points& x, double mass_scale, double spline_k, double spline_c,
                     bool with_splines, double field_k, double field_c);
  void build_matrix();
  void build_linear_stiffness();
  /// F -= scale L^T (k_w H + c_w C) R v for the spline springs in the matrix (H stiffness, C
  /// damping blocks; (L, R) the operators of jacobian_operators()).
  void add_spline_product(const Points& x, const Points& v, double scale, double k_w, double c_w,
                          Points& F) const;
  std::pair<const RowOperator<D>&, const RowOperator<D>&>
  jacobian_operators(const SplineState& s) const;
  /// Factorises A_ (throws NumericalError if it cannot be, unless may_fail: then false).
  bool factorize(bool may_fail = false);
  /// u = A_r^-1 b, factorising or by CG with the last factor (spec_.refactor); u holds the
  /// initial guess for CG.
  void solve(const Eigen::VectorXd& b, Eigen::VectorXd& u, bool matrix_changed);
  /// Joint limits: corrects u (a solution of A_r u = b) so that no limit is passed after h u.
  void enforce_limits(Eigen::VectorXd& u, double h, bool matrix_changed);
  /// Reduced momentum-like terms of the bones: rhs += sum_b (projection of the bone's velocity
  /// field onto each joint rate) [+ h gravity on the bone volume].
  void add_rigid_rhs(Eigen::VectorXd& rhs, double h, bool momentum) const;
  /// rhs += scale M_rigid u (the bones' rigid mass times joint rates).
  void add_rigid_product(const Eigen::VectorXd& u, double scale, Eigen::VectorXd& rhs) const;
  /// Positions after moving by h u from the start of the step (free vertices x0 + h v, bones by
  /// their joints); leaves the skeleton at that configuration.
  void move(const Eigen::VectorXd& u, double h, Points& x);
  void update_bone_velocities(const Eigen::VectorXd& u);
  void step_symplectic();
  /// One backward-Euler solve of weight h from the current (x_, v_) to time t1 (see BDF2).
  void step_implicit(double h, double t1);
  void step_bdf2();
  void step_static();
  /// The static potential at x (elastic + spline springs - work of loads and gravity), and in
  /// `scale` the sum of its terms' magnitudes (its round-off is about eps times that).
  double potential(const Points& x, double* scale);
  /// The Newton residual's round-off floor (SolveStatus::floor, absolute): static solves
  /// (0, 1, false), implicit steps (1 + h a_M, h / (h b_K + h^2), true).
  double round_off_floor(double mass_scale, double k_scale, bool velocities) const;
  void check(const char* stage, const Points& x_good) const;
  void check_energy();
  double energy_limit() const;
  [[noreturn]] void fail(const std::string& what, const Points& x_diag) const;
  typename ForceField<D>::StepInfo step_info(bool implicit) const;
  void add_field_damping_product(const Points& v, double scale, Points& F) const;

  std::shared_ptr<const Mesh<D>> mesh_;
  SimulationSpec<D> spec_;
  Elasticity<D> elastic_;
  Tangent tangent_ = Tangent::Warped; // spec_.tangent resolved for the integrator
  bool project_ = true;               // exact Hessians projected (Elasticity::Pass::project)
  typename Elasticity<D>::Workspace pass_work_; // per-element results of a parallel pass
  std::unique_ptr<Skeleton<D>> skeleton_;
  std::unique_ptr<Unknowns<D>> unknowns_;
  std::vector<SplineState> splines_;
  Points x_, v_, loads_, gravity_force_;
  std::vector<char> pinned_vertex_;
  Eigen::VectorXd mass_;    // lumped vertex masses (a bone's own elements excluded)
  std::vector<int> active_; // elements of the elastic pass
  double t_ = 0;
  long steps_ = 0;
  bool damping_ = false;      // Rayleigh damping present
  bool has_external_ = false; // loads or gravity
  std::vector<Twist> bone_vel_;

  // Implicit solver state.
  std::unique_ptr<ReducedMatrix<D>> A_;
  // Per spline and segment: its group of pair terms in A_ (the entries of W^T H B, merged by
  // slot; see build_matrix and assemble_rest).
  std::vector<std::vector<int>> spline_groups_;
  LinearSolver solver_;
  LinearSolver::Groups translations_; // CG's coarse space (momentum to round-off)
  // The linear model's stiffness over all vertices (upper triangle; built on first use) and
  // the product's work vectors.
  Eigen::SparseMatrix<double> K_linear_;
  Eigen::VectorXd lin_w_, lin_f_;
  bool use_lu_ = false; // unsymmetric matrix (a spline with W != B in the matrix)
  bool factor_valid_ = false;
  bool factor_plain_ = false;               // the factor is of M + hC + h^2 K alone (reusable)
  bool factor_current_ = false;             // the factor is of the matrix as assembled now
  double factor_cost_ = 0, cycle_cost_ = 0; // in CG iterations (see solve())
  long cycle_steps_ = 0;
  bool refactor_next_ = true; // CG needed too many iterations: factorise the next matrix
  double factor_dt_ = 0;
  Timing timing_;
  SolveStatus last_solve_;

  std::vector<std::shared_ptr<ForceField<D>>> fields_;
  std::vector<typename S::Mat> field_K_, field_C_; // per-vertex Jacobian blocks of the fields
  bool field_jacobians_ = false;                   // some field has blocks this step
  // The state at the start of the current step (restored on failure) and step buffers.
  struct Checkpoint {
    Points x, v;
    typename Skeleton<D>::State q;
    std::vector<Twist> bone_vel;
    double t = 0;
    long steps = 0;
  };
  void save(Checkpoint& c) const;
  void restore(const Checkpoint& c);
  Checkpoint good_;    // start of the current step
  Checkpoint checked_; // the last state the energy guard passed
  Points F_, G_, xt_, vt_, p_, pv_, q_;
  Eigen::VectorXd b_, u_, du_, r_;
  std::vector<Eigen::VectorXd> limit_guess_; // per Skeleton::Limit::id: A^-1 g of the last step
  // Warp-cancelling preconditioner of CG (co-rotational): the body's local rotation since the
  // last factorisation, per free vertex (the mean rotation of its elements) and per bone.
  struct Warp : LinearSolver::Warp {
    const Simulation* sim = nullptr;
    void apply(Eigen::VectorXd& v, bool transpose) const override;
  };
  void update_warp();
  Warp warp_;
  bool use_warp_ = false;
  bool rotations_warm_ = false; // elem_rot_ holds the rotations of an earlier pass
  std::vector<typename S::Mat> elem_rot_, vert_rot_, vert_rot_f_, warp_q_, bone_rot_f_, bone_q_;
  std::vector<std::pair<int, int>> warp_free_; // (vertex, its first unknown) of the free vertices
  Eigen::VectorXd vert_weight_;
  double energy0_ = 0, capacity_max_ = 0, work_scale_ = 0;
  // BDF2: the state one step back (valid when have_prev_; a restart makes the next step BDF1).
  Points prev_x_, prev_v_;
  bool have_prev_ = false;
};

extern template class Simulation<2>;
extern template class Simulation<3>;

} // namespace actspline
