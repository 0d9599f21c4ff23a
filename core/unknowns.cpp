#include "core/unknowns.hpp"

namespace actspline {

template <int D>
Unknowns<D>::Unknowns(const Mesh<D>& mesh, const std::vector<char>& pinned,
                      const Skeleton<D>* skeleton)
    : skeleton_(skeleton && skeleton->n_bones() > 0 ? skeleton : nullptr) {
  const int nv = mesh.n_vertices();
  offset_.assign(nv, -1);
  bone_.assign(nv, -1);
  int n = 0;
  for (int j = 0; j < nv; ++j) {
    const int b = skeleton_ ? skeleton_->bone_of_vertex()[j] : -1;
    if (b >= 0) {
      if (!skeleton_->grounded(b)) bone_[j] = b; // a welded bone's vertices are fixed
      continue;
    }
    if (pinned[j]) continue;
    offset_[j] = n;
    n += D;
  }
  joint_offset_ = n;
  size_ = n + (skeleton_ ? skeleton_->n_dofs() : 0);
  if (skeleton_) wrench_.resize(skeleton_->n_bones());
}

template <int D>
void Unknowns<D>::prolong(const Eigen::VectorXd& u, const Points& x, Points& v) const {
  const int nv = int(offset_.size());
  v.resize(D, nv);
  if (skeleton_)
    for (int b = 0; b < skeleton_->n_bones(); ++b)
      wrench_[b] = skeleton_->bone_twist(b, u.tail(size_ - joint_offset_));
  for (int j = 0; j < nv; ++j)
    if (offset_[j] >= 0)
      v.col(j) = u.template segment<D>(offset_[j]);
    else if (bone_[j] >= 0) // V + Omega x x with the bone's world twist
      v.col(j) = wrench_[bone_[j]].lin + Skeleton<D>::spin(wrench_[bone_[j]].ang, Vec(x.col(j)));
    else
      v.col(j).setZero();
}

template <int D>
void Unknowns<D>::restrict(const Points& F, const Points& x, Eigen::VectorXd& r) const {
  r.resize(size_);
  const int nv = int(offset_.size());
  for (int j = 0; j < nv; ++j)
    if (offset_[j] >= 0) r.template segment<D>(offset_[j]) = F.col(j);
  if (!skeleton_) return;
  using Sk = Skeleton<D>;
  // Per bone the net force and torque (about the origin) of its vertices; a twist's generalised
  // force is then lin . force + ang . torque.
  for (auto& w : wrench_) w.lin.setZero(), w.ang.setZero();
  for (int j = 0; j < nv; ++j)
    if (bone_[j] >= 0) {
      wrench_[bone_[j]].lin += F.col(j);
      wrench_[bone_[j]].ang += Sk::torque(Vec(x.col(j)), Vec(F.col(j)));
    }
  r.tail(size_ - joint_offset_).setZero();
  for (int b = 0; b < skeleton_->n_bones(); ++b)
    for (int d : skeleton_->chain(b)) {
      const auto& t = skeleton_->twist(d);
      r[joint_offset_ + d] += t.lin.dot(wrench_[b].lin) + t.ang.dot(wrench_[b].ang);
    }
}

template <int D>
void Unknowns<D>::bone_rows(int b, const Vec& x,
                            Eigen::Matrix<double, D, Eigen::Dynamic>& G) const {
  G.setZero(D, size_ - joint_offset_);
  for (int d : skeleton_->chain(b)) G.col(d) = skeleton_->velocity(d, x);
}

template class Unknowns<2>;
template class Unknowns<3>;

} // namespace actspline
