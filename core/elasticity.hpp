// Passive elasticity of the body: linear and co-rotational linear P1 finite elements.
//
// Per element, F = X_e G^T is the deformation gradient (G: D x (D+1) shape-function gradients at
// rest) and the energy density is psi(eps) = mu eps:eps + lambda/2 tr(eps)^2 with
//   linear:        eps = sym(F) - I                 (P = sigma(eps))
//   co-rotational: eps = sym(R^T F) - I, R = the rotation closest to F  (P = R sigma(eps))
// With R from the polar decomposition, P is the exact gradient of psi (McAdams et al. 2011), so
// the force -w P G is the exact negative gradient of the energy. Two stiffnesses of the
// co-rotational model (Tangent):
//   warped: the rotated rest stiffness R K_e R^T ("stiffness warping"): symmetric, positive
//           semi-definite, cheap; it leaves out the derivative of R, so Newton converges only
//           linearly where elements rotate;
//   exact:  the energy's Hessian, derivative of R included, projected onto the positive
//           semi-definite cone per element (F-space), with the warped stiffness as the fallback
//           on inverted or flattened elements (where dR/dF is singular).
// The linear model's K_e is exact; the Neo-Hookean Hessian is always the exact, projected one.
#pragma once

#include "core/mesh.hpp"

#include <functional>
#include <vector>

namespace actspline {

/// Linear: small-strain elasticity (its stiffness never changes). Corotational: linear
/// elasticity in each element's rotated frame (large rotations, small strains). NeoHookean: the
/// stable Neo-Hookean energy of Smith, de Goes and Kim (2018), without its log term,
///   Psi(F) = mu/2 (|F|^2 - D) - mu (J - 1) + lambda'/2 (J - 1)^2,  lambda' = lambda + mu,
/// which linearises to linear elasticity with the same mu and lambda, is defined for inverted
/// elements too (J <= 0), and pushes them back towards J = 1: an element crushed through itself
/// recovers, which co-rotated linear elasticity does not guarantee.
enum class ElasticModel { Linear, Corotational, NeoHookean };
enum class PlaneModel { Stress, Strain }; ///< 2D only: thin slab (stress) or long prism (strain)
/// The co-rotational stiffness of implicit and static solves (see the top of this file).
enum class Tangent { Warped, Exact };

struct Material {
  double youngs = 1e5;   ///< Young's modulus E [Pa]
  double poisson = 0.3;  ///< Poisson ratio nu [-], 0 <= nu < 0.5
  double density = 1000; ///< mass density [kg/m^3]
  ElasticModel model = ElasticModel::Corotational;
  PlaneModel plane = PlaneModel::Stress;
  double thickness = 0.1;        ///< out-of-plane thickness of a 2D body [m]
  double rayleigh_mass = 0;      ///< mass-proportional damping a_M [1/s]: C = a_M M + b_K K
  double rayleigh_stiffness = 0; ///< stiffness-proportional damping b_K [s]
};

template <int D> class Elasticity {
public:
  using S = Simplex<D>;
  using Points = typename S::Points;
  using ElementMat = typename S::ElementMat;

  Elasticity(const Mesh<D>& mesh, const Material& material);

  /// Lame parameters actually used (2D plane stress uses lambda* = 2 lambda mu / (lambda + 2 mu)).
  double mu() const { return mu_; }
  double lambda() const { return lambda_; }
  /// Integration weight of element e: rest area x thickness (2D) or rest volume (3D) [m^3].
  double weight(int e) const { return w_[e]; }
  const Eigen::VectorXd& weights() const { return w_; }
  /// Lumped masses per vertex [kg].
  const Eigen::VectorXd& masses() const { return mass_; }
  bool is_linear() const { return model_ == ElasticModel::Linear; }

  double energy(const Points& X) const; ///< total elastic energy [J]
  /// Per-element strain energy density [J/m^3].
  Eigen::VectorXd energy_density(const Points& X) const;
  void add_forces(const Points& X, Points& F) const; ///< F += -dE/dX
  /// F -= scale K(X) V: the stiffness (warped at X) applied to a vertex field, element by
  /// element, without assembling (used for Rayleigh damping in explicit steps).
  void add_stiffness_product(const Points& X, const Points& V, double scale, Points& F) const;
  /// The element stiffness at X: for the linear model the constant K_e, co-rotational R K_e R^T,
  /// Neo-Hookean the energy's Hessian with its per-element F-space Hessian projected onto the
  /// positive semi-definite cone (exact where that is already positive semi-definite).
  /// `tangent` chooses the co-rotational one (the others ignore it).
  /// `project` = false leaves the exact Hessians (Neo-Hookean, exact co-rotational) unprojected.
  ElementMat element_stiffness(int e, const Points& X, Tangent tangent = Tangent::Warped,
                               bool project = true) const;
  /// Co-rotational, exact tangent: d vec(P) / d vec(F) of element e at X (column-major vec);
  /// false (and H untouched) where the fallback applies: det F <= 0, or in 3D
  /// a pair of singular values summing to less than 1e-6 of the mean pair sum (a needle). For
  /// tests and teaching.
  /// With `project`, its projection onto the positive semi-definite cone, in closed form.
  bool corotational_hessian(int e, const Points& X, Eigen::Matrix<double, D * D, D * D>& H,
                            bool project = false) const;

  /// Per-element results of a parallel pass, kept between passes (sized once: no allocation
  /// afterwards). Each thread writes only its own elements' entries; the sums over elements
  /// (forces, the matrix, the energy) are then formed by one thread in element order, exactly
  /// as a one-thread pass forms them, so results do not depend on the thread count.
  struct Workspace {
    std::vector<Eigen::Matrix<double, D, D + 1>> f;
    std::vector<typename S::Blocks> K;
    std::vector<double> energy;
  };
  /// What one pass over the elements computes at positions X: per element F, its rotation (or
  /// the projected Neo-Hookean Hessian) once, and from them everything asked for.
  struct Pass {
    Points* forces = nullptr;  ///< forces += -dE/dX
    const Points* V = nullptr; ///< with kv_scale: forces -= kv_scale K(X) V (Rayleigh)
    double kv_scale = 0;
    /// Receives each listed element's stiffness K(X) as packed lower blocks (Simplex::Blocks),
    /// with its index in the element list.
    std::function<void(int, const typename S::Blocks&)> stiffness;
    double* energy = nullptr; ///< += E(X) of the listed elements [J]
    /// Per listed element its rotation (co-rotational; identity for the others), D x D each.
    typename S::Mat* rotations = nullptr;
    /// The rotations already hold each element's rotation at a nearby state: start there.
    bool warm = false;
    /// Co-rotational stiffness (and the Rayleigh product with it): warped or exact.
    Tangent tangent = Tangent::Warped;
    /// The exact Hessians (Neo-Hookean, exact co-rotational) projected per element onto the
    /// positive semi-definite cone. false: the true Hessian, indefinite where elements are
    /// compressed (for a Newton solve that checks its factorisation and falls back).
    bool project = true;
    /// OpenMP threads of the per-element work; more than one needs `work` (see Workspace).
    int threads = 1;
    Workspace* work = nullptr;
  };
  /// One pass over the listed elements at X.
  void pass(const Points& X, const std::vector<int>& elements, const Pass& out) const;
  /// Signed deformed measure over rest measure (det F) of element e; <= 0 means inverted.
  double det_F(int e, const Points& X) const;
  /// Index of the element with the smallest det F, and that value.
  std::pair<int, double> worst_element(const Points& X) const;

  const Mesh<D>& mesh() const { return *mesh_; }

  /// F = X_e G^T of element e at X.
  typename S::Mat deformation_gradient(int e, const Points& X) const {
    // F = sum_k x_k grad N_k^T (inline: every element pass and the friction's axis use it).
    const auto& T = mesh_->elements();
    const auto& G = G_[size_t(e)];
    typename S::Mat F = X.col(T(0, e)) * G.col(0).transpose();
    for (int k = 1; k <= D; ++k) F.noalias() += X.col(T(k, e)) * G.col(k).transpose();
    return F;
  }
  /// The rotation closest to F (polar factor; inversion-safe when det F <= 0): in 2D in closed
  /// form, in 3D by the scaled Newton iteration for the polar factor (Higham 1986; about five
  /// iterations of a 3 x 3 inverse, converged to round-off) and, for det F <= 1e-3 where that
  /// converges to a reflection or slowly, by the SVD with the reflection moved to the smallest
  /// singular value.
  /// `guess`, if given, is a rotation near the answer (the element's at the last pass).
  typename S::Mat rotation(const typename S::Mat& F, const typename S::Mat* guess = nullptr) const {
    if constexpr (D == 2) {
      // R = [c -s; s c] maximises c (F00 + F11) + s (F10 - F01): (c, s) is that vector
      // normalised (no trigonometry); F = 0 gives the identity. (Inline: the warp and the
      // friction take one per vertex.)
      (void)guess;
      const double a = F(0, 0) + F(1, 1), b = F(1, 0) - F(0, 1);
      const double n = std::sqrt(a * a + b * b);
      const double c = n > 0 ? a / n : 1.0, s = n > 0 ? b / n : 0.0;
      typename S::Mat R;
      R << c, -s, s, c;
      return R;
    } else {
      return rotation_3d(F, guess);
    }
  }

  /// 0 .. #E - 1, for pass() over every element.
  const std::vector<int>& all_elements() const;

private:
  typename S::Mat rotation_3d(const typename S::Mat& F, const typename S::Mat* guess) const;
  struct Local;
  void evaluate(int e, const Points& X, bool hessian, Local& L,
                const typename S::Mat* guess = nullptr, Tangent tangent = Tangent::Warped,
                bool project = true) const;
  bool corotational_hessian(Local& L, bool project) const;
  void stiffness_product(int e, const Local& L, const Points& V,
                         Eigen::Matrix<double, D, D + 1>& kv) const;
  void blocks(int e, const Local& L, typename S::Blocks& K) const;
  const Mesh<D>* mesh_;
  ElasticModel model_;
  double mu_, lambda_, lambda_nh_;
  Eigen::VectorXd w_, mass_;
  std::vector<Eigen::Matrix<double, D, D + 1>> G_; // shape-function gradients per element
  std::vector<int> all_;
};

extern template class Elasticity<2>;
extern template class Elasticity<3>;

} // namespace actspline
