// The unknowns of a solve: what moves freely, what is held, what follows a bone.
//
// A vertex is free (D unknowns of its own), fixed (pinned, or in a bone welded to the world: no
// unknowns, it stays where it is) or in a movable bone (no unknowns of its own: it follows the
// bone's joint rates, core/skeleton.hpp). The reduced vector u lists the free vertices' D values
// in vertex order, then the skeleton's joint rates. Vertex fields and reduced vectors map by
//   v = P u     (prolong: free vertices copy, bone vertices get lin + ang x x, fixed ones 0)
//   r = P^T f   (restrict: free vertices copy, bones collect force and torque along each twist)
// Without a skeleton this is the elimination of pinned vertices from the unknowns (DESIGN.md §1).
#pragma once

#include "core/skeleton.hpp"

#include <vector>

namespace actspline {

template <int D> class Unknowns {
public:
  using Points = typename Simplex<D>::Points;
  using Vec = typename Simplex<D>::Vec;

  /// `pinned`: per vertex, held at rest. `skeleton` may be null (no bones); it must outlive this.
  Unknowns(const Mesh<D>& mesh, const std::vector<char>& pinned, const Skeleton<D>* skeleton);

  int size() const { return size_; }                 ///< D * free vertices + joint rates
  int joint_offset() const { return joint_offset_; } ///< index of the first joint rate
  int n_joint() const { return size_ - joint_offset_; }
  /// First unknown of free vertex j, or -1 (fixed, or in a movable bone: see bone()).
  int offset(int j) const { return offset_[j]; }
  /// The movable bone vertex j follows, or -1.
  int bone(int j) const { return bone_[j]; }
  bool fixed(int j) const { return offset_[j] < 0 && bone_[j] < 0; }
  const Skeleton<D>* skeleton() const { return skeleton_; }

  /// v = P u (D x #V; fixed vertices get 0), at the skeleton's current configuration and the
  /// bone vertices' positions x.
  void prolong(const Eigen::VectorXd& u, const Points& x, Points& v) const;
  /// r = P^T F (size()), at the skeleton's current configuration and positions x.
  void restrict(const Points& F, const Points& x, Eigen::VectorXd& r) const;
  /// The D x n_joint block of P for a bone vertex at position x (rows: coordinates).
  void bone_rows(int b, const Vec& x, Eigen::Matrix<double, D, Eigen::Dynamic>& G) const;

private:
  const Skeleton<D>* skeleton_;
  std::vector<int> offset_, bone_;
  int size_ = 0, joint_offset_ = 0;
  mutable std::vector<typename Skeleton<D>::Twist> wrench_; // per bone: twist or net wrench
};

extern template class Unknowns<2>;
extern template class Unknowns<3>;

} // namespace actspline
