// Forces from the body's surroundings (DESIGN.md §2, "F_ext + F_act + contact"): ground friction,
// contact with a rigid world. A force field acts on vertices; the simulation calls it in every
// force evaluation and, for implicit steps, adds its per-vertex Jacobian blocks to the matrix.
//
// A field may freeze quantities at the start of each step (friction coefficients, contact
// candidates and normals): begin_step() sees the state at the start of the step, add_forces()
// then evaluates the frozen model at whatever state the integrator asks for, and
// vertex_jacobians() returns its derivatives. end_step() sees the new state, e.g. to advance a
// rigid world by the same dt with the reaction forces of this step.
#pragma once

#include "core/elasticity.hpp"

#include <vector>

namespace actspline {

template <int D> class ForceField {
public:
  using Points = typename Simplex<D>::Points;
  using Mat = typename Simplex<D>::Mat;

  /// What a field sees of a step.
  struct StepInfo {
    const Mesh<D>& mesh;
    const Elasticity<D>& elasticity; ///< masses, deformation gradients
    double t;                        ///< time at the start of the step [s]
    double dt;                       ///< [s]
    bool implicit;                   ///< the integrator uses vertex_jacobians()
  };

  virtual ~ForceField() = default;
  /// Short name for reports ("ground_friction", "rigid_world").
  virtual const char* name() const = 0;
  /// Once per step, before any force evaluation, with the state (x, v) at the start of the step.
  virtual void begin_step(const StepInfo&, const Points& x, const Points& v) { (void)x, (void)v; }
  /// F += f(x, v) (D x #V).
  virtual void add_forces(const Points& x, const Points& v, Points& F) const = 0;
  /// True if the field has per-vertex Jacobian blocks; then K[j] += -df_j/dx_j and
  /// C[j] += -df_j/dv_j (both sized #V by the caller and zeroed). Blocks must be symmetric
  /// positive semi-definite: the implicit matrix stays symmetric positive definite.
  virtual bool add_vertex_jacobians(const Points& x, const Points& v, std::vector<Mat>& K,
                                    std::vector<Mat>& C) const {
    (void)x, (void)v, (void)K, (void)C;
    return false;
  }
  /// After the step, with the state at its start (x0, v0) and its end (x1, v1). The force the
  /// step applied to vertex j is f_j(x0, v0) for explicit steps and, for an implicit step with
  /// one Newton iteration, f_j(x0, v0) - K_j (x1 - x0) - C_j (v1 - v0) (the linearised force).
  virtual void end_step(const StepInfo&, const Points& x0, const Points& v0, const Points& x1,
                        const Points& v1) {
    (void)x0, (void)v0, (void)x1, (void)v1;
  }
  /// Energy the field holds in a state of its own (a rigid world: the bodies' kinetic energy and
  /// the contact springs' stored energy at mesh positions x) [J]. The energy guard adds it to the
  /// body's energy, so a fast prop does not count as energy from nowhere when it hits the body.
  virtual double energy(const Points& x) const {
    (void)x;
    return 0;
  }
  /// The energy guard keeps the state of its last passed check and rolls back to it on failure:
  /// a field with a state of its own saves it here (checkpoint) and returns to it (restore).
  /// (The rigid world saves its bodies' positions and velocities; its contact statistics and
  /// Box2D's warm-start caches are not rolled back: the run stops after a failed check.)
  virtual void checkpoint() {}
  virtual void restore() {}
};

/// Anisotropic ground friction, regularised Coulomb (a body seen from above, lying on the
/// ground): on vertex j with normal load N_j = m_j g,
///   f_j = -N_j (mu_t (t.v) t + mu_n (n.v) n) / sqrt(|v|^2 + eps^2),
/// t the body's axis at vertex j (its rest axis rotated with the vertex's neighbourhood), n the
/// normal to it. Below the regularisation speed eps the force is viscous (so a body at rest
/// relaxes to its static equilibrium); above it, its magnitude is the Coulomb value. The
/// coefficient N mu / sqrt(|v|^2 + eps^2) is frozen at the start of each step (lagged), which
/// makes the force linear in v within a step: implicit steps treat it exactly as a damping
/// matrix C_j, always symmetric positive semi-definite, so the friction never injects energy.
/// In 3D the same model acts in the ground plane normal to `up`: t is the rotated axis projected
/// onto that plane, n spans the rest of the plane, and there is no friction along `up` (the load
/// is carried by the ground, not by friction); only vertices listed as touching the ground feel
/// it; |v| is then the speed on the ground. (2D is the view from above: the whole plane is the
/// ground.)
template <int D> class GroundFriction : public ForceField<D> {
public:
  using typename ForceField<D>::Points;
  using typename ForceField<D>::Mat;
  using typename ForceField<D>::StepInfo;
  using Vec = typename Simplex<D>::Vec;

  struct Options {
    double mu_axial = 0.1;     ///< mu_t along the body axis [-]
    double mu_normal = 0.3;    ///< mu_n across it [-]
    double gravity = 9.81;     ///< g of the normal load [m/s^2]
    double regularize = 0.01;  ///< eps [m/s]
    Points axis;               ///< D x #V rest axis directions (unit); empty: +x everywhere
    std::vector<int> vertices; ///< vertices on the ground; empty: all
    /// 3D only: the ground's normal (normalised on construction), +y by default like the
    /// scenes' gravity (0, -g, 0). Ignored in 2D.
    Vec up = Vec::Unit(1);
  };

  GroundFriction(const Mesh<D>& mesh, const Eigen::VectorXd& masses, Options options);
  const char* name() const override { return "ground_friction"; }
  void begin_step(const StepInfo& info, const Points& x, const Points& v) override;
  void add_forces(const Points& x, const Points& v, Points& F) const override;
  bool add_vertex_jacobians(const Points& x, const Points& v, std::vector<Mat>& K,
                            std::vector<Mat>& C) const override;
  const Options& options() const { return opt_; }
  /// Current axis direction of each vertex (after the last begin_step).
  const Points& axis() const { return axis_; }
  /// Friction power -sum f.v at the state of the last begin_step [W] (>= 0).
  double dissipation() const { return dissipation_; }

private:
  Options opt_;
  std::vector<int> vertices_;
  Eigen::VectorXd load_;  // N_j per listed vertex
  Points axis_;           // current axis per mesh vertex
  std::vector<Mat> C_;    // frozen damping block per listed vertex
  std::vector<Mat> Fsum_; // begin_step's volume-weighted F sums per vertex (workspace)
  double dissipation_ = 0;
};

extern template class GroundFriction<2>;
extern template class GroundFriction<3>;

} // namespace actspline
