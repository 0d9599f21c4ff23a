// Pose control (the paper's Figure 3: "explicit control of the poses of the bodies"): per-segment
// contraction factors on a body's two side splines so that its equilibrium centreline takes a
// target shape (a letter).
//
// Method. A side at signed distance d from the centreline (d > 0 on the left) of a strip bent to
// curvature kappa(s) has strain -kappa d, so the geometric first guess is alpha = 1 - kappa d on
// each side, clamped to [alpha_min, alpha_max]; with alpha_max = 1 (contraction only, the
// default) the concave side gets 1 - kappa |d| and the convex side 1. The body and the convex
// side's spring resist, so the first guess under-bends; the controller then iterates on the
// equilibrium pose: a static solve of the free body (Integrator::Static, warm-started), the
// turning angle of the simulated centreline over each spline segment against the target's
// turning over the same fraction of arc length, and a diagonal (per segment) secant update of the
// commanded curvature, kappa_cmd += G (kappa_target - kappa_sim), with G measured from the
// response (initially the first guess's kappa_cmd / kappa_sim, smoothed along the body). It stops
// when the RMS distance between the simulated centreline and the rigidly aligned target is below
// the tolerance (in body widths) or after max_iterations equilibria, and returns the best pose.
//
// Length. Contraction alone cannot bend a strip without shortening it: the concave side shortens
// and the convex side cannot lengthen, so the centreline shortens by about kappa |d| where it
// bends. The controller therefore controls the *shape*: the target is scaled to the simulated
// centreline's current length (arc-length correspondence) each iteration, and the result also
// reports the error against the target scaled to the rest length (rms_rest). Allowing
// alpha_max > 1 (the convex side extends) removes most of the shortening.
#pragma once

#include "core/simulation.hpp"
#include "src2d/generators.hpp"
#include "src2d/letters.hpp"

#include <memory>
#include <vector>

namespace actspline::src2d {

/// A body to pose: its rest mesh, its simulation setup (material and splines; the controller
/// sets the integrator) with two side splines, and the centreline it tracks.
struct PoseProblem {
  std::shared_ptr<const Mesh<2>> mesh;
  SimulationSpec<2> spec;
  int left = 0;  ///< index into spec.splines of the spline on the body's left (+w) side
  int right = 1; ///< ... and on its right (-w) side
  /// >= 3 rest centreline points, tail to head, inside (or on the boundary of) the mesh; they are
  /// bound barycentrically (snapped onto the mesh when just outside) and move with it.
  Eigen::Matrix2Xd centreline;
  double width = 0; ///< the body's full middle width [m]: the unit of the reported errors
};

/// The snake body of lesson 02 (1 m x 0.08 m, 60 x 6 cells, E = 2e5, nu = 0.3, thickness 0.05)
/// with the side splines a pose needs. Two values differ from lesson 02's bending snake, for
/// the letters' curvature (radius down to 1.2 body widths): kappa 3000 N instead of 400 and the
/// splines at 40% of the half-width instead of 60%. With contraction only the convex side's
/// spring (alpha = 1) resists the bend, so the concave side must shorten by about
/// kappa_bend d (2 + EI / (kappa d^2)); at 400 N and 60% S, C and A saturate at alpha_min = 0.3
/// (see tests/test_pose.cpp, "measure").
struct SnakePoseBody {
  SnakeShape shape; ///< default: 1 m long, 0.08 m wide
  int n_along = 60; ///< mesh cells along the body
  int n_across = 6; ///< mesh cells across
  Material material = {.youngs = 2e5,
                       .poisson = 0.3,
                       .density = 1000,
                       .model = ElasticModel::Corotational,
                       .plane = PlaneModel::Stress,
                       .thickness = 0.05,
                       .rayleigh_mass = 0,
                       .rayleigh_stiffness = 0.01};
  double kappa = 3000; ///< spline modulus [N], both sides
  double offset = 0.4; ///< side splines at w = +-offset (fraction of the local half-width)
  double from = 0.05;  ///< splines span u in [from, to] of the body
  double to = 0.95;
  int segments = 40;       ///< spline segments per side
  int control_points = 13; ///< Catmull-Rom control points per side, placed in the body frame
  BindOptions bind = {.scheme = Transfer::Consistent,
                      .radius = 1.5,
                      .radius_in_edges = true,
                      .snap_outside = false};
  int centreline_points = 121; ///< tracked centreline points, u = 0 .. 1
};
PoseProblem snake_pose_problem(const SnakePoseBody& body = {});

struct PoseOptions {
  double tolerance = 0.05; ///< stop when the RMS error is below this [body widths]
  int max_iterations = 30; ///< static equilibria after the first guess, at most
  double alpha_min = 0.3;  ///< lower bound on every alpha (> 0)
  double alpha_max = 1.0;  ///< upper bound; 1 = contraction only
  double relaxation = 1.0; ///< factor on the measured gain (< 1 damps the update)
  int samples = 200;       ///< arc-length samples of the alignment and error
  int glyph_points = 400;  ///< polyline resolution of a Glyph target
  int ramp_stages = 4;     ///< continuation stages of the first static solve from rest
  int static_calls = 8;    ///< Simulation::step() calls per equilibrium, at most
  /// Stop early when the best RMS has not improved by 1% over this many iterations (the pose is
  /// as close as the bounds on alpha allow).
  int stall_iterations = 5;
};

struct PoseResult {
  bool converged = false;  ///< rms <= tolerance
  bool saturated = false;  ///< some alpha of the best pose is within 0.01 of alpha_min (or of
                           ///< alpha_max > 1)
  int iterations = 0;      ///< equilibria solved after the first guess
  double rms = 0, max = 0; ///< [widths] vs the target scaled to the simulated length
  double rms_rest = 0, max_rest = 0;       ///< [widths] vs the target scaled to the rest length
  double rest_length = 0, length = 0;      ///< centreline length at rest and in the pose [m]
  Eigen::VectorXd alpha_left, alpha_right; ///< per segment, of the best pose
  Eigen::VectorXd first_left, first_right; ///< the geometric first guess
  std::vector<double> rms_history;         ///< [widths] per equilibrium; [0] is the first guess
  Eigen::Matrix2Xd x;                      ///< vertex positions of the best pose
  Eigen::Matrix2Xd centreline;             ///< its centreline (the tracked points)
  Eigen::Matrix2Xd target;                 ///< the target, scaled and aligned onto `centreline`
  long newton_iterations = 0;              ///< static Newton steps in total
  int static_solves = 0;                   ///< equilibria solved (first guess ramp included)
};

/// Holds a problem's static simulation and bindings, so repeated solves reuse them.
class PoseController {
public:
  /// Binds the splines and the centreline. Throws Error on a bad problem.
  explicit PoseController(PoseProblem problem);
  ~PoseController();

  /// Poses the body as `target` (a polyline of any scale, tail to head). Starts from rest.
  PoseResult solve(const Eigen::Matrix2Xd& target, const PoseOptions& options = {});
  PoseResult solve(const Glyph& glyph, const PoseOptions& options = {});

  /// The geometric first guess for `target` (scaled to the rest centreline length): per segment
  /// alpha = clamp(1 - kappa d, alpha_min, alpha_max), kappa the target's mean curvature over the
  /// segment, d the segment's signed offset. Returns {left, right}.
  std::pair<Eigen::VectorXd, Eigen::VectorXd> first_guess(const Eigen::Matrix2Xd& target,
                                                          const PoseOptions& options = {}) const;

  /// Static equilibrium with these alphas, warm-started from the current pose (or from rest,
  /// ramping alpha in `ramp_stages` stages). Returns the vertex positions.
  const Eigen::Matrix2Xd& equilibrium(const Eigen::VectorXd& left, const Eigen::VectorXd& right,
                                      bool from_rest = false, int ramp_stages = 1,
                                      int static_calls = 8);

  /// The tracked centreline of vertex positions x (2 x #V).
  Eigen::Matrix2Xd centreline(const Eigen::Matrix2Xd& x) const;
  /// Signed offset d of each segment of spline `side` (0 = left, 1 = right) from the rest
  /// centreline [m], and the rest centreline arc length of its mid-point [m].
  const Eigen::VectorXd& offsets(int side) const { return side_[side].d; }
  const Eigen::VectorXd& mid_arc(int side) const { return side_[side].s_mid; }
  double rest_length() const { return rest_length_; }
  const PoseProblem& problem() const { return problem_; }
  const Simulation<2>& simulation() const { return *sim_; }

private:
  struct Side {
    int spline = 0;
    Eigen::VectorXd s_node; ///< rest centreline arc length of each spline point
    Eigen::VectorXd s_mid, d;
  };
  PoseProblem problem_;
  std::unique_ptr<Simulation<2>> sim_;
  RowOperator<2> tracker_;
  Eigen::VectorXd s_rest_; ///< rest arc length of each centreline point
  double rest_length_ = 0;
  Side side_[2];
};

/// One call: PoseController(problem).solve(target, options).
PoseResult solve_pose(const PoseProblem& problem, const Eigen::Matrix2Xd& target,
                      const PoseOptions& options = {});

/// Dynamic check: the same alphas under implicit Euler from rest (ramped in over `ramp` s), run
/// until every vertex is slower than `settle_speed` or `max_time`; the rest state should be the
/// static pose. Damping changes how fast it settles, not where.
struct RelaxOptions {
  double dt = 2e-3;           ///< [s]
  double ramp = 0.2;          ///< [s] alpha ramps from 1 to its value
  double max_time = 6.0;      ///< [s]
  double rayleigh_mass = 5.0; ///< [1/s] added mass-proportional damping (settles faster)
  double settle_speed = 1e-5; ///< [m/s] largest vertex speed at rest
};
struct RelaxResult {
  bool settled = false;
  double time = 0; ///< [s] simulated
  long steps = 0;
  double max_speed = 0;    ///< [m/s] at the end
  double rms = 0, max = 0; ///< [widths] centreline at rest vs `x_static`'s, rigidly aligned
  Eigen::Matrix2Xd x;      ///< final vertex positions
};
RelaxResult relax_dynamic(const PoseProblem& problem, const Eigen::VectorXd& left,
                          const Eigen::VectorXd& right, const Eigen::Matrix2Xd& x_static,
                          const RelaxOptions& options = {});

} // namespace actspline::src2d
