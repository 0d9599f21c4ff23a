// The camera of the 3D figures: where it looks from (azimuth, elevation, distance), how it
// projects (orthographic or perspective), and the projector that maps a world point to a pixel
// of one panel.
//
// Angles: the camera sits on a sphere around the target (the centre of the box it fits). With
// the up axis y, azimuth 0 and elevation 0 look from +z towards -z (x to the right, y up);
// azimuth turns the camera about the up axis towards +x, elevation lifts it above the
// horizontal plane. With the up axis z, azimuth 0 and elevation 0 look from -y towards +y
// (x to the right, z up), and azimuth turns it towards +x.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry> // cross products

#include <array>
#include <string>
#include <vector>

namespace actspline::render {

using Vec3 = Eigen::Vector3d;

enum class Projection { Ortho, Persp };

struct Camera {
  double azimuth = 30;   ///< [deg] about the up axis (see above)
  double elevation = 20; ///< [deg] above the horizontal plane, -90 .. 90
  /// [m] from the target to the eye; 0: fit the box into the panel. In an orthographic view a
  /// distance sets the zoom: the panel's height shows 2 distance tan(fov / 2) at the target.
  double distance = 0;
  Projection projection = Projection::Ortho;
  char up = 'y';   ///< 'y' or 'z': the world axis drawn upwards
  double fov = 30; ///< [deg] vertical opening angle (perspective; the zoom of a set distance)
};

/// Parses "ortho" / "persp"; throws std::invalid_argument.
Projection parse_projection(const std::string& s);

/// An axis-aligned box in world coordinates [m].
struct Bounds3 {
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  void add(const Vec3& p) { lo = lo.cwiseMin(p), hi = hi.cwiseMax(p); }
  void add(const Bounds3& b) {
    if (b.valid()) add(b.lo), add(b.hi);
  }
  bool valid() const { return (hi.array() >= lo.array()).all(); }
  Vec3 centre() const { return 0.5 * (lo + hi); }
  /// Half the diagonal (at least 1e-12).
  double radius() const { return std::max(0.5 * (hi - lo).norm(), 1e-12); }
};

/// What a camera fits: the box (its centre is the target, its size sets an auto-fitted
/// perspective distance) and the points whose projection must fill the panel (empty: the box's
/// eight corners, which bound everything inside the box). Points fit tighter: a box's corners
/// stick out of a cylinder seen at an angle.
struct Fit {
  Bounds3 box;
  std::vector<Vec3> points;
  bool valid() const { return box.valid(); }
  void add(const Fit& f) {
    box.add(f.box);
    points.insert(points.end(), f.points.begin(), f.points.end());
  }
};

/// A camera resolved for one panel: world point -> device pixel (x right, y down) and depth.
struct Projector {
  Vec3 target = Vec3::Zero();
  Vec3 right = Vec3::UnitX(), up = Vec3::UnitY();
  Vec3 toward = Vec3::UnitZ(); ///< unit vector from the target to the eye
  double dist = 1;             ///< target to eye [m]
  bool persp = false;
  double scale = 1, ox = 0, oy = 0; ///< pixels per metre at the target's depth; offsets

  /// (x, y, depth) of p: device coordinates, and the distance in front of the eye along the view
  /// axis [m] (larger: farther). Perspective: only points with depth > 0 project sensibly.
  Vec3 project(const Vec3& p) const {
    const Vec3 q = p - target;
    const double depth = dist - q.dot(toward);
    const double k = persp ? dist / std::max(depth, 1e-9 * dist) : 1.0;
    return {ox + scale * k * q.dot(right), oy - scale * k * q.dot(up), depth};
  }
  Vec3 eye() const { return target + dist * toward; }
  /// Unit vector from p towards the eye (the same everywhere in an orthographic view).
  Vec3 to_eye(const Vec3& p) const { return persp ? (eye() - p).normalized() : toward; }
  /// Device length of a world vector `d` at p (its projection; foreshortened).
  Eigen::Vector2d device_vector(const Vec3& p, const Vec3& d) const {
    const Vec3 a = project(p), b = project(p + d);
    return {b.x() - a.x(), b.y() - a.y()};
  }
};

/// The camera's orientation alone (target at the origin, scale 1, no offset).
Projector orient(const Camera& cam);

/// The projector that shows `world` in the rectangle (x, y, w, h) with `margin` pixels free on
/// every side: the target is the box centre; with distance 0 the fit's points (or the box's
/// corners) fill the rectangle, otherwise the distance sets the scale.
Projector fit_camera(const Camera& cam, const Fit& world, double x, double y, double w, double h,
                     double margin);

/// Width over height of `world` as `cam` shows it (auto-fitted): for layouts.
double projected_aspect(const Camera& cam, const Fit& world);

} // namespace actspline::render
