// A skeleton: rigid bones embedded in the body, connected by joints into a tree whose root hangs
// from the world (DESIGN.md §5: "a vertex inside a bone moves rigidly with it; the tissue carries
// the splines' pull to the bones").
//
// Reduced coordinates. The vertices of a bone are not unknowns of their own: they follow the
// bone's rigid motion x_j = R_b X_j + t_b, and the bone follows its joint (and its parent's):
//   fixed  welded to its parent (or the world)                           0 unknowns
//   hinge  rotation about a rest axis through the pivot (2D: about z)     1
//   ball   any rotation about the pivot                                   3 in 3D, 1 in 2D
//   free   any rigid motion (a root that is not held)                     6 in 3D, 3 in 2D
// The unknowns of a joint are velocities in the world frame ("twists"): each moves every vertex
// of the bones below it with the velocity lin + ang x x. So the vertex velocities are v = P u
// with u the joint rates, the joints hold exactly (no drift: the positions come from the joint
// coordinates, never from integrated vertex velocities) and bones are rigid to round-off. The
// implicit solve sees P^T A P and P^T f: the tissue's reaction moves the bones two-way, and with
// a free root every force that sums to zero (the splines' pull, elasticity) leaves the total
// momentum unchanged, because a uniform translation is one of the reduced motions.
//
// Mass. A bone's own elements give it the mass, centre of mass and inertia of their volume at
// the bone's density, integrated exactly over the tetrahedra (triangles); the tissue around it
// keeps its lumped vertex masses, which move with the bone.
//
// Limits. A hinge keeps its angle in [min, max]; a 3D ball joint keeps the angle between the
// bone's axis and a cone axis (fixed in the parent) at most the cone angle (2D ball joints use
// [min, max] like hinges). Limits are one-sided velocity constraints of the step, resolved with
// Lagrange multipliers in the reduced system (an inelastic stop: they never add energy).
#pragma once

#include "core/mesh.hpp"

#include <limits>
#include <string>
#include <vector>

namespace actspline {

template <int D> struct JointSpec {
  using Vec = typename Simplex<D>::Vec;
  enum class Type { Fixed, Hinge, Ball, Free } type = Type::Fixed;
  Vec pivot = Vec::Zero(); ///< rest position of the joint centre [m] (hinge, ball)
  Vec axis = Vec::Zero();  ///< 3D hinge: rest rotation axis (normalised on use); 2D: unused (z)
  /// Hinge (and 2D ball) limits on the joint angle, 0 at rest [rad]; infinite: no limit.
  double min_angle = -std::numeric_limits<double>::infinity();
  double max_angle = std::numeric_limits<double>::infinity();
  /// 3D ball: the angle between the bone's axis and the cone axis stays <= cone_angle [rad]
  /// (>= pi: no limit). Both axes are rest directions; the cone axis turns with the parent.
  double cone_angle = 4.0;
  Vec cone_axis = Vec::Zero();
  Vec bone_axis = Vec::Zero();
};

/// The joint type's name as scenes spell it.
template <int D> constexpr const char* name(typename JointSpec<D>::Type t) {
  using T = typename JointSpec<D>::Type;
  return t == T::Fixed ? "fixed" : t == T::Hinge ? "hinge" : t == T::Ball ? "ball" : "free";
}

template <int D> struct BoneSpec {
  std::string name = "bone";
  std::vector<int> elements; ///< the elements that make up the bone (its vertices move with it)
  double density = 1900;     ///< [kg/m^3] of the bone's elements (cortical bone: about 1900)
  int parent = -1;           ///< index of the parent bone (earlier in the list); -1: the world
  JointSpec<D> joint;        ///< how it hangs from its parent
};

template <int D> class Skeleton {
public:
  using S = Simplex<D>;
  using Vec = typename S::Vec;
  using Mat = typename S::Mat;
  using Points = typename S::Points;
  static constexpr int A = D == 2 ? 1 : 3; ///< rotational degrees of freedom of a rigid body
  using Ang = Eigen::Matrix<double, A, 1>;

  /// Throws Error naming the bone: no elements, an element index out of range, a vertex shared
  /// by two bones, a parent that is not an earlier bone, a zero hinge axis or cone axis.
  /// `weights`: the elements' integration weights (volume, or area x thickness in 2D) [m^3].
  Skeleton(const Mesh<D>& mesh, const Eigen::VectorXd& weights, std::vector<BoneSpec<D>> bones);

  int n_bones() const { return int(bones_.size()); }
  /// Joint rates: the reduced unknowns the skeleton adds to the solve.
  int n_dofs() const { return n_dofs_; }
  const BoneSpec<D>& spec(int b) const { return bones_[b].spec; }
  /// Bone of each mesh vertex, -1 for tissue.
  const std::vector<int>& bone_of_vertex() const { return bone_of_; }
  /// Vertices of bone b.
  const std::vector<int>& vertices(int b) const { return bones_[b].vertices; }
  /// True when the bone cannot move (welded to the world through fixed joints only).
  bool grounded(int b) const { return bones_[b].chain.empty(); }
  /// True for elements of a bone (rigid: no elastic work, mass in the rigid body).
  const std::vector<char>& bone_element() const { return bone_element_; }

  // --- Configuration ---
  /// Joint coordinates: per bone a rotation relative to the parent (ball, free), an angle (hinge)
  /// and the current reference point (free). Plain data, to save and restore.
  struct State {
    std::vector<Mat> Q;
    std::vector<double> theta;
    std::vector<Vec> c;
  };
  const State& state() const { return q_; }
  void set_state(const State& q);
  /// World transform of bone b: its vertices are at R X + t.
  const Mat& R(int b) const { return bones_[b].R; }
  const Vec& t(int b) const { return bones_[b].t; }
  /// The joint centre of bone b now (the free joint's reference point: the rest centre of mass).
  Vec pivot(int b) const;
  /// 3D hinge axis of bone b now (unit), zero otherwise.
  Vec hinge_axis(int b) const;
  /// x.col(j) = R X_j + t for every bone vertex j.
  void place(Points& x) const;
  /// Advances the joint coordinates by h times the rates u (size n_dofs): the rotation
  /// exp(h ang) about each world axis, the hinge angle by h theta_dot, a free joint's reference
  /// point by h v; then recomputes every bone's transform.
  void advance(const Eigen::Ref<const Eigen::VectorXd>& u, double h);

  // --- Velocities: v = P u ---
  /// The twist (lin, ang) of joint rate d now: it moves a point x with lin + ang x x.
  struct Twist {
    Vec lin;
    Ang ang;
  };
  const Twist& twist(int d) const { return twist_[d]; }
  /// Joint rates that move bone b: its own and its ancestors' (indices into u).
  const std::vector<int>& chain(int b) const { return bones_[b].chain; }
  /// The bone's world twist for rates u: V + Omega x x is the velocity of its point x.
  Twist bone_twist(int b, const Eigen::Ref<const Eigen::VectorXd>& u) const;
  static Vec spin(const Ang& w, const Vec& x);   ///< w x x (2D: w (-y, x))
  static Ang torque(const Vec& x, const Vec& f); ///< x x f (2D: its z component)
  /// Column d of P at point x: the velocity of x under unit rate d.
  Vec velocity(int d, const Vec& x) const { return twist_[d].lin + spin(twist_[d].ang, x); }

  // --- Rigid mass of the bones' own volume ---
  double mass(int b) const { return bones_[b].m; }
  /// Centre of mass of bone b now.
  Vec centre_of_mass(int b) const;
  /// Inertia tensor about the centre of mass now (2D: the polar moment, 1 x 1).
  using Inertia = Eigen::Matrix<double, A, A>;
  Inertia inertia(int b) const;
  /// int_bone rho (lin_d + ang_d x x) . (lin_e + ang_e x x) dV for the twists of rates d, e.
  double mass_product(int b, const Twist& d, const Twist& e) const;
  /// The generalised force of a uniform acceleration g (gravity) on bone b's volume along twist.
  double gravity_work(int b, const Twist& d, const Vec& g) const;

  // --- Joint limits ---
  /// One-sided constraint c(q) <= 0 with gradient grad . u = dc/dt (over the joint rates).
  struct Limit {
    int bone;
    int id; ///< 2 bone + (0 upper or cone, 1 lower): the same limit in every step
    double c;
    Eigen::VectorXd grad; ///< size n_dofs
  };
  /// The limits that are active or within `margin` of it [rad], at the current state.
  std::vector<Limit> limits(double margin) const;

  // --- Angles for reports ---
  /// Hinge (and 2D ball) angle [rad], 0 at rest.
  double angle(int b) const;
  /// 3D ball: angle between the bone axis and the cone axis now [rad].
  double cone_angle_now(int b) const;
  /// The bone's axis direction now (its joint's bone_axis rotated), zero if it has none.
  Vec bone_axis(int b) const;

private:
  struct Bone {
    BoneSpec<D> spec;
    std::vector<int> vertices;
    std::vector<int> chain; // joint rates moving it (ancestors' first)
    int first_dof = 0;      // its own joint's rates: first_dof .. first_dof + own_dofs
    int own_dofs = 0;
    Vec c0 = Vec::Zero(); // rest pivot (free: rest centre of mass)
    double m = 0;         // rigid mass and moments at rest: first s0, second S0
    Vec s0 = Vec::Zero();
    Mat S0 = Mat::Zero();
    Mat R = Mat::Identity(); // world transform
    Vec t = Vec::Zero();
  };
  void update();
  Mat joint_rotation(int b) const;
  const Mesh<D>* mesh_;
  std::vector<Bone> bones_;
  std::vector<int> bone_of_;
  std::vector<char> bone_element_;
  State q_;
  std::vector<Twist> twist_;
  int n_dofs_ = 0;
};

extern template class Skeleton<2>;
extern template class Skeleton<3>;

} // namespace actspline
