#include "src2d/pose.hpp"

#include "core/spatial_grid.hpp"
#include "core/spline.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace actspline::src2d {

namespace {

/// Linear interpolation of y(x) at q, xs increasing, clamped to the end values.
double interp(const Eigen::VectorXd& xs, const Eigen::VectorXd& ys, double q) {
  const Eigen::Index n = xs.size();
  if (q <= xs[0]) return ys[0];
  if (q >= xs[n - 1]) return ys[n - 1];
  const auto it = std::upper_bound(xs.data(), xs.data() + n, q);
  const Eigen::Index j = std::clamp<Eigen::Index>(it - xs.data(), 1, n - 1);
  const double h = xs[j] - xs[j - 1];
  const double t = h > 0 ? (q - xs[j - 1]) / h : 0.0;
  return (1 - t) * ys[j - 1] + t * ys[j];
}

/// Arc length along the polyline P (cumulative lengths arc) of the nearest point to p, and the
/// signed distance of p from it (> 0 on the left of the direction of travel).
std::pair<double, double> project(const Eigen::Matrix2Xd& P, const Eigen::VectorXd& arc,
                                  const Eigen::Vector2d& p) {
  double best = std::numeric_limits<double>::infinity(), s = 0, d = 0;
  for (Eigen::Index j = 0; j + 1 < P.cols(); ++j) {
    const Eigen::Vector2d a = P.col(j), e = P.col(j + 1) - P.col(j);
    const double l2 = e.squaredNorm();
    if (l2 == 0) continue;
    const double t = std::clamp((p - a).dot(e) / l2, 0.0, 1.0);
    const Eigen::Vector2d r = p - (a + t * e);
    const double dist = r.norm();
    if (dist < best) {
      best = dist;
      s = arc[j] + t * std::sqrt(l2);
      d = (e.x() * r.y() - e.y() * r.x()) >= 0 ? dist : -dist;
    }
  }
  return {s, d};
}

/// A curve's direction angle as a function of arc length: chord angles (unwrapped) at the
/// chords' mid-points.
struct AngleCurve {
  Eigen::VectorXd s_mid, theta;
  AngleCurve(const Eigen::Matrix2Xd& P, const Eigen::VectorXd& param) {
    theta = chord_angles(P);
    s_mid = 0.5 * (param.head(param.size() - 1) + param.tail(param.size() - 1));
  }
  double operator()(double s) const { return interp(s_mid, theta, s); }
};

[[noreturn]] void bad(const std::string& what) {
  throw Error("pose: " + what);
}

void check_options(const PoseOptions& o) {
  if (!(o.tolerance > 0)) bad("tolerance must be > 0");
  if (o.max_iterations < 0) bad("max_iterations must be >= 0");
  if (!(o.alpha_min > 0 && o.alpha_min <= 1)) bad("alpha_min must be in (0, 1]");
  if (!(o.alpha_max >= 1)) bad("alpha_max must be >= 1 (1: contraction only)");
  if (!(o.relaxation > 0 && o.relaxation <= 2)) bad("relaxation must be in (0, 2]");
  if (o.samples < 2) bad("samples must be >= 2");
  if (o.glyph_points < 2) bad("glyph_points must be >= 2");
  if (o.ramp_stages < 1) bad("ramp_stages must be >= 1");
  if (o.static_calls < 1) bad("static_calls must be >= 1");
  if (o.stall_iterations < 1) bad("stall_iterations must be >= 1");
}

} // namespace

PoseProblem snake_pose_problem(const SnakePoseBody& b) {
  const TriMesh tm = snake(b.shape, b.n_along, b.n_across);
  const BodyFrame2 frame = snake_frame(b.shape);
  PoseProblem p;
  p.mesh = std::make_shared<const Mesh<2>>(tm.X, tm.T);
  p.spec.material = b.material;
  for (int side = 0; side < 2; ++side) {
    SplineSpec<2> s;
    s.name = side == 0 ? "left" : "right";
    const auto cps =
        frame_polyline(frame, side == 0 ? b.offset : -b.offset, b.from, b.to, b.control_points);
    const Spline<2> curve(cps, Basis::CatmullRom);
    const auto pts = curve.sample_arclength(b.segments);
    s.points.resize(2, Eigen::Index(pts.size()));
    for (size_t k = 0; k < pts.size(); ++k) s.points.col(Eigen::Index(k)) = pts[k];
    s.bind = b.bind;
    s.kappa = b.kappa;
    p.spec.splines.push_back(std::move(s));
  }
  p.left = 0, p.right = 1;
  const auto c = frame_polyline(frame, 0.0, 0.0, 1.0, b.centreline_points);
  p.centreline.resize(2, Eigen::Index(c.size()));
  for (size_t k = 0; k < c.size(); ++k) p.centreline.col(Eigen::Index(k)) = c[k];
  p.width = b.shape.width;
  return p;
}

PoseController::PoseController(PoseProblem problem) : problem_(std::move(problem)) {
  const auto& P = problem_;
  if (!P.mesh) bad("the problem has no mesh");
  const int ns = int(P.spec.splines.size());
  if (P.left < 0 || P.left >= ns || P.right < 0 || P.right >= ns || P.left == P.right)
    bad("left and right must be two different spline indices in [0, " + std::to_string(ns) + ")");
  if (P.centreline.cols() < 3) bad("the centreline needs at least 3 points");
  if (!(P.width > 0)) bad("width must be > 0");
  SimulationSpec<2> spec = P.spec;
  spec.integrator = Integrator::Static;
  spec.dt = 1.0;
  spec.energy_limit = -1; // no dynamics: the energy guard has nothing to watch
  spec.static_iterations = 50;
  spec.newton_tolerance = 1e-9;
  sim_ = std::make_unique<Simulation<2>>(P.mesh, spec);

  const SpatialGrid<2> grid(*P.mesh);
  BindOptions bo;
  bo.scheme = Transfer::Barycentric;
  bo.snap_outside = true; // tips of the centreline lie on the boundary
  tracker_ = bind<2>(*P.mesh, grid, P.centreline, bo, "centreline").B;
  s_rest_ = arc_lengths(P.centreline);
  rest_length_ = s_rest_[s_rest_.size() - 1];
  if (!(rest_length_ > 0)) bad("the centreline has zero length");

  for (int k = 0; k < 2; ++k) {
    Side& sd = side_[k];
    sd.spline = k == 0 ? P.left : P.right;
    const auto& b = sim_->splines()[size_t(sd.spline)].binding;
    const Eigen::Index n = b.l0.size();
    sd.s_node.resize(n + 1);
    for (Eigen::Index j = 0; j <= n; ++j)
      sd.s_node[j] = project(P.centreline, s_rest_, b.p0.col(j)).first;
    sd.s_mid.resize(n), sd.d.resize(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      const auto [s, d] = project(P.centreline, s_rest_, 0.5 * (b.p0.col(i) + b.p0.col(i + 1)));
      sd.s_mid[i] = s, sd.d[i] = d;
    }
  }
  if (!(side_[0].d.minCoeff() > 0)) bad("the left spline must lie on the left of the centreline");
  if (!(side_[1].d.maxCoeff() < 0)) bad("the right spline must lie on the right of the centreline");
  for (int k = 0; k < 2; ++k)
    for (Eigen::Index j = 0; j + 1 < side_[k].s_node.size(); ++j)
      if (!(side_[k].s_node[j + 1] > side_[k].s_node[j]))
        bad(std::string(k == 0 ? "left" : "right") +
            " spline must run from tail to head along the centreline");
}

PoseController::~PoseController() = default;

Eigen::Matrix2Xd PoseController::centreline(const Eigen::Matrix2Xd& x) const {
  Simplex<2>::Points out;
  tracker_.apply(x, out);
  return out;
}

std::pair<Eigen::VectorXd, Eigen::VectorXd>
PoseController::first_guess(const Eigen::Matrix2Xd& target, const PoseOptions& o) const {
  check_options(o);
  const Eigen::Matrix2Xd T = scale_to_length(resample(target, 1000), rest_length_);
  const AngleCurve th(T, arc_lengths(T));
  std::pair<Eigen::VectorXd, Eigen::VectorXd> out;
  for (int k = 0; k < 2; ++k) {
    const Side& sd = side_[k];
    Eigen::VectorXd& a = k == 0 ? out.first : out.second;
    a.resize(sd.d.size());
    for (Eigen::Index i = 0; i < a.size(); ++i) {
      const double s0 = sd.s_node[i], s1 = sd.s_node[i + 1];
      const double kappa = (th(s1) - th(s0)) / (s1 - s0);
      a[i] = std::clamp(1 - kappa * sd.d[i], o.alpha_min, o.alpha_max);
    }
  }
  return out;
}

const Eigen::Matrix2Xd& PoseController::equilibrium(const Eigen::VectorXd& left,
                                                    const Eigen::VectorXd& right, bool from_rest,
                                                    int ramp_stages, int static_calls) {
  Simulation<2>& sim = *sim_;
  const Simplex<2>::Points zero = Simplex<2>::Points::Zero(2, sim.x().cols());
  auto solve_at = [&](double lambda) {
    sim.set_alpha(side_[0].spline,
                  (1 - lambda) * Eigen::VectorXd::Ones(left.size()) + lambda * left);
    sim.set_alpha(side_[1].spline,
                  (1 - lambda) * Eigen::VectorXd::Ones(right.size()) + lambda * right);
    for (int c = 0; c < static_calls; ++c) {
      const long before = sim.timing().newton_iterations;
      sim.step();
      if (sim.timing().newton_iterations == before) break; // converged at the start of the step
    }
  };
  try {
    if (from_rest) sim.set_state(problem_.mesh->rest(), zero);
    const int stages = from_rest ? std::max(1, ramp_stages) : 1;
    for (int k = 1; k <= stages; ++k) solve_at(double(k) / stages);
  } catch (const NumericalError&) {
    // Retry from rest with a finer ramp; a second failure is reported.
    sim.set_state(problem_.mesh->rest(), zero);
    const int stages = 4 * std::max(1, ramp_stages);
    for (int k = 1; k <= stages; ++k) solve_at(double(k) / stages);
  }
  return sim.x();
}

PoseResult PoseController::solve(const Glyph& glyph, const PoseOptions& options) {
  check_options(options);
  return solve(glyph.polyline(options.glyph_points), options);
}

PoseResult PoseController::solve(const Eigen::Matrix2Xd& target_in, const PoseOptions& o) {
  check_options(o);
  const Eigen::Matrix2Xd T = scale_to_length(resample(target_in, 1000), 1.0);
  const AngleCurve th_target(T, arc_lengths(T)); // angle vs normalised arc length
  const double W = problem_.width;
  const long newton0 = sim_->timing().newton_iterations;

  // The command lives on the left spline's segments (rest arc lengths s_mid); the right spline
  // reads it at its own segment mid-points. alpha = clamp(1 - kappa_cmd d).
  const Side& L = side_[0];
  const Side& R = side_[1];
  const Eigen::Index n = L.d.size();
  Eigen::VectorXd kcmd(n);
  {
    const AngleCurve th0(T * rest_length_, arc_lengths(T * rest_length_));
    for (Eigen::Index i = 0; i < n; ++i)
      kcmd[i] = (th0(L.s_node[i + 1]) - th0(L.s_node[i])) / (L.s_node[i + 1] - L.s_node[i]);
  }
  // Bounds on the command: beyond them both sides are clamped (anti-windup).
  Eigen::VectorXd klo(n), khi(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double dl = L.d[i], dr = -interp(R.s_mid, R.d, L.s_mid[i]); // both > 0
    khi[i] = std::max((1 - o.alpha_min) / dl, (o.alpha_max - 1) / dr);
    klo[i] = -std::max((1 - o.alpha_min) / dr, (o.alpha_max - 1) / dl);
  }
  auto alphas = [&](const Eigen::VectorXd& k) {
    std::pair<Eigen::VectorXd, Eigen::VectorXd> a{Eigen::VectorXd(n), Eigen::VectorXd(R.d.size())};
    for (Eigen::Index i = 0; i < n; ++i)
      a.first[i] = std::clamp(1 - k[i] * L.d[i], o.alpha_min, o.alpha_max);
    for (Eigen::Index i = 0; i < R.d.size(); ++i)
      a.second[i] =
          std::clamp(1 - interp(L.s_mid, k, R.s_mid[i]) * R.d[i], o.alpha_min, o.alpha_max);
    return a;
  };

  // Measures a pose: simulated and wanted curvature per command segment, and the errors.
  struct Measure {
    Eigen::VectorXd ksim, kwant;
    double rms, max, rms_rest, max_rest, length;
    Eigen::Matrix2Xd C, target;
  };
  auto measure = [&](const Eigen::Matrix2Xd& x) {
    Measure m;
    m.C = centreline(x);
    const Eigen::VectorXd s_sim = arc_lengths(m.C);
    m.length = s_sim[s_sim.size() - 1];
    const AngleCurve th_sim(m.C, s_rest_); // angle vs rest (material) arc length
    m.ksim.resize(n), m.kwant.resize(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      const double a = L.s_node[i], b = L.s_node[i + 1];
      const double sa = interp(s_rest_, s_sim, a), sb = interp(s_rest_, s_sim, b);
      m.ksim[i] = (th_sim(b) - th_sim(a)) / (sb - sa);
      m.kwant[i] = (th_target(sb / m.length) - th_target(sa / m.length)) / (sb - sa);
    }
    const Alignment al = align_arclength(T * m.length, m.C, o.samples);
    m.rms = al.rms / W, m.max = al.max / W, m.target = al.moved;
    const Alignment ar = align_arclength(T * rest_length_, m.C, o.samples);
    m.rms_rest = ar.rms / W, m.max_rest = ar.max / W;
    return m;
  };

  PoseResult res;
  res.rest_length = rest_length_;
  std::tie(res.first_left, res.first_right) = alphas(kcmd);
  Eigen::VectorXd kbest = kcmd;
  double best = std::numeric_limits<double>::infinity();
  Measure mbest;
  Eigen::Matrix2Xd xbest;
  auto record = [&](const Measure& m, const Eigen::VectorXd& k) {
    res.rms_history.push_back(m.rms);
    if (m.rms < best) best = m.rms, mbest = m, kbest = k, xbest = sim_->x();
  };

  // First guess, from rest with a ramp.
  auto [al0, ar0] = alphas(kcmd);
  equilibrium(al0, ar0, true, o.ramp_stages, o.static_calls);
  res.static_solves += o.ramp_stages;
  Measure m = measure(sim_->x());
  record(m, kcmd);

  // Gain G = d kappa_cmd / d kappa_sim, measured from the first guess's response: a regression
  // over a window of segments (the body smooths the response over about a width), limited.
  Eigen::VectorXd G(n);
  auto regress = [&](const Eigen::VectorXd& dc, const Eigen::VectorXd& ds, Eigen::VectorXd& g,
                     bool keep_old) {
    const int w = 3;
    const double global = dc.dot(ds) / std::max(ds.squaredNorm(), 1e-300);
    const double scale = ds.cwiseAbs().maxCoeff();
    for (Eigen::Index i = 0; i < n; ++i) {
      double num = 0, den = 0;
      for (Eigen::Index j = std::max<Eigen::Index>(0, i - w); j <= std::min(n - 1, i + w); ++j)
        num += dc[j] * ds[j], den += ds[j] * ds[j];
      double gi = den > 1e-4 * scale * scale * (2 * w + 1) ? num / den : keep_old ? g[i] : global;
      if (!std::isfinite(gi)) gi = keep_old ? g[i] : 2.0;
      g[i] = std::clamp(gi, 1.0, 10.0);
    }
  };
  regress(kcmd, m.ksim, G, false);

  Eigen::VectorXd kprev = kcmd, ksim_prev = m.ksim;
  int best_at = 0; // iteration of the last 1% improvement
  double best_mark = best;
  for (int it = 0; it < o.max_iterations && best > o.tolerance; ++it) {
    if (it - best_at >= o.stall_iterations) break; // stalled: alpha is at its bounds
    const Eigen::VectorXd err = m.kwant - m.ksim;
    kcmd = (kcmd + o.relaxation * G.cwiseProduct(err)).cwiseMax(klo).cwiseMin(khi);
    auto [al, ar] = alphas(kcmd);
    equilibrium(al, ar, false, 1, o.static_calls);
    ++res.static_solves;
    ++res.iterations;
    m = measure(sim_->x());
    record(m, kcmd);
    if (best < 0.99 * best_mark) best_mark = best, best_at = it + 1;
    // Secant update of the gain from this step's change, where the change is informative.
    const Eigen::VectorXd dc = kcmd - kprev, ds = m.ksim - ksim_prev;
    Eigen::VectorXd Gn = G;
    regress(dc, ds, Gn, true);
    G = 0.5 * (G + Gn);
    kprev = kcmd, ksim_prev = m.ksim;
  }

  res.converged = best <= o.tolerance;
  std::tie(res.alpha_left, res.alpha_right) = alphas(kbest);
  for (const Eigen::VectorXd* a : {&res.alpha_left, &res.alpha_right})
    // alpha = 1 is the relaxed side, not a bound, when only contraction is allowed.
    res.saturated = res.saturated || a->minCoeff() <= o.alpha_min + 0.01 ||
                    (o.alpha_max > 1 && a->maxCoeff() >= o.alpha_max - 0.01);
  res.rms = mbest.rms, res.max = mbest.max;
  res.rms_rest = mbest.rms_rest, res.max_rest = mbest.max_rest;
  res.length = mbest.length;
  res.x = xbest;
  res.centreline = mbest.C;
  res.target = mbest.target;
  res.newton_iterations = sim_->timing().newton_iterations - newton0;
  // Leave the simulation at the best pose, so a caller can continue from it.
  sim_->set_state(xbest, Simplex<2>::Points::Zero(2, xbest.cols()));
  sim_->set_alpha(L.spline, res.alpha_left);
  sim_->set_alpha(R.spline, res.alpha_right);
  return res;
}

PoseResult solve_pose(const PoseProblem& problem, const Eigen::Matrix2Xd& target,
                      const PoseOptions& options) {
  PoseController c(problem);
  return c.solve(target, options);
}

RelaxResult relax_dynamic(const PoseProblem& problem, const Eigen::VectorXd& left,
                          const Eigen::VectorXd& right, const Eigen::Matrix2Xd& x_static,
                          const RelaxOptions& o) {
  if (!(o.dt > 0) || !(o.max_time > 0) || !(o.ramp >= 0) || !(o.settle_speed > 0))
    bad("relax: dt, max_time and settle_speed must be > 0, ramp >= 0");
  PoseController tracker(problem); // for its centreline operator
  SimulationSpec<2> spec = problem.spec;
  spec.integrator = Integrator::ImplicitEuler;
  spec.tangent.reset(); // (the problem's tangent is its static solves'; implicit: warped)
  spec.dt = o.dt;
  spec.material.rayleigh_mass += o.rayleigh_mass;
  Simulation<2> sim(problem.mesh, spec);
  RelaxResult r;
  const long max_steps = long(std::ceil(o.max_time / o.dt));
  for (; r.steps < max_steps; ++r.steps) {
    const double lambda = o.ramp > 0 ? std::min(1.0, sim.time() / o.ramp) : 1.0;
    sim.set_alpha(problem.left, (1 - lambda) * Eigen::VectorXd::Ones(left.size()) + lambda * left);
    sim.set_alpha(problem.right,
                  (1 - lambda) * Eigen::VectorXd::Ones(right.size()) + lambda * right);
    sim.step();
    r.max_speed = sim.v().colwise().norm().maxCoeff();
    if (lambda >= 1 && r.max_speed < o.settle_speed) {
      r.settled = true;
      ++r.steps;
      break;
    }
  }
  r.time = sim.time();
  r.x = sim.x();
  const Eigen::Matrix2Xd Cs = tracker.centreline(x_static), Cd = tracker.centreline(sim.x());
  // Same material points: direct correspondence.
  const Rigid2 T = fit_rigid(Cd, Cs);
  const Eigen::VectorXd dist = (T.apply(Cd) - Cs).colwise().norm().transpose();
  r.rms = std::sqrt(dist.squaredNorm() / double(dist.size())) / problem.width;
  r.max = dist.maxCoeff() / problem.width;
  return r;
}

} // namespace actspline::src2d
