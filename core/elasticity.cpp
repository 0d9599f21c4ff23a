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
  all_.resize(ne);
  for (int e = 0; e < ne; ++e) all_[e] = e;
  for (int e = 0; e < ne; ++e) {
    typename S::Mat Dm;
    for (int k = 0; k < D; ++k) Dm.col(k) = X.col(T(k + 1, e)) - X.col(T(0, e));
    const typename S::Mat Dinv = Dm.inverse();
    // grad N_k (k >= 1) are the rows of Dm^{-1}; grad N_0 = -sum of the others.
    auto& G = G_[e];
    G.template rightCols<D>() = Dinv.transpose();
    G.col(0) = -G.template rightCols<D>().rowwise().sum();
  }
}

template <int D>
typename Elasticity<D>::S::Mat Elasticity<D>::rotation_3d(const typename S::Mat& F,
                                                          const typename S::Mat* guess) const {
  // The rotation R in SO(3) that maximises tr(R^T F): the polar factor when det F > 0, and the
  // inversion-safe choice (reflection moved to the smallest singular value) when det F <= 0.
  // (2D: in closed form, inline in the header; this is not called there.)
  if constexpr (D == 2) {
    return rotation(F, guess);
  } else {
    // Newton's iteration for the polar factor, X <- (g X + X^-T / g) / 2 (Higham 1986): it
    // converges quadratically for det F > 0; X^-T = cof(X) / det X. Started from F turned back
    // by a guess (the element's rotation at the last pass), X is nearly symmetric and a few
    // iterations suffice; the scale g = |det X|^(-1/3) speeds up the first steps from far away.
    const typename S::Mat Y = guess ? typename S::Mat(guess->transpose() * F) : F;
    const double det = Y.determinant();
    const double scale = Y.squaredNorm();
    if (det > 1e-3 * scale * std::sqrt(scale) / 5.196152422706632) { // det / (|F|/sqrt 3)^3
      typename S::Mat X = Y;
      for (int it = 0; it < 20; ++it) {
        typename S::Mat C;
        C.col(0) = X.col(1).cross(X.col(2));
        C.col(1) = X.col(2).cross(X.col(0));
        C.col(2) = X.col(0).cross(X.col(1));
        const double dx = X.col(0).dot(C.col(0));
        const double g = std::abs(dx - 1) > 0.05 ? std::cbrt(1.0 / dx) : 1.0;
        const typename S::Mat Xn = 0.5 * (g * X + C / (g * dx));
        const double change = (Xn - X).squaredNorm();
        X = Xn;
        if (change < 1e-18) return guess ? typename S::Mat(*guess * X) : X; // error ~ change^2
      }
    }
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

// One element at one state: F, and from it the stress P, the energy density psi and, for
// stiffness, the rotation R (co-rotational; identity for the linear model) or the projected
// F-space Hessian H (Neo-Hookean). Everything the pass derives for the element comes from this.
template <int D> struct Elasticity<D>::Local {
  typename S::Mat F, R, P;
  double psi = 0;
  Eigen::Matrix<double, D * D, D * D> H; // on vec(F), column-major
  bool use_H = false;                    // the stiffness is H (Neo-Hookean, exact co-rotational)
};

namespace {

// Projects a symmetric F-space Hessian onto the positive semi-definite cone (its negative
// eigenvalues set to zero); untouched where it is positive semi-definite already.
template <int D> void project_psd(FMat<D>& H) {
  Eigen::SelfAdjointEigenSolver<FMat<D>> eig(H);
  if (eig.eigenvalues().minCoeff() < 0)
    H = eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).asDiagonal() *
        eig.eigenvectors().transpose();
}

} // namespace

template <int D> bool Elasticity<D>::corotational_hessian(Local& L, bool project) const {
  // psi(F) = mu |F - R|^2 + lambda/2 (tr(R^T F) - D)^2 with R the polar factor of F = R S, so
  //   P = 2 mu (F - R) + lambda (tr S - D) R,
  //   dP = 2 mu (dF - dR) + lambda tr(R^T dF) R + lambda (tr S - D) dR,
  // (d tr(R^T F) = tr(R^T dF): tr(dR^T F) = tr(W^T S) = 0 for dR = R W, W skew, S symmetric).
  // dR from dF = dR S + R dS: W S + S W = R^T dF - dF^T R =: M, that is in 3D
  // (tr S I - S) w = axial(M) for W = [w]x, and in 2D (W = theta J) theta tr S = M(1, 0).
  // tr S I - S has the eigenvalues s_i + s_j (s: singular values of F, the eigenvalues of S):
  // singular only for inverted elements or needles, where the warped stiffness is used instead.
  using Mat = typename S::Mat;
  if (L.F.determinant() <= 0) return false;
  Mat Sm = L.R.transpose() * L.F;
  Sm = (0.5 * (Sm + Sm.transpose())).eval();
  const double trS = Sm.trace();
  // Pair sums s_i + s_j and, in 3D, the eigenvectors V of S (those of tr S I - S too): pair k is
  // the two singular values other than s_k.
  Eigen::Matrix<double, D == 3 ? 3 : 1, 1> pair;
  Mat V = Mat::Identity(), Ainv;
  if constexpr (D == 3) {
    Eigen::SelfAdjointEigenSolver<Mat> eig;
    eig.computeDirect(trS * Mat::Identity() - Sm);
    pair = eig.eigenvalues();
    V = eig.eigenvectors();
    if (!(pair.minCoeff() > 1e-6 * (2 * trS / 3))) return false;
    Ainv = V * pair.cwiseInverse().asDiagonal() * V.transpose();
  } else {
    pair[0] = trS;
    if (!(trS > 0)) return false; // (s_1 + s_2 > 0 whenever det F > 0)
  }
  const double k = lambda_ * (trS - D);
  for (int j = 0; j < D; ++j)
    for (int i = 0; i < D; ++i) {
      // dF = e_i e_j^T: R^T dF has column j = R.row(i)^T and is zero elsewhere.
      Mat RtdF = Mat::Zero();
      RtdF.col(j) = L.R.row(i).transpose();
      const Mat M = RtdF - RtdF.transpose();
      Mat W;
      if constexpr (D == 3) {
        const Eigen::Vector3d w = Ainv * Eigen::Vector3d(M(2, 1), M(0, 2), M(1, 0));
        W << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
      } else {
        const double theta = M(1, 0) / trS;
        W << 0, -theta, theta, 0;
      }
      const Mat dR = L.R * W;
      Mat dP = (k - 2 * mu_) * dR + (lambda_ * L.R(i, j)) * L.R;
      dP(i, j) += 2 * mu_;
      L.H.col(i + D * j) = Eigen::Map<const Eigen::Matrix<double, D * D, 1>>(dP.data());
    }
  L.H = (0.5 * (L.H + L.H.transpose())).eval(); // (symmetric to round-off already)
  if (project) {
    // The eigensystem in closed form (Smith et al. 2019, "Analytic eigensystems for isotropic
    // distortion energies"): with F = U Sigma V^T, the flips and the scalings have the
    // eigenvalues 2 mu and those of 2 mu I + lambda 1 1^T (positive); only the twists
    // T_ij = U (e_i e_j^T - e_j e_i^T) V^T / sqrt 2 can be negative, with the eigenvalue
    // (psi_i + psi_j) / (s_i + s_j) = 2 mu - 2 (2 mu - lambda (tr S - D)) / (s_i + s_j): negative
    // under compression. Projection removes those: H -= lambda_ij t t^T, t = vec(T_ij).
    const Mat U = L.R * V;
    for (int p = 0; p < pair.size(); ++p) {
      const double ev = 2 * mu_ - 2 * (2 * mu_ - k) / pair[p];
      if (ev >= 0) continue;
      // The pair's two singular values: in 3D those other than s_p, in 2D both (V = I, U = R).
      const int a = D == 3 ? (p + 1) % 3 : 0, b = D == 3 ? (p + 2) % 3 : 1;
      const Mat T =
          (U.col(a) * V.col(b).transpose() - U.col(b) * V.col(a).transpose()) / std::sqrt(2.0);
      const Eigen::Map<const Eigen::Matrix<double, D * D, 1>> t(T.data());
      L.H.noalias() -= ev * t * t.transpose();
    }
  }
  return true;
}

template <int D>
bool Elasticity<D>::corotational_hessian(int e, const Points& X,
                                         Eigen::Matrix<double, D * D, D * D>& H,
                                         bool project) const {
  Local L;
  L.F = deformation_gradient(e, X);
  L.R = rotation(L.F);
  if (!corotational_hessian(L, project)) return false;
  H = L.H;
  return true;
}

template <int D>
void Elasticity<D>::evaluate(int e, const Points& X, bool hessian, Local& L,
                             const typename S::Mat* guess, Tangent tangent, bool project) const {
  L.F = deformation_gradient(e, X);
  L.use_H = model_ == ElasticModel::NeoHookean;
  if (model_ == ElasticModel::NeoHookean) {
    const double J = L.F.determinant();
    const typename S::Mat C = cofactor<D>(L.F);
    L.P = mu_ * L.F + (lambda_nh_ * (J - 1) - mu_) * C;
    L.psi =
        0.5 * mu_ * (L.F.squaredNorm() - D) - mu_ * (J - 1) + 0.5 * lambda_nh_ * (J - 1) * (J - 1);
    if (hessian) {
      // d2Psi/dF2 = mu I + lambda' g g^T + (lambda' (J - 1) - mu) d2J/dF2, g = vec(cof F),
      // projected onto the PSD cone.
      const Eigen::Map<const Eigen::Matrix<double, D * D, 1>> g(C.data());
      L.H = mu_ * FMat<D>::Identity() + lambda_nh_ * g * g.transpose() +
            (lambda_nh_ * (J - 1) - mu_) * hessian_of_det<D>(L.F);
      if (project) project_psd<D>(L.H);
    }
    return;
  }
  L.R = model_ == ElasticModel::Corotational ? rotation(L.F, guess) : S::Mat::Identity();
  const typename S::Mat RtF = L.R.transpose() * L.F;
  const typename S::Mat eps = 0.5 * (RtF + RtF.transpose()) - S::Mat::Identity();
  const double tr = eps.trace();
  L.P = L.R * (2 * mu_ * eps + lambda_ * tr * S::Mat::Identity());
  L.psi = mu_ * eps.squaredNorm() + 0.5 * lambda_ * tr * tr;
  L.use_H = hessian && tangent == Tangent::Exact && model_ == ElasticModel::Corotational &&
            corotational_hessian(L, project);
}

template <int D>
void Elasticity<D>::stiffness_product(int e, const Local& L, const Points& V,
                                      Eigen::Matrix<double, D, D + 1>& kv) const {
  // K v is the stress of the velocity gradient Lv = sum_b v_b g_b^T: linear and co-rotational
  // R sigma(sym(R^T Lv)) (that is R K_e R^T v), Neo-Hookean H : Lv; then (K v)_a = w dP g_a.
  const auto& T = mesh_->elements();
  const auto& G = G_[e];
  typename S::Mat Lv = S::Mat::Zero();
  for (int b = 0; b <= D; ++b) Lv += V.col(T(b, e)) * G.col(b).transpose();
  typename S::Mat dP;
  if (L.use_H) {
    const Eigen::Map<const Eigen::Matrix<double, D * D, 1>> l(Lv.data());
    const Eigen::Matrix<double, D * D, 1> p = L.H * l;
    dP = Eigen::Map<const typename S::Mat>(p.data());
  } else {
    const typename S::Mat Lr = L.R.transpose() * Lv;
    dP = L.R * (mu_ * (Lr + Lr.transpose()) + lambda_ * Lr.trace() * S::Mat::Identity());
  }
  kv.noalias() = w_[e] * dP * G;
}

template <int D> void Elasticity<D>::blocks(int e, const Local& L, typename S::Blocks& K) const {
  const auto& G = G_[e];
  const double w = w_[e];
  if (L.use_H) {
    // K_ab(i, j) = w sum_{k,l} g_a(k) H(i + D k, j + D l) g_b(l).
    for (int a = 0; a <= D; ++a) {
      Eigen::Matrix<double, D, D* D> Ha = Eigen::Matrix<double, D, D * D>::Zero();
      for (int k = 0; k < D; ++k) Ha += G(k, a) * L.H.template middleRows<D>(D * k);
      for (int b = 0; b <= a; ++b) {
        typename S::Mat& Kab = K[S::block(a, b)];
        Kab.setZero();
        for (int l = 0; l < D; ++l) Kab += w * G(l, b) * Ha.template middleCols<D>(D * l);
      }
    }
    return;
  }
  // R K_ab R^T = w (lambda r_a r_b^T + mu r_b r_a^T + mu (g_a . g_b) I) with r = R g: the rest
  // stiffness of the rotated gradients (R = I: the linear model's constant K_e).
  Eigen::Matrix<double, D, D + 1> r;
  r.noalias() = L.R * G;
  for (int a = 0; a <= D; ++a)
    for (int b = 0; b <= a; ++b) {
      typename S::Mat& Kab = K[S::block(a, b)];
      Kab.noalias() = (w * lambda_) * r.col(a) * r.col(b).transpose();
      Kab.noalias() += (w * mu_) * r.col(b) * r.col(a).transpose();
      Kab.diagonal().array() += w * mu_ * G.col(a).dot(G.col(b));
    }
}

template <int D>
void Elasticity<D>::pass(const Points& X, const std::vector<int>& elements, const Pass& out) const {
  const auto& T = mesh_->elements();
  const bool kv = out.V && out.kv_scale != 0;
  const bool hessian = bool(out.stiffness) || kv;
  const int n = int(elements.size());
  using Forces = Eigen::Matrix<double, D, D + 1>;
  // Element k alone: its energy, rotation, force columns f and stiffness blocks K.
  auto element = [&](int k, Local& L, Forces& f, typename S::Blocks& K, double& energy) {
    const int e = elements[k];
    evaluate(e, X, hessian, L, out.warm ? &out.rotations[k] : nullptr, out.tangent, out.project);
    energy = w_[e] * L.psi;
    if (out.rotations)
      out.rotations[k] = model_ == ElasticModel::NeoHookean ? S::Mat::Identity() : L.R;
    if (out.forces) {
      f.noalias() = -w_[e] * L.P * G_[e];
      if (kv) {
        Forces g;
        stiffness_product(e, L, *out.V, g);
        f -= out.kv_scale * g;
      }
    }
    if (out.stiffness) blocks(e, L, K);
  };
  // The sums over elements, in element order.
  auto gather = [&](int k, const Forces& f, const typename S::Blocks& K, double energy) {
    if (out.energy) *out.energy += energy;
    if (out.forces)
      for (int a = 0; a <= D; ++a) out.forces->col(T(a, elements[k])) += f.col(a);
    if (out.stiffness) out.stiffness(k, K);
  };
  if constexpr (D == 2) {
    // The 2D co-rotational element on one thread, with nothing but forces, stiffness and
    // rotations asked for (the implicit step's pass): the same formulas as evaluate() and
    // blocks(), in scalars. The rotations of all elements come first, in their own loop, so
    // that the square roots and divisions of consecutive elements overlap; then each element's
    // stress, forces and blocks. (bench sca: the element stage went
    // from 0.054 to 0.044 ms a step; F is recomputed in the second loop: 12 multiply-adds.)
    if (model_ == ElasticModel::Corotational && out.tangent == Tangent::Warped && out.rotations &&
        !kv && !out.energy && (out.threads <= 1 || !out.work || n < 4 * out.threads)) {
      for (int k = 0; k < n; ++k) out.rotations[k] = rotation(deformation_gradient(elements[k], X));
      typename S::Blocks K;
      for (int k = 0; k < n; ++k) {
        const int e = elements[k];
        const auto& G = G_[size_t(e)];
        const double w = w_[size_t(e)];
        const typename S::Mat F = deformation_gradient(e, X);
        const double F00 = F(0, 0), F01 = F(0, 1), F10 = F(1, 0), F11 = F(1, 1);
        const auto& R = out.rotations[k];
        const double c = R(0, 0), sn = R(1, 0);
        // eps = sym(R^T F) - I; P = R (2 mu eps + lambda tr(eps) I).
        const double e00 = c * F00 + sn * F10 - 1, e11 = -sn * F01 + c * F11 - 1;
        const double e01 = 0.5 * ((c * F01 + sn * F11) + (-sn * F00 + c * F10));
        const double tr = e00 + e11;
        const double S00 = 2 * mu_ * e00 + lambda_ * tr, S11 = 2 * mu_ * e11 + lambda_ * tr;
        const double S01 = 2 * mu_ * e01;
        const double P00 = c * S00 - sn * S01, P01 = c * S01 - sn * S11;
        const double P10 = sn * S00 + c * S01, P11 = sn * S01 + c * S11;
        if (out.forces)
          for (int q = 0; q <= 2; ++q) {
            const double g0 = G(0, q), g1 = G(1, q);
            auto fq = out.forces->col(T(q, e));
            fq[0] -= w * (P00 * g0 + P01 * g1);
            fq[1] -= w * (P10 * g0 + P11 * g1);
          }
        if (out.stiffness) {
          // R K_ab R^T = w (lambda r_a r_b^T + mu r_b r_a^T + mu (g_a . g_b) I), r = R g.
          double r[2][3];
          for (int q = 0; q <= 2; ++q)
            r[0][q] = c * G(0, q) - sn * G(1, q), r[1][q] = sn * G(0, q) + c * G(1, q);
          const double wl = w * lambda_, wm = w * mu_;
          for (int qa = 0; qa <= 2; ++qa)
            for (int qb = 0; qb <= qa; ++qb) {
              typename S::Mat& Kab = K[S::block(qa, qb)];
              const double gg = wm * (G(0, qa) * G(0, qb) + G(1, qa) * G(1, qb));
              for (int i = 0; i < 2; ++i)
                for (int j = 0; j < 2; ++j)
                  Kab(i, j) = wl * r[i][qa] * r[j][qb] + wm * r[i][qb] * r[j][qa];
              Kab(0, 0) += gg, Kab(1, 1) += gg;
            }
          out.stiffness(k, K);
        }
      }
      return;
    }
  }
  if (out.threads <= 1 || !out.work || n < 4 * out.threads) {
    Local L;
    typename S::Blocks K{}; // (read only when computed)
    Forces f = Forces::Zero();
    double energy = 0;
    for (int k = 0; k < n; ++k) {
      element(k, L, f, K, energy);
      gather(k, f, K, energy);
    }
    return;
  }
  // In parallel: per-element results into per-element storage, then the same gather.
  Workspace& w = *out.work;
  if (out.forces && int(w.f.size()) < n) w.f.resize(size_t(n));
  if (out.stiffness && int(w.K.size()) < n) w.K.resize(size_t(n));
  if (int(w.energy.size()) < n) w.energy.resize(size_t(n));
#pragma omp parallel num_threads(out.threads)
  {
    Local L;
    Forces f_unused = Forces::Zero();
    typename S::Blocks K_unused{};
#pragma omp for schedule(dynamic, 256)
    for (int k = 0; k < n; ++k)
      element(k, L, out.forces ? w.f[size_t(k)] : f_unused,
              out.stiffness ? w.K[size_t(k)] : K_unused, w.energy[size_t(k)]);
  }
  static const Forces f_none = Forces::Zero();
  static const typename S::Blocks K_none{};
  for (int k = 0; k < n; ++k)
    gather(k, out.forces ? w.f[size_t(k)] : f_none, out.stiffness ? w.K[size_t(k)] : K_none,
           w.energy[size_t(k)]);
}

template <int D> const std::vector<int>& Elasticity<D>::all_elements() const {
  return all_;
}

template <int D> double Elasticity<D>::energy(const Points& X) const {
  double E = 0;
  Pass p;
  p.energy = &E;
  pass(X, all_, p);
  return E;
}

template <int D> Eigen::VectorXd Elasticity<D>::energy_density(const Points& X) const {
  const int ne = mesh_->n_elements();
  Eigen::VectorXd psi(ne);
  Local L;
  for (int e = 0; e < ne; ++e) {
    evaluate(e, X, false, L);
    psi[e] = L.psi;
  }
  return psi;
}

template <int D> void Elasticity<D>::add_forces(const Points& X, Points& Fout) const {
  Pass p;
  p.forces = &Fout;
  pass(X, all_, p);
}

template <int D>
typename Elasticity<D>::ElementMat
Elasticity<D>::element_stiffness(int e, const Points& X, Tangent tangent, bool project) const {
  Local L;
  evaluate(e, X, true, L, nullptr, tangent, project);
  typename S::Blocks K;
  blocks(e, L, K);
  ElementMat M;
  for (int a = 0; a <= D; ++a)
    for (int b = 0; b <= a; ++b) {
      M.template block<D, D>(a * D, b * D) = K[S::block(a, b)];
      M.template block<D, D>(b * D, a * D) = K[S::block(a, b)].transpose();
    }
  return M;
}

template <int D>
void Elasticity<D>::add_stiffness_product(const Points& X, const Points& V, double scale,
                                          Points& F) const {
  const auto& T = mesh_->elements();
  Local L;
  Eigen::Matrix<double, D, D + 1> kv;
  for (int e = 0; e < mesh_->n_elements(); ++e) {
    evaluate(e, X, true, L);
    stiffness_product(e, L, V, kv);
    for (int a = 0; a <= D; ++a) F.col(T(a, e)) -= scale * kv.col(a);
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
