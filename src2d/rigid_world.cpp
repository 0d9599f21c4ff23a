#include "src2d/rigid_world.hpp"

#include <box2d/box2d.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numbers>
#include <sstream>

namespace actspline::src2d {

namespace {

std::atomic<long> g_worlds_created{0};

using Vec = Eigen::Vector2d;
using Shape = RigidBodySpec::Shape;

const char* shape_name(Shape s) {
  switch (s) {
  case Shape::Box:
    return "box";
  case Shape::Circle:
    return "circle";
  case Shape::Polygon:
    return "polygon";
  case Shape::Edge:
    return "edge";
  }
  return "?";
}

[[noreturn]] void bad_body(int i, const RigidBodySpec& b, const std::string& what) {
  std::ostringstream os;
  os << "rigid body " << i << " (\"" << b.name << "\", " << shape_name(b.shape) << "): " << what;
  throw Error(os.str());
}

[[noreturn]] void bad_world(const std::string& what) {
  throw Error("rigid world: " + what);
}

bool finite(const Vec& v) {
  return v.allFinite();
}

std::string str(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

Vec perp(const Vec& a) {
  return Vec(-a.y(), a.x());
}
double cross(const Vec& a, const Vec& b) {
  return a.x() * b.y() - a.y() * b.x();
}

/// Signed area (positive: counter-clockwise) of a closed polygon.
double signed_area(const std::vector<Vec>& p) {
  double a = 0;
  for (size_t i = 0; i < p.size(); ++i) a += cross(p[i], p[(i + 1) % p.size()]);
  return 0.5 * a;
}

constexpr double kMaxReachUnits = 1e4;

void validate_body(int i, const RigidBodySpec& b, double units) {
  // Box2D welds polygon corners closer than half its linear slop and its solver assumes shapes
  // well above the slop: ask for at least 2 slops (in metres: 2 b2_linearSlop / units).
  const double min_len = 2 * double(b2_linearSlop) / units;
  if (!finite(b.position) || !std::isfinite(b.angle))
    bad_body(i, b, "position and angle must be finite");
  if (!finite(b.velocity) || !std::isfinite(b.angular_velocity))
    bad_body(i, b, "velocity and angular_velocity must be finite");
  switch (b.shape) {
  case Shape::Box:
    if (!(b.size.x() > 0) || !(b.size.y() > 0) || !finite(b.size))
      bad_body(i, b,
               "size must be > 0 in both directions (got " + str(b.size.x()) + " x " +
                   str(b.size.y()) + " m)");
    if (b.size.minCoeff() < min_len)
      bad_body(i, b,
               "size " + str(b.size.minCoeff()) + " m is below Box2D's resolution (" +
                   str(min_len) + " m at box2d_units_per_metre " + str(units) + ")");
    break;
  case Shape::Circle:
    if (!(b.radius > 0) || !std::isfinite(b.radius))
      bad_body(i, b, "radius must be > 0 (got " + str(b.radius) + " m)");
    if (2 * b.radius < min_len)
      bad_body(i, b, "radius " + str(b.radius) + " m is below Box2D's resolution");
    break;
  case Shape::Polygon: {
    const int n = int(b.vertices.size());
    if (n < 3 || n > b2_maxPolygonVertices)
      bad_body(i, b,
               "vertices must hold 3 to " + std::to_string(b2_maxPolygonVertices) +
                   " corners (got " + std::to_string(n) + ")");
    for (const auto& p : b.vertices)
      if (!finite(p)) bad_body(i, b, "vertices must be finite");
    const double area = signed_area(b.vertices);
    if (!(std::abs(area) > 0)) bad_body(i, b, "vertices enclose no area");
    const double sign = area > 0 ? 1 : -1;
    for (int k = 0; k < n; ++k) {
      const Vec a = b.vertices[size_t(k)], c = b.vertices[size_t((k + 1) % n)],
                d = b.vertices[size_t((k + 2) % n)];
      if ((c - a).norm() < min_len)
        bad_body(i, b,
                 "vertices " + std::to_string(k) + " and " + std::to_string((k + 1) % n) +
                     " are closer than Box2D's resolution (" + str(min_len) + " m)");
      if (!(sign * cross(c - a, d - c) > 1e-12 * (c - a).norm() * (d - c).norm()))
        bad_body(i, b,
                 "vertices must form a strictly convex polygon (corner " +
                     std::to_string((k + 1) % n) + " is not convex)");
    }
    break;
  }
  case Shape::Edge:
    if (b.vertices.size() != 2)
      bad_body(i, b,
               "vertices must hold the edge's 2 end points (got " +
                   std::to_string(b.vertices.size()) + ")");
    if (!finite(b.vertices[0]) || !finite(b.vertices[1])) bad_body(i, b, "vertices must be finite");
    if ((b.vertices[1] - b.vertices[0]).norm() < min_len)
      bad_body(i, b,
               "vertices: the edge is shorter than Box2D's resolution (" + str(min_len) + " m)");
    if (!(b.radius > 0) || !std::isfinite(b.radius))
      bad_body(i, b, "radius (half-thickness) must be > 0 (got " + str(b.radius) + " m)");
    if (b.dynamic) bad_body(i, b, "dynamic must be false: edges have no area, hence no mass");
    break;
  }
  // Box2D computes in float: beyond about 1e4 units from the origin a float's spacing (1e-3
  // units) nears its contact tolerance (b2_linearSlop, 5e-3 units) and its time-of-impact
  // iteration can fail an assertion (a wall 1e9 m thick around a dynamic circle did, in
  // b2_time_of_impact.cpp). Every point of every shape must lie within that reach.
  {
    double r = 0; // the farthest point of the shape from the body origin [m]
    if (b.shape == Shape::Box) r = 0.5 * b.size.norm();
    if (b.shape == Shape::Circle) r = b.radius;
    for (const auto& p : b.vertices)
      r = std::max(r, p.norm() + (b.shape == Shape::Edge ? b.radius : 0));
    const double reach = kMaxReachUnits / units;
    if (!(b.position.norm() + r <= reach))
      bad_body(i, b,
               "reaches " + str(b.position.norm() + r) +
                   " m from the origin; Box2D's float "
                   "coordinates allow at most " +
                   str(reach) + " m (" + str(kMaxReachUnits) + " units at box2d_units_per_metre " +
                   str(units) + ")");
  }
  if (b.dynamic && !(b.density > 0 && std::isfinite(b.density) && b.density <= 1e6))
    bad_body(i, b,
             "density must be > 0 and <= 1e6 kg/m^2 for a dynamic body (got " + str(b.density) +
                 " kg/m^2)");
  if (b.dynamic && !(b.velocity.norm() <= 1e3 && std::abs(b.angular_velocity) <= 1e4))
    bad_body(i, b, "velocity must be at most 1000 m/s and angular_velocity 10^4 rad/s");
  if (!(b.ground_friction >= 0 && b.ground_friction <= 100))
    bad_body(i, b, "ground_friction must be >= 0 and <= 100 (got " + str(b.ground_friction) + ")");
  if (!b.dynamic && b.ground_friction > 0)
    bad_body(i, b, "ground_friction applies to dynamic bodies only");
  // Box2D keeps these in floats and asserts that they are finite: bounded well inside that.
  if (!(b.linear_damping >= 0 && b.linear_damping <= 1e6) ||
      !(b.angular_damping >= 0 && b.angular_damping <= 1e6))
    bad_body(i, b, "linear_damping and angular_damping must be >= 0 and <= 1e6 1/s");
  if (!(b.friction >= 0 && b.friction <= 100))
    bad_body(i, b, "friction must be >= 0 and <= 100 (got " + str(b.friction) + ")");
  if (!(b.restitution >= 0 && b.restitution <= 1))
    bad_body(i, b, "restitution must be in [0, 1] (got " + str(b.restitution) + ")");
}

void validate_world(const RigidWorldSpec& s) {
  const auto& c = s.contact;
  if (!(c.stiffness > 0) || !std::isfinite(c.stiffness))
    bad_world("contact.stiffness must be > 0 N/m (got " + str(c.stiffness) + ")");
  if (!(c.damping >= 0) || !std::isfinite(c.damping))
    bad_world("contact.damping must be >= 0 N s/m (got " + str(c.damping) + ")");
  if (!(c.friction >= 0) || !std::isfinite(c.friction))
    bad_world("contact.friction must be >= 0 (got " + str(c.friction) + ")");
  if (!(c.regularize > 0) || !std::isfinite(c.regularize))
    bad_world("contact.regularize must be > 0 m/s (got " + str(c.regularize) + ")");
  if (!(c.margin > 0) || !std::isfinite(c.margin))
    bad_world("contact.margin must be > 0 m (got " + str(c.margin) + ")");
  if (!(s.gravity >= 0) || !std::isfinite(s.gravity))
    bad_world("gravity must be >= 0 m/s^2 (got " + str(s.gravity) + ")");
  if (!(s.box2d_units_per_metre > 0) || !std::isfinite(s.box2d_units_per_metre))
    bad_world("box2d_units_per_metre must be > 0 (got " + str(s.box2d_units_per_metre) + ")");
  if (s.velocity_iterations < 1 || s.position_iterations < 1)
    bad_world("velocity_iterations and position_iterations must be >= 1");
  if (s.arena.enabled) {
    if (!finite(s.arena.lower) || !finite(s.arena.upper) ||
        !(s.arena.upper.x() > s.arena.lower.x()) || !(s.arena.upper.y() > s.arena.lower.y()))
      bad_world("arena.upper must exceed arena.lower in x and y");
    if (!(s.arena.thickness > 0) || !std::isfinite(s.arena.thickness))
      bad_world("arena.thickness must be > 0 m (got " + str(s.arena.thickness) + ")");
  }
}

/// The four walls of an arena: boxes outside the rectangle, overlapping at the corners.
std::vector<RigidBodySpec> arena_walls(const RigidWorldSpec::Arena& a) {
  const double t = a.thickness;
  const Vec lo = a.lower, hi = a.upper, mid = 0.5 * (lo + hi), ext = hi - lo;
  auto wall = [&](const char* name, Vec centre, Vec size) {
    RigidBodySpec w;
    w.name = name;
    w.shape = Shape::Box;
    w.dynamic = false;
    w.position = centre;
    w.size = size;
    return w;
  };
  return {wall("wall_left", Vec(lo.x() - t / 2, mid.y()), Vec(t, ext.y() + 2 * t)),
          wall("wall_right", Vec(hi.x() + t / 2, mid.y()), Vec(t, ext.y() + 2 * t)),
          wall("wall_bottom", Vec(mid.x(), lo.y() - t / 2), Vec(ext.x() + 2 * t, t)),
          wall("wall_top", Vec(mid.x(), hi.y() + t / 2), Vec(ext.x() + 2 * t, t))};
}

struct Collect : b2QueryCallback {
  std::vector<b2Fixture*> found;
  bool ReportFixture(b2Fixture* f) override {
    found.push_back(f);
    return true;
  }
};

} // namespace

long box2d_worlds_created() {
  return g_worlds_created.load();
}

struct RigidWorld::Impl {
  double s = 1; // Box2D units per metre
  std::unique_ptr<b2World> world;
  b2Body* ground = nullptr;
  std::vector<b2Body*> bodies;

  struct Saved {
    b2Vec2 position;
    float angle;
    b2Vec2 velocity;
    float angular_velocity;
  };
  std::vector<Saved> saved; // checkpoint(), one per body
  // begin_step's workspace: every fixture with its box, one vertex's candidates and contacts.
  struct Candidate {
    b2Fixture* fixture;
    b2AABB box;
  };
  std::vector<Candidate> candidates;
  std::vector<b2Fixture*> hits;
  std::vector<Contact> found;

  b2Vec2 to_b2(const Vec& p) const { return b2Vec2(float(s * p.x()), float(s * p.y())); }
  Vec from_b2(const b2Vec2& p) const { return Vec(double(p.x), double(p.y)) / s; }
};

RigidWorld::RigidWorld(const Mesh<2>& mesh, RigidWorldSpec spec) : spec_(std::move(spec)) {
  validate_world(spec_);
  n_mesh_vertices_ = mesh.n_vertices();
  specs_ = spec_.bodies;
  if (spec_.arena.enabled)
    for (auto& w : arena_walls(spec_.arena)) specs_.push_back(std::move(w));
  const double s = spec_.box2d_units_per_metre;
  for (int i = 0; i < int(specs_.size()); ++i) validate_body(i, specs_[size_t(i)], s);

  // Contact candidates: the boundary vertices, or the listed ones.
  if (spec_.vertices.empty()) {
    std::vector<char> on(size_t(mesh.n_vertices()), 0);
    for (const auto& f : mesh.boundary_facets())
      for (int v : f) on[size_t(v)] = 1;
    for (int v = 0; v < mesh.n_vertices(); ++v)
      if (on[size_t(v)]) vertices_.push_back(v);
  } else {
    for (int v : spec_.vertices) {
      if (v < 0 || v >= mesh.n_vertices())
        bad_world("vertices: vertex " + std::to_string(v) + " does not exist (the mesh has " +
                  std::to_string(mesh.n_vertices()) + ")");
      vertices_.push_back(v);
    }
    std::sort(vertices_.begin(), vertices_.end());
    vertices_.erase(std::unique(vertices_.begin(), vertices_.end()), vertices_.end());
  }

  if (specs_.empty()) return; // nothing rigid: no b2World (DESIGN.md §3)

  impl_ = std::make_unique<Impl>();
  impl_->s = s;
  impl_->world = std::make_unique<b2World>(b2Vec2(0.0f, 0.0f)); // top-down: no gravity in plane
  g_worlds_created.fetch_add(1);
  b2World& world = *impl_->world;
  world.SetAllowSleeping(spec_.allow_sleep);

  for (int i = 0; i < int(specs_.size()); ++i) {
    const RigidBodySpec& b = specs_[size_t(i)];
    b2BodyDef bd;
    bd.type = b.dynamic ? b2_dynamicBody : b2_staticBody;
    bd.position = impl_->to_b2(b.position);
    // Wrapped to [-pi, pi] (exactly the angle when it is already there): a finite angle such as
    // 1e300 rad would be an infinite float, which b2Body asserts against (found by
    // tests/fuzz/fuzz_rigid_world).
    bd.angle = float(std::remainder(b.angle, 2 * std::numbers::pi));
    bd.linearDamping = float(b.linear_damping);
    bd.angularDamping = float(b.angular_damping);
    bd.allowSleep = spec_.allow_sleep;
    bd.userData.pointer = uintptr_t(i + 1);
    b2Body* body = world.CreateBody(&bd);

    b2PolygonShape poly;
    b2CircleShape circle;
    b2EdgeShape edge;
    b2FixtureDef fd;
    switch (b.shape) {
    case Shape::Box:
      poly.SetAsBox(float(s * b.size.x() / 2), float(s * b.size.y() / 2));
      fd.shape = &poly;
      break;
    case Shape::Polygon: {
      std::vector<b2Vec2> pts;
      for (const auto& p : b.vertices) pts.push_back(impl_->to_b2(p));
      poly.Set(pts.data(), int32(pts.size()));
      fd.shape = &poly;
      break;
    }
    case Shape::Circle:
      circle.m_p.SetZero();
      circle.m_radius = float(s * b.radius);
      fd.shape = &circle;
      break;
    case Shape::Edge:
      edge.SetTwoSided(impl_->to_b2(b.vertices[0]), impl_->to_b2(b.vertices[1]));
      // The edge's radius is its half-thickness: Box2D's edge tests add it (a capsule), for
      // the vertex probes and for props alike.
      edge.m_radius = float(s * b.radius);
      fd.shape = &edge;
      break;
    }
    // Areal density per Box2D unit^2, so that masses stay in kg.
    fd.density = b.dynamic ? float(b.density / (s * s)) : 0.0f;
    fd.friction = float(b.friction);
    fd.restitution = float(b.restitution);
    fd.userData.pointer = uintptr_t(i + 1);
    body->CreateFixture(&fd);
    if (b.dynamic) {
      // The initial velocity is the centre of mass's.
      body->SetLinearVelocity(impl_->to_b2(b.velocity));
      body->SetAngularVelocity(float(b.angular_velocity));
    }
    if (b.dynamic && b.ground_friction > 0) {
      if (!impl_->ground) {
        b2BodyDef gd; // static, no fixtures: only an anchor for the friction joints
        impl_->ground = world.CreateBody(&gd);
      }
      const double m = double(body->GetMass());
      const double lc2 = double(b2Dot(body->GetLocalCenter(), body->GetLocalCenter()));
      const double Ic = (double(body->GetInertia()) - m * lc2) / (s * s); // [kg m^2]
      const double r_eff = 2 * std::sqrt(2.0) / 3 * std::sqrt(std::max(Ic, 0.0) / m);
      const double fmax = b.ground_friction * m * spec_.gravity; // [N]
      b2FrictionJointDef jd;
      jd.Initialize(impl_->ground, body, body->GetWorldCenter());
      jd.maxForce = float(s * fmax);              // Box2D force unit: kg unit / s^2
      jd.maxTorque = float(s * s * fmax * r_eff); // kg unit^2 / s^2
      jd.collideConnected = false;
      world.CreateJoint(&jd);
    }
    impl_->bodies.push_back(body);
  }
  rest_outlines_ = outlines();
}

RigidWorld::~RigidWorld() = default;

bool RigidWorld::has_world() const {
  return impl_ != nullptr;
}

std::vector<RigidWorld::Contact> RigidWorld::probe(const Vec& p) const {
  std::vector<Contact> out;
  if (!impl_) return out;
  // The fixtures whose (fat) AABBs meet the probe's box, from Box2D's broad phase.
  const float r = float(impl_->s * spec_.contact.margin);
  const b2Vec2 q = impl_->to_b2(p);
  b2AABB box;
  box.lowerBound = q - b2Vec2(r, r);
  box.upperBound = q + b2Vec2(r, r);
  Collect hits;
  impl_->world->QueryAABB(&hits, box);
  collide(p, hits.found.data(), int(hits.found.size()), out);
  return out;
}

void RigidWorld::collide(const Vec& p, b2Fixture* const* fixtures, int count,
                         std::vector<Contact>& out) const {
  // The narrow phase of probe(), on the candidate fixtures given; out is cleared first.
  out.clear();
  const double s = impl_->s;
  const b2Vec2 q = impl_->to_b2(p);
  // What float rounding moved the probe by, in metres: added back to the gap below.
  const Vec rounding = p - impl_->from_b2(q);
  const float r = float(s * spec_.contact.margin);
  b2CircleShape probe_shape; // a small circle at the vertex, radius = the margin
  probe_shape.m_p.SetZero();
  probe_shape.m_radius = r;
  const b2Transform xfB(q, b2Rot(0.0f));
  for (int i = 0; i < count; ++i) {
    b2Fixture* f = fixtures[i];
    const int bi = int(f->GetUserData().pointer) - 1;
    if (bi < 0) continue;
    const b2Transform& xfA = f->GetBody()->GetTransform();
    const b2Shape* shape = f->GetShape();
    b2Manifold m;
    m.pointCount = 0;
    double skin = 0; // shape radius that is not part of the body's surface
    switch (shape->GetType()) {
    case b2Shape::e_polygon:
      b2CollidePolygonAndCircle(&m, static_cast<const b2PolygonShape*>(shape), xfA, &probe_shape,
                                xfB);
      skin = double(shape->m_radius); // Box2D's polygon skin: not part of the obstacle
      break;
    case b2Shape::e_circle:
      b2CollideCircles(&m, static_cast<const b2CircleShape*>(shape), xfA, &probe_shape, xfB);
      break;
    case b2Shape::e_edge:
      b2CollideEdgeAndCircle(&m, static_cast<const b2EdgeShape*>(shape), xfA, &probe_shape, xfB);
      break;
    default:
      continue;
    }
    if (m.pointCount < 1) continue;
    b2WorldManifold wm;
    wm.Initialize(&m, xfA, shape->m_radius, xfB, r);
    // separation = (distance of the probe centre to the shape's core) - radiusA - radiusB.
    Vec n(double(wm.normal.x), double(wm.normal.y));
    const double nn = n.norm();
    if (!(nn > 0)) continue;
    n /= nn;
    const double gap = (double(wm.separations[0]) + double(r) + skin) / s + n.dot(rounding);
    if (gap > spec_.contact.margin) continue;
    Contact c;
    c.body = bi;
    c.normal = n;
    c.gap = gap;
    c.point = p - gap * n;
    out.push_back(c);
  }
  std::sort(out.begin(), out.end(),
            [](const Contact& a, const Contact& b) { return a.body < b.body; });
}

RigidWorld::Vec RigidWorld::frozen_force(const Frozen& c, const Vec& x, const Vec& v) const {
  const double g = c.g0 + c.n.dot(x - c.x0); // the linearised gap
  const Vec vr = v - c.vb, t = perp(c.n);
  return -spec_.contact.stiffness * g * c.n - c.cn * c.n.dot(vr) * c.n - c.ct * t.dot(vr) * t;
}

void RigidWorld::begin_step(const StepInfo& info, const Points& x, const Points& v) {
  frozen_.clear();
  contacts_.clear();
  if (!impl_) return;
  if (x.cols() != n_mesh_vertices_ || info.mesh.n_vertices() != n_mesh_vertices_)
    bad_world("the mesh has " + std::to_string(x.cols()) +
              " vertices, the rigid world was built for " + std::to_string(n_mesh_vertices_));
  const auto& cs = spec_.contact;
  // Body velocity fields at the start of the step.
  const int nb = int(impl_->bodies.size());
  std::vector<Vec> com(static_cast<size_t>(nb)), vcom(static_cast<size_t>(nb));
  std::vector<double> omega(static_cast<size_t>(nb), 0.0);
  for (int b = 0; b < nb; ++b) {
    const b2Body* body = impl_->bodies[size_t(b)];
    com[size_t(b)] = impl_->from_b2(body->GetWorldCenter());
    vcom[size_t(b)] = impl_->from_b2(body->GetLinearVelocity());
    omega[size_t(b)] = double(body->GetAngularVelocity());
  }
  // The candidates of every vertex: the fixtures with their tight boxes at the bodies' current
  // transforms, tested here in one loop (a handful of shapes: cheaper than a tree query per
  // vertex). A probe circle that touches a shape lies in that shape's box, so the contacts are
  // those of probe().
  auto& cand = impl_->candidates;
  cand.clear();
  for (b2Body* body = impl_->world->GetBodyList(); body; body = body->GetNext())
    for (b2Fixture* f = body->GetFixtureList(); f; f = f->GetNext()) {
      b2AABB bb;
      f->GetShape()->ComputeAABB(&bb, body->GetTransform(), 0);
      cand.push_back({f, bb});
    }
  const float r = float(impl_->s * cs.margin);
  auto& hits = impl_->hits;
  auto& found = impl_->found;
  for (int j : vertices_) {
    const b2Vec2 q = impl_->to_b2(x.col(j));
    b2AABB box;
    box.lowerBound = q - b2Vec2(r, r);
    box.upperBound = q + b2Vec2(r, r);
    hits.clear();
    for (const auto& c : cand)
      if (b2TestOverlap(c.box, box)) hits.push_back(c.fixture);
    if (hits.empty()) continue;
    collide(x.col(j), hits.data(), int(hits.size()), found);
    for (const Contact& c : found) {
      if (!(c.gap < 0)) continue;
      const size_t b = size_t(c.body);
      const Vec vb = vcom[b] + omega[b] * perp(c.point - com[b]);
      const double pen = -c.gap;
      const Vec vr = v.col(j) - vb;
      const double vn = c.normal.dot(vr);
      Frozen f{j, c.body, c.normal, x.col(j), vb, c.gap, cs.damping, 0.0};
      // Damping only while it does not make the contact pull at the start of the step.
      if (cs.stiffness * pen - f.cn * vn < 0) f.cn = 0;
      if (cs.friction > 0) {
        const double N0 = cs.stiffness * pen - f.cn * vn;
        const double vt = perp(c.normal).dot(vr);
        f.ct = cs.friction * N0 / std::sqrt(vt * vt + cs.regularize * cs.regularize);
      }
      frozen_.push_back(f);
      Contact out = c;
      out.vertex = j;
      out.force = frozen_force(f, x.col(j), v.col(j));
      contacts_.push_back(out);
      max_penetration_ = std::max(max_penetration_, pen);
    }
  }
  total_contacts_ += long(frozen_.size());
  contact_steps_ += frozen_.empty() ? 0 : 1;
}

void RigidWorld::add_forces(const Points& x, const Points& v, Points& F) const {
  for (const Frozen& c : frozen_)
    F.col(c.vertex) += frozen_force(c, x.col(c.vertex), v.col(c.vertex));
}

bool RigidWorld::add_vertex_jacobians(const Points&, const Points&, std::vector<Mat>& K,
                                      std::vector<Mat>& C) const {
  const double k = spec_.contact.stiffness;
  for (const Frozen& c : frozen_) {
    const Vec t = perp(c.n);
    const Mat nn = c.n * c.n.transpose(), tt = t * t.transpose();
    K[size_t(c.vertex)] += k * nn;
    C[size_t(c.vertex)] += c.cn * nn + c.ct * tt;
  }
  return !frozen_.empty();
}

void RigidWorld::end_step(const StepInfo& info, const Points& x0, const Points& v0,
                          const Points& x1, const Points& v1) {
  if (!impl_) return;
  // The force each vertex received in this step (force_field.hpp's contract). The model is
  // linear within the step, so f(x0, v0) - K (x1 - x0) - C (v1 - v0) is f(x1, v1).
  const Points& xa = info.implicit ? x1 : x0;
  const Points& va = info.implicit ? v1 : v0;
  for (size_t i = 0; i < frozen_.size(); ++i) {
    const Frozen& c = frozen_[i];
    const Vec f = frozen_force(c, xa.col(c.vertex), va.col(c.vertex));
    contacts_[i].force = f;
    b2Body* body = impl_->bodies[size_t(c.body)];
    if (body->GetType() != b2_dynamicBody) continue;
    // The opposite force on the body, at the vertex's start position: the same line of action,
    // so the pair also carries no net torque. Box2D force unit: kg unit / s^2 = s N.
    body->ApplyForce(impl_->to_b2(-f), impl_->to_b2(x0.col(c.vertex)), true);
  }
  impl_->world->Step(float(info.dt), spec_.velocity_iterations, spec_.position_iterations);
}

RigidWorld::BodyView RigidWorld::body(int i) const {
  if (i < 0 || i >= n_bodies())
    bad_world("body " + std::to_string(i) + " does not exist (" + std::to_string(n_bodies()) +
              " bodies)");
  const RigidBodySpec& spec = specs_[size_t(i)];
  const b2Body* b = impl_->bodies[size_t(i)];
  const double s = impl_->s;
  BodyView out;
  out.name = spec.name;
  out.dynamic = spec.dynamic;
  out.position = impl_->from_b2(b->GetPosition());
  out.angle = double(b->GetAngle());
  out.centre_of_mass = impl_->from_b2(b->GetWorldCenter());
  out.velocity = impl_->from_b2(b->GetLinearVelocity());
  out.angular_velocity = double(b->GetAngularVelocity());
  if (spec.dynamic) {
    out.mass = double(b->GetMass());
    const double lc2 = double(b2Dot(b->GetLocalCenter(), b->GetLocalCenter()));
    out.inertia = (double(b->GetInertia()) - out.mass * lc2) / (s * s);
  }
  const b2Transform& xf = b->GetTransform();
  const b2Shape* shape = b->GetFixtureList()->GetShape();
  out.shape.shape = spec.shape;
  switch (shape->GetType()) {
  case b2Shape::e_polygon: {
    const auto* p = static_cast<const b2PolygonShape*>(shape);
    for (int k = 0; k < p->m_count; ++k)
      out.shape.points.push_back(impl_->from_b2(b2Mul(xf, p->m_vertices[k])));
    break;
  }
  case b2Shape::e_circle: {
    const auto* c = static_cast<const b2CircleShape*>(shape);
    out.shape.centre = impl_->from_b2(b2Mul(xf, c->m_p));
    out.shape.radius = double(c->m_radius) / s;
    break;
  }
  case b2Shape::e_edge: {
    const auto* e = static_cast<const b2EdgeShape*>(shape);
    out.shape.points = {impl_->from_b2(b2Mul(xf, e->m_vertex1)),
                        impl_->from_b2(b2Mul(xf, e->m_vertex2))};
    out.shape.radius = double(e->m_radius) / s;
    break;
  }
  default:
    break;
  }
  return out;
}

std::vector<RigidWorld::BodyView> RigidWorld::bodies() const {
  std::vector<BodyView> out;
  for (int i = 0; i < n_bodies(); ++i) out.push_back(body(i));
  return out;
}

double RigidWorld::energy(const Points& x) const {
  double E = 0;
  for (int i = 0; i < n_bodies(); ++i)
    if (specs_[size_t(i)].dynamic) {
      const BodyView b = body(i);
      E += 0.5 * (b.mass * b.velocity.squaredNorm() +
                  b.inertia * b.angular_velocity * b.angular_velocity);
    }
  for (const Frozen& c : frozen_) {
    const double g = c.g0 + c.n.dot(x.col(c.vertex) - c.x0);
    if (g < 0) E += 0.5 * spec_.contact.stiffness * g * g;
  }
  return E;
}

void RigidWorld::checkpoint() {
  if (!impl_) return;
  impl_->saved.clear();
  for (const b2Body* b : impl_->bodies)
    impl_->saved.push_back(
        {b->GetPosition(), b->GetAngle(), b->GetLinearVelocity(), b->GetAngularVelocity()});
}

void RigidWorld::restore() {
  if (!impl_ || impl_->saved.size() != impl_->bodies.size()) return;
  for (size_t i = 0; i < impl_->bodies.size(); ++i) {
    b2Body* b = impl_->bodies[i];
    const auto& s = impl_->saved[i];
    b->SetTransform(s.position, s.angle);
    b->SetLinearVelocity(s.velocity);
    b->SetAngularVelocity(s.angular_velocity);
  }
  frozen_.clear();
  contacts_.clear();
}

RigidWorld::Vec RigidWorld::linear_momentum() const {
  Vec p = Vec::Zero();
  for (int i = 0; i < n_bodies(); ++i)
    if (specs_[size_t(i)].dynamic) {
      const b2Body* b = impl_->bodies[size_t(i)];
      p += double(b->GetMass()) * impl_->from_b2(b->GetLinearVelocity());
    }
  return p;
}

double RigidWorld::angular_momentum() const {
  double L = 0;
  for (int i = 0; i < n_bodies(); ++i)
    if (specs_[size_t(i)].dynamic) {
      const BodyView b = body(i);
      L += b.mass * cross(b.centre_of_mass, b.velocity) + b.inertia * b.angular_velocity;
    }
  return L;
}

std::vector<Outline<2>> RigidWorld::outlines() const {
  std::vector<Outline<2>> out;
  for (int i = 0; i < n_bodies(); ++i) {
    const BodyView b = body(i);
    Outline<2> o;
    o.name = b.name;
    o.dynamic = b.dynamic;
    o.angle = b.angle;
    switch (b.shape.shape) {
    case Shape::Circle:
      o.shape = Outline<2>::Shape::Circle;
      o.centre = b.shape.centre;
      o.radius = b.shape.radius;
      break;
    case Shape::Box:
    case Shape::Polygon:
    case Shape::Edge:
      o.shape =
          b.shape.shape == Shape::Edge ? Outline<2>::Shape::Segment : Outline<2>::Shape::Polygon;
      o.points.resize(2, Eigen::Index(b.shape.points.size()));
      for (size_t k = 0; k < b.shape.points.size(); ++k)
        o.points.col(Eigen::Index(k)) = b.shape.points[k];
      o.radius = b.shape.shape == Shape::Edge ? b.shape.radius : 0.0;
      break;
    }
    out.push_back(std::move(o));
  }
  return out;
}

} // namespace actspline::src2d
