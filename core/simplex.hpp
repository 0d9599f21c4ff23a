// Dimension traits shared by every kernel of the core.
//
// `Simplex<D>` names the fixed-size Eigen types of a D-dimensional P1 element:
// a triangle (D = 2, three vertices) or a tetrahedron (D = 3, four vertices).
#pragma once

#include <Eigen/Core>

#include <array>

#include <stdexcept>
#include <string>

namespace actspline {

template <int D> struct Simplex {
  static_assert(D == 2 || D == 3, "actspline supports D = 2 and D = 3");
  static constexpr int dim = D;
  static constexpr int n_vertices = D + 1;   ///< vertices per element
  static constexpr int n_dofs = D * (D + 1); ///< displacement unknowns per element
  using Vec = Eigen::Matrix<double, D, 1>;
  using Mat = Eigen::Matrix<double, D, D>;
  using Bary = Eigen::Matrix<double, D + 1, 1>;
  /// D x #V list of vertex positions (one column per vertex).
  using Points = Eigen::Matrix<double, D, Eigen::Dynamic>;
  /// (D+1) x #E list of vertex indices (one column per element).
  using Elements = Eigen::Matrix<int, D + 1, Eigen::Dynamic>;
  using ElementMat = Eigen::Matrix<double, n_dofs, n_dofs>;
  /// A symmetric element matrix as its lower D x D blocks (a, b), a >= b, packed row by row:
  /// (0,0), (1,0), (1,1), (2,0), ... (what the element pass computes and the matrix stores).
  static constexpr int n_blocks = (D + 1) * (D + 2) / 2;
  using Blocks = std::array<Mat, n_blocks>;
  static constexpr int block(int a, int b) { return a * (a + 1) / 2 + b; }
};

/// Every error the core reports to a user: a one-line message that names what is wrong.
struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// An error about one element of a mesh (inverted, degenerate, bad index).
struct ElementError : Error {
  ElementError(int element, const std::string& what) : Error(what), element(element) {}
  int element;
};

/// An error about one bone of a skeleton (no elements, a vertex in two bones, ...).
struct BoneError : Error {
  BoneError(int bone, const std::string& what) : Error(what), bone(bone) {}
  int bone;
};

/// An error about one spline of a scene (outside the mesh, bad activation, ...).
struct SplineError : Error {
  SplineError(int spline, const std::string& what) : Error(what), spline(spline) {}
  int spline;
};

} // namespace actspline
