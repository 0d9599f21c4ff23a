// Letters as data: single-stroke glyph centrelines and the polyline geometry a pose controller
// needs (arc-length resampling, scaling to a body length, signed curvature along arc length, and
// the rigid least-squares alignment of one curve to another with arc-length correspondence).
//
// A polyline is a 2 x N matrix, one point per column, in order along the curve. Bad input throws
// actspline::Error with a one-line message naming the function and what is allowed.
#pragma once

#include <Eigen/Core>

#include <string>

namespace actspline::src2d {

/// A single-stroke glyph: the target centreline of a body, in glyph units (any scale; only its
/// shape matters: a pose controller scales it to the body's centreline length). The stroke
/// starts at the body's tail (u = 0) and ends at its head (u = 1).
struct Glyph {
  enum class Basis {
    Linear,     ///< `points` is the polyline itself
    CatmullRom, ///< `points` are control points of a uniform Catmull-Rom spline through them
  };
  std::string name;
  Basis basis = Basis::CatmullRom;
  Eigen::Matrix2Xd points; ///< >= 2 points (control points or polyline vertices)

  /// The centreline as a polyline of n >= 2 points evenly spaced in arc length (the Catmull-Rom
  /// curve is sampled through core's Spline<2>).
  Eigen::Matrix2Xd polyline(int n = 400) const;
};

/// Cumulative arc length at each point (0 at the first point). Needs >= 1 point.
Eigen::VectorXd arc_lengths(const Eigen::Matrix2Xd& P);

/// Total length of the polyline.
double polyline_length(const Eigen::Matrix2Xd& P);

/// The point at arc length s along P (clamped to [0, length]), by linear interpolation.
Eigen::Vector2d point_at(const Eigen::Matrix2Xd& P, const Eigen::VectorXd& arc, double s);

/// n >= 2 points evenly spaced in arc length along P (first and last points kept). P needs >= 2
/// points and a positive length.
Eigen::Matrix2Xd resample(const Eigen::Matrix2Xd& P, int n);

/// P scaled uniformly about its first point so that its length is `length` (> 0).
Eigen::Matrix2Xd scale_to_length(const Eigen::Matrix2Xd& P, double length);

/// Signed curvature at every point [1/length unit]: positive where the curve turns left
/// (counter-clockwise). Interior points use the circle through the point and its two neighbours
/// (Menger curvature, 4 area / product of the three side lengths; exact for points on a circle);
/// the two end points copy their neighbour. Needs >= 3 points; for curvature *along arc length*
/// resample() first.
Eigen::VectorXd curvature(const Eigen::Matrix2Xd& P);

/// Direction angle of each chord P_i -> P_{i+1} [rad], unwrapped (consecutive values differ by
/// less than pi), so the total turning is angles.back() - angles.front(). N - 1 values.
Eigen::VectorXd chord_angles(const Eigen::Matrix2Xd& P);

/// A proper rigid motion of the plane: x -> R x + t.
struct Rigid2 {
  Eigen::Matrix2d R = Eigen::Matrix2d::Identity();
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  double angle() const; ///< rotation angle [rad] in (-pi, pi]
  Eigen::Matrix2Xd apply(const Eigen::Matrix2Xd& P) const;
};

/// The rotation + translation (no reflection, no scale) that minimises
/// sum_i |R from_i + t - to_i|^2 over corresponding columns (2D Kabsch / Procrustes). Both need
/// the same number (>= 1) of points; with one point, or all points coincident, R = I.
Rigid2 fit_rigid(const Eigen::Matrix2Xd& from, const Eigen::Matrix2Xd& to);

/// The rigid alignment of `moving` onto `fixed` with arc-length correspondence: both are
/// resampled to `samples` points evenly spaced in arc length (point i of one corresponds to
/// point i of the other, i.e. the same fraction of each curve's length), then fit_rigid; with
/// rotate = false the best translation alone (R = I, t = the centroids' difference), so that a
/// turned curve counts as an error.
struct Alignment {
  Rigid2 transform;          ///< moves `moving` onto `fixed`
  Eigen::Matrix2Xd moved;    ///< resampled `moving` after the transform
  Eigen::Matrix2Xd fixed;    ///< resampled `fixed`
  Eigen::VectorXd distances; ///< |moved_i - fixed_i| per sample
  double rms = 0, max = 0;   ///< of distances, in the curves' length unit
};
Alignment align_arclength(const Eigen::Matrix2Xd& moving, const Eigen::Matrix2Xd& fixed,
                          int samples = 200, bool rotate = true);

} // namespace actspline::src2d
