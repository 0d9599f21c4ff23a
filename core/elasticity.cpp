#include "core/elasticity.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>

#include <cmath>

namespace actspline {

template <int D>
Elasticity<D>::Elasticity(const Mesh<D>& mesh, const Material& m) : mesh_(&mesh), model_(m.model) {
  if (!(m.youngs > 0)) throw Error("material: Young's modulus must be > 0");
  if (!(m.poisson >= 0 && m.poisson < 0.5))
    throw Error("material: Poisson ratio must be in [0, 0.5)");
  if (!(m.density > 0)) throw Error("material: density must be > 0");
  const double E = m.youngs, nu = m.poisson;
  mu_ = E / (2 * (1 + nu));
  lambda_ = E * nu / ((1 + nu) * (1 - 2 * nu));
  if (D == 2 && m.plane == PlaneModel::Stress) lambda_ = 2 * lambda_ * mu_ / (lambda_ + 2 * mu_);
  const double depth = D == 2 ? m.thickness : 1.0;
  if (D == 2 && !(m.thickness > 0)) throw Error("material: thickness must be > 0");

  const int ne = mesh.n_elements();
  const auto& X = mesh.rest();
  const auto& T = mesh.elements();
  w_ = mesh.volumes() * depth;
  mass_ = mesh.vertex_volumes() * (depth * m.density);
  G_.resize(ne);
  Ke_.resize(ne);
  for (int e = 0; e < ne; ++e) {
    typename S::Mat Dm;
    for (int k = 0; k < D; ++k) Dm.col(k) = X.col(T(k + 1, e)) - X.col(T(0, e));
    const typename S::Mat Dinv = Dm.inverse();
    // grad N_k (k >= 1) are the rows of Dm^{-1}; grad N_0 = -sum of the others.
    auto& G = G_[e];
    G.template rightCols<D>() = Dinv.transpose();
    G.col(0) = -G.template rightCols<D>().rowwise().sum();
    // K_e[(a,i),(b,j)] = w (lambda dN_a/dx_i dN_b/dx_j + mu (dN_a/dx_j dN_b/dx_i + delta_ij
    // gradN_a . gradN_b)).
    auto& K = Ke_[e];
    for (int a = 0; a <= D; ++a)
      for (int b = 0; b <= D; ++b) {
        const double dot = G.col(a).dot(G.col(b));
        for (int i = 0; i < D; ++i)
          for (int j = 0; j < D; ++j)
            K(a * D + i, b * D + j) = w_[e] * (lambda_ * G(i, a) * G(j, b) +
                                               mu_ * (G(j, a) * G(i, b) + (i == j ? dot : 0.0)));
      }
  }
}

template <int D>
typename Elasticity<D>::S::Mat Elasticity<D>::deformation_gradient(int e, const Points& X) const {
  const auto& T = mesh_->elements();
  typename S::Mat F = S::Mat::Zero();
  for (int k = 0; k <= D; ++k) F += X.col(T(k, e)) * G_[e].col(k).transpose();
  return F;
}

template <int D>
typename Elasticity<D>::S::Mat Elasticity<D>::rotation(const typename S::Mat& F) const {
  // The rotation R in SO(D) that maximises tr(R^T F): the polar factor when det F > 0, and the
  // inversion-safe choice (reflection moved to the smallest singular value) when det F <= 0.
  if constexpr (D == 2) {
    const double th = std::atan2(F(1, 0) - F(0, 1), F(0, 0) + F(1, 1));
    const double c = std::cos(th), s = std::sin(th);
    typename S::Mat R;
    R << c, -s, s, c;
    return R;
  } else {
    Eigen::JacobiSVD<typename S::Mat> svd(F, Eigen::ComputeFullU | Eigen::ComputeFullV);
    typename S::Mat U = svd.matrixU();
    const typename S::Mat V = svd.matrixV();
    if ((U * V.transpose()).determinant() < 0) U.col(2) = -U.col(2);
    return U * V.transpose();
  }
}

template <int D> double Elasticity<D>::energy(const Points& X) const {
  return energy_density(X).dot(w_);
}

template <int D> Eigen::VectorXd Elasticity<D>::energy_density(const Points& X) const {
  const int ne = mesh_->n_elements();
  Eigen::VectorXd psi(ne);
  for (int e = 0; e < ne; ++e) {
    typename S::Mat F = deformation_gradient(e, X);
    if (model_ == ElasticModel::Corotational) F = rotation(F).transpose() * F;
    const typename S::Mat eps = 0.5 * (F + F.transpose()) - S::Mat::Identity();
    const double tr = eps.trace();
    psi[e] = mu_ * eps.squaredNorm() + 0.5 * lambda_ * tr * tr;
  }
  return psi;
}

template <int D> void Elasticity<D>::add_forces(const Points& X, Points& Fout) const {
  const auto& T = mesh_->elements();
  for (int e = 0; e < mesh_->n_elements(); ++e) {
    const typename S::Mat F = deformation_gradient(e, X);
    typename S::Mat R = S::Mat::Identity();
    if (model_ == ElasticModel::Corotational) R = rotation(F);
    const typename S::Mat RtF = R.transpose() * F;
    const typename S::Mat eps = 0.5 * (RtF + RtF.transpose()) - S::Mat::Identity();
    const typename S::Mat P = R * (2 * mu_ * eps + lambda_ * eps.trace() * S::Mat::Identity());
    const Eigen::Matrix<double, D, D + 1> f = -w_[e] * P * G_[e];
    for (int k = 0; k <= D; ++k) Fout.col(T(k, e)) += f.col(k);
  }
}

template <int D>
typename Elasticity<D>::ElementMat Elasticity<D>::element_stiffness(int e, const Points& X) const {
  if (model_ == ElasticModel::Linear) return Ke_[e];
  const typename S::Mat R = rotation(deformation_gradient(e, X));
  ElementMat Rb = ElementMat::Zero();
  for (int a = 0; a <= D; ++a) Rb.template block<D, D>(a * D, a * D) = R;
  return Rb * Ke_[e] * Rb.transpose();
}

template <int D>
void Elasticity<D>::add_stiffness_product(const Points& X, const Points& V, double scale,
                                          Points& F) const {
  const auto& T = mesh_->elements();
  Eigen::Matrix<double, S::n_dofs, 1> ve;
  for (int e = 0; e < mesh_->n_elements(); ++e) {
    for (int k = 0; k <= D; ++k) ve.template segment<D>(k * D) = V.col(T(k, e));
    Eigen::Matrix<double, S::n_dofs, 1> fe;
    if (model_ == ElasticModel::Linear) {
      fe.noalias() = Ke_[e] * ve;
    } else {
      const typename S::Mat R = rotation(deformation_gradient(e, X));
      Eigen::Matrix<double, S::n_dofs, 1> local;
      for (int k = 0; k <= D; ++k)
        local.template segment<D>(k * D) = R.transpose() * ve.template segment<D>(k * D);
      local = Ke_[e] * local;
      for (int k = 0; k <= D; ++k)
        fe.template segment<D>(k * D) = R * local.template segment<D>(k * D);
    }
    for (int k = 0; k <= D; ++k) F.col(T(k, e)) -= scale * fe.template segment<D>(k * D);
  }
}

template <int D> double Elasticity<D>::det_F(int e, const Points& X) const {
  return deformation_gradient(e, X).determinant();
}

template <int D> std::pair<int, double> Elasticity<D>::worst_element(const Points& X) const {
  int worst = 0;
  double best = det_F(0, X);
  for (int e = 1; e < mesh_->n_elements(); ++e) {
    const double d = det_F(e, X);
    if (d < best) best = d, worst = e;
  }
  return {worst, best};
}

template class Elasticity<2>;
template class Elasticity<3>;

} // namespace actspline
