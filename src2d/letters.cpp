#include "src2d/letters.hpp"

#include "core/simplex.hpp"
#include "core/spline.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <vector>

namespace actspline::src2d {

namespace {

[[noreturn]] void fail(const char* fn, const std::string& what) {
  throw Error(std::string(fn) + ": " + what);
}

void require_points(const char* fn, const Eigen::Matrix2Xd& P, Eigen::Index n) {
  if (P.cols() < n) {
    std::ostringstream os;
    os << "needs at least " << n << " points (got " << P.cols() << ")";
    fail(fn, os.str());
  }
  if (!P.allFinite()) fail(fn, "points must be finite");
}

} // namespace

Eigen::Matrix2Xd Glyph::polyline(int n) const {
  require_points("Glyph::polyline", points, 2);
  if (n < 2) fail("Glyph::polyline", "n must be >= 2 (got " + std::to_string(n) + ")");
  if (basis == Basis::Linear) return resample(points, n);
  std::vector<Eigen::Vector2d> cps;
  for (Eigen::Index k = 0; k < points.cols(); ++k) cps.emplace_back(points.col(k));
  const Spline<2> curve(cps, actspline::Basis::CatmullRom);
  const auto pts = curve.sample_arclength(n - 1, 1e-8);
  Eigen::Matrix2Xd out(2, Eigen::Index(pts.size()));
  for (size_t k = 0; k < pts.size(); ++k) out.col(Eigen::Index(k)) = pts[k];
  return out;
}

Eigen::VectorXd arc_lengths(const Eigen::Matrix2Xd& P) {
  require_points("arc_lengths", P, 1);
  Eigen::VectorXd s(P.cols());
  s[0] = 0;
  for (Eigen::Index i = 1; i < P.cols(); ++i) s[i] = s[i - 1] + (P.col(i) - P.col(i - 1)).norm();
  return s;
}

double polyline_length(const Eigen::Matrix2Xd& P) {
  return arc_lengths(P).tail(1)[0];
}

Eigen::Vector2d point_at(const Eigen::Matrix2Xd& P, const Eigen::VectorXd& arc, double s) {
  const Eigen::Index n = P.cols();
  if (n == 1 || s <= arc[0]) return P.col(0);
  if (s >= arc[n - 1]) return P.col(n - 1);
  const auto it = std::upper_bound(arc.data(), arc.data() + n, s);
  const Eigen::Index j = std::clamp<Eigen::Index>(it - arc.data(), 1, n - 1); // arc[j-1] <= s
  const double ds = arc[j] - arc[j - 1];
  const double t = ds > 0 ? (s - arc[j - 1]) / ds : 0.0;
  return (1 - t) * P.col(j - 1) + t * P.col(j);
}

Eigen::Matrix2Xd resample(const Eigen::Matrix2Xd& P, int n) {
  require_points("resample", P, 2);
  if (n < 2) fail("resample", "n must be >= 2 (got " + std::to_string(n) + ")");
  const Eigen::VectorXd arc = arc_lengths(P);
  const double L = arc[arc.size() - 1];
  if (!(L > 0)) fail("resample", "the polyline has zero length");
  Eigen::Matrix2Xd out(2, n);
  for (int i = 0; i < n; ++i) out.col(i) = point_at(P, arc, L * i / (n - 1));
  out.col(0) = P.col(0);
  out.col(n - 1) = P.col(P.cols() - 1);
  return out;
}

Eigen::Matrix2Xd scale_to_length(const Eigen::Matrix2Xd& P, double length) {
  require_points("scale_to_length", P, 2);
  if (!(length > 0) || !std::isfinite(length))
    fail("scale_to_length", "length must be > 0 (got " + std::to_string(length) + ")");
  const double L = polyline_length(P);
  if (!(L > 0)) fail("scale_to_length", "the polyline has zero length");
  const Eigen::Vector2d o = P.col(0);
  return ((P.colwise() - o) * (length / L)).colwise() + o;
}

Eigen::VectorXd curvature(const Eigen::Matrix2Xd& P) {
  require_points("curvature", P, 3);
  const Eigen::Index n = P.cols();
  Eigen::VectorXd k(n);
  for (Eigen::Index i = 1; i + 1 < n; ++i) {
    const Eigen::Vector2d a = P.col(i) - P.col(i - 1), b = P.col(i + 1) - P.col(i);
    const double cross = a.x() * b.y() - a.y() * b.x(); // 2 x signed area of the triangle
    const double den = a.norm() * b.norm() * (P.col(i + 1) - P.col(i - 1)).norm();
    k[i] = den > 0 ? 2 * cross / den : 0.0;
  }
  k[0] = k[1];
  k[n - 1] = k[n - 2];
  return k;
}

Eigen::VectorXd chord_angles(const Eigen::Matrix2Xd& P) {
  require_points("chord_angles", P, 2);
  const Eigen::Index n = P.cols() - 1;
  Eigen::VectorXd a(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector2d d = P.col(i + 1) - P.col(i);
    a[i] = std::atan2(d.y(), d.x());
    if (i > 0) {
      // Unwrap: the turning between consecutive chords is in (-pi, pi].
      double turn = std::remainder(a[i] - a[i - 1], 2 * std::numbers::pi);
      a[i] = a[i - 1] + turn;
    }
  }
  return a;
}

double Rigid2::angle() const {
  return std::atan2(R(1, 0), R(0, 0));
}

Eigen::Matrix2Xd Rigid2::apply(const Eigen::Matrix2Xd& P) const {
  return (R * P).colwise() + t;
}

Rigid2 fit_rigid(const Eigen::Matrix2Xd& from, const Eigen::Matrix2Xd& to) {
  require_points("fit_rigid", from, 1);
  require_points("fit_rigid", to, 1);
  if (from.cols() != to.cols())
    fail("fit_rigid", "both point sets need the same number of points (got " +
                          std::to_string(from.cols()) + " and " + std::to_string(to.cols()) + ")");
  const Eigen::Vector2d cf = from.rowwise().mean(), ct = to.rowwise().mean();
  // Kabsch in 2D: with a = from_i - cf, b = to_i - ct, sum |R a - b|^2 is smallest for the angle
  // that maximises sum b . R a = cos(th) sum a . b + sin(th) sum a x b, i.e.
  // th = atan2(sum a x b, sum a . b); then t = ct - R cf.
  double sdot = 0, scross = 0;
  for (Eigen::Index i = 0; i < from.cols(); ++i) {
    const Eigen::Vector2d a = from.col(i) - cf, b = to.col(i) - ct;
    sdot += a.dot(b);
    scross += a.x() * b.y() - a.y() * b.x();
  }
  Rigid2 T;
  const double th = (sdot == 0 && scross == 0) ? 0.0 : std::atan2(scross, sdot);
  T.R << std::cos(th), -std::sin(th), std::sin(th), std::cos(th);
  T.t = ct - T.R * cf;
  return T;
}

Alignment align_arclength(const Eigen::Matrix2Xd& moving, const Eigen::Matrix2Xd& fixed,
                          int samples, bool rotate) {
  if (samples < 2)
    fail("align_arclength", "samples must be >= 2 (got " + std::to_string(samples) + ")");
  Alignment a;
  const Eigen::Matrix2Xd m = resample(moving, samples);
  a.fixed = resample(fixed, samples);
  if (rotate) {
    a.transform = fit_rigid(m, a.fixed);
  } else { // the best translation alone: the one that matches the centroids
    a.transform.t = a.fixed.rowwise().mean() - m.rowwise().mean();
  }
  a.moved = a.transform.apply(m);
  a.distances = (a.moved - a.fixed).colwise().norm().transpose();
  a.rms = std::sqrt(a.distances.squaredNorm() / double(samples));
  a.max = a.distances.maxCoeff();
  return a;
}

} // namespace actspline::src2d
