#include "core/skeleton.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>

namespace actspline {

namespace {

template <int D> using Mat = typename Simplex<D>::Mat;
template <int D> using Vec = typename Simplex<D>::Vec;

// Rotation exp([w]x): about the axis w by |w| (3D), by w[0] (2D).
template <int D> Mat<D> rotation_of(const Eigen::Matrix<double, D == 2 ? 1 : 3, 1>& w) {
  if constexpr (D == 2) {
    const double c = std::cos(w[0]), s = std::sin(w[0]);
    Mat<2> R;
    R << c, -s, s, c;
    return R;
  } else {
    const double a = w.norm();
    if (!(a > 0)) return Mat<3>::Identity();
    return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
  }
}

// Re-orthonormalise a rotation that accumulated round-off (many small exp() products).
template <int D> Mat<D> orthonormal(const Mat<D>& Q) {
  if constexpr (D == 2) {
    const double n = std::hypot(Q(0, 0), Q(1, 0));
    Mat<2> R;
    R << Q(0, 0) / n, -Q(1, 0) / n, Q(1, 0) / n, Q(0, 0) / n;
    return R;
  } else {
    return Eigen::Quaterniond(Q).normalized().toRotationMatrix();
  }
}

} // namespace

template <int D> typename Skeleton<D>::Vec Skeleton<D>::spin(const Ang& w, const Vec& x) {
  if constexpr (D == 2)
    return Vec(-w[0] * x[1], w[0] * x[0]);
  else
    return w.cross(x);
}

template <int D> typename Skeleton<D>::Ang Skeleton<D>::torque(const Vec& x, const Vec& f) {
  if constexpr (D == 2)
    return Ang(x[0] * f[1] - x[1] * f[0]);
  else
    return x.cross(f);
}

template <int D>
Skeleton<D>::Skeleton(const Mesh<D>& mesh, const Eigen::VectorXd& weights,
                      std::vector<BoneSpec<D>> specs)
    : mesh_(&mesh) {
  using Type = typename JointSpec<D>::Type;
  const int nv = mesh.n_vertices(), ne = mesh.n_elements();
  bone_of_.assign(nv, -1);
  bone_element_.assign(ne, 0);
  const auto& T = mesh.elements();
  const auto& X = mesh.rest();
  for (int b = 0; b < int(specs.size()); ++b) {
    Bone bone;
    bone.spec = std::move(specs[b]);
    auto& sp = bone.spec;
    auto fail = [&](const std::string& what) {
      throw BoneError(b, "bone " + sp.name + ": " + what);
    };
    if (sp.elements.empty()) fail("has no elements");
    if (!(sp.density > 0)) fail("density must be > 0");
    if (sp.parent >= b || sp.parent < -1)
      fail("parent must be an earlier bone (or -1 for the world), got " +
           std::to_string(sp.parent));
    for (int e : sp.elements) {
      if (e < 0 || e >= ne)
        fail("element " + std::to_string(e) + " does not exist (the mesh has " +
             std::to_string(ne) + ")");
      if (bone_element_[e]) fail("element " + std::to_string(e) + " belongs to two bones");
      bone_element_[e] = 1;
      // Exact moments of the simplex: int x dV = V xbar, int x x^T dV = V / ((D+1)(D+2))
      // (sum_i x_i x_i^T + (sum_i x_i)(sum_i x_i)^T).
      const double m = sp.density * weights[e];
      Vec sum = Vec::Zero();
      Mat sq = Mat::Zero();
      for (int k = 0; k <= D; ++k) {
        const Vec x = X.col(T(k, e));
        sum += x, sq += x * x.transpose();
        const int v = T(k, e);
        if (bone_of_[v] >= 0 && bone_of_[v] != b)
          fail("vertex " + std::to_string(v) + " also belongs to bone " +
               bones_[bone_of_[v]].spec.name + " (bones must not touch: keep tissue between)");
        if (bone_of_[v] < 0) bone.vertices.push_back(v);
        bone_of_[v] = b;
      }
      bone.m += m;
      bone.s0 += m * sum / (D + 1);
      bone.S0 += m / ((D + 1) * (D + 2)) * (sq + sum * sum.transpose());
    }
    auto& j = sp.joint;
    bone.c0 = j.type == Type::Free ? Vec(bone.s0 / bone.m) : j.pivot;
    if constexpr (D == 3) {
      if (j.type == Type::Hinge) {
        if (!(j.axis.norm() > 0)) fail("a hinge needs a non-zero axis");
        j.axis.normalize();
      }
      if (j.type == Type::Ball && j.cone_angle < M_PI &&
          (!(j.cone_axis.norm() > 0) || !(j.bone_axis.norm() > 0)))
        fail("a cone limit needs a non-zero cone_axis and bone_axis");
    }
    if (j.bone_axis.norm() > 0) j.bone_axis.normalize();
    if (j.cone_axis.norm() > 0) j.cone_axis.normalize();
    if (j.min_angle > j.max_angle) fail("min_angle must be <= max_angle");
    bone.own_dofs = j.type == Type::Fixed   ? 0
                    : j.type == Type::Hinge ? 1
                    : j.type == Type::Ball  ? A
                                            : D + A;
    bone.first_dof = n_dofs_;
    n_dofs_ += bone.own_dofs;
    if (sp.parent >= 0) bone.chain = bones_[sp.parent].chain;
    for (int d = 0; d < bone.own_dofs; ++d) bone.chain.push_back(bone.first_dof + d);
    bones_.push_back(std::move(bone));
  }
  q_.Q.assign(bones_.size(), Mat::Identity());
  q_.theta.assign(bones_.size(), 0.0);
  q_.c.resize(bones_.size());
  for (int b = 0; b < n_bones(); ++b) q_.c[b] = bones_[b].c0;
  twist_.resize(n_dofs_);
  update();
}

template <int D> void Skeleton<D>::set_state(const State& q) {
  q_ = q;
  update();
}

template <int D> typename Skeleton<D>::Mat Skeleton<D>::joint_rotation(int b) const {
  using Type = typename JointSpec<D>::Type;
  const auto& j = bones_[b].spec.joint;
  if (j.type == Type::Hinge) {
    if constexpr (D == 2)
      return rotation_of<2>(Ang(q_.theta[b]));
    else
      return Eigen::AngleAxisd(q_.theta[b], j.axis).toRotationMatrix();
  }
  return q_.Q[b]; // identity for fixed joints
}

template <int D> void Skeleton<D>::update() {
  using Type = typename JointSpec<D>::Type;
  for (int b = 0; b < n_bones(); ++b) {
    Bone& bone = bones_[b];
    const int p = bone.spec.parent;
    const Mat Rp = p >= 0 ? bones_[p].R : Mat::Identity();
    const Vec tp = p >= 0 ? bones_[p].t : Vec::Zero();
    const Mat Q = joint_rotation(b);
    // Local: X -> c + Q (X - c0), with c the reference point's position in the parent's rest
    // frame (the pivot for hinge and ball, the centre of mass for free).
    bone.R = Rp * Q;
    bone.t = Rp * (q_.c[b] - Q * bone.c0) + tp;
    // Twists of its own rates, in the world frame, about the current joint centre.
    const Vec pivot = Rp * q_.c[b] + tp;
    const auto type = bone.spec.joint.type;
    for (int d = 0; d < bone.own_dofs; ++d) {
      Twist& tw = twist_[bone.first_dof + d];
      tw.lin.setZero(), tw.ang.setZero();
      if (type == Type::Hinge) {
        if constexpr (D == 2)
          tw.ang[0] = 1;
        else
          tw.ang = Rp * bone.spec.joint.axis;
      } else if (type == Type::Free && d < D) {
        tw.lin[d] = 1;
        continue;
      } else {
        tw.ang[type == Type::Free ? d - D : d] = 1;
      }
      tw.lin = -spin(tw.ang, pivot);
    }
  }
}

template <int D> typename Skeleton<D>::Vec Skeleton<D>::pivot(int b) const {
  const int p = bones_[b].spec.parent;
  return p >= 0 ? Vec(bones_[p].R * q_.c[b] + bones_[p].t) : q_.c[b];
}

template <int D> typename Skeleton<D>::Vec Skeleton<D>::hinge_axis(int b) const {
  if constexpr (D == 3)
    if (bones_[b].spec.joint.type == JointSpec<D>::Type::Hinge) {
      const int p = bones_[b].spec.parent;
      return (p >= 0 ? bones_[p].R : Mat::Identity()) * bones_[b].spec.joint.axis;
    }
  return Vec::Zero();
}

template <int D> void Skeleton<D>::place(Points& x) const {
  const auto& X = mesh_->rest();
  for (const Bone& bone : bones_)
    for (int j : bone.vertices) x.col(j) = bone.R * X.col(j) + bone.t;
}

template <int D> void Skeleton<D>::advance(const Eigen::Ref<const Eigen::VectorXd>& u, double h) {
  using Type = typename JointSpec<D>::Type;
  for (int b = 0; b < n_bones(); ++b) {
    const Bone& bone = bones_[b];
    const auto type = bone.spec.joint.type;
    if (type == Type::Fixed) continue;
    const int p = bone.spec.parent;
    const Mat Rp = p >= 0 ? bones_[p].R : Mat::Identity();
    const int d0 = bone.first_dof;
    if (type == Type::Hinge) {
      q_.theta[b] += h * u[d0];
      continue;
    }
    const int r0 = type == Type::Free ? d0 + D : d0;
    Ang w = u.template segment<A>(r0);
    // World-frame rates to the parent's frame (3D); in 2D rotations commute.
    if constexpr (D == 3) w = Rp.transpose() * w;
    q_.Q[b] = orthonormal<D>(rotation_of<D>(Ang(h * w)) * q_.Q[b]);
    if (type == Type::Free) q_.c[b] += h * (Rp.transpose() * u.template segment<D>(d0));
  }
  update();
}

template <int D>
typename Skeleton<D>::Twist
Skeleton<D>::bone_twist(int b, const Eigen::Ref<const Eigen::VectorXd>& u) const {
  Twist t{Vec::Zero(), Ang::Zero()};
  for (int d : bones_[b].chain) t.lin += u[d] * twist_[d].lin, t.ang += u[d] * twist_[d].ang;
  return t;
}

template <int D> typename Skeleton<D>::Vec Skeleton<D>::centre_of_mass(int b) const {
  const Bone& bone = bones_[b];
  return bone.R * bone.s0 / bone.m + bone.t;
}

template <int D> typename Skeleton<D>::Inertia Skeleton<D>::inertia(int b) const {
  const Bone& bone = bones_[b];
  const Vec c0 = bone.s0 / bone.m;
  const Mat Sc = bone.R * (bone.S0 - bone.m * c0 * c0.transpose()) * bone.R.transpose();
  if constexpr (D == 2)
    return Eigen::Matrix<double, 1, 1>(Sc.trace());
  else
    return Sc.trace() * Mat::Identity() - Sc;
}

template <int D> double Skeleton<D>::mass_product(int b, const Twist& d, const Twist& e) const {
  const Bone& bone = bones_[b];
  // Moments now: s = R s0 + m t, S = R S0 R^T + R s0 t^T + t s0^T R^T + m t t^T.
  const Vec Rs = bone.R * bone.s0;
  const Vec s = Rs + bone.m * bone.t;
  const Mat S = bone.R * bone.S0 * bone.R.transpose() + Rs * bone.t.transpose() +
                bone.t * Rs.transpose() + bone.m * bone.t * bone.t.transpose();
  double rot;
  if constexpr (D == 2)
    rot = d.ang[0] * e.ang[0] * S.trace();
  else
    rot = d.ang.dot(S.trace() * e.ang - S * e.ang);
  return bone.m * d.lin.dot(e.lin) + d.lin.dot(spin(e.ang, s)) + e.lin.dot(spin(d.ang, s)) + rot;
}

template <int D> double Skeleton<D>::gravity_work(int b, const Twist& d, const Vec& g) const {
  const Bone& bone = bones_[b];
  const Vec s = bone.R * bone.s0 + bone.m * bone.t;
  return bone.m * g.dot(d.lin) + g.dot(spin(d.ang, s));
}

template <int D> double Skeleton<D>::angle(int b) const {
  using Type = typename JointSpec<D>::Type;
  const auto type = bones_[b].spec.joint.type;
  if (type == Type::Hinge) return q_.theta[b];
  if constexpr (D == 2)
    if (type == Type::Ball) return std::atan2(q_.Q[b](1, 0), q_.Q[b](0, 0));
  return 0;
}

template <int D> typename Skeleton<D>::Vec Skeleton<D>::bone_axis(int b) const {
  return bones_[b].R * bones_[b].spec.joint.bone_axis;
}

template <int D> double Skeleton<D>::cone_angle_now(int b) const {
  if constexpr (D == 3) {
    const auto& j = bones_[b].spec.joint;
    const int p = bones_[b].spec.parent;
    const Vec n = (p >= 0 ? bones_[p].R : Mat::Identity()) * j.cone_axis;
    return std::acos(std::clamp(bone_axis(b).dot(n), -1.0, 1.0));
  }
  return 0;
}

template <int D> std::vector<typename Skeleton<D>::Limit> Skeleton<D>::limits(double margin) const {
  using Type = typename JointSpec<D>::Type;
  std::vector<Limit> out;
  for (int b = 0; b < n_bones(); ++b) {
    const Bone& bone = bones_[b];
    const auto& j = bone.spec.joint;
    const bool angular = j.type == Type::Hinge || (D == 2 && j.type == Type::Ball);
    if (angular) {
      const double th = angle(b);
      // The rate of the joint angle: the hinge's rate, or a 2D ball's rotation rate.
      for (int side = 0; side < 2; ++side) {
        const double c = side == 0 ? th - j.max_angle : j.min_angle - th;
        if (!(c > -margin)) continue;
        Limit l{b, 2 * b + side, c, Eigen::VectorXd::Zero(n_dofs_)};
        l.grad[bone.first_dof] = side == 0 ? 1.0 : -1.0;
        out.push_back(std::move(l));
      }
    }
    if constexpr (D == 3)
      if (j.type == Type::Ball && j.cone_angle < M_PI) {
        const double phi = cone_angle_now(b);
        const double c = phi - j.cone_angle;
        if (!(c > -margin)) continue;
        const int p = bone.spec.parent;
        const Vec n = (p >= 0 ? bones_[p].R : Mat::Identity()) * j.cone_axis;
        const Vec dxn = bone_axis(b).cross(n);
        const double s = dxn.norm();
        if (!(s > 1e-12)) continue; // on the cone axis: far from the limit
        Limit l{b, 2 * b, c, Eigen::VectorXd::Zero(n_dofs_)};
        l.grad.template segment<3>(bone.first_dof) = -dxn / s; // d phi / dt = grad . omega
        out.push_back(std::move(l));
      }
  }
  return out;
}

template class Skeleton<2>;
template class Skeleton<3>;

} // namespace actspline
