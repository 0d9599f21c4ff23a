// Snakes that crawl by lateral undulation: a travelling wave of contraction on alternating sides
// of the body, against anisotropic ground friction (core/force_field.hpp, GroundFriction), with
// implicit Euler steps.
//
// The body is src2d::snake() lying along +x, tail tip at x = 0 and head tip at x = length, so the
// initial heading (tail to head) is +x. Two splines run along its sides (left: w = +offset, y > 0
// at rest; right: w = -offset), each sampled from the tail end to the head end, so a segment's
// arc length s grows towards the head. The left side contracts by
//   alpha_L(s, t) = 1 - A max(0, sin(2 pi (s / lambda + d f t) + phase)),
// the right side the same with phase + pi, so where one side contracts the other is relaxed and
// the body's curvature follows sin(2 pi (s / lambda + d f t) + phase), a full sinusoid.
// d = CrawlWave::direction: with d = +1 the crests sit at s = -d f lambda t + const, i.e. the
// wave travels towards the tail (-s) at speed f lambda in the body frame, and the body crawls
// head first (+x); d = -1 sends the wave towards the head and the body backs up tail first.
// (DESIGN.md writes the wave as sin(2 pi (s / lambda - f t)), s from the spline's start: with s
// from the tail that is d = -1, the tail-first direction. As an Activation it is frequency = -d f.)
#pragma once

#include "core/activation.hpp"
#include "core/force_field.hpp"
#include "core/simulation.hpp"
#include "src2d/generators.hpp"

#include <memory>
#include <vector>

namespace actspline::src2d {

/// The sides of a body lying along +x: left is +y (w > 0), right is -y.
enum class Side { Left, Right };

/// The travelling wave of contraction (see the file comment).
struct CrawlWave {
  double frequency = 1.0;   ///< f [Hz], >= 0
  double amplitude = 0.3;   ///< A [-] in [0, 1): alpha goes down to 1 - A
  double wavelength = 0.75; ///< lambda [m] of spline arc length, > 0
  int direction = +1;       ///< +1: wave tail-ward, body crawls head first; -1: the reverse
  double phase = 0;         ///< [rad], of the left side (the right side adds pi)
  /// Wave speed f lambda [m/s] in the body frame.
  double speed() const { return frequency * wavelength; }
};

/// Throws actspline::Error naming the bad field of `wave`.
void validate(const CrawlWave& wave);

/// The activation of one side's spline (Activation::Kind::Wave) for a spline sampled from the
/// tail end to the head end: what a SplineSpec (or a scene's "wave" activation: frequency
/// -d f, phase as returned) needs to crawl.
Activation crawl_activation(const CrawlWave& wave, Side side);

/// alpha of one side at time t for segments whose mid-points lie at arc lengths s_mid [m] from
/// the spline's tail end (Simulation::splines()[i].s_mid): the values crawl_activation() gives.
/// For controllers that blend crawling with other poses and set them with Simulation::set_alpha.
Eigen::VectorXd crawl_alpha(const CrawlWave& wave, Side side, double t,
                            const Eigen::VectorXd& s_mid);

/// n + 1 spline points along one side of the snake at body offset |w| = offset (in (0, 1)), from
/// u = u0 (tail end) to u = u1 (head end), evenly spaced in arc length (a Catmull-Rom spline
/// through 9 points of the body frame, sampled with Spline::sample_arclength).
Eigen::Matrix2Xd side_spline_points(const SnakeShape& shape, Side side, double offset, double u0,
                                    double u1, int n);

/// Lesson 02's material: E = 2e5 Pa, nu = 0.3, density 1000 kg/m^3, thickness 0.05 m,
/// co-rotational plane stress, Rayleigh b_K = 0.01 s.
Material crawl_material();
/// Consistent transfer over a radius of 1.5 mean edge lengths (lesson 02's binding).
BindOptions crawl_bind();

/// A crawling snake. Defaults: lesson 02's body and material (length 1 m, width 0.08 m,
/// E = 2e5 Pa, thickness 0.05 m, density 1000 kg/m^3, co-rotational, Rayleigh b_K = 0.01 s) on a
/// coarser mesh (40 x 4 cells; the speed changes by < 1% at 80 x 8 and dt = 1 ms), side splines
/// at w = +-0.6 from u = 0.1 to 0.9 with kappa = 1000 N: quasi-static curvature amplitude about
/// kappa d A / (EI + 2 kappa d^2) ~ 15 A 1/m (d = 0.024 m the spline offset, EI = 0.43 N m^2),
/// 4.6 1/m at A = 0.3 (CrawlResult::curvature_amplitude measures it). The wave (f = 1 Hz,
/// A = 0.3, lambda = 0.75 m: about one wave on the 0.8 m of spline, slope amplitude ~0.6 rad) on
/// mu_axial = 0.1, mu_normal = 0.3 crawls head first at about 0.1 m/s (bench suite `crawl`).
struct CrawlOptions {
  CrawlWave wave;
  double mu_axial = 0.1;    ///< friction along the body axis [-]
  double mu_normal = 0.3;   ///< friction across it [-]
  double regularize = 0.01; ///< friction regularisation speed eps [m/s]
  double gravity = 9.81;    ///< normal load per vertex m_j g [m/s^2]
  int n_along = 40;         ///< mesh cells along the body
  int n_across = 4;         ///< mesh cells across it
  int segments = 0;         ///< spline segments per side; 0: n_along
  double dt = 2e-3;         ///< implicit Euler step [s]
  double duration = 3.0;    ///< simulated time [s]
  double transient = 1.0;   ///< time before the measurement window [s]
  SnakeShape shape;
  Material material = crawl_material();
  double kappa = 1000; ///< spline stiffness modulus [N] of each side
  double eta = 0;      ///< spline damping modulus [N s]
  double offset = 0.6; ///< side splines at w = +-offset (fraction of the local half-width)
  double u0 = 0.1;     ///< spline start along the body (tail end), fraction of its length
  double u1 = 0.9;     ///< spline end (head end)
  BindOptions bind = crawl_bind();
  bool splines = true;       ///< false: no splines (friction and elasticity only)
  int newton_iterations = 1; ///< implicit Euler Newton steps per time step
};

/// The parts of a crawling snake. spline index `left`/`right` in sim (-1 when options.splines is
/// false). Drive it with sim->step(); its splines follow crawl_activation() unless a controller
/// calls sim->set_alpha (e.g. with crawl_alpha()).
struct CrawlSnake {
  std::shared_ptr<const Mesh<2>> mesh;
  std::unique_ptr<Simulation<2>> sim;
  std::shared_ptr<GroundFriction<2>> friction;
  int left = -1, right = -1;
};

/// The simulation spec of a crawling snake (side splines, material, implicit Euler, dt).
SimulationSpec<2> crawl_spec(const CrawlOptions& opt);

/// Builds the mesh (src2d::snake), the simulation and the ground friction (axis +x at rest,
/// turning with the body). Throws actspline::Error on bad options.
CrawlSnake make_crawl_snake(const CrawlOptions& opt);

/// Where a body lying along +x at rest is and where it points.
struct BodyPose {
  Eigen::Vector2d com; ///< centre of mass [m]
  double heading = 0;  ///< angle [rad] of (COM of the front half - COM of the back half), the
                       ///< halves split at the rest COM's x; 0 at rest (not unwrapped)
};
BodyPose body_pose(const Simulation<2>& sim);

/// What a crawl run measured. The window is [window_start, window_end]: the whole wave periods
/// that fit after the transient (f = 0: all of [transient, duration]).
struct CrawlResult {
  double wave_speed = 0; ///< f lambda [m/s]
  double speed = 0; ///< mean COM velocity along the initial heading (+x) [m/s]; > 0: head first
  double lateral_speed = 0;  ///< mean COM velocity across it (+y, left) [m/s]
  double lateral_drift = 0;  ///< COM displacement across the initial heading over the window [m]
  double distance = 0;       ///< COM displacement along it over the window [m]
  double heading_change = 0; ///< period-mean heading over the last period of the window minus the
                             ///< initial heading (0) [rad]; > 0: turned left
  double heading_rate = 0;   ///< (last - first period-mean heading) / their time apart [rad/s]
                             ///< (0 with one period)
  double curvature_amplitude = 0; ///< mean over the window of sqrt(2) x the RMS curvature of the
                                  ///< mid-line of the two splines (ends left out) [1/m]
  double dissipation = 0;         ///< mean friction power over the window [W]
  double window_start = 0, window_end = 0;
  int periods = 0; ///< whole wave periods in the window
  long steps = 0;
  double mass = 0;                              ///< body mass [kg]
  std::vector<double> t, com_x, com_y, heading; ///< every step (t = 0 included), heading unwrapped
};

/// Builds the snake and runs it for opt.duration. Throws actspline::Error when the window holds
/// no whole period (duration - transient < 1 / f), NumericalError when the run fails.
CrawlResult run_crawl(const CrawlOptions& opt);

/// Runs an already built snake (from make_crawl_snake(opt), at time 0) and measures it.
CrawlResult measure_crawl(CrawlSnake& snake, const CrawlOptions& opt);

} // namespace actspline::src2d
