#include "core/reduced_matrix.hpp"

#include <algorithm>
#include <unordered_map>

namespace actspline {

namespace {

// The reduced unknowns a vertex maps to, in the order its rows of P use them: a free vertex's D
// own ones, or every joint rate for a movable bone vertex (rates outside its chain have zero
// rows), or none for a fixed vertex.
template <int D> void vertex_dofs(const Unknowns<D>& u, int j, std::vector<int>& out) {
  out.clear();
  if (u.offset(j) >= 0)
    for (int p = 0; p < D; ++p) out.push_back(u.offset(j) + p);
  else if (u.bone(j) >= 0)
    for (int d = 0; d < u.n_joint(); ++d) out.push_back(u.joint_offset() + d);
}

} // namespace

template <int D>
ReducedMatrix<D>::ReducedMatrix(const Unknowns<D>& u, const Mesh<D>& mesh,
                                std::vector<int> elements, Storage storage,
                                const std::vector<std::pair<int, int>>& pairs)
    : u_(&u), mesh_(&mesh), elements_(std::move(elements)), storage_(storage), pairs_(pairs) {
  const bool upper = storage_ == Storage::Upper;
  const int n = u.size();
  nj_ = u.n_joint(), jo_ = u.joint_offset();
  const auto& T = mesh.elements();
  std::vector<Eigen::Triplet<double>> t;
  auto want = [&](int r, int c) {
    if (upper)
      t.emplace_back(std::min(r, c), std::max(r, c), 0.0);
    else
      t.emplace_back(r, c, 0.0), t.emplace_back(c, r, 0.0);
  };
  std::vector<int> dofs, dj, dk;
  auto element_dofs = [&](int e, std::vector<int>& out) {
    out.clear();
    for (int a = 0; a <= D; ++a) {
      vertex_dofs(u, T(a, e), dj);
      out.insert(out.end(), dj.begin(), dj.end());
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  };
  for (int e : elements_) {
    element_dofs(e, dofs);
    for (int r : dofs)
      for (int c : dofs)
        if (!upper || r <= c) want(r, c);
  }
  for (auto [j, k] : pairs_) {
    vertex_dofs(u, j, dj);
    vertex_dofs(u, k, dk);
    for (int r : dj)
      for (int c : dk)
        if (upper)
          want(r, c);
        else
          t.emplace_back(r, c, 0.0);
  }
  for (int r = 0; r < n; ++r) t.emplace_back(r, r, 0.0);
  for (int r = jo_; r < n; ++r)
    for (int c = jo_; c < n; ++c)
      if (!upper || r <= c) want(r, c);
  A_.resize(n, n);
  A_.setFromTriplets(t.begin(), t.end());
  A_.makeCompressed();
  t.clear();
  t.shrink_to_fit();

  // Slots of the elements.
  mixed_of_.assign(elements_.size(), -1);
  mixed_off_.assign(1, 0);
  mixed_slot_off_.assign(1, 0);
  for (size_t k = 0; k < elements_.size(); ++k) {
    const int e = elements_[k];
    bool bone = false;
    for (int a = 0; a <= D; ++a) bone = bone || u.bone(T(a, e)) >= 0;
    if (bone) {
      mixed_of_[k] = int(mixed_off_.size()) - 1;
      element_dofs(e, dofs);
      mixed_dofs_.insert(mixed_dofs_.end(), dofs.begin(), dofs.end());
      mixed_off_.push_back(int(mixed_dofs_.size()));
      for (int r : dofs)
        for (int c : dofs) mixed_slot_.push_back(!upper || r <= c ? slot(r, c) : -1);
      mixed_slot_off_.push_back(int(mixed_slot_.size()));
      // Keep the fast tables aligned: this element's entries there are unused.
      slot_.insert(slot_.end(), size_t(NB) * D * D, -1);
      if (!upper) slot_t_.insert(slot_t_.end(), size_t(NB) * D * D, -1);
      continue;
    }
    for (int a = 0; a <= D; ++a)
      for (int b = 0; b <= a; ++b)
        for (int q = 0; q < D; ++q)
          for (int p = 0; p < D; ++p) { // column-major in the block: (p, q) at p + D q
            const int oa = u.offset(T(a, e)), ob = u.offset(T(b, e));
            const int r = oa < 0 ? -1 : oa + p, c = ob < 0 ? -1 : ob + q;
            if (r < 0 || c < 0) {
              slot_.push_back(-1);
              if (!upper) slot_t_.push_back(-1);
              continue;
            }
            if (upper) {
              slot_.push_back(a == b && p > q ? -1 : slot(std::min(r, c), std::max(r, c)));
            } else {
              slot_.push_back(slot(r, c));
              slot_t_.push_back(a == b ? -1 : slot(c, r));
            }
          }
  }
  // Pair terms.
  pair_slot_off_.assign(1, 0);
  for (auto [j, k] : pairs_) {
    vertex_dofs(u, j, dj);
    vertex_dofs(u, k, dk);
    for (int r : dj)
      for (int c : dk)
        pair_slot_.push_back(upper ? slot(std::min(r, c), std::max(r, c)) : slot(r, c));
    pair_slot_off_.push_back(int(pair_slot_.size()));
  }
  // Free vertices' diagonal blocks.
  vslot_.assign(size_t(mesh.n_vertices()) * D * D, -1);
  for (int j = 0; j < mesh.n_vertices(); ++j) {
    const int o = u.offset(j);
    if (o < 0) continue;
    for (int q = 0; q < D; ++q)
      for (int p = 0; p < D; ++p)
        if (!upper || p <= q) vslot_[(size_t(j) * D + q) * D + p] = slot(o + p, o + q);
  }
  Se_.setZero(D * (D + 1) + nj_, D * (D + 1) + nj_);
  for (auto& G : Gv_) G.setZero(D, nj_);
  jslot_.assign(size_t(nj_) * nj_, -1);
  for (int c = 0; c < nj_; ++c)
    for (int r = 0; r < nj_; ++r)
      if (!upper || r <= c) jslot_[size_t(c) * nj_ + r] = slot(jo_ + r, jo_ + c);
  joint_acc_.setZero(nj_, nj_);
}

template <int D> int ReducedMatrix<D>::slot(int r, int c) const {
  const int* outer = A_.outerIndexPtr();
  const int* inner = A_.innerIndexPtr();
  const int* it = std::lower_bound(inner + outer[c], inner + outer[c + 1], r);
  return int(it - inner);
}

template <int D> void ReducedMatrix<D>::set_zero() {
  std::fill(A_.valuePtr(), A_.valuePtr() + A_.nonZeros(), 0.0);
  joint_acc_.setZero();
}

template <int D>
void ReducedMatrix<D>::reduce_rows(int j, const Points& x,
                                   Eigen::Matrix<double, D, Eigen::Dynamic>& P) const {
  // Rows of P for vertex j over its vertex_dofs(): identity (free), the joint twists (bone).
  if (u_->offset(j) >= 0)
    P = Eigen::Matrix<double, D, D>::Identity();
  else if (u_->bone(j) >= 0)
    u_->bone_rows(u_->bone(j), x.col(j), P);
  else
    P.resize(D, 0);
}

template <int D>
void ReducedMatrix<D>::add_element(int k, const Blocks& K, double scale, const Points& x) {
  double* v = A_.valuePtr();
  const int mixed = mixed_of_[k];
  if (mixed < 0) {
    const int* s = &slot_[size_t(k) * NB * D * D];
    const int* st = storage_ == Storage::Full ? &slot_t_[size_t(k) * NB * D * D] : nullptr;
    for (int b = 0; b < NB; ++b) {
      const double* m = K[b].data();
      for (int i = 0; i < D * D; ++i) {
        if (s[i] >= 0) v[s[i]] += scale * m[i];
        if (st && st[i] >= 0) v[st[i]] += scale * m[i];
      }
      s += D * D;
      if (st) st += D * D;
    }
    return;
  }
  // Reduce: S = P_e^T K_e P_e over the element's reduced unknowns (its free vertices' own,
  // sorted, then every joint rate), block by block: a free vertex's rows of P are the identity
  // (D columns from pos[a]), a bone vertex's the joint twists G_a (the last nj columns).
  const int e = elements_[k];
  const auto& T = mesh_->elements();
  const int* dofs = &mixed_dofs_[mixed_off_[mixed]];
  const int m = mixed_off_[mixed + 1] - mixed_off_[mixed];
  const int J0 = m - nj_;
  int kind[D + 1], pos[D + 1]; // 0 fixed, 1 free, 2 bone
  for (int a = 0; a <= D; ++a) {
    const int j = T(a, e);
    if (u_->offset(j) >= 0) {
      kind[a] = 1;
      pos[a] = int(std::lower_bound(dofs, dofs + m, u_->offset(j)) - dofs);
    } else if (u_->bone(j) >= 0) {
      kind[a] = 2;
      u_->bone_rows(u_->bone(j), x.col(j), Gv_[a]);
    } else {
      kind[a] = 0;
    }
  }
  auto S = Se_.topLeftCorner(m, m);
  S.setZero();
  for (int a = 0; a <= D; ++a) {
    if (!kind[a]) continue;
    for (int b = 0; b <= D; ++b) {
      if (!kind[b]) continue;
      const Mat Kab = a >= b ? K[block(a, b)] : Mat(K[block(b, a)].transpose());
      if (kind[a] == 1 && kind[b] == 1)
        S.template block<D, D>(pos[a], pos[b]) += Kab;
      else if (kind[a] == 1)
        S.block(pos[a], J0, D, nj_).noalias() += Kab * Gv_[b];
      else if (kind[b] == 1)
        S.block(J0, pos[b], nj_, D).noalias() += Gv_[a].transpose() * Kab;
      else
        S.block(J0, J0, nj_, nj_).noalias() += Gv_[a].transpose() * (Kab * Gv_[b]);
    }
  }
  const int* s = &mixed_slot_[mixed_slot_off_[mixed]];
  for (int r = 0; r < m; ++r)
    for (int c = 0; c < m; ++c)
      if (s[r * m + c] >= 0) v[s[r * m + c]] += scale * S(r, c);
}

template <int D> void ReducedMatrix<D>::add_pair(int k, const Mat& M, const Points& x) {
  const auto [j, l] = pairs_[k];
  double* v = A_.valuePtr();
  const int* s = &pair_slot_[pair_slot_off_[k]];
  const bool upper = storage_ == Storage::Upper;
  if (u_->offset(j) >= 0 && u_->offset(l) >= 0) {
    // Both free: entry (r, c) = (o_j + p, o_l + q). In Lower storage the contribution and its
    // transpose meet in one slot, twice on the diagonal.
    const int oj = u_->offset(j), ol = u_->offset(l);
    for (int p = 0; p < D; ++p)
      for (int q = 0; q < D; ++q) {
        const double f = upper ? (oj + p == ol + q ? 2.0 : 1.0) : 2.0;
        v[s[p * D + q]] += f * M(p, q);
      }
    return;
  }
  Eigen::Matrix<double, D, Eigen::Dynamic> Pj, Pl;
  reduce_rows(j, x, Pj);
  reduce_rows(l, x, Pl);
  if (Pj.cols() == 0 || Pl.cols() == 0) return;
  const Eigen::MatrixXd S = Pj.transpose() * M * Pl;
  std::vector<int> dj, dl;
  vertex_dofs(*u_, j, dj);
  vertex_dofs(*u_, l, dl);
  for (int r = 0; r < int(dj.size()); ++r)
    for (int c = 0; c < int(dl.size()); ++c) {
      const double f = upper ? (dj[r] == dl[c] ? 2.0 : 1.0) : 2.0;
      v[s[r * dl.size() + c]] += f * S(r, c);
    }
}

template <int D>
int ReducedMatrix<D>::make_group(const std::vector<int>& pair, const std::vector<double>& coef,
                                 int begin, int end) {
  const bool upper = storage_ == Storage::Upper;
  // (slot, entry of M) -> position in the merged list.
  std::unordered_map<long long, int> seen;
  for (int e = begin; e < end; ++e) {
    const auto [j, l] = pairs_[size_t(pair[size_t(e)])];
    if (u_->offset(j) < 0 || u_->offset(l) < 0) {
      group_rest_pair_.push_back(pair[size_t(e)]);
      group_rest_coef_.push_back(coef[size_t(e)]);
      continue;
    }
    const int oj = u_->offset(j), ol = u_->offset(l);
    const int* sl = &pair_slot_[size_t(pair_slot_off_[size_t(pair[size_t(e)])])];
    for (int p = 0; p < D; ++p)
      for (int q = 0; q < D; ++q) {
        // What add_pair adds: f M(p, q) at slot s; M symmetric, so M(p, q) = M(q, p) and the
        // entry is named by min/max of (p, q), column-major.
        const double f = upper ? (oj + p == ol + q ? 2.0 : 1.0) : 2.0;
        const int slot = sl[p * D + q];
        const int m = std::min(p, q) + D * std::max(p, q);
        const long long key = (long long)slot * (D * D) + m;
        const auto [it, fresh] = seen.try_emplace(key, int(group_slot_.size()));
        if (fresh) {
          group_slot_.push_back(slot);
          group_m_.push_back(m);
          group_coef_.push_back(f * coef[size_t(e)]);
        } else {
          group_coef_[size_t(it->second)] += f * coef[size_t(e)];
        }
      }
  }
  group_off_.push_back(int(group_slot_.size()));
  group_rest_off_.push_back(int(group_rest_pair_.size()));
  return int(group_off_.size()) - 2;
}

template <int D> void ReducedMatrix<D>::add_group(int g, const Mat& M, const Points& x) {
  double* v = A_.valuePtr();
  const double* m = M.data();
  for (int i = group_off_[size_t(g)]; i < group_off_[size_t(g) + 1]; ++i)
    v[group_slot_[size_t(i)]] += group_coef_[size_t(i)] * m[group_m_[size_t(i)]];
  for (int i = group_rest_off_[size_t(g)]; i < group_rest_off_[size_t(g) + 1]; ++i)
    add_pair(group_rest_pair_[size_t(i)], group_rest_coef_[size_t(i)] * M, x);
}

template <int D> void ReducedMatrix<D>::add_vertex(int j, const Mat& M, const Points& x) {
  if (u_->offset(j) >= 0) {
    double* v = A_.valuePtr();
    const int* s = &vslot_[size_t(j) * D * D];
    for (int i = 0; i < D * D; ++i)
      if (s[i] >= 0) v[s[i]] += M.data()[i];
  } else if (u_->bone(j) >= 0) {
    u_->bone_rows(u_->bone(j), x.col(j), G_);
    joint_acc_.noalias() += G_.transpose() * M * G_;
  }
}

template <int D> void ReducedMatrix<D>::add_joints(const Eigen::MatrixXd& J) {
  double* v = A_.valuePtr();
  for (int i = 0; i < nj_ * nj_; ++i)
    if (jslot_[i] >= 0) v[jslot_[i]] += J.data()[i];
}

template <int D> void ReducedMatrix<D>::finish() {
  if (nj_ == 0) return;
  add_joints(joint_acc_);
  joint_acc_.setZero();
}

template class ReducedMatrix<2>;
template class ReducedMatrix<3>;

} // namespace actspline
