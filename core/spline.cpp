#include "core/spline.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace actspline {

template <int D>
Spline<D>::Spline(std::vector<Vec> control_points, Basis basis)
    : g_(std::move(control_points)), basis_(basis) {
  if (g_.size() < 2) throw Error("a spline needs at least 2 control points");
  for (auto& g : g_)
    if (!g.allFinite()) throw Error("a spline control point is not finite");
  // The arc-length quadrature needs |p'| and its tolerance (1e-13 of the polygon's length) to be
  // normal doubles: beyond 1e100 the squared norms overflow to inf (and inf - inf is NaN), below
  // 1e-100 the tolerance nears the subnormal range. A fuzz finding: +-1e308 never returned.
  double largest = 0;
  for (const auto& g : g_) largest = std::max(largest, g.cwiseAbs().maxCoeff());
  for (size_t k = 1; k < g_.size(); ++k) polygon_length_ += (g_[k] - g_[k - 1]).norm();
  for (const auto& g : g_) reach_ = std::max(reach_, g.norm());
  if (largest > 1e100 || (polygon_length_ > 0 && polygon_length_ < 1e-100)) {
    char got[96];
    std::snprintf(got, sizeof got, " (largest %.3g, length %.3g)", largest, polygon_length_);
    throw Error("a spline's control points must have coordinates within +-1e100 and a polygon at "
                "least 1e-100 long" +
                std::string(got));
  }
  if (basis_ == Basis::BSpline) {
    const int K = int(g_.size());
    degree_ = std::min(3, K - 1);
    // Clamped uniform knots: degree+1 zeros, interior 1..K-degree-1, degree+1 copies of the end.
    const int spans = K - degree_;
    for (int i = 0; i <= degree_; ++i) knots_.push_back(0.0);
    for (int i = 1; i < spans; ++i) knots_.push_back(double(i) / spans);
    for (int i = 0; i <= degree_; ++i) knots_.push_back(1.0);
  }
}

namespace {

// Cox-de Boor: the p + 1 B-spline basis functions of degree p (<= 3) that are non-zero at u,
// N_{first..first+p}(u), and their first derivatives. The span is found by bisection, so an
// evaluation costs O(log K), not O(K), and a whole spline's set-up stays O(K log K).
int bspline_local(const std::vector<double>& t, int p, int K, double u, double* Nd, double* dN) {
  // Span index s with t[s] <= u < t[s+1], u = 1 belonging to the last non-empty span.
  const int s =
      p + int(std::upper_bound(t.begin() + p + 1, t.begin() + K, u) - (t.begin() + p + 1));
  // Triangular table of degree-0..p functions that are non-zero on span s.
  double left[4] = {}, right[4] = {}, Nprev[4] = {};
  for (int r = 0; r <= p; ++r) Nd[r] = 0.0;
  Nd[0] = 1.0;
  for (int j = 1; j <= p; ++j) {
    left[j] = u - t[s + 1 - j];
    right[j] = t[s + j] - u;
    for (int r = 0; r <= p; ++r) Nprev[r] = Nd[r];
    double saved = 0.0;
    for (int r = 0; r < j; ++r) {
      const double tmp = Nprev[r] / (right[r + 1] + left[j - r]);
      Nd[r] = saved + right[r + 1] * tmp;
      saved = left[j - r] * tmp;
    }
    Nd[j] = saved;
  }
  if (dN) {
    // Derivative from the degree p-1 values held in Nprev: N'_{i,p} = p (N_{i,p-1}/(t_{i+p}-t_i)
    // - N_{i+1,p-1}/(t_{i+p+1}-t_{i+1})).
    for (int r = 0; r <= p; ++r) {
      const int i = s - p + r;
      double v = 0.0;
      if (p > 0 && r >= 1) {
        const double den = t[i + p] - t[i];
        if (den > 0) v += Nprev[r - 1] / den;
      }
      if (p > 0 && r <= p - 1) {
        const double den = t[i + p + 1] - t[i + 1];
        if (den > 0) v -= Nprev[r] / den;
      }
      dN[r] = p * v;
    }
  }
  return s - p;
}

// Catmull-Rom piece weights for the four points (P_{j-1}, P_j, P_{j+1}, P_{j+2}) at local tau.
Eigen::Vector4d cr_weights(double t) {
  const double t2 = t * t, t3 = t2 * t;
  return {0.5 * (-t3 + 2 * t2 - t), 0.5 * (3 * t3 - 5 * t2 + 2), 0.5 * (-3 * t3 + 4 * t2 + t),
          0.5 * (t3 - t2)};
}
Eigen::Vector4d cr_dweights(double t) {
  const double t2 = t * t;
  return {0.5 * (-3 * t2 + 4 * t - 1), 0.5 * (9 * t2 - 10 * t), 0.5 * (-9 * t2 + 8 * t + 1),
          0.5 * (3 * t2 - 2 * t)};
}

// Maps global u to (piece j, local tau) for a curve of `pieces` uniform pieces.
void piece(double u, int pieces, int& j, double& tau) {
  const double x = std::clamp(u, 0.0, 1.0) * pieces;
  j = std::min(int(std::floor(x)), pieces - 1);
  tau = x - j;
}

// Adds Catmull-Rom piece weights into the local weights of indices first..first+3; the phantom
// end points P_{-1} = 2 P_0 - P_1 and P_K = 2 P_{K-1} - P_{K-2} keep the weights a partition of
// unity (and stay inside that range: first = max(0, j - 1) and j <= K - 2).
void scatter_cr(const Eigen::Vector4d& w, int j, int K, int first, double* out) {
  for (int a = 0; a < 4; ++a) {
    const int k = j - 1 + a;
    if (k < 0) {
      out[0 - first] += 2 * w[a];
      out[1 - first] -= w[a];
    } else if (k >= K) {
      out[K - 1 - first] += 2 * w[a];
      out[K - 2 - first] -= w[a];
    } else {
      out[k - first] += w[a];
    }
  }
}

} // namespace

template <int D> typename Spline<D>::Local Spline<D>::local(double u, bool derivative) const {
  const int K = int(g_.size());
  u = std::clamp(u, 0.0, 1.0);
  Local out;
  switch (basis_) {
  case Basis::Linear: {
    int j;
    double tau;
    piece(u, K - 1, j, tau);
    out.first = j, out.count = 2;
    if (derivative)
      out.w[0] = -(K - 1), out.w[1] = K - 1;
    else
      out.w[0] = 1 - tau, out.w[1] = tau;
    return out;
  }
  case Basis::CatmullRom: {
    int j;
    double tau;
    piece(u, K - 1, j, tau);
    out.first = std::max(0, j - 1);
    out.count = std::min(K - 1, j + 2) - out.first + 1;
    scatter_cr(derivative ? Eigen::Vector4d(cr_dweights(tau) * double(K - 1)) : cr_weights(tau), j,
               K, out.first, out.w.data());
    return out;
  }
  case Basis::BSpline: {
    double N[4];
    out.first = bspline_local(knots_, degree_, K, u, derivative ? N : out.w.data(),
                              derivative ? out.w.data() : nullptr);
    out.count = degree_ + 1;
    return out;
  }
  }
  return out;
}

template <int D> void Spline<D>::weights(double u, Eigen::VectorXd& out) const {
  const Local l = local(u, false);
  out.setZero(int(g_.size()));
  for (int r = 0; r < l.count; ++r) out[l.first + r] = l.w[r];
}

template <int D> void Spline<D>::weight_derivatives(double u, Eigen::VectorXd& out) const {
  const Local l = local(u, true);
  out.setZero(int(g_.size()));
  for (int r = 0; r < l.count; ++r) out[l.first + r] = l.w[r];
}

template <int D> typename Spline<D>::Vec Spline<D>::combine(const Local& l) const {
  Vec p = Vec::Zero();
  for (int r = 0; r < l.count; ++r) p += l.w[r] * g_[l.first + r];
  return p;
}

template <int D> typename Spline<D>::Vec Spline<D>::eval(double u) const {
  return combine(local(u, false));
}

template <int D> typename Spline<D>::Vec Spline<D>::tangent(double u) const {
  return combine(local(u, true));
}

namespace {
// 7-point Gauss-Legendre nodes and weights on [-1, 1].
constexpr double kGLx[7] = {0.0,
                            0.4058451513773971669066,
                            -0.4058451513773971669066,
                            0.7415311855993944398639,
                            -0.7415311855993944398639,
                            0.9491079123427585245262,
                            -0.9491079123427585245262};
constexpr double kGLw[7] = {0.4179591836734693877551, 0.3818300505051189449504,
                            0.3818300505051189449504, 0.2797053914892766679015,
                            0.2797053914892766679015, 0.1294849661688696932706,
                            0.1294849661688696932706};
} // namespace

template <int D> double Spline<D>::arc(double u0, double u1) const {
  // Adaptive Gauss-Legendre: each sub-interval (never straddling a piece boundary, where the
  // speed |p'| may have a kink) is accepted when its 7-point rule agrees with the sum over its
  // two halves to 1e-13 of the curve's length scale, and halved otherwise. Where the speed
  // nearly vanishes (a cusp-like turn) |p'| is not smooth and the halving does the work.
  const int pieces = basis_ == Basis::BSpline ? int(g_.size()) - degree_ : int(g_.size()) - 1;
  const int sub = 8 * pieces;
  auto rule = [&](double lo, double hi) {
    const double mid = 0.5 * (lo + hi), half = 0.5 * (hi - lo);
    double r = 0;
    for (int q = 0; q < 7; ++q) r += kGLw[q] * half * tangent(mid + half * kGLx[q]).norm();
    return r;
  };
  // The absolute tolerance: 1e-13 of the control polygon's length. The speed |p'| is a
  // difference of control points times the piece count, so it carries a round-off of about
  // eps (K - 1) max|g_k| that no halving removes: the tolerance never goes below 16 times that
  // (without this floor, 8000 collinear control points recursed to depth 40 on every interval,
  // 2^40 rule evaluations). Both lengths are the constructor's (arc() is called O(n) times).
  const double tol = std::max(1e-13 * polygon_length_, 16 * std::numeric_limits<double>::epsilon() *
                                                           double(pieces) * reach_);
  // A budget of rule evaluations, far above what the cusp case needs (two intervals a level to
  // depth 40 in each place where |p'| nearly vanishes): a curve that exhausts it is refused
  // rather than summed for ever.
  const long rules = 64L * sub + 4096;
  long budget = rules;
  auto adapt = [&](auto&& self, double lo, double hi, double whole, int depth) -> double {
    const double mid = 0.5 * (lo + hi), left = rule(lo, mid), right = rule(mid, hi);
    if ((budget -= 2) < 0)
      throw Error("a spline's arc length did not converge in " + std::to_string(rules) +
                  " quadrature rules (its speed |p'| is not resolved)");
    if (depth >= 40 || std::abs(left + right - whole) <= tol * (hi - lo)) return left + right;
    return self(self, lo, mid, left, depth + 1) + self(self, mid, hi, right, depth + 1);
  };
  double total = 0;
  const double a = std::min(u0, u1), b = std::max(u0, u1);
  const int i0 = int(std::floor(a * sub)), i1 = std::min(sub - 1, int(std::floor(b * sub)));
  for (int i = i0; i <= i1; ++i) {
    const double lo = std::max(a, double(i) / sub), hi = std::min(b, double(i + 1) / sub);
    if (hi > lo) total += adapt(adapt, lo, hi, rule(lo, hi), 0);
  }
  return u1 >= u0 ? total : -total;
}

template <int D> double Spline<D>::length() const {
  return arc(0.0, 1.0);
}

template <int D>
std::vector<typename Spline<D>::Vec>
Spline<D>::sample_arclength(int n, double rel_tol, std::vector<double>* params) const {
  if (n < 1) throw Error("a spline needs at least 1 segment");
  const double L = length();
  if (!(L > 0)) throw Error("spline has zero length (coincident control points)");
  std::vector<Vec> out;
  out.reserve(n + 1);
  out.push_back(eval(0.0));
  if (params) params->assign(1, 0.0);
  double u_prev = 0.0, s_prev = 0.0;
  for (int i = 1; i < n; ++i) {
    const double target = L * i / n;
    // Safeguarded Newton on s(u) = target, starting from the previous point plus one step.
    double lo = u_prev, hi = 1.0, u = std::min(1.0, u_prev + 1.0 / n);
    for (int it = 0; it < 100; ++it) {
      const double r = s_prev + arc(u_prev, u) - target;
      if (std::abs(r) <= 0.1 * rel_tol * L / n) break;
      if (r > 0)
        hi = u;
      else
        lo = u;
      const double ds = tangent(u).norm();
      double un = ds > 0 ? u - r / ds : 0.5 * (lo + hi);
      if (!(un > lo && un < hi)) un = 0.5 * (lo + hi);
      u = un;
    }
    out.push_back(eval(u));
    if (params) params->push_back(u);
    s_prev += arc(u_prev, u);
    u_prev = u;
  }
  out.push_back(eval(1.0));
  if (params) params->push_back(1.0);
  return out;
}

template class Spline<2>;
template class Spline<3>;

} // namespace actspline
