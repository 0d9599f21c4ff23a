#include "core/elasticity.hpp"

#include <Eigen/Eigenvalues>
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
  lambda_nh_ = lambda_ + mu_; // Neo-Hookean: the same small-strain behaviour (see ElasticModel)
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

namespace {

// Stable Neo-Hookean pieces (see ElasticModel). J = det F; its gradient is the cofactor matrix.
template <int D> Eigen::Matrix<double, D, D> cofactor(const Eigen::Matrix<double, D, D>& F) {
  Eigen::Matrix<double, D, D> C;
  if constexpr (D == 2) {
    C << F(1, 1), -F(1, 0), -F(0, 1), F(0, 0);
  } else {
    C.col(0) = F.col(1).cross(F.col(2));
    C.col(1) = F.col(2).cross(F.col(0));
    C.col(2) = F.col(0).cross(F.col(1));
  }
  return C;
}

template <int D> using FMat = Eigen::Matrix<double, D * D, D * D>; // on vec(F), column-major

// d^2 J / dF^2 on vec(F): in 2D J = F00 F11 - F01 F10; in 3D J = f0 . (f1 x f2) for the columns
// f_j, so the (a, b) block is d(f_b x f_c)/d f_b = -[f_c]x for (a, b, c) cyclic, +[f_b]x for
// (a, c, b).
template <int D> FMat<D> hessian_of_det(const Eigen::Matrix<double, D, D>& F) {
  FMat<D> H = FMat<D>::Zero();
  if constexpr (D == 2) {
    H(0, 3) = H(3, 0) = 1;
    H(1, 2) = H(2, 1) = -1;
  } else {
    auto cross = [](const Eigen::Vector3d& v) {
      Eigen::Matrix3d M;
      M << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
      return M;
    };
    for (int a = 0; a < 3; ++a) {
      const int b = (a + 1) % 3, c = (a + 2) % 3;
      H.template block<3, 3>(3 * a, 3 * b) = -cross(F.col(c));
      H.template block<3, 3>(3 * a, 3 * c) = cross(F.col(b));
    }
  }
  return H;
}

} // namespace

template <int D> double Elasticity<D>::neo_hookean_psi(const typename S::Mat& F) const {
  const double J = F.determinant();
  return 0.5 * mu_ * (F.squaredNorm() - D) - mu_ * (J - 1) + 0.5 * lambda_nh_ * (J - 1) * (J - 1);
}

template <int D>
typename Elasticity<D>::S::Mat Elasticity<D>::neo_hookean_stress(const typename S::Mat& F) const {
  const double J = F.determinant();
  return mu_ * F + (lambda_nh_ * (J - 1) - mu_) * cofactor<D>(F);
}

template <int D> double Elasticity<D>::energy(const Points& X) const {
  return energy_density(X).dot(w_);
}

template <int D> Eigen::VectorXd Elasticity<D>::energy_density(const Points& X) const {
  const int ne = mesh_->n_elements();
  Eigen::VectorXd psi(ne);
  for (int e = 0; e < ne; ++e) {
    typename S::Mat F = deformation_gradient(e, X);
    if (model_ == ElasticModel::NeoHookean) {
      psi[e] = neo_hookean_psi(F);
      continue;
    }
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
    typename S::Mat P;
    if (model_ == ElasticModel::NeoHookean) {
      P = neo_hookean_stress(F);
    } else {
      typename S::Mat R = S::Mat::Identity();
      if (model_ == ElasticModel::Corotational) R = rotation(F);
      const typename S::Mat RtF = R.transpose() * F;
      const typename S::Mat eps = 0.5 * (RtF + RtF.transpose()) - S::Mat::Identity();
      P = R * (2 * mu_ * eps + lambda_ * eps.trace() * S::Mat::Identity());
    }
    const Eigen::Matrix<double, D, D + 1> f = -w_[e] * P * G_[e];
    for (int k = 0; k <= D; ++k) Fout.col(T(k, e)) += f.col(k);
  }
}

template <int D>
typename Elasticity<D>::ElementMat Elasticity<D>::element_stiffness(int e, const Points& X) const {
  if (model_ == ElasticModel::Linear) return Ke_[e];
  if (model_ == ElasticModel::NeoHookean) {
    // d2Psi/dF2 = mu I + lambda' g g^T + (lambda' (J - 1) - mu) d2J/dF2, g = vec(cof F),
    // projected onto the PSD cone, then K = w B^T H B with dvec(F)/dx_(a,i) = G(j, a) at
    // vec index i + D j.
    const typename S::Mat F = deformation_gradient(e, X);
    const double J = F.determinant();
    const typename S::Mat C = cofactor<D>(F);
    const Eigen::Map<const Eigen::Matrix<double, D * D, 1>> g(C.data());
    FMat<D> H = mu_ * FMat<D>::Identity() + lambda_nh_ * g * g.transpose() +
                (lambda_nh_ * (J - 1) - mu_) * hessian_of_det<D>(F);
    Eigen::SelfAdjointEigenSolver<FMat<D>> eig(H);
    if (eig.eigenvalues().minCoeff() < 0)
      H = eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).asDiagonal() *
          eig.eigenvectors().transpose();
    Eigen::Matrix<double, D * D, S::n_dofs> B = Eigen::Matrix<double, D * D, S::n_dofs>::Zero();
    for (int a = 0; a <= D; ++a)
      for (int i = 0; i < D; ++i)
        for (int j = 0; j < D; ++j) B(i + D * j, D * a + i) = G_[e](j, a);
    return w_[e] * B.transpose() * H * B;
  }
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
    } else if (model_ == ElasticModel::NeoHookean) {
      fe.noalias() = element_stiffness(e, X) * ve;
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
