#include "core/force_field.hpp"

#include <cmath>

namespace actspline {

template <int D>
GroundFriction<D>::GroundFriction(const Mesh<D>& mesh, const Eigen::VectorXd& masses,
                                  Options options)
    : opt_(std::move(options)) {
  const int nv = mesh.n_vertices();
  if (!(opt_.mu_axial >= 0) || !(opt_.mu_normal >= 0))
    throw Error("ground friction: mu_axial and mu_normal must be >= 0");
  if (!(opt_.regularize > 0)) throw Error("ground friction: regularize must be > 0 (m/s)");
  if (!(opt_.gravity >= 0)) throw Error("ground friction: gravity must be >= 0");
  if (masses.size() != nv) throw Error("ground friction: give one mass per vertex");
  if (opt_.axis.cols() == 0) {
    opt_.axis.setZero(D, nv);
    opt_.axis.row(0).setOnes();
  }
  if (opt_.axis.cols() != nv) throw Error("ground friction: give one axis direction per vertex");
  for (int j = 0; j < nv; ++j) {
    const double n = opt_.axis.col(j).norm();
    if (!(n > 0)) throw Error("ground friction: axis of vertex " + std::to_string(j) + " is zero");
    opt_.axis.col(j) /= n;
  }
  if constexpr (D == 3) {
    const double n = opt_.up.norm();
    if (!(n > 0) || !opt_.up.allFinite())
      throw Error("ground friction: up must be a non-zero vector");
    opt_.up /= n;
  }
  if (opt_.vertices.empty())
    for (int j = 0; j < nv; ++j) vertices_.push_back(j);
  else
    vertices_ = opt_.vertices;
  load_.resize(int(vertices_.size()));
  std::vector<char> listed(size_t(nv), 0);
  for (int i = 0; i < int(vertices_.size()); ++i) {
    const int j = vertices_[i];
    if (j < 0 || j >= nv)
      throw Error("ground friction: vertex " + std::to_string(j) + " does not exist");
    if (listed[size_t(j)]++)
      throw Error("ground friction: vertex " + std::to_string(j) + " is listed twice");
    load_[i] = masses[j] * opt_.gravity;
  }
  axis_ = opt_.axis;
  C_.assign(vertices_.size(), Mat::Zero());
}

template <int D>
void GroundFriction<D>::begin_step(const StepInfo& info, const Points& x, const Points& v) {
  // The axis turns with the body: each vertex's rest axis rotated by the polar factor of the
  // volume-weighted mean deformation gradient of its elements.
  const auto& mesh = info.mesh;
  const auto& T = mesh.elements();
  auto& Fsum = Fsum_; // kept: no allocation in a step
  Fsum.assign(size_t(mesh.n_vertices()), Mat::Zero());
  for (int e = 0; e < mesh.n_elements(); ++e) {
    const Mat F = mesh.volumes()[e] * info.elasticity.deformation_gradient(e, x);
    for (int k = 0; k <= D; ++k) Fsum[size_t(T(k, e))] += F;
  }
  double dissipation = 0; // (a local: the member would be summed through memory)
  const double eps2 = opt_.regularize * opt_.regularize;
  const int nf = int(vertices_.size());
  if constexpr (D == 2) {
    // The same in 2D, written out: t = R a is a unit vector already (a rotation of the unit
    // rest axis), and A = mu_n I + (mu_t - mu_n) t t^T. The square roots and divisions of R
    // and of the speed bound this loop.
    const int* vs = vertices_.data();
    const double mu_n = opt_.mu_normal, dmu = opt_.mu_axial - opt_.mu_normal;
    for (int i = 0; i < nf; ++i) {
      const int j = vs[i];
      // R in closed form as Elasticity::rotation, with one division instead of two (measured:
      // 1.5 % of the SCA loop; rotation() itself keeps its rounding, which lesson 06 pins).
      const Mat& F = Fsum[size_t(j)];
      const double a = F(0, 0) + F(1, 1), b = F(1, 0) - F(0, 1), n2 = a * a + b * b;
      const double inv = n2 > 0 ? 1 / std::sqrt(n2) : 0.0;
      const double c = n2 > 0 ? a * inv : 1.0, sn = b * inv;
      const double ax = opt_.axis(0, j), ay = opt_.axis(1, j);
      const double tx = c * ax - sn * ay, ty = sn * ax + c * ay;
      axis_(0, j) = tx, axis_(1, j) = ty;
      const double vx = v(0, j), vy = v(1, j);
      const double k = load_[i] / std::sqrt(vx * vx + vy * vy + eps2);
      Mat& C = C_[size_t(i)];
      C(0, 0) = k * (mu_n + dmu * tx * tx), C(1, 1) = k * (mu_n + dmu * ty * ty);
      C(0, 1) = C(1, 0) = k * dmu * tx * ty;
      dissipation += vx * (C(0, 0) * vx + C(0, 1) * vy) + vy * (C(1, 0) * vx + C(1, 1) * vy);
    }
    dissipation_ = dissipation;
    return;
  }
  for (int i = 0; i < nf; ++i) {
    const int j = vertices_[i];
    Vec t = info.elasticity.rotation(Fsum[size_t(j)]) * opt_.axis.col(j);
    // The ground plane's projector P (I in 2D); t is kept in the plane. mu_n acts on the rest of
    // the plane: in 2D n n^T = I - t t^T, in 3D P - t t^T (nothing along up).
    Mat P = Mat::Identity();
    if constexpr (D == 3) {
      P -= opt_.up * opt_.up.transpose();
      t = P * t;
    }
    const double tn = t.norm();
    // An axis standing straight up has no direction on the ground: isotropic mu_n there.
    t = tn > 1e-12 ? Vec(t / tn) : Vec(Vec::Zero());
    axis_.col(j) = t;
    const Mat tt = t * t.transpose();
    const Mat A = opt_.mu_axial * tt + opt_.mu_normal * (P - tt);
    // The sliding speed is the speed on the ground (all of |v| in 2D).
    C_[i] = (load_[i] / std::sqrt((P * v.col(j)).squaredNorm() + eps2)) * A;
    dissipation += v.col(j).dot(C_[i] * v.col(j));
  }
  dissipation_ = dissipation;
}

template <int D>
void GroundFriction<D>::add_forces(const Points&, const Points& v, Points& F) const {
  for (int i = 0; i < int(vertices_.size()); ++i) {
    const int j = vertices_[i];
    F.col(j) -= C_[i] * v.col(j);
  }
}

template <int D>
bool GroundFriction<D>::add_vertex_jacobians(const Points&, const Points&, std::vector<Mat>&,
                                             std::vector<Mat>& C) const {
  for (int i = 0; i < int(vertices_.size()); ++i) C[vertices_[i]] += C_[i];
  return true;
}

template class GroundFriction<2>;
template class GroundFriction<3>;

} // namespace actspline
