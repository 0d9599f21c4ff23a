// Joint-angle targets for a skeleton moved by muscle splines: the 3D sibling of the letters'
// pose controller (src2d/pose.hpp). Given a requested angle per joint, it finds the contraction
// factors that hold the body there at rest, against gravity.
//
// Each controlled joint has an antagonistic pair of muscles and one drive u in [-1, 1]: u > 0
// contracts the agonist (alpha = 1 - u (1 - alpha_min)) with the antagonist relaxed (alpha = 1),
// u < 0 the antagonist. The joints' angles at equilibrium are a function theta(u) of the drives;
// the controller solves theta(u) = target by Broyden's method (a secant update of the Jacobian
// d theta / d u, started from finite differences), clamping u to [-1, 1].
//
// Equilibrium. A Newton static solve of the arm (Integrator::Static) needs the exact spline
// Jacobian W^T H B, which on the arm's 3D neighbourhoods costs about 110 ms to assemble per
// Newton step, and it did not converge in 100 steps at full gravity (measured on lesson 04's
// scene); so each equilibrium is found by damped implicit relaxation instead: implicit Euler
// steps with added mass-proportional damping, warm-started from the last equilibrium, until
// every vertex is slower than `settle_speed` (the equilibrium does not depend on damping). An
// equilibrium that does not settle within `max_settle_steps` is reported (`settled` false).
#pragma once

#include "core/simulation.hpp"

#include <memory>
#include <string>
#include <vector>

namespace actspline::src3d {

/// One controlled joint: which bone's angle, and the two muscles (spline indices) that move it.
struct JointControl {
  enum class Angle {
    Hinge,     ///< the bone's hinge angle (Skeleton::angle)
    Elevation, ///< the bone axis's angle above the horizontal plane (normal to gravity)
  };
  int bone = -1;
  Angle angle = Angle::Hinge;
  int agonist = -1;    ///< contracts for u > 0 (raises the angle)
  int antagonist = -1; ///< contracts for u < 0
};

struct ArmControlOptions {
  double tolerance = 1.0;      ///< [deg] stop when every joint is this close to its target
  int max_iterations = 15;     ///< equilibria after the first, at most
  double alpha_min = 0.3;      ///< the most a muscle contracts
  double settle_speed = 2e-3;  ///< [m/s] an equilibrium: every vertex slower than this
  int max_settle_steps = 600;  ///< implicit steps per equilibrium, at most
  double extra_damping = 10.0; ///< [1/s] mass-proportional damping added while relaxing
  double probe = 0.1;          ///< drive step of the finite-difference Jacobian
};

struct ArmControlResult {
  bool converged = false;             ///< every joint within tolerance, every equilibrium settled
  int iterations = 0;                 ///< equilibria solved (the first guess and probes included)
  long steps = 0;                     ///< implicit relaxation steps in total
  std::vector<double> target;         ///< [deg] per joint
  std::vector<double> angle;          ///< [deg] per joint at the returned equilibrium
  std::vector<double> drive;          ///< u per joint
  std::vector<Eigen::VectorXd> alpha; ///< per spline, the alphas of the returned equilibrium
  std::vector<double> max_error;      ///< [deg] worst joint error per iteration
  bool settled = true;                ///< the returned equilibrium settled
};

/// Holds a relaxing copy of a scene's simulation; solve() may be called for several targets in
/// a row (each starts from the last equilibrium).
class ArmController {
public:
  /// Throws Error on a joint without a bone or muscles, or a muscle used twice.
  ArmController(std::shared_ptr<const Mesh<3>> mesh, SimulationSpec<3> spec,
                std::vector<JointControl> joints, ArmControlOptions options = {});

  /// Alphas that hold the joints at `target_deg` (one per joint).
  ArmControlResult solve(const std::vector<double>& target_deg);

  /// The joint angles [deg] of the current state.
  std::vector<double> angles() const;
  /// Sets the drives and relaxes to equilibrium; returns false if it did not settle.
  bool relax(const std::vector<double>& drive);
  const Simulation<3>& simulation() const { return *sim_; }
  long steps() const { return steps_; }

private:
  std::unique_ptr<Simulation<3>> sim_;
  std::vector<JointControl> joints_;
  ArmControlOptions options_;
  long steps_ = 0;
};

} // namespace actspline::src3d
