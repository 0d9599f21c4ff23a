// Passive elasticity (linear, co-rotational and stable Neo-Hookean P1 elements; 2D plane stress
// and plane strain, 3D): forces are the exact negative energy gradient, the linear stiffness is
// the force Jacobian, the rest state is stress-free, co-rotation removes rigid rotations, affine
// states pass the patch test, a uniform stretch stores the energy density of continuum
// elasticity, and the Neo-Hookean model linearises to linear elasticity, handles inverted
// elements and has a positive semi-definite stiffness; the co-rotational exact tangent is the
// force Jacobian, its projection positive semi-definite, and inverted elements fall back.
#include <doctest/doctest.h>

#include "core/elasticity.hpp"
#include "tests/support.hpp"

#include <Eigen/Eigenvalues>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

using namespace actspline;
using test::D2;
using test::D3;

namespace {

constexpr double kE = 2e5, kNu = 0.3, kThickness = 0.05;

struct Case {
  std::string name;
  Material material;
};

/// The models to check in dimension D (linear and co-rotational unless given), in 2D with both
/// plane models.
template <int D>
std::vector<Case> cases(std::vector<ElasticModel> models = {ElasticModel::Linear,
                                                            ElasticModel::Corotational}) {
  std::vector<Case> out;
  for (ElasticModel model : models)
    for (PlaneModel plane : {PlaneModel::Stress, PlaneModel::Strain}) {
      if (D == 3 && plane == PlaneModel::Strain) continue; // no plane model in 3D
      Material m;
      m.youngs = kE;
      m.poisson = kNu;
      m.thickness = kThickness;
      m.model = model;
      m.plane = plane;
      std::string name = model == ElasticModel::Linear       ? "linear"
                         : model == ElasticModel::NeoHookean ? "neo-hookean"
                                                             : "corotational";
      if (D == 2) name += plane == PlaneModel::Stress ? " plane-stress" : " plane-strain";
      out.push_back({name, m});
    }
  return out;
}

/// A small body: [0, 0.6] x [-0.2, 0.2] (x [-0.2, 0.2] in 3D).
template <int D> std::shared_ptr<const Mesh<D>> small_body(int n_along, int n_across) {
  return test::bar<D>(0.6, 0.4, 0.4, n_along, n_across);
}

template <int D> test::Points<D> forces(const Elasticity<D>& el, const test::Points<D>& X) {
  test::Points<D> F = test::Points<D>::Zero(D, X.cols());
  el.add_forces(X, F);
  return F;
}

/// Total integration weight: area x thickness (2D) or volume (3D).
template <int D> double total_weight(const Mesh<D>& mesh) {
  return mesh.total_volume() * (D == 2 ? kThickness : 1.0);
}

/// A rotation times a symmetric positive-definite stretch, plus a translation, applied to X0.
template <int D> test::Mat<D> rotated_stretch(double angle) {
  test::Mat<D> S = test::Mat<D>::Identity();
  S(0, 0) = 1.08;
  S(1, 1) = 0.95;
  S(0, 1) = S(1, 0) = 0.03;
  if constexpr (D == 3) {
    S(2, 2) = 1.02;
    S(0, 2) = S(2, 0) = -0.02;
    S(1, 2) = S(2, 1) = 0.01;
  }
  return test::rotation<D>(angle) * S;
}

template <int D> test::Points<D> affine(const Mesh<D>& mesh, const test::Mat<D>& A) {
  test::Vec<D> b = test::Vec<D>::Constant(0.3);
  b[0] = -0.7;
  return (A * mesh.rest()).colwise() + b;
}

template <int D>
Eigen::MatrixXd assemble_stiffness(const Elasticity<D>& el, const test::Points<D>& X,
                                   Tangent tangent = Tangent::Warped, bool project = true) {
  const auto& mesh = el.mesh();
  const int n = D * mesh.n_vertices();
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n, n);
  for (int e = 0; e < mesh.n_elements(); ++e) {
    const auto Ke = el.element_stiffness(e, X, tangent, project);
    for (int a = 0; a <= D; ++a)
      for (int b = 0; b <= D; ++b)
        K.block(D * mesh.elements()(a, e), D * mesh.elements()(b, e), D, D) +=
            Ke.block(D * a, D * b, D, D);
  }
  return K;
}

} // namespace

TEST_CASE_TEMPLATE("Lame parameters and masses follow from E, nu, density", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(3, 2);
  for (const Case& c : cases<D>()) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    CHECK(el.mu() == doctest::Approx(kE / (2 * (1 + kNu))));
    const bool stress = D == 2 && c.material.plane == PlaneModel::Stress;
    // Plane stress: lambda* = E nu / (1 - nu^2); otherwise lambda = E nu / ((1 + nu)(1 - 2 nu)).
    CHECK(el.lambda() == doctest::Approx(stress ? kE * kNu / (1 - kNu * kNu)
                                                : kE * kNu / ((1 + kNu) * (1 - 2 * kNu))));
    CHECK(el.masses().sum() == doctest::Approx(c.material.density * total_weight(*mesh)));
  }
}

TEST_CASE_TEMPLATE("energy and forces vanish at rest", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(3, 2);
  for (const Case& c : cases<D>()) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    CHECK(std::abs(el.energy(mesh->rest())) <= 1e-20);
    CHECK(forces(el, mesh->rest()).cwiseAbs().maxCoeff() <= 1e-9);
    // ... and a tiny deformation gives a positive energy (the test can fail).
    CHECK(el.energy(mesh->rest() + test::random_field<D>(mesh->n_vertices(), 3, 1e-4)) > 0);
  }
}

TEST_CASE_TEMPLATE("add_forces is minus the central-difference gradient of energy", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(3, 2);
  // A rotated, stretched state with random perturbations (all elements stay positive).
  const test::Points<D> X = affine<D>(*mesh, rotated_stretch<D>(0.7)) +
                            test::random_field<D>(mesh->n_vertices(), 5, 0.01);
  for (const Case& c : cases<D>()) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    REQUIRE(el.worst_element(X).second > 0.5);
    const test::Points<D> F = forces(el, X);
    const test::Points<D> G =
        test::fd_gradient<D>([&](const test::Points<D>& Y) { return el.energy(Y); }, X, 1e-6);
    CHECK((F + G).cwiseAbs().maxCoeff() <= 1e-6 * F.cwiseAbs().maxCoeff());
  }
}

TEST_CASE_TEMPLATE("stiffness: linear K is -dF/dx, co-rotational R K R^T is exact when unstressed",
                   T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(2, 2);
  for (const Case& c : cases<D>()) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    const std::function<test::Points<D>(const test::Points<D>&)> F = [&](const test::Points<D>& X) {
      return forces(el, X);
    };
    if (el.is_linear()) {
      // Anywhere: the linear model's forces are -K (x - x0).
      const test::Points<D> X = mesh->rest() + test::random_field<D>(mesh->n_vertices(), 9, 0.05);
      const Eigen::MatrixXd K = assemble_stiffness<D>(el, X);
      const Eigen::MatrixXd J = test::fd_jacobian<D>(F, X, 1e-6);
      CHECK((K + J).cwiseAbs().maxCoeff() <= 1e-6 * K.cwiseAbs().maxCoeff());
      CHECK((K - K.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * K.cwiseAbs().maxCoeff());
    } else {
      // A rigidly rotated rest state carries no stress, so the geometric term vanishes and
      // the warped stiffness is the exact Jacobian.
      const test::Points<D> X = affine<D>(*mesh, test::rotation<D>(1.1));
      const Eigen::MatrixXd K = assemble_stiffness<D>(el, X);
      const Eigen::MatrixXd J = test::fd_jacobian<D>(F, X, 1e-6);
      CHECK((K + J).cwiseAbs().maxCoeff() <= 1e-6 * K.cwiseAbs().maxCoeff());
      // At rest the warped stiffness is the linear one.
      Material lin = c.material;
      lin.model = ElasticModel::Linear;
      const Elasticity<D> linear(*mesh, lin);
      CHECK((assemble_stiffness<D>(el, mesh->rest()) - assemble_stiffness<D>(linear, mesh->rest()))
                .cwiseAbs()
                .maxCoeff() <= 1e-9 * K.cwiseAbs().maxCoeff());
    }
  }
}

TEST_CASE_TEMPLATE("a rigid rotation: co-rotational energy is invariant, linear energy is not", T,
                   D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(3, 2);
  const test::Points<D> X = mesh->rest() + test::random_field<D>(mesh->n_vertices(), 13, 0.01);
  const double angle = std::acos(0.5); // 60 degrees
  const test::Mat<D> Q = test::rotation<D>(angle);
  const test::Points<D> QX = (Q * X).colwise() + test::Vec<D>::Constant(0.4);
  const test::Points<D> Q0 = Q * mesh->rest();
  for (const Case& c : cases<D>()) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    const double E = el.energy(X);
    REQUIRE(E > 0);
    if (!el.is_linear()) {
      CHECK(el.energy(QX) == doctest::Approx(E).epsilon(1e-10));
      CHECK(el.energy(Q0) <= 1e-12 * E);
      // Forces rotate with the body.
      CHECK((forces(el, QX) - Q * forces(el, X)).cwiseAbs().maxCoeff() <=
            1e-9 * forces(el, X).cwiseAbs().maxCoeff());
    } else {
      // Linear strain of the rotated rest shape: eps = sym(Q) - I, the same in every element.
      const test::Mat<D> eps = 0.5 * (Q + Q.transpose()) - test::Mat<D>::Identity();
      const double psi =
          el.mu() * eps.squaredNorm() + 0.5 * el.lambda() * eps.trace() * eps.trace();
      CHECK(el.energy(Q0) == doctest::Approx(psi * total_weight(*mesh)).epsilon(1e-10));
      CHECK(std::abs(el.energy(QX) - E) > 0.1 * E);
    }
  }
}

TEST_CASE_TEMPLATE("patch test: affine states give zero force at interior vertices", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(6, D == 2 ? 4 : 3);
  const std::vector<int> interior = test::interior_vertices(*mesh);
  REQUIRE(interior.size() == (D == 2 ? 15u : 20u)); // (nx-1)(ny-1)[(nz-1)]
  test::Mat<D> A = test::Mat<D>::Identity() + test::random_field<D>(D, 17, 0.1);
  for (const Case& c : cases<D>()) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    // Linear: any affine map. Co-rotational: a rotation times a symmetric stretch.
    const test::Points<D> X = affine<D>(*mesh, el.is_linear() ? A : rotated_stretch<D>(0.9));
    const test::Points<D> F = forces(el, X);
    const double scale = F.cwiseAbs().maxCoeff();
    REQUIRE(scale > 1.0); // the boundary carries the stress
    double worst = 0;
    for (int v : interior) worst = std::max(worst, F.col(v).norm());
    CHECK(worst <= 1e-10 * scale);
    // Total force on a free body in any state is zero.
    CHECK(F.rowwise().sum().norm() <= 1e-10 * scale);
  }
}

TEST_CASE_TEMPLATE("uniform stretch: energy = weight x psi of continuum elasticity", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(4, 3);
  const double s = 0.01, E = kE, nu = kNu;
  for (const Case& c : cases<D>()) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    const bool plane_stress = D == 2 && c.material.plane == PlaneModel::Stress;
    // Uniaxial strain (x stretched by s, other directions held):
    //   3D and plane strain: psi = (lambda + 2 mu) s^2 / 2 = E (1 - nu) / (2 (1 + nu)(1 - 2 nu))
    //   s^2 plane stress (sigma_zz = 0): psi = E / (2 (1 - nu^2)) s^2.
    const double psi_strain = plane_stress ? E / (2 * (1 - nu * nu)) * s * s
                                           : E * (1 - nu) / (2 * (1 + nu) * (1 - 2 * nu)) * s * s;
    test::Points<D> X = mesh->rest();
    X.row(0) *= 1 + s;
    CHECK(el.energy(X) == doctest::Approx(total_weight(*mesh) * psi_strain).epsilon(1e-10));
    // Uniaxial stress (lateral sides free): the sides contract by nu' s with nu' = nu (3D,
    // plane stress) or nu / (1 - nu) (plane strain), and psi = E' s^2 / 2 with E' = E (3D,
    // plane stress) or E / (1 - nu^2) (plane strain).
    const bool plane_strain = D == 2 && !plane_stress;
    const double nu_eff = plane_strain ? nu / (1 - nu) : nu;
    const double E_eff = plane_strain ? E / (1 - nu * nu) : E;
    X = mesh->rest();
    X.row(0) *= 1 + s;
    for (int d = 1; d < D; ++d) X.row(d) *= 1 - nu_eff * s;
    CHECK(el.energy(X) ==
          doctest::Approx(total_weight(*mesh) * 0.5 * E_eff * s * s).epsilon(1e-10));
    // The stress is uniaxial: no net force on the free lateral faces' vertices in the interior
    // columns, i.e. all forces point along x.
    const test::Points<D> F = forces(el, X);
    CHECK(F.bottomRows(D - 1).cwiseAbs().maxCoeff() <= 1e-10 * F.cwiseAbs().maxCoeff());
  }
}

// --- Stable Neo-Hookean ---

TEST_CASE_TEMPLATE("neo-hookean: rest is stress-free, forces are -grad E, inverted states too", T,
                   D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(3, 2);
  // A general state, and the same state mirrored (every element inverted, det F < 0).
  const test::Points<D> X = affine<D>(*mesh, rotated_stretch<D>(0.7)) +
                            test::random_field<D>(mesh->n_vertices(), 5, 0.01);
  test::Points<D> Xm = X;
  Xm.row(1) *= -1;
  for (const Case& c : cases<D>({ElasticModel::NeoHookean})) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    CHECK(std::abs(el.energy(mesh->rest())) <= 1e-20);
    CHECK(forces(el, mesh->rest()).cwiseAbs().maxCoeff() <= 1e-9);
    REQUIRE(el.worst_element(Xm).second < -0.5);
    for (const test::Points<D>* Y : std::initializer_list<const test::Points<D>*>{&X, &Xm}) {
      const test::Points<D> F = forces(el, *Y);
      const test::Points<D> G =
          test::fd_gradient<D>([&](const test::Points<D>& Z) { return el.energy(Z); }, *Y, 1e-6);
      CHECK((F + G).cwiseAbs().maxCoeff() <= 1e-6 * F.cwiseAbs().maxCoeff());
      CHECK(F.rowwise().sum().norm() <= 1e-9 * F.cwiseAbs().maxCoeff()); // no net force
    }
    // An inverted body stores more energy than its mirror image, which is only stretched: the
    // model tells the two apart (a reflection-invariant model could not push back).
    CHECK(el.energy(Xm) > 2 * el.energy(X));
  }
}

TEST_CASE_TEMPLATE("neo-hookean: linear elasticity at small strain, rotation invariant at large", T,
                   D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(3, 2);
  const test::Points<D> X = mesh->rest() + test::random_field<D>(mesh->n_vertices(), 13, 0.01);
  const test::Mat<D> Q = test::rotation<D>(std::acos(0.5));
  for (const Case& c : cases<D>({ElasticModel::NeoHookean})) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    Material lin = c.material;
    lin.model = ElasticModel::Linear;
    const Elasticity<D> linear(*mesh, lin);
    // The same Lame parameters are reported, and at rest the Hessian is the linear stiffness.
    CHECK(el.mu() == linear.mu());
    CHECK(el.lambda() == linear.lambda());
    const Eigen::MatrixXd K0 = assemble_stiffness(el, mesh->rest());
    CHECK((K0 - assemble_stiffness(linear, mesh->rest())).cwiseAbs().maxCoeff() <=
          1e-9 * K0.cwiseAbs().maxCoeff());
    // Small strains: energies agree to first order in the strain (1e-5 here).
    const test::Points<D> Xs = mesh->rest() + test::random_field<D>(mesh->n_vertices(), 21, 1e-5);
    CHECK(el.energy(Xs) == doctest::Approx(linear.energy(Xs)).epsilon(1e-3));
    // Large rotation of a deformed state: energy and (rotated) forces unchanged.
    const test::Points<D> QX = (Q * X).colwise() + test::Vec<D>::Constant(0.4);
    CHECK(el.energy(QX) == doctest::Approx(el.energy(X)).epsilon(1e-10));
    CHECK((forces(el, QX) - Q * forces(el, X)).cwiseAbs().maxCoeff() <=
          1e-9 * forces(el, X).cwiseAbs().maxCoeff());
  }
}

TEST_CASE_TEMPLATE("neo-hookean stiffness: the exact -dF/dx where PSD, PSD everywhere", T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(2, 2);
  for (const Case& c : cases<D>({ElasticModel::NeoHookean})) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    const std::function<test::Points<D>(const test::Points<D>&)> F = [&](const test::Points<D>& X) {
      return forces(el, X);
    };
    // Rotated and stretched to J = 1 + mu / lambda' (slightly perturbed): there the factor of
    // d2J/dF2 in the Hessian, lambda' (J - 1) - mu, is about zero, so the F-space Hessian
    // mu I + lambda' g g^T is positive definite, the projection leaves it alone and the element
    // stiffness must be the exact Jacobian. (Near J = 1 it is only semi-definite: its zero modes
    // are rotations, and under stress they turn slightly negative.)
    const double J_pd = 1 + el.mu() / (el.lambda() + el.mu());
    const test::Points<D> X = affine<D>(*mesh, std::pow(J_pd, 1.0 / D) * test::rotation<D>(0.4)) +
                              test::random_field<D>(mesh->n_vertices(), 9, 0.001);
    const Eigen::MatrixXd K = assemble_stiffness(el, X);
    const Eigen::MatrixXd J = test::fd_jacobian<D>(F, X, 1e-6);
    CHECK((K + J).cwiseAbs().maxCoeff() <= 1e-6 * K.cwiseAbs().maxCoeff());
    // Inverted: the true Hessian is indefinite; the projected one is symmetric and PSD, and
    // differs from the exact Jacobian (so the projection did something).
    test::Points<D> Xm = X;
    Xm.row(1) *= -1;
    const Eigen::MatrixXd Km = assemble_stiffness(el, Xm);
    CHECK((Km - Km.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * Km.cwiseAbs().maxCoeff());
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (Km + Km.transpose()));
    CHECK(eig.eigenvalues().minCoeff() >= -1e-9 * Km.cwiseAbs().maxCoeff());
    const Eigen::MatrixXd Jm = test::fd_jacobian<D>(F, Xm, 1e-6);
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> exact(-0.5 * (Jm + Jm.transpose()));
    CHECK(exact.eigenvalues().minCoeff() < -1e-3 * Km.cwiseAbs().maxCoeff());
  }
}

TEST_CASE_TEMPLATE("an element pass that keeps rotations gives the plain pass's forces and blocks",
                   T, D2, D3) {
  // The implicit step's pass (forces, stiffness, per-element rotations) has a 2D co-rotational
  // path of its own, written out in scalars (Elasticity::pass); it must agree with the general
  // per-element evaluation, which a pass without rotations takes, to round-off: at a large
  // random deformation, with some elements inverted.
  constexpr int D = T::value;
  const auto mesh = small_body<D>(6, 3);
  for (const Case& c : cases<D>({ElasticModel::Corotational})) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    const test::Points<D> X = affine<D>(*mesh, rotated_stretch<D>(0.7)) +
                              test::random_field<D>(mesh->n_vertices(), 3, 0.08);
    int inverted = 0;
    for (int e = 0; e < mesh->n_elements(); ++e) inverted += el.det_F(e, X) <= 0;
    CHECK(inverted > 0);
    using Blocks = typename Elasticity<D>::S::Blocks;
    const int n = mesh->n_elements();
    auto run = [&](bool rotations, test::Points<D>& f, std::vector<Blocks>& K,
                   std::vector<typename Elasticity<D>::S::Mat>& R) {
      f = test::Points<D>::Zero(D, mesh->n_vertices());
      Blocks zero;
      for (auto& m : zero) m.setZero();
      K.assign(size_t(n), zero);
      R.assign(size_t(n), Elasticity<D>::S::Mat::Zero());
      typename Elasticity<D>::Pass p;
      p.forces = &f;
      p.stiffness = [&](int k, const Blocks& b) { K[size_t(k)] = b; };
      if (rotations) p.rotations = R.data();
      el.pass(X, el.all_elements(), p);
    };
    test::Points<D> f0, f1;
    std::vector<Blocks> K0, K1;
    std::vector<typename Elasticity<D>::S::Mat> R0, R1;
    run(false, f0, K0, R0);
    run(true, f1, K1, R1);
    CHECK((f1 - f0).cwiseAbs().maxCoeff() <= 1e-12 * f0.cwiseAbs().maxCoeff());
    double worst = 0, scale = 0, rot = 0;
    for (int e = 0; e < n; ++e) {
      for (size_t b = 0; b < K0[size_t(e)].size(); ++b) {
        worst = std::max(worst, (K1[size_t(e)][b] - K0[size_t(e)][b]).cwiseAbs().maxCoeff());
        scale = std::max(scale, K0[size_t(e)][b].cwiseAbs().maxCoeff());
      }
      rot = std::max(rot, (R1[size_t(e)] - el.rotation(el.deformation_gradient(e, X))).norm());
    }
    CHECK(worst <= 1e-12 * scale);
    CHECK(rot <= 1e-12);
  }
}

TEST_CASE_TEMPLATE("co-rotational exact tangent: the finite-difference -dF/dx stretched or "
                   "compressed and PSD when projected (the warped stiffness on inverted elements)",
                   T, D2, D3) {
  constexpr int D = T::value;
  const auto mesh = small_body<D>(2, 2);
  for (const Case& c : cases<D>({ElasticModel::Corotational})) {
    CAPTURE(c.name);
    const Elasticity<D> el(*mesh, c.material);
    const std::function<test::Points<D>(const test::Points<D>&)> F = [&](const test::Points<D>& X) {
      return forces(el, X);
    };
    auto rel = [](const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) {
      return (A - B).cwiseAbs().maxCoeff() / B.cwiseAbs().maxCoeff();
    };
    // Stretched (every singular value above 1) and rotated by 0.7 rad: each element's Hessian is
    // positive definite, so the projection leaves it alone and the tangent is the exact Jacobian;
    // the warped stiffness R K R^T misses dR/dF and is visibly off.
    test::Mat<D> S = 1.15 * test::Mat<D>::Identity();
    S(0, 1) = S(1, 0) = 0.04;
    const test::Points<D> X = affine<D>(*mesh, test::rotation<D>(0.7) * S) +
                              test::random_field<D>(mesh->n_vertices(), 5, 0.002);
    const Eigen::MatrixXd J = -test::fd_jacobian<D>(F, X, 1e-6);
    CHECK(rel(assemble_stiffness(el, X, Tangent::Exact), J) <= 1e-6);
    CHECK(rel(assemble_stiffness(el, X, Tangent::Warped), J) >= 1e-2);
    // Compressed (singular values about 0.85): the true Hessian is still the Jacobian, but it
    // is indefinite (the twist modes soften under compression); projected per element it is
    // symmetric positive semi-definite and no longer the Jacobian.
    const test::Points<D> Xc = affine<D>(*mesh, 0.85 * test::rotation<D>(-0.5) * S / 1.15) +
                               test::random_field<D>(mesh->n_vertices(), 6, 0.002);
    const Eigen::MatrixXd Jc = -test::fd_jacobian<D>(F, Xc, 1e-6);
    const Eigen::MatrixXd Kt = assemble_stiffness(el, Xc, Tangent::Exact, false);
    CHECK(rel(Kt, Jc) <= 1e-6);
    bool indefinite = false;
    for (int e = 0; e < mesh->n_elements(); ++e) {
      const auto Ke = el.element_stiffness(e, Xc, Tangent::Exact, false);
      indefinite = indefinite ||
                   Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(Ke).eigenvalues().minCoeff() <
                       -1e-3 * Ke.cwiseAbs().maxCoeff();
    }
    CHECK(indefinite);
    const Eigen::MatrixXd Kp = assemble_stiffness(el, Xc, Tangent::Exact);
    CHECK((Kp - Kp.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * Kp.cwiseAbs().maxCoeff());
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (Kp + Kp.transpose()));
    CHECK(eig.eigenvalues().minCoeff() >= -1e-9 * Kp.cwiseAbs().maxCoeff());
    CHECK(rel(Kp, Jc) >= 1e-3);
    // The F-space Hessian itself, at element 0 of the compressed state: its columns are the
    // central differences of P(F) on a one-element body, P = -f G^T (G G^T)^-1 / w from the
    // element's force columns f = -w P G.
    {
      const auto& Tm = mesh->elements();
      Eigen::Matrix<double, D * D, D * D> H;
      REQUIRE(el.corotational_hessian(0, Xc, H));
      // P from the element's forces: f = -w P G, G G^T invertible -> P = -f G^T (G G^T)^-1 / w.
      Eigen::Matrix<double, D, D + 1> G; // shape-function gradients at rest
      {
        test::Mat<D> Dm;
        for (int k = 0; k < D; ++k)
          Dm.col(k) = mesh->rest().col(Tm(k + 1, 0)) - mesh->rest().col(Tm(0, 0));
        G.template rightCols<D>() = Dm.inverse().transpose();
        G.col(0) = -G.template rightCols<D>().rowwise().sum();
      }
      typename Mesh<D>::Elements T1(D + 1, 1);
      test::Points<D> X1(D, D + 1);
      for (int k = 0; k <= D; ++k) T1(k, 0) = k, X1.col(k) = mesh->rest().col(Tm(k, 0));
      const Mesh<D> one(X1, T1);
      const Elasticity<D> el1(one, c.material);
      const test::Mat<D> F0 = el.deformation_gradient(0, Xc);
      auto P_of = [&](const test::Mat<D>& Fm) {
        const test::Points<D> Y = Fm * X1;
        test::Points<D> f = test::Points<D>::Zero(D, D + 1);
        el1.add_forces(Y, f);
        return test::Mat<D>(-f * G.transpose() * (G * G.transpose()).inverse() / el1.weight(0));
      };
      Eigen::Matrix<double, D * D, D * D> Hfd;
      const double h = 1e-6;
      for (int j = 0; j < D * D; ++j) {
        test::Mat<D> dF = test::Mat<D>::Zero();
        dF.data()[j] = h;
        const test::Mat<D> dP = (P_of(F0 + dF) - P_of(F0 - dF)) / (2 * h);
        Hfd.col(j) = Eigen::Map<const Eigen::Matrix<double, D * D, 1>>(dP.data());
      }
      CHECK((H - Hfd).cwiseAbs().maxCoeff() <= 1e-6 * H.cwiseAbs().maxCoeff());
    }
    // The closed-form projection (twist modes only) is the eigen-decomposition's: negative
    // eigenvalues set to zero; and some element had one.
    int projected = 0;
    for (int e = 0; e < mesh->n_elements(); ++e) {
      Eigen::Matrix<double, D * D, D * D> Ht, Hp;
      REQUIRE(el.corotational_hessian(e, Xc, Ht));
      REQUIRE(el.corotational_hessian(e, Xc, Hp, true));
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, D * D, D * D>> eig(Ht);
      const Eigen::Matrix<double, D * D, D* D> ref = eig.eigenvectors() *
                                                     eig.eigenvalues().cwiseMax(0.0).asDiagonal() *
                                                     eig.eigenvectors().transpose();
      CHECK((Hp - ref).cwiseAbs().maxCoeff() <= 1e-9 * Ht.cwiseAbs().maxCoeff());
      projected += (Hp - Ht).cwiseAbs().maxCoeff() > 1e-6 * Ht.cwiseAbs().maxCoeff();
    }
    CHECK(projected > 0);
    // Inverted (mirrored): no exact Hessian there; the element falls back to R K R^T.
    test::Points<D> Xm = X;
    Xm.row(1) *= -1;
    Eigen::Matrix<double, D * D, D * D> H;
    for (int e = 0; e < mesh->n_elements(); ++e) {
      REQUIRE(el.det_F(e, Xm) < 0);
      CHECK_FALSE(el.corotational_hessian(e, Xm, H));
      CHECK(el.element_stiffness(e, Xm, Tangent::Exact) == el.element_stiffness(e, Xm));
    }
  }
}
