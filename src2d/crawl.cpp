#include "src2d/crawl.hpp"

#include "core/spline.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

namespace actspline::src2d {

namespace {

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

} // namespace

void validate(const CrawlWave& w) {
  if (!(w.frequency >= 0) || !std::isfinite(w.frequency))
    throw Error("crawl wave: frequency must be >= 0 Hz (got " + num(w.frequency) + ")");
  if (!(w.amplitude >= 0 && w.amplitude < 1))
    throw Error("crawl wave: amplitude must be in [0, 1) (got " + num(w.amplitude) + ")");
  if (!(w.wavelength > 0) || !std::isfinite(w.wavelength))
    throw Error("crawl wave: wavelength must be > 0 m (got " + num(w.wavelength) + ")");
  if (w.direction != 1 && w.direction != -1)
    throw Error("crawl wave: direction must be +1 (head first) or -1 (tail first)");
  if (!std::isfinite(w.phase)) throw Error("crawl wave: phase must be finite");
}

Activation crawl_activation(const CrawlWave& wave, Side side) {
  validate(wave);
  Activation a;
  a.kind = Activation::Kind::Wave;
  a.amplitude = wave.amplitude;
  a.wavelength = wave.wavelength;
  // Activation's argument is 2 pi (s / lambda - f' t) + phase: f' = -d f puts the crests at
  // s = -d f lambda t + const (tail-ward for d = +1, s growing towards the head).
  a.frequency = -wave.direction * wave.frequency;
  a.phase = wave.phase + (side == Side::Right ? std::numbers::pi : 0.0);
  return a;
}

Eigen::VectorXd crawl_alpha(const CrawlWave& wave, Side side, double t,
                            const Eigen::VectorXd& s_mid) {
  Eigen::VectorXd out;
  crawl_activation(wave, side).evaluate(t, s_mid, out);
  return out;
}

Eigen::Matrix2Xd side_spline_points(const SnakeShape& shape, Side side, double offset, double u0,
                                    double u1, int n) {
  if (!(offset > 0 && offset < 1))
    throw Error("side_spline_points: offset must be in (0, 1) (got " + num(offset) + ")");
  if (!(u0 >= 0 && u1 <= 1 && u1 > u0))
    throw Error("side_spline_points: need 0 <= u0 < u1 <= 1 (got " + num(u0) + ", " + num(u1) +
                ")");
  if (n < 1) throw Error("side_spline_points: need n >= 1 segments");
  const BodyFrame2 frame = snake_frame(shape);
  const double w = side == Side::Left ? offset : -offset;
  const std::vector<Eigen::Vector2d> cps = frame_polyline(frame, w, u0, u1, 9);
  const Spline<2> curve(cps, Basis::CatmullRom);
  const auto pts = curve.sample_arclength(n);
  Eigen::Matrix2Xd P(2, n + 1);
  for (int i = 0; i <= n; ++i) P.col(i) = pts[size_t(i)];
  return P;
}

Material crawl_material() {
  Material m;
  m.youngs = 2e5;
  m.poisson = 0.3;
  m.density = 1000;
  m.thickness = 0.05;
  m.model = ElasticModel::Corotational;
  m.plane = PlaneModel::Stress;
  m.rayleigh_stiffness = 0.01;
  return m;
}

BindOptions crawl_bind() {
  BindOptions b;
  b.scheme = Transfer::Consistent;
  b.radius = 1.5;
  b.radius_in_edges = true;
  return b;
}

SimulationSpec<2> crawl_spec(const CrawlOptions& opt) {
  validate(opt.wave);
  if (!(opt.dt > 0)) throw Error("crawl: dt must be > 0 s (got " + num(opt.dt) + ")");
  if (opt.n_along < 1 || opt.n_across < 1) throw Error("crawl: n_along and n_across must be >= 1");
  SimulationSpec<2> spec;
  spec.material = opt.material;
  spec.integrator = Integrator::ImplicitEuler;
  spec.dt = opt.dt;
  spec.newton_iterations = opt.newton_iterations;
  if (opt.splines) {
    const int n = opt.segments > 0 ? opt.segments : opt.n_along;
    for (Side side : {Side::Left, Side::Right}) {
      SplineSpec<2> s;
      s.name = side == Side::Left ? "left" : "right";
      s.points = side_spline_points(opt.shape, side, opt.offset, opt.u0, opt.u1, n);
      s.bind = opt.bind;
      s.kappa = opt.kappa;
      s.eta = opt.eta;
      s.activation = crawl_activation(opt.wave, side);
      spec.splines.push_back(std::move(s));
    }
  }
  return spec;
}

CrawlSnake make_crawl_snake(const CrawlOptions& opt) {
  CrawlSnake s;
  const TriMesh tm = snake(opt.shape, opt.n_along, opt.n_across);
  s.mesh = std::make_shared<const Mesh<2>>(tm.X, tm.T);
  s.sim = std::make_unique<Simulation<2>>(s.mesh, crawl_spec(opt));
  if (opt.splines) s.left = 0, s.right = 1;
  GroundFriction<2>::Options fo;
  fo.mu_axial = opt.mu_axial;
  fo.mu_normal = opt.mu_normal;
  fo.gravity = opt.gravity;
  fo.regularize = opt.regularize; // axis: +x everywhere at rest (the body lies along +x)
  s.friction = std::make_shared<GroundFriction<2>>(*s.mesh, s.sim->elasticity().masses(), fo);
  s.sim->add_force_field(s.friction);
  return s;
}

namespace {

// Mass-weighted centre of the vertices flagged in `part` (all when empty).
Eigen::Vector2d centre(const Eigen::Matrix2Xd& x, const Eigen::VectorXd& m,
                       const std::vector<char>& part) {
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  double M = 0;
  for (int j = 0; j < int(x.cols()); ++j)
    if (part.empty() || part[size_t(j)]) c += m[j] * x.col(j), M += m[j];
  return c / M;
}

struct Halves {
  std::vector<char> front, back;
};

Halves halves(const Simulation<2>& sim) {
  const auto& X0 = sim.mesh().rest();
  const Eigen::VectorXd& m = sim.elasticity().masses();
  const double xc = centre(X0, m, {})[0];
  Halves h;
  for (int j = 0; j < int(X0.cols()); ++j) {
    h.front.push_back(X0(0, j) >= xc);
    h.back.push_back(X0(0, j) < xc);
  }
  return h;
}

double heading(const Simulation<2>& sim, const Halves& h) {
  const Eigen::VectorXd& m = sim.elasticity().masses();
  const Eigen::Vector2d d = centre(sim.x(), m, h.front) - centre(sim.x(), m, h.back);
  return std::atan2(d[1], d[0]);
}

// Curvature amplitude of the mid-line of the two side splines: sqrt(2) x the RMS of the
// discrete curvature (turning angle per length) over the interior points, two points left out
// at each end where the splines end: the amplitude of a sinusoid with the same RMS, robust to
// the point-to-point noise of a coarse mesh that a maximum would pick up.
double curvature_amplitude(const Simulation<2>& sim, int left, int right) {
  const Eigen::Matrix2Xd m = 0.5 * (sim.spline_points(left) + sim.spline_points(right));
  double sum = 0;
  int n = 0;
  for (int i = 3; i + 3 < int(m.cols()); ++i, ++n) {
    const Eigen::Vector2d a = m.col(i) - m.col(i - 1), b = m.col(i + 1) - m.col(i);
    const double k =
        std::atan2(a[0] * b[1] - a[1] * b[0], a.dot(b)) / (0.5 * (a.norm() + b.norm()));
    sum += k * k;
  }
  return n > 0 ? std::sqrt(2 * sum / n) : 0.0;
}

} // namespace

BodyPose body_pose(const Simulation<2>& sim) {
  const Halves h = halves(sim);
  return {centre(sim.x(), sim.elasticity().masses(), {}), heading(sim, h)};
}

CrawlResult measure_crawl(CrawlSnake& snake, const CrawlOptions& opt) {
  Simulation<2>& sim = *snake.sim;
  const double f = opt.wave.frequency, dt = opt.dt;
  if (!(opt.transient >= 0) || !(opt.duration > opt.transient))
    throw Error("crawl: need 0 <= transient < duration (got " + num(opt.transient) + ", " +
                num(opt.duration) + ")");
  CrawlResult r;
  r.wave_speed = opt.wave.speed();
  r.window_start = opt.transient;
  if (f > 0) {
    r.periods = int(std::floor((opt.duration - opt.transient) * f + 1e-9));
    if (r.periods < 1)
      throw Error("crawl: the window after the transient (" + num(opt.duration - opt.transient) +
                  " s) holds no whole wave period (" + num(1 / f) + " s)");
    r.window_end = opt.transient + r.periods / f;
  } else {
    r.window_end = opt.duration;
  }
  const long i0 = std::lround(r.window_start / dt), i1 = std::lround(r.window_end / dt);
  const long per = f > 0 ? std::max(1L, std::lround(1 / (f * dt))) : i1 - i0;
  r.mass = sim.elasticity().masses().sum();
  const Halves h = halves(sim);
  const Eigen::VectorXd& m = sim.elasticity().masses();
  auto sample = [&] {
    const Eigen::Vector2d c = centre(sim.x(), m, {});
    double th = heading(sim, h);
    if (!r.heading.empty()) { // unwrap
      const double prev = r.heading.back();
      th = prev + std::remainder(th - prev, 2 * std::numbers::pi);
    }
    r.t.push_back(sim.time());
    r.com_x.push_back(c[0]);
    r.com_y.push_back(c[1]);
    r.heading.push_back(th);
  };
  sample();
  double diss = 0, curv = 0;
  const bool curves = snake.left >= 0 && snake.right >= 0;
  for (long i = 1; i <= i1; ++i) {
    sim.step();
    sample();
    if (i > i0) {
      diss += snake.friction->dissipation() * dt;
      if (curves) curv += curvature_amplitude(sim, snake.left, snake.right);
    }
  }
  r.steps = sim.steps();
  const double T = double(i1 - i0) * dt;
  r.distance = r.com_x[size_t(i1)] - r.com_x[size_t(i0)];
  r.lateral_drift = r.com_y[size_t(i1)] - r.com_y[size_t(i0)];
  r.speed = r.distance / T;
  r.lateral_speed = r.lateral_drift / T;
  r.dissipation = diss / T;
  r.curvature_amplitude = curv / double(i1 - i0);
  auto mean_heading = [&](long a, long b) { // samples a+1 .. b
    double s = 0;
    for (long i = a + 1; i <= b; ++i) s += r.heading[size_t(i)];
    return s / double(b - a);
  };
  const double last = mean_heading(i1 - per, i1), first = mean_heading(i0, i0 + per);
  r.heading_change = last;
  r.heading_rate = r.periods >= 2 ? (last - first) / (double(i1 - per - i0) * dt) : 0.0;
  return r;
}

CrawlResult run_crawl(const CrawlOptions& opt) {
  CrawlSnake s = make_crawl_snake(opt);
  return measure_crawl(s, opt);
}

} // namespace actspline::src2d
