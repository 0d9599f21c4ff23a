#include "app/scene_schema.hpp"

namespace actspline::app {

namespace {

constexpr double inf = std::numeric_limits<double>::infinity();

Field base(std::string key, Kind kind, json def, std::string unit) {
  Field f;
  f.key = std::move(key), f.kind = kind, f.def = std::move(def), f.unit = std::move(unit);
  return f;
}
Schema schema(std::string name, std::vector<Field> fields = {}) {
  Schema s;
  s.name = std::move(name), s.fields = std::move(fields);
  return s;
}

Field num(std::string key, json def, std::string unit, double lo, double hi, std::string doc,
          bool lo_open = false, bool hi_open = false) {
  Field f = base(key, Kind::Number, def, unit);
  f.lo = lo, f.hi = hi, f.lo_open = lo_open, f.hi_open = hi_open, f.doc = doc;
  return f;
}
Field positive(std::string key, json def, std::string unit, std::string doc) {
  return num(key, def, unit, 0, inf, doc, true);
}
Field integer(std::string key, json def, double lo, double hi, std::string doc) {
  Field f = base(key, Kind::Integer, def, "");
  f.lo = lo, f.hi = hi, f.doc = doc;
  return f;
}
Field choice(std::string key, json def, std::vector<std::string> choices, std::string doc) {
  Field f = base(key, Kind::Enum, def, "");
  f.choices = std::move(choices), f.doc = doc;
  return f;
}
Field boolean(std::string key, bool def, std::string doc) {
  Field f = base(key, Kind::Bool, def, "");
  f.doc = doc;
  return f;
}
Field of(Kind kind, std::string key, json def, std::string unit, std::string doc) {
  Field f = base(key, kind, def, unit);
  f.doc = doc;
  return f;
}
/// An object field; `def` is what an absent one becomes (null: stays absent).
Field object(std::string key, const Schema& s, std::string doc, json def = json::object()) {
  Field f = base(key, Kind::Object, def, "");
  f.object = &s, f.doc = doc;
  return f;
}
Field objects(std::string key, const Schema& s, std::string doc) {
  Field f = base(key, Kind::Objects, json::array(), "");
  f.object = &s, f.doc = doc;
  return f;
}

Schema make_mesh() {
  Schema s = schema("mesh");
  s.discriminator = "type";
  s.variants["rectangle"] = {
      positive("length", 1.0, "m", "extent along x (the bar runs from x = 0 to length)"),
      positive("height", 0.1, "m", "extent along y, centred on y = 0"),
      integer("nx", 40, 1, 100000, "cells along x (2 triangles each)"),
      integer("ny", 4, 1, 100000, "cells along y")};
  s.variants["capsule"] = {positive("length", 1.0, "m", "distance between the two cap centres"),
                           positive("radius", 0.1, "m", "cap radius = half the width"),
                           integer("nx", 40, 1, 100000, "cells along the straight part"),
                           integer("ny", 8, 2, 100000, "cells across")};
  s.variants["snake"] = {positive("length", 1.0, "m", "tail tip (x = 0) to head tip (x = length)"),
                         positive("width", 0.08, "m", "full width of the middle of the body"),
                         positive("head_length", 0.08, "m", "length of the rounded head taper"),
                         positive("tail_length", 0.3, "m", "length of the tail taper"),
                         positive("tip_width", 0.01, "m", "width at both tips"),
                         integer("n_along", 60, 2, 100000, "cells along the body"),
                         integer("n_across", 6, 1, 100000, "cells across the body")};
  s.variants["box"] = {positive("lx", 1.0, "m", "extent along x, from 0"),
                       positive("ly", 0.1, "m", "extent along y, centred"),
                       positive("lz", 0.1, "m", "extent along z, centred"),
                       integer("nx", 20, 1, 10000, "cubes along x (6 tets each)"),
                       integer("ny", 2, 1, 10000, "cubes along y"),
                       integer("nz", 2, 1, 10000, "cubes along z")};
  s.variants["cylinder"] = {positive("length", 1.0, "m", "along x, from 0"),
                            positive("radius", 0.05, "m", "radius"),
                            integer("n_along", 20, 1, 10000, "slices along x"),
                            integer("n_radial", 4, 1, 1000, "cells across the section")};
  s.variants["arm"] = {
      num("size", 0.026, "m", 0.005, 0.1,
          "target element size in the arm and shoulder (0.026: about 7000 tets)"),
      num("torso_size", 0.07, "m", 0.005, 0.3, "target element size in the torso and head"),
      num("bone_size", 0.75, "", 0.2, 1, "element size in and on the bones, times size", true),
      num("optimize_threshold", 0.45, "", 0, 0.9,
          "Gmsh optimises the tets whose quality is below this"),
      boolean("cache", true,
              "keep the mesh (when meshing took > 1 s) in $ACTSPLINE_CACHE, "
              "$XDG_CACHE_HOME/actspline or ~/.cache/actspline, named by its parameters")};
  s.variant_docs["arm"] =
      "the cartoon upper body of Figure 1 (3D, meshed by Gmsh): regions 0 tissue, 1 shoulder "
      "girdle, 2 humerus, 3 forearm bone";
  Field v = of(Kind::Matrix, "vertices", nullptr, "m", "one [x, y] or [x, y, z] per vertex");
  v.required = true, v.min_items = 3;
  Field e = of(Kind::Matrix, "elements", nullptr, "",
               "vertex indices, D+1 per element, counter-clockwise / positively oriented");
  e.required = true, e.min_items = 1;
  s.variants["inline"] = {v, e};
  Field path = of(Kind::String, "path", nullptr, "",
                  "Gmsh ASCII .msh file (2.2 or 4.1), relative to the scene file");
  path.required = true;
  s.variants["file"] = {path};
  return s;
}

Schema make_material() {
  return schema(
      "material",
      {positive("youngs", 1e5, "Pa", "Young's modulus E"),
       num("poisson", 0.3, "", 0, 0.5, "Poisson ratio", false, true),
       positive("density", 1000.0, "kg/m^3", "mass density"),
       choice("model", "corotational", {"linear", "corotational", "neo-hookean"},
              "elasticity model (co-rotational and neo-hookean are rotation "
              "invariant; neo-hookean also recovers from inversion)"),
       choice("plane", "stress", {"stress", "strain"},
              "2D only: plane stress (thin slab) or plane strain"),
       positive("thickness", 0.1, "m", "2D only: out-of-plane thickness"),
       num("rayleigh_mass", 0.0, "1/s", 0, inf, "Rayleigh damping a_M (C = a_M M + b_K K)"),
       num("rayleigh_stiffness", 0.0, "s", 0, inf, "Rayleigh damping b_K")});
}

Schema make_box() {
  Field lo = of(Kind::Vector, "min", nullptr, "m", "lower corner"),
        hi = of(Kind::Vector, "max", nullptr, "m", "upper corner");
  lo.required = hi.required = true;
  return schema("box", {lo, hi});
}

Schema make_selection(const Schema& box, bool with_force) {
  Field v = of(Kind::Integers, "vertices", nullptr, "", "vertex indices");
  v.lo = 0;
  Schema s = schema(
      "selection",
      {v, object("box", box, "all vertices inside this axis-aligned box (rest positions)", nullptr),
       choice("side", nullptr, {"left", "right", "bottom", "top", "back", "front"},
              "all vertices within 1e-9 of that side of the bounding box (x, y, z min/max)")});
  if (with_force) {
    Field f = of(Kind::Vector, "force", nullptr, "N", "force on each selected vertex");
    f.required = true;
    s.fields.push_back(f);
  }
  return s;
}

Schema make_joint() {
  Schema s = schema("joint");
  s.discriminator = "type";
  Field pivot = of(Kind::Vector, "pivot", nullptr, "m", "joint centre at rest");
  pivot.required = true;
  Field axis = of(Kind::Vector, "axis", nullptr, "", "3D: rotation axis at rest (2D: z)");
  s.variants["fixed"] = {};
  s.variant_docs["fixed"] = "welded to the parent (to the world for a root)";
  s.variants["hinge"] = {pivot, axis,
                         num("min_angle", -180.0, "deg", -360, 360, "lower limit (0 at rest)"),
                         num("max_angle", 180.0, "deg", -360, 360, "upper limit")};
  s.variant_docs["hinge"] = "rotation about one axis through the pivot";
  s.variants["ball"] = {
      pivot,
      num("cone_angle", 180.0, "deg", 0, 180,
          "3D: the bone axis stays within this angle of the cone axis (180: no limit)"),
      of(Kind::Vector, "cone_axis", nullptr, "", "3D: cone axis at rest (fixed in the parent)"),
      of(Kind::Vector, "bone_axis", nullptr, "", "3D: the bone's own axis at rest"),
      num("min_angle", -180.0, "deg", -360, 360, "2D: lower limit of the rotation"),
      num("max_angle", 180.0, "deg", -360, 360, "2D: upper limit")};
  s.variant_docs["ball"] = "any rotation about the pivot (2D: a hinge)";
  s.variants["free"] = {};
  s.variant_docs["free"] = "any rigid motion (a root that is not held)";
  return s;
}

Schema make_bone(const Schema& box, const Schema& joint) {
  Field name = of(Kind::String, "name", nullptr, "", "label; children name it as parent");
  name.required = true;
  Field region = integer("region", nullptr, 0, 1000000,
                         "the mesh region the bone is (arm: 1 girdle, 2 humerus, 3 forearm; a "
                         ".msh file: a physical group)");
  return schema(
      "bone",
      {name, region,
       object("box", box, "the elements whose centroid is inside this box (rest)", nullptr),
       positive("density", 1900.0, "kg/m^3", "of the bone's own elements"),
       of(Kind::String, "parent", nullptr, "", "the parent bone's name (none: the world)"),
       object("joint", joint, "how the bone hangs from its parent", json{{"type", "fixed"}})});
}

Schema make_joint_control() {
  Field bone = of(Kind::String, "bone", nullptr, "", "the bone whose angle is controlled");
  bone.required = true;
  Field ag = of(Kind::String, "agonist", nullptr, "", "the spline that raises the angle");
  ag.required = true;
  Field an = of(Kind::String, "antagonist", nullptr, "", "the spline that lowers it");
  an.required = true;
  return schema("joint control",
                {bone,
                 choice("angle", "hinge", {"hinge", "elevation"},
                        "hinge: the bone's hinge angle; elevation: its axis above the horizontal "
                        "plane (normal to gravity)"),
                 ag, an});
}

Schema make_pose() {
  Field time = num("time", nullptr, "s", 0, 1e6, "when the pose is reached");
  time.required = true;
  Field angles = of(Kind::Numbers, "angles", nullptr, "deg", "one target per controlled joint");
  angles.required = true;
  return schema("pose", {time, angles,
                         num("ramp", 0.5, "s", 0, 1e6,
                             "the alphas blend from the previous pose's over this time")});
}

Schema make_control(const Schema& joint, const Schema& pose) {
  return schema(
      "control",
      {objects("joints", joint, "the controlled joints, each moved by a pair of muscles"),
       objects("poses", pose, "joint-angle targets in time order"),
       positive("tolerance", 1.0, "deg", "every joint this close to its target"),
       integer("max_iterations", 15, 1, 1000, "equilibria per pose after the first, at most"),
       num("alpha_min", 0.3, "", 0, 1, "the most a controlled muscle contracts", true),
       positive("settle_speed", 2e-3, "m/s", "an equilibrium: every vertex slower than this"),
       integer("max_settle_steps", 600, 1, 1000000, "implicit steps per equilibrium, at most"),
       num("damping", 10.0, "1/s", 0, 1e6,
           "mass-proportional damping added while relaxing to an equilibrium")});
}

Schema make_transfer() {
  return schema("transfer",
                {choice("scheme", "barycentric", {"barycentric", "average", "consistent"},
                        "how spline-point forces reach the mesh (DESIGN.md §1)"),
                 positive("radius", 2.0, "", "neighbourhood radius for average/consistent"),
                 choice("radius_unit", "edges", {"edges", "m"},
                        "radius in mean edge lengths or in scene units"),
                 boolean("snap", false, "move spline points just outside the mesh onto it")});
}

Schema make_activation() {
  Schema s = schema("activation");
  s.discriminator = "type";
  Field a = of(Kind::Numbers, "alpha", 1.0, "", "contraction factor, one or one per segment");
  a.lo = 0, a.lo_open = true, a.hi = 10;
  s.variants["constant"] = {a};
  s.variant_docs["constant"] = "alpha fixed in time";
  return s;
}

Schema make_key() {
  Field a = of(Kind::Numbers, "alpha", nullptr, "", "one value or one per segment");
  a.lo = 0, a.lo_open = true, a.hi = 10, a.required = true;
  Field t = num("time", nullptr, "s", 0, inf, "time of the key");
  t.required = true;
  return schema("key", {t, a});
}

Schema make_body() {
  Field off = of(Kind::Numbers, "offset", 0.0, "",
                 "across the body: w in [-1, 1] (2D; -1 right, +1 left side), [w1, w2] in 3D");
  off.lo = -1, off.hi = 1;
  return schema("body",
                {off, num("from", 0.05, "", 0, 1, "start along the body axis (0 = x min end)"),
                 num("to", 0.95, "", 0, 1, "end along the body axis"),
                 integer("count", 5, 2, 10000, "number of control points")});
}

Schema make_spline(const Schema& transfer, const Schema& activation, const Schema& body) {
  Field cp = of(Kind::Matrix, "control_points", nullptr, "m",
                "control points in scene coordinates (or give body)");
  cp.min_items = 2;
  return schema(
      "spline",
      {of(Kind::String, "name", nullptr, "", "label used in reports (default spline N)"), cp,
       object("body", body, "control points relative to a generated body", nullptr),
       choice("basis", "catmull-rom", {"linear", "catmull-rom", "bspline"}, "spline basis (eq. 1)"),
       integer("segments", 40, 1, 100000, "spline segments n (n + 1 spline points)"),
       num("kappa", nullptr, "N", 0, inf, "stiffness modulus: k_i = kappa / l0_i (default 1000)"),
       num("eta", nullptr, "N s", 0, inf, "damping modulus: c_i = eta / l0_i (default 0)"),
       num("k", nullptr, "N/m", 0, inf, "raw per-segment stiffness (instead of kappa)"),
       num("c", nullptr, "N s/m", 0, inf, "raw per-segment damping (instead of eta)"),
       object("transfer", transfer, "force transfer to the mesh"),
       object("activation", activation, "alpha over time", json{{"type", "constant"}}),
       choice("inactive", "spring", {"spring", "off"},
              "with alpha = 1 on every segment and no damping: spring (eq. 4, still resists "
              "length changes) or off (a relaxed muscle: no force; its stages are skipped)")});
}

Schema make_integrator() {
  return schema(
      "integrator",
      {choice("type", "implicit-euler", {"symplectic-euler", "implicit-euler", "bdf2", "static"},
              "time stepping (bdf2: second-order backward differentiation, the same Newton "
              "solve as implicit Euler with the weight 2 dt / 3; no bones)"),
       num("dt", 1e-3, "s", 0, 1, "time step", true),
       integer("newton_iterations", 1, 1, 100, "implicit Euler and BDF2: Newton steps per step"),
       num("newton_tolerance", 1e-8, "", 0, 1, "relative residual that ends Newton early", true),
       integer("static_iterations", 50, 1, 1000, "static: Newton steps at most"),
       integer("load_steps", 0, 0, 1000,
               "static: apply loads and gravity in this many equal increments, each solved from "
               "the last; 0 = automatic (all at once, and where that does not converge, again "
               "in 2, 4, then 8, within 4 x static_iterations Newton steps in all)"),
       choice(
           "tangent", nullptr, {"warped", "exact"},
           "co-rotational stiffness in the matrix: warped R K R^T, or the energy's exact "
           "Hessian with the rotation's derivative (static solves: the true Hessian, or its "
           "per-element positive semi-definite projection where that is not definite; "
           "implicit steps: the projection, also in Rayleigh's b_K K); default exact for static, "
           "warped for implicit; neo-hookean static solves: exact tries the true Hessian first"),
       integer("threads", 1, 1, 256,
               "threads of the element loops (factorisation and solves stay on one thread)"),
       boolean("implicit_splines", true,
               "implicit Euler and BDF2: spline springs in the system matrix (W^T H B)"),
       choice("spline_jacobian", "local", {"exact", "local"},
              "implicit Euler and BDF2: spline springs in the matrix as the exact W^T H B, or as "
              "E^T H E on "
              "the containing elements (as sparse as the mesh; approximate Jacobian, exact "
              "forces); static solves always use the exact one"),
       num("energy_limit", 0.0, "J", -inf, inf,
           "energy guard: stop when kinetic + elastic + spline energy (+ rigid bodies and "
           "contact springs) exceeds it; 0 = automatic (1000 x what the splines, loads and "
           "initial state can supply), < 0 = off"),
       integer("guard_every", 10, 1, 1000000, "energy guard: check every k steps"),
       choice("solver", "cholmod", {"cholmod", "eigen-ldlt"},
              "sparse factorisation of implicit and static solves: CHOLMOD's supernodal "
              "Cholesky or Eigen's simplicial LDL^T (unsymmetric matrices always use sparse LU)"),
       choice("refactor", "adaptive", {"adaptive", "always"},
              "implicit Euler and BDF2, a matrix that changes every step: solve by conjugate "
              "gradients "
              "preconditioned by the last factorisation and refactorise when that needs more "
              "than cg_refactor iterations (adaptive), or factorise for every solve (always)"),
       num("cg_tolerance", 1e-4, "", 0, 1, "relative residual at which CG stops", true),
       integer("cg_refactor", 30, 0, 1000,
               "CG iterations above which the next solve factorises afresh (it also does when "
               "a solve's CG costs more than the average since the last factorisation, that "
               "included)"),
       integer("cg_max_iterations", 40, 1, 10000,
               "CG gives up after this many iterations (and the solve factorises)")});
}

Schema make_rigid_body() {
  Schema s = schema("rigid body");
  s.discriminator = "shape";
  Field size = of(Kind::Vector, "size", nullptr, "m", "full width and height");
  size.required = true;
  Field radius = positive("radius", nullptr, "m", "radius");
  radius.required = true;
  Field corners = of(Kind::Matrix, "vertices", nullptr, "m",
                     "3 to 8 corners of a convex polygon, in body coordinates");
  corners.required = true, corners.min_items = 3;
  Field ends = of(Kind::Matrix, "vertices", nullptr, "m", "the two end points, body coordinates");
  ends.required = true, ends.min_items = 2;
  s.variants["box"] = {size};
  s.variants["circle"] = {radius};
  s.variants["polygon"] = {corners};
  s.variants["edge"] = {ends, positive("radius", 0.01, "m", "half-thickness of the edge")};
  Field pos = of(Kind::Vector, "position", nullptr, "m", "body origin in the scene");
  pos.required = true;
  s.fields = {of(Kind::String, "name", nullptr, "", "label in reports (default body N)"),
              pos,
              num("angle", 0.0, "deg", -inf, inf, "orientation"),
              boolean("dynamic", false, "a prop that moves (true) or a static wall or obstacle"),
              positive("density", 100.0, "kg/m^2", "areal density of a prop"),
              of(Kind::Vector, "velocity", nullptr, "m/s", "initial velocity of a prop"),
              num("ground_friction", 0.0, "", 0, 100, "Coulomb mu of a prop on the ground"),
              num("linear_damping", 0.0, "1/s", 0, 1e6, "Box2D linear damping"),
              num("angular_damping", 0.0, "1/s", 0, 1e6, "Box2D angular damping"),
              num("friction", 0.3, "", 0, 100, "Box2D friction between rigid bodies"),
              num("restitution", 0.0, "", 0, 1, "Box2D restitution between rigid bodies")};
  return s;
}

Schema make_arena() {
  Field lo = of(Kind::Vector, "min", nullptr, "m", "lower-left corner of the inside");
  Field hi = of(Kind::Vector, "max", nullptr, "m", "upper-right corner of the inside");
  lo.required = hi.required = true;
  return schema("arena", {lo, hi, positive("thickness", 0.1, "m", "wall thickness")});
}

Schema make_contact() {
  return schema("contact",
                {positive("stiffness", 1e4, "N/m", "penalty stiffness per boundary vertex"),
                 num("damping", 5.0, "N s/m", 0, inf, "normal damping per vertex"),
                 num("friction", 0.0, "", 0, 100, "Coulomb mu between the body and rigid shapes"),
                 positive("regularize", 0.01, "m/s", "speed below which that friction is viscous"),
                 positive("margin", 0.005, "m", "broad-phase enlargement of each vertex's box")});
}

Schema make_rigid(const Schema& body, const Schema& arena, const Schema& contact) {
  return schema("rigid",
                {object("arena", arena, "four static walls around a rectangle", nullptr),
                 objects("bodies", body, "static obstacles and dynamic props (Box2D)"),
                 object("contact", contact, "penalty contact of boundary vertices with the bodies"),
                 num("gravity", 9.81, "m/s^2", 0, 1000, "g of the props' ground friction")});
}

Schema make_snake() {
  Field letter = of(Kind::String, "letter", nullptr, "", "glyph name in the glyph file");
  letter.required = true;
  Field place = of(Kind::Vector, "place", nullptr, "m",
                   "where the body centre crawls to before it curls into the letter");
  place.required = true;
  return schema(
      "snake",
      {letter, place,
       num("heading", nullptr, "deg", -inf, inf,
           "tail-to-head direction at t = 0 (default: the one from which the pose comes out "
           "upright)"),
       of(Kind::Vector, "start", nullptr, "m",
          "body centre at t = 0 (default: approach metres before the place along the heading); "
          "with a start, the snake approaches along start -> place"),
       positive("approach", 0.8, "m", "crawl distance when no start is given")});
}

Schema make_letters(const Schema& transfer, const Schema& snake) {
  Field snakes = objects("snakes", snake, "one snake per letter");
  snakes.required = true, snakes.min_items = 1;
  return schema(
      "letters",
      {of(Kind::String, "glyphs", "glyphs.json", "",
          "glyph file (single-stroke centrelines), relative to the scene file"),
       snakes,
       positive("length", 1.0, "m", "snake body: tail tip to head tip"),
       positive("width", 0.08, "m", "full width of the middle of the body"),
       positive("head_length", 0.08, "m", "rounded head taper"),
       positive("tail_length", 0.3, "m", "tail taper"),
       positive("tip_width", 0.01, "m", "width at both tips"),
       integer("n_along", 60, 2, 100000, "cells along each body"),
       integer("n_across", 6, 1, 100000, "cells across each body"),
       num("offset", 0.4, "", 0, 1, "side splines at w = +-offset of the half-width", true, true),
       num("from", 0.05, "", 0, 1, "side splines start along the body"),
       num("to", 0.95, "", 0, 1, "side splines end along the body"),
       integer("segments", 40, 2, 100000, "segments per side spline"),
       positive("kappa", 3000.0, "N", "stiffness modulus of each side spline"),
       object("transfer", transfer, "force transfer of the side splines",
              json{{"scheme", "consistent"}, {"radius", 1.5}, {"radius_unit", "edges"}}),
       positive("frequency", 1.0, "Hz", "crawl: wave frequency"),
       num("amplitude", 0.2, "", 0, 1, "crawl: alpha goes down to 1 - amplitude", false, true),
       positive("wavelength", 0.75, "m", "crawl: wavelength along the spline"),
       num("steer_gain", 0.3, "1/rad", 0, 10,
           "crawl: extra contraction per radian of heading error"),
       num("max_steer", 0.1, "", 0, 1, "crawl: the steering contraction at most"),
       positive("arrive", 0.1, "m",
                "a snake has arrived when its centre is this far before its place along its "
                "approach line (it then crawls on to curl_phase and curls)"),
       num("curl_phase", 0.0, "periods", 0, 1,
           "an arrived snake crawls on to this phase of the wave (f t mod 1), then curls", false,
           true),
       positive("blend", 1.5, "s", "time over which the crawl wave blends into the pose"),
       num("max_crawl", 30.0, "s", 0, 1e6, "a snake curls at this time even if it has not arrived"),
       boolean("calibrate", true,
               "turn each snake's heading until its letter, crawled and curled alone, ends "
               "upright (snakes without heading and start)"),
       positive("pose_tolerance", 0.05, "body widths", "pose controller: RMS error to stop at"),
       integer("pose_iterations", 30, 1, 1000, "pose controller: static solves at most"),
       choice("pose_tangent", "exact", {"exact", "warped"},
              "pose controller: the co-rotational stiffness of its static solves "
              "(integrator/tangent)"),
       num("alpha_min", 0.3, "", 0, 1, "pose controller: alpha at least", true)});
}

Schema make_friction() {
  return schema(
      "friction",
      {num("mu_axial", 0.1, "", 0, 100, "Coulomb coefficient along the body axis"),
       num("mu_normal", 0.3, "", 0, 100, "Coulomb coefficient across the body axis"),
       positive("regularize", 0.01, "m/s", "speed below which the friction is viscous"),
       num("gravity", 9.81, "m/s^2", 0, 1000, "g of the normal load m g (seen from above)"),
       choice("axis", "x", {"x", "y", "z"}, "the body axis at rest (a snake lies along x)")});
}

const std::vector<std::string> kStages = {"a",       "b",      "c",        "d",     "all",
                                          "binding", "forces", "transfer", "update"};
const std::vector<std::string> kFormats = {"png", "svg", "pdf"};

const std::vector<std::string> kLooks = {"auto", "surface", "see-through", "section"};
constexpr const char* kLookDoc =
    "3D: auto (see-through in stages a-c, the opaque surface in d), surface, see-through (the "
    "surface at `opacity`, splines inside show), section (stage d cut by the plane "
    "view/section, the cut filled by strain-energy density)";

// The camera of the 3D figures. `defaults`: the outputs' camera (every field has one); without:
// a figure's own camera, whose missing fields are the outputs' camera's.
Schema make_camera(bool defaults) {
  auto d = [&](json v) { return defaults ? v : json(); };
  return schema(
      "camera",
      {num("azimuth", d(30.0), "deg", -360, 360,
           "turn about the up axis: 0 looks from +z (up y) or from -y (up z) with x to the "
           "right; positive turns the camera towards +x"),
       num("elevation", d(20.0), "deg", -90, 90, "height of the eye above the horizontal plane"),
       num("distance", d(0.0), "m", 0, inf,
           "from the body's centre to the eye; 0 = fit the body into the panel (orthographic: "
           "a distance sets the zoom, the panel's height showing 2 distance tan(fov/2))"),
       choice("projection", d("ortho"), {"ortho", "persp"}, "orthographic or perspective"),
       choice("up", d("y"), {"y", "z"}, "the world axis drawn upwards"),
       num("fov", d(30.0), "deg", 1, 170, "vertical opening angle (perspective; zoom)")});
}

Schema make_section() {
  return schema("section",
                {of(Kind::Vector, "point", nullptr, "m",
                    "a point of the cut plane (default: the centre of the body's current box)"),
                 of(Kind::Vector, "normal", nullptr, "",
                    "the plane's normal, any length > 0 (default [0, 0, 1]); the half nearer "
                    "the camera is removed")});
}

Schema make_view(const Schema& section) {
  return schema(
      "view", {choice("look", "auto", kLooks, kLookDoc),
               num("opacity", 0.3, "", 0.05, 1, "see-through: opacity of the body's surface"),
               num("feature_angle", 40.0, "deg", 0, 180,
                   "surface edges whose faces meet at a larger angle are drawn (and the outline)"),
               object("section", section, "3D: the cut plane of the section look", nullptr)});
}

Field size(json def, std::string doc) {
  Field f = of(Kind::Integers, "size", std::move(def), "px",
               "[width, height]: 64..20000 each, height 0 = from the body's shape; " + doc);
  f.lo = 0, f.hi = 20000, f.min_items = 2;
  return f;
}

Schema make_figure(const Schema& camera) {
  Field t =
      of(Kind::Numbers, "times", nullptr, "s",
         "when to draw: one time or a list, each drawn after round(t / dt) steps, <= duration");
  t.lo = 0, t.required = true;
  return schema(
      "figure",
      {choice("stage", "all", kStages,
              "a binding, b spline forces, c transfer, d update, all: the four-panel "
              "Figure 2"),
       t, choice("format", "png", kFormats, "file format"),
       size(json::array({1200, 0}), "PNG pixels, SVG/PDF points"),
       of(Kind::Numbers, "window", nullptr, "m",
          "2D: [x0, y0, x1, y1]: draw only this part of the scene (default: all of "
          "it)"),
       choice("view", nullptr, kLooks, "3D: this figure's look (default: outputs/view/look)"),
       object("camera", camera, "3D: this figure's camera; fields not given are outputs/camera's",
              nullptr)});
}

Schema make_frames() {
  Field every = integer("every", nullptr, 1, 1e9,
                        "one frame every k steps, step 0 included: floor(steps / k) + 1 frames");
  every.required = true;
  Field video =
      choice("video", nullptr, {"none", "mp4", "gif"},
             "DIR/animation.mp4 or .gif from the frames with ffmpeg where it is installed "
             "(default mp4 for PNG frames, none otherwise)");
  Field flip =
      of(Kind::Bool, "flipbook", nullptr, "",
         "DIR/flipbook.html: one self-contained page with every frame, a slider and a play "
         "button (default true for PNG frames)");
  return schema(
      "frames",
      {every, choice("stage", "update", kStages, "what each frame shows (as in figures)"),
       choice("format", "png", kFormats, "frame file format"),
       size(json::array({800, 0}), "the same for every frame"), video,
       num("fps", 10.0, "1/s", 0, 120, "frames per second of the video and flipbook", true), flip,
       choice("view", nullptr, kLooks, "3D: the frames' look (default: outputs/view/look)")});
}

Schema make_figure1() {
  Field t = of(Kind::Numbers, "times", nullptr, "s",
               "two or more moments, each drawn after round(t / dt) steps, <= duration");
  t.lo = 0, t.required = true;
  return schema("figure1",
                {t,
                 choice("view", "see-through", {"surface", "see-through"},
                        "3D: see-through (splines and bones show) or the opaque surface"),
                 choice("format", "png", kFormats, "file format (DIR/figure1.<ext>)"),
                 size(json::array({1200, 0}), "the whole figure")});
}

Schema make_vtk() {
  Field every = integer("every", nullptr, 1, 1e9,
                        "one file pair every k steps, step 0 included: floor(steps / k) + 1");
  every.required = true;
  return schema("vtk", {every, choice("encoding", "base64", {"base64", "ascii"},
                                      "data arrays as base64 binary (compact) or ASCII text")});
}

Schema make_timelapse() {
  Field every = positive("every_s", nullptr, "s",
                         "time between the moments overlaid (t = 0, every_s, ..., the end)");
  every.required = true;
  return schema(
      "timelapse",
      {every,
       choice("stage", "update", {"update", "forces", "d", "b"},
              "update (d): the bodies, older ones fainter; forces (b): outlines and spline forces"),
       choice("format", "png", kFormats, "file format (DIR/timelapse.<ext>)"),
       size(json::array({1200, 0}), "one image")});
}

Schema make_charts() {
  return schema(
      "charts",
      {integer("every", 10, 1, 1e9, "sample the time series every k steps (step 0 included)"),
       boolean("lengths", true, "charts/lengths: strain of each spline, whole and middle half"),
       of(Kind::Numbers, "strain_reference", nullptr, "",
          "charts/lengths: horizontal reference lines, e.g. a predicted strain (one value or "
          "a list; drawn dotted and labelled with their value)"),
       boolean("energies", true, "charts/energies: kinetic, elastic and spline energy"),
       boolean("momentum", true,
               "charts/momentum: magnitudes of the linear and angular momentum (log scale)"),
       boolean("joints", true,
               "charts/joints: each joint's hinge angle and each bone's elevation (scenes with "
               "bones)"),
       boolean("alphas", true, "charts/alphas: each spline's mean contraction factor"),
       choice("format", "png", kFormats, "file format"),
       size(json::array({900, 500}), "each chart; height must be >= 64 here")});
}

Schema make_outputs(const Schema& figure, const Schema& frames, const Schema& timelapse,
                    const Schema& charts, const Schema& figure1, const Schema& vtk,
                    const Schema& camera, const Schema& view) {
  return schema(
      "outputs",
      {boolean("state", true,
               "write state.json (final positions, velocities, spline points; rest positions "
               "and elements)"),
       integer("series_every", 0, 0, 1e9, "record metrics every k steps (0 = off)"),
       objects("figures", figure, "stage figures at chosen times into DIR/figures/"),
       object("frames", frames, "a frame sequence into DIR/frames/, a video and a flipbook",
              nullptr),
       object("timelapse", timelapse,
              "DIR/timelapse: moments of the run overlaid, older ones fading", nullptr),
       object("charts", charts, "line charts of the run's time series into DIR/charts/", nullptr),
       object("figure1", figure1,
              "DIR/figure1: moments of one run side by side, one camera (the paper's Figure 1)",
              nullptr),
       object("vtk", vtk,
              "files for ParaView: DIR/vtk/*.vtu (mesh, displacement, velocity, energy density, "
              "inverted elements) and *.vtp (splines: alpha per segment, force per point), "
              "DIR/body.pvd and DIR/splines.pvd (time series)",
              nullptr),
       object("camera", camera, "3D: one camera for every figure, frame and time-lapse"),
       object("view", view, "3D: how the body is drawn")});
}

} // namespace

const Schema& scene_schema() {
  static const Schema mesh = make_mesh(), material = make_material(), box = make_box();
  static const Schema pin = make_selection(box, false), load = make_selection(box, true);
  static const Schema transfer = make_transfer(), key = make_key(), body = make_body();
  static const Schema activation = [] {
    Schema s = make_activation();
    Field keys = base("keys", Kind::Objects, nullptr, "");
    keys.object = &key, keys.required = true, keys.min_items = 1;
    keys.doc = "keyframes, sorted by time; alpha is linear in between";
    s.variants["keyframes"] = {keys};
    s.variants["wave"] = {
        num("amplitude", 0.2, "", 0, 1, "A: alpha = 1 - A max(0, sin(...))", false, true),
        positive("wavelength", 0.5, "m", "lambda, along the spline's arc length"),
        num("frequency", 1.0, "Hz", -inf, inf, "f (negative: wave runs backwards)"),
        num("phase", 0.0, "rad", -inf, inf, "phase offset")};
    return s;
  }();
  static const Schema spline = make_spline(transfer, activation, body);
  static const Schema camera = make_camera(true), figure_camera = make_camera(false),
                      section = make_section(), view = make_view(section);
  static const Schema figure = make_figure(figure_camera), frames = make_frames(),
                      timelapse = make_timelapse(), charts = make_charts(),
                      figure1 = make_figure1(), vtk = make_vtk();
  static const Schema friction = make_friction();
  static const Schema rigid_body = make_rigid_body(), arena = make_arena(),
                      contact = make_contact(), rigid = make_rigid(rigid_body, arena, contact);
  static const Schema snake = make_snake(), letters = make_letters(transfer, snake);
  static const Schema joint = make_joint(), bone = make_bone(box, joint);
  static const Schema joint_control = make_joint_control(), pose = make_pose(),
                      control = make_control(joint_control, pose);
  static const Schema integrator = make_integrator(),
                      outputs = make_outputs(figure, frames, timelapse, charts, figure1, vtk,
                                             camera, view);
  static const Schema scene = [&] {
    Field dim = integer("dimension", 2, 2, 3, "2 (triangles) or 3 (tetrahedra)");
    Field m = object("mesh", mesh, "the body (required unless the scene has letters)", nullptr);
    Field grav = of(Kind::Vector, "gravity", nullptr, "m/s^2", "gravity (default zero)");
    return schema("scene",
                  {dim, m, object("material", material, "passive material"),
                   objects("pins", pin, "vertices held at their rest position"),
                   objects("loads", load, "constant nodal forces"), grav,
                   objects("bones", bone,
                           "rigid bones on joints; their vertices follow the joints (listed "
                           "parents first)"),
                   objects("splines", spline, "activation splines"),
                   object("control", control,
                          "3D: joint-angle targets held by the muscles (src3d/arm_control.hpp; "
                          "none when absent)",
                          nullptr),
                   object("integrator", integrator, "time integration"),
                   object("friction", friction,
                          "anisotropic ground friction on every vertex (regularised "
                          "Coulomb; none when absent)",
                          nullptr),
                   object("rigid", rigid, "a Box2D rigid world (2D; none when absent)", nullptr),
                   object("letters", letters,
                          "snakes that crawl and curl into letters (2D; generates the "
                          "mesh and splines)",
                          nullptr),
                   num("duration", 1.0, "s", 0, 1e6, "simulated time"),
                   object("outputs", outputs, "what a run writes besides report.json"),
                   of(Kind::String, "description", nullptr, "", "free text for people")});
  }();
  return scene;
}

} // namespace actspline::app
