// Shared helpers of the physics tests: structured meshes from the generators, interior vertices,
// straight spline points, rotations, and central finite differences over D x N point fields.
#pragma once

#include "core/mesh.hpp"
#include "src2d/generators.hpp"
#include "src3d/generators.hpp"

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <cmath>
#include <functional>
#include <memory>
#include <random>
#include <type_traits>
#include <vector>

namespace actspline::test {

using D2 = std::integral_constant<int, 2>;
using D3 = std::integral_constant<int, 3>;

template <int D> using Points = typename Simplex<D>::Points;
template <int D> using Vec = typename Simplex<D>::Vec;
template <int D> using Mat = typename Simplex<D>::Mat;

/// A bar [0, length] x [-height/2, height/2] (x [-depth/2, depth/2] in 3D): the rectangle
/// (D = 2; depth is then the material thickness and not part of the mesh) or the box (D = 3)
/// with n_along cells along x and n_across cells across each transverse direction.
template <int D>
std::shared_ptr<const Mesh<D>> bar(double length, double height, double depth, int n_along,
                                   int n_across) {
  if constexpr (D == 2) {
    (void)depth;
    const src2d::TriMesh m = src2d::rectangle(length, height, n_along, n_across);
    return std::make_shared<const Mesh<2>>(m.X, m.T);
  } else {
    const src3d::TetMesh m = src3d::box(length, height, depth, n_along, n_across, n_across);
    return std::make_shared<const Mesh<3>>(m.X, m.T);
  }
}

/// Vertices that lie on no boundary facet.
template <int D> std::vector<int> interior_vertices(const Mesh<D>& mesh) {
  std::vector<char> on_boundary(size_t(mesh.n_vertices()), 0);
  for (const auto& f : mesh.boundary_facets())
    for (int v : f) on_boundary[size_t(v)] = 1;
  std::vector<int> out;
  for (int v = 0; v < mesh.n_vertices(); ++v)
    if (!on_boundary[size_t(v)]) out.push_back(v);
  return out;
}

/// n + 1 points evenly spaced on the segment from a to b (columns of a D x (n+1) matrix).
template <int D> Points<D> segment_points(const Vec<D>& a, const Vec<D>& b, int n) {
  Points<D> P(D, n + 1);
  for (int i = 0; i <= n; ++i) P.col(i) = a + (b - a) * (double(i) / n);
  return P;
}

/// Unit vector along x (the bar axis).
template <int D> Vec<D> ex() {
  return Vec<D>::Unit(0);
}

/// A proper rotation by `angle`: about z in 2D, about the fixed axis (1, 2, 3)/|.| in 3D.
template <int D> Mat<D> rotation(double angle) {
  if constexpr (D == 2) {
    return Eigen::Rotation2Dd(angle).toRotationMatrix();
  } else {
    return Eigen::AngleAxisd(angle, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  }
}

/// A D x N field of uniform random numbers in [-scale, scale], reproducible from `seed`.
template <int D> Points<D> random_field(Eigen::Index n, unsigned seed, double scale) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> u(-scale, scale);
  Points<D> X(D, n);
  for (Eigen::Index j = 0; j < n; ++j)
    for (int d = 0; d < D; ++d) X(d, j) = u(gen);
  return X;
}

/// Central-difference gradient of a scalar function of a D x N field (step h per entry).
template <int D>
Points<D> fd_gradient(const std::function<double(const Points<D>&)>& f, const Points<D>& X,
                      double h) {
  Points<D> G(D, X.cols());
  Points<D> Y = X;
  for (Eigen::Index j = 0; j < X.cols(); ++j)
    for (int d = 0; d < D; ++d) {
      Y(d, j) = X(d, j) + h;
      const double fp = f(Y);
      Y(d, j) = X(d, j) - h;
      const double fm = f(Y);
      Y(d, j) = X(d, j);
      G(d, j) = (fp - fm) / (2 * h);
    }
  return G;
}

/// Central-difference Jacobian d vec(F(X)) / d vec(X) of a field-valued function; vec() stacks
/// the columns, so entry (D j + d) is coordinate d of point j.
template <int D>
Eigen::MatrixXd fd_jacobian(const std::function<Points<D>(const Points<D>&)>& F, const Points<D>& X,
                            double h) {
  const Points<D> F0 = F(X);
  Eigen::MatrixXd J(F0.size(), X.size());
  Points<D> Y = X;
  for (Eigen::Index j = 0; j < X.cols(); ++j)
    for (int d = 0; d < D; ++d) {
      Y(d, j) = X(d, j) + h;
      const Points<D> Fp = F(Y);
      Y(d, j) = X(d, j) - h;
      const Points<D> Fm = F(Y);
      Y(d, j) = X(d, j);
      J.col(D * j + d) = (Fp - Fm).reshaped() / (2 * h);
    }
  return J;
}

// Rigid fit (Kabsch) of the bone's vertices: x ~ R X + t.
template <int D>
std::pair<Mat<D>, Vec<D>> rigid_fit(const Mesh<D>& mesh, const Points<D>& x,
                                    const std::vector<int>& vs) {
  Vec<D> c0 = Vec<D>::Zero(), c = Vec<D>::Zero();
  for (int j : vs) c0 += mesh.rest().col(j), c += x.col(j);
  c0 /= double(vs.size()), c /= double(vs.size());
  Mat<D> H = Mat<D>::Zero();
  for (int j : vs) H += (x.col(j) - c) * (mesh.rest().col(j) - c0).transpose();
  Eigen::JacobiSVD<Mat<D>> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat<D> U = svd.matrixU();
  if ((U * svd.matrixV().transpose()).determinant() < 0) U.col(D - 1) *= -1;
  const Mat<D> R = U * svd.matrixV().transpose();
  return {R, c - R * c0};
}

// Largest relative change of the pairwise distances between a bone's vertices.
template <int D>
double rigidity_error(const Mesh<D>& mesh, const Points<D>& x, const std::vector<int>& vs) {
  double worst = 0;
  for (size_t a = 0; a < vs.size(); ++a)
    for (size_t b = a + 1; b < vs.size(); ++b) {
      const double l0 = (mesh.rest().col(vs[a]) - mesh.rest().col(vs[b])).norm();
      const double l = (x.col(vs[a]) - x.col(vs[b])).norm();
      worst = std::max(worst, std::abs(l / l0 - 1));
    }
  return worst;
}

} // namespace actspline::test
