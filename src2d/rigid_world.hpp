// Two-way coupling of a 2D deformable body (seen from above, plane stress) with a Box2D rigid
// world: arena walls, static obstacles and dynamic props that the body can push.
//
// Contact model (penalty, vertex against rigid shape). Candidates are the mesh's boundary
// vertices (Mesh<2>::boundary_facets). At the start of every step (begin_step) each vertex j is
// tested against the fixtures that Box2D's broad phase reports for the vertex's AABB enlarged by
// the contact margin (b2World::QueryAABB); the narrow phase is Box2D's own shape test of a small
// probe circle at the vertex (b2CollidePolygonAndCircle, b2CollideCircles, b2CollideEdgeAndCircle)
// evaluated through b2WorldManifold. That gives the signed gap g0 of the vertex to the body's
// surface and the outward normal n of the body there; a vertex that is already inside a polygon
// gets the face of least penetration (Box2D's "centre inside" branch), so deep penetrations keep
// pushing outwards. A contact is active when g0 < 0. Frozen at begin_step per active contact:
// n, g0, x0_j, the body's velocity at the contact point v_b, and the coefficients. Within the
// step the force is the linear model
//
//   f_j(x, v) = k_c (-g0 - n.(x_j - x0_j)) n - (c_n n n^T + c_t t t^T) (v_j - v_b),   t = perp(n)
//
// (the linearised gap g(x) = g0 + n.(x - x0)), so add_vertex_jacobians() gives exactly
// K_j = k_c n n^T and C_j = c_n n n^T + c_t t t^T: symmetric positive semi-definite blocks.
//   - c_n = contact.damping, except that a contact separating so fast that k_c (-g0) - c_n
//     n.(v0 - v_b) < 0 gets c_n = 0 for that step (damping does not glue a leaving vertex);
//   - c_t = mu N0 / sqrt(|t.(v0 - v_b)|^2 + eps^2), the lagged regularised Coulomb friction of
//     force_field.hpp's GroundFriction, N0 = k_c (-g0) - c_n n.(v0 - v_b) >= 0 (off when mu = 0).
// Because the model is linear in (x, v) within a step, the force the integrator applied (the
// end_step contract: f(x0, v0) explicit; f(x0, v0) - K (x1 - x0) - C (v1 - v0) implicit, which
// here equals f(x1, v1) for any number of Newton iterations) is recomputed exactly in end_step,
// and its opposite is applied to the dynamic body (b2Body::ApplyForce) at the vertex's position
// x0_j. Then the world is stepped with the same dt (b2World::Step). Box2D integrates
// v_b += dt F / m before its constraints, so with no walls and no ground friction the total
// linear momentum (mesh + bodies) is conserved up to Box2D's float arithmetic; with the reaction
// applied at x0_j, explicit steps conserve angular momentum about the origin the same way.
//
// Ground friction of props (top-down: Box2D gravity is zero): a b2FrictionJoint from each
// prop with ground_friction > 0 to one static ground body, maxForce = mu m g and maxTorque =
// mu m g r_eff, r_eff = (2 sqrt(2) / 3) sqrt(I_c / m) (exact for a uniform disc, 0.6% high for a
// square). It is Coulomb friction (a prop at rest stays at rest under a push below mu m g).
// Box2D's own linear/angular damping is available per body as well (off by default).
//
// Units. Box2D's tolerances are fixed in its build (linear slop 0.005, polygon skin 0.01, in its
// length units): at 1 unit = 1 m a 1 cm skin is an eighth of a snake's width. The world is
// therefore kept in Box2D units of RigidWorldSpec::box2d_units_per_metre (default 10: 1 unit = 1
// dm, so the skin is 1 mm and props of 0.1 - 1 m are 1 - 10 units, Box2D's sweet spot). Masses and
// times are unchanged; everything this class reports is in metres, kilograms, seconds. The skin
// only affects rigid-rigid contacts (a prop against a wall); vertex contacts use the exact
// shapes below.
//
// Scenes without rigid bodies pay nothing: a RigidWorld with no bodies and no arena creates no
// b2World (see box2d_worlds_created()), and a Simulation without a RigidWorld never has one.
#pragma once

#include "core/force_field.hpp"
#include "core/outline.hpp"

#include <Eigen/Core>

#include <memory>
#include <string>
#include <vector>

class b2Fixture; // Box2D's (the header stays free of Box2D)

namespace actspline::src2d {

/// How many b2World objects this process has constructed (every RigidWorld that has bodies
/// constructs exactly one). For tests that show a scene without rigid bodies never creates one.
long box2d_worlds_created();

/// One rigid body with one shape, in scene units (m, kg, s, rad).
struct RigidBodySpec {
  enum class Shape { Box, Circle, Polygon, Edge };
  std::string name = "body";
  Shape shape = Shape::Box;
  bool dynamic = false;                               ///< a prop (true) or a static obstacle/wall
  Eigen::Vector2d position = Eigen::Vector2d::Zero(); ///< body origin in the world [m]
  double angle = 0; ///< [rad]; Box2D holds it wrapped to [-pi, pi] (and reports it so)
  Eigen::Vector2d size = Eigen::Vector2d(0.1, 0.1); ///< Box: full width and height [m], > 0
  /// Circle: radius [m] (> 0). Edge: half-thickness [m] (> 0): the edge is the capsule of that
  /// radius around the segment, so a vertex that crossed it by less than the radius still gets
  /// pushed back to the side it came from.
  double radius = 0.05;
  /// Polygon: 3..8 corners in body coordinates [m], convex (either orientation). Edge: its two
  /// end points in body coordinates.
  std::vector<Eigen::Vector2d> vertices;
  double density = 100; ///< dynamic: areal density [kg/m^2] (= volumetric density x height), > 0
  Eigen::Vector2d velocity = Eigen::Vector2d::Zero(); ///< initial [m/s] (dynamic)
  double angular_velocity = 0;                        ///< initial [rad/s] (dynamic)
  double ground_friction = 0; ///< mu against the ground (b2FrictionJoint), >= 0, dynamic only
  double linear_damping = 0;  ///< Box2D linear damping [1/s], >= 0
  double angular_damping = 0; ///< Box2D angular damping [1/s], >= 0
  double friction = 0.3;      ///< Box2D friction between rigid bodies, >= 0
  double restitution = 0;     ///< Box2D restitution between rigid bodies, in [0, 1]
};

struct RigidWorldSpec {
  std::vector<RigidBodySpec> bodies;
  /// Arena: four static walls (boxes of the given thickness, outside the rectangle, so their
  /// inner faces are the rectangle's sides), appended after `bodies` as "wall_left",
  /// "wall_right", "wall_bottom", "wall_top" (in that order). Thick boxes rather than edge or
  /// chain shapes: a vertex that penetrates a box is still inside it and is pushed back out.
  struct Arena {
    bool enabled = false;
    Eigen::Vector2d lower = Eigen::Vector2d(-1, -1), upper = Eigen::Vector2d(1, 1); ///< [m]
    double thickness = 0.1;                                                         ///< [m]
  } arena;

  /// Per-vertex penalty contact. The defaults suit a 1 m snake (E = 2e5 Pa, 1000 kg/m^3, 5 cm
  /// thick, 50 x 4 cells, 3.4 kg, vertex masses 0.8 - 27 g): 10 N on one vertex sinks it 1 mm. The
  /// stiffness is per vertex, so a contact patch of n vertices is n times stiffer; refine the
  /// mesh and scale k_c and c_n down with the vertex spacing to keep the physics. Explicit steps
  /// need dt < 2 sqrt(m_j / k_c) and dt < 2 m_j / c_n for the lightest touching vertex m_j
  /// (8e-4 kg: dt < 3e-4 s); implicit steps take the contact into the matrix.
  struct Contact {
    double stiffness = 1e4;   ///< k_c per vertex [N/m]
    double damping = 5;       ///< c_n per vertex [N s/m]
    double friction = 0;      ///< mu between the body and rigid shapes (0: frictionless)
    double regularize = 0.01; ///< eps of the regularised friction [m/s]
    double margin = 0.005;    ///< broad-phase enlargement of each vertex's AABB [m]
  } contact;

  double gravity = 9.81;             ///< g of the props' ground friction normal load [m/s^2]
  double box2d_units_per_metre = 10; ///< Box2D length units per metre (see the header)
  int velocity_iterations = 8;       ///< b2World::Step
  int position_iterations = 3;       ///< b2World::Step
  /// Let Box2D put resting props to sleep. Off by default: sleeping zeroes a slow prop's
  /// velocity, which breaks momentum conservation.
  bool allow_sleep = false;
  /// Mesh vertices that can touch the rigid world; empty: every boundary vertex.
  std::vector<int> vertices;
};

/// The rigid world as a force field of a 2D simulation. See the header comment for the model.
class RigidWorld : public ForceField<2>, public HasOutlines<2> {
public:
  using Vec = Eigen::Vector2d;

  /// Validates the spec (Error naming the body index, its name and the field) and, if there is
  /// at least one body (or an arena), builds the Box2D world.
  RigidWorld(const Mesh<2>& mesh, RigidWorldSpec spec);
  ~RigidWorld() override;
  RigidWorld(const RigidWorld&) = delete;
  RigidWorld& operator=(const RigidWorld&) = delete;

  const char* name() const override { return "rigid_world"; }
  void begin_step(const StepInfo& info, const Points& x, const Points& v) override;
  void add_forces(const Points& x, const Points& v, Points& F) const override;
  bool add_vertex_jacobians(const Points& x, const Points& v, std::vector<Mat>& K,
                            std::vector<Mat>& C) const override;
  void end_step(const StepInfo& info, const Points& x0, const Points& v0, const Points& x1,
                const Points& v1) override;
  /// Kinetic energy of the dynamic bodies plus k_c / 2 (linearised penetration)^2 of this step's
  /// contacts at mesh positions x [J].
  double energy(const Points& x) const override;
  /// Saves / restores every body's position, angle and velocities (the energy guard's rollback).
  void checkpoint() override;
  void restore() override;

  // --- Read-only views (scene units) ---
  const RigidWorldSpec& spec() const { return spec_; }
  bool has_world() const;
  int n_bodies() const { return int(specs_.size()); }

  struct ShapeView {
    RigidBodySpec::Shape shape;
    std::vector<Vec> points;  ///< Box/Polygon: corners (CCW) in world coordinates; Edge: its ends
    Vec centre = Vec::Zero(); ///< Circle
    double radius = 0;        ///< Circle: radius; Edge: half-thickness
  };
  struct BodyView {
    std::string name;
    bool dynamic = false;
    Vec position = Vec::Zero(); ///< body origin [m]
    double angle = 0;           ///< [rad]
    Vec centre_of_mass = Vec::Zero();
    Vec velocity = Vec::Zero();  ///< of the centre of mass [m/s]
    double angular_velocity = 0; ///< [rad/s]
    double mass = 0;             ///< [kg] (0 for static bodies)
    double inertia = 0;          ///< about the centre of mass [kg m^2]
    ShapeView shape;             ///< in world coordinates
  };
  BodyView body(int i) const;
  std::vector<BodyView> bodies() const;

  /// An active contact of the current step: frozen at begin_step; `force` is the force on the
  /// vertex at the start of the step until end_step, then the force the step applied.
  struct Contact {
    int vertex = -1;
    int body = -1;
    Vec point = Vec::Zero();  ///< closest point on the body's surface [m]
    Vec normal = Vec::Zero(); ///< outward normal of the body (towards the vertex)
    double gap = 0;           ///< signed gap g0 [m] (< 0: penetration)
    Vec force = Vec::Zero();  ///< on the vertex [N]; the body receives -force
  };
  const std::vector<Contact>& contacts() const { return contacts_; }
  int contact_count() const { return int(contacts_.size()); }
  /// Sum over all steps so far of the active contacts of each step.
  long total_contacts() const { return total_contacts_; }
  /// Steps that had at least one active contact.
  long contact_steps() const { return contact_steps_; }
  /// Largest penetration -g0 seen at the start of any step so far [m].
  double max_penetration() const { return max_penetration_; }

  /// The shape test on its own: for a point (scene units), every body whose surface is within
  /// the contact margin, with its signed gap, normal and surface point (Contact::force zero,
  /// Contact::vertex -1). What begin_step uses per vertex.
  std::vector<Contact> probe(const Vec& point) const;

  /// Sum of m v over the dynamic bodies [kg m/s].
  Vec linear_momentum() const;
  /// Angular momentum of the dynamic bodies about the origin [kg m^2/s].
  double angular_momentum() const;

  /// Outlines for render (HasOutlines<2>).
  std::vector<Outline<2>> outlines() const override;
  /// The outlines as the world was built, before any step (stage a draws the scene at rest).
  std::vector<Outline<2>> rest_outlines() const override { return rest_outlines_; }

private:
  struct Impl;
  struct Frozen {
    int vertex, body;
    Vec n, x0, vb;
    double g0, cn, ct;
  };
  Vec frozen_force(const Frozen& c, const Vec& x, const Vec& v) const;
  /// probe()'s narrow phase against `count` candidate fixtures (b2Fixture*: Box2D's, opaque here).
  void collide(const Vec& p, b2Fixture* const* fixtures, int count,
               std::vector<Contact>& out) const;

  RigidWorldSpec spec_;
  std::vector<RigidBodySpec> specs_; // bodies, then the arena's walls
  std::vector<int> vertices_;        // contact candidates
  int n_mesh_vertices_ = 0;
  std::unique_ptr<Impl> impl_; // null: no rigid bodies, no b2World
  std::vector<Frozen> frozen_;
  std::vector<Contact> contacts_;
  long total_contacts_ = 0, contact_steps_ = 0;
  double max_penetration_ = 0;
  std::vector<Outline<2>> rest_outlines_;
};

} // namespace actspline::src2d
