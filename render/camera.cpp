#include "render/camera.hpp"

#include <cmath>
#include <stdexcept>

namespace actspline::render {

namespace {

constexpr double kDeg = M_PI / 180;

// The 2D bounds [x0, y0, x1, y1] under p (device units of p) of the fit's points, or of its
// box's corners when it has none.
std::array<double, 4> corner_bounds(const Projector& p, const Fit& f) {
  std::array<double, 4> r{1e300, 1e300, -1e300, -1e300};
  auto add = [&](const Vec3& c) {
    const Vec3 q = p.project(c);
    r[0] = std::min(r[0], q.x()), r[1] = std::min(r[1], q.y());
    r[2] = std::max(r[2], q.x()), r[3] = std::max(r[3], q.y());
  };
  const Bounds3& b = f.box;
  if (f.points.empty())
    for (int k = 0; k < 8; ++k)
      add(Vec3((k & 1) ? b.hi.x() : b.lo.x(), (k & 2) ? b.hi.y() : b.lo.y(),
               (k & 4) ? b.hi.z() : b.lo.z()));
  for (const Vec3& q : f.points) add(q);
  return r;
}

// The eye distance of an auto-fitted camera: the box's bounding sphere fits the opening angle
// (perspective); far enough for positive depths (orthographic, where it changes nothing else).
double auto_distance(const Camera& cam, const Bounds3& b) { // b: the fit's box
  const double R = b.radius();
  if (cam.projection == Projection::Persp)
    return 1.1 * R / std::sin(0.5 * std::clamp(cam.fov, 1.0, 170.0) * kDeg);
  return 4 * R;
}

} // namespace

Projection parse_projection(const std::string& s) {
  if (s == "ortho") return Projection::Ortho;
  if (s == "persp") return Projection::Persp;
  throw std::invalid_argument("projection must be ortho or persp (got " + s + ")");
}

Projector orient(const Camera& cam) {
  const double az = cam.azimuth * kDeg, el = std::clamp(cam.elevation, -90.0, 90.0) * kDeg;
  Projector p;
  if (cam.up == 'z') {
    p.toward = Vec3(std::cos(el) * std::sin(az), -std::cos(el) * std::cos(az), std::sin(el));
    p.right = Vec3(std::cos(az), std::sin(az), 0);
  } else {
    p.toward = Vec3(std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));
    p.right = Vec3(std::cos(az), 0, -std::sin(az));
  }
  // The right vector does not depend on the elevation, so looking straight down is defined.
  p.up = p.toward.cross(p.right);
  p.persp = cam.projection == Projection::Persp;
  return p;
}

Projector fit_camera(const Camera& cam, const Fit& world, double x, double y, double w, double h,
                     double margin) {
  Projector p = orient(cam);
  p.target = world.valid() ? world.box.centre() : Vec3::Zero();
  const double cx = x + 0.5 * w, cy = y + 0.5 * h;
  const double aw = std::max(w - 2 * margin, 1.0), ah = std::max(h - 2 * margin, 1.0);
  if (cam.distance > 0) {
    p.dist = cam.distance;
    p.scale = 0.5 * ah / (cam.distance * std::tan(0.5 * std::clamp(cam.fov, 1.0, 170.0) * kDeg));
    p.ox = cx, p.oy = cy;
    return p;
  }
  p.dist = auto_distance(cam, world.box);
  if (!world.valid()) {
    p.ox = cx, p.oy = cy;
    return p;
  }
  const auto b = corner_bounds(p, world); // at scale 1, offset 0
  const double bw = std::max(b[2] - b[0], 1e-12), bh = std::max(b[3] - b[1], 1e-12);
  p.scale = std::min(aw / bw, ah / bh);
  p.ox = cx - p.scale * 0.5 * (b[0] + b[2]);
  p.oy = cy - p.scale * 0.5 * (b[1] + b[3]);
  return p;
}

double projected_aspect(const Camera& cam, const Fit& world) {
  if (!world.valid()) return 1;
  Projector p = orient(cam);
  p.target = world.box.centre();
  p.dist = cam.distance > 0 ? cam.distance : auto_distance(cam, world.box);
  const auto b = corner_bounds(p, world);
  return std::max(b[2] - b[0], 1e-12) / std::max(b[3] - b[1], 1e-12);
}

} // namespace actspline::render
