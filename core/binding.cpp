#include "core/binding.hpp"

#include <Eigen/LU>

#include <cmath>
#include <sstream>

namespace actspline {

template <int D> int Binding<D>::fallbacks() const {
  int n = 0;
  for (auto& p : points) n += p.fallback;
  return n;
}
template <int D> int Binding<D>::snapped() const {
  int n = 0;
  for (auto& p : points) n += p.snapped > 0;
  return n;
}

namespace {

// Smooth compactly supported kernel: (1 - (d/r)^2)^2 for d < r.
double kernel(double d, double r) {
  const double q = 1.0 - (d * d) / (r * r);
  return q > 0 ? q * q : 0.0;
}

// Consistent (moving-least-squares) weights: w_j = V_j phi_j (beta0 + beta . (x_j - p)), chosen so
// that sum_j w_j = 1 and sum_j w_j (x_j - p) = 0. Returns false when the moment matrix is singular
// (too few or collinear/coplanar vertices), so the caller falls back to barycentric weights.
template <int D>
bool consistent_weights(const Mesh<D>& mesh, const typename Simplex<D>::Vec& p, double r,
                        const std::vector<int>& nb, std::vector<double>& w) {
  using MatM = Eigen::Matrix<double, D + 1, D + 1>;
  using VecM = Eigen::Matrix<double, D + 1, 1>;
  MatM M = MatM::Zero();
  std::vector<double> omega(nb.size());
  for (size_t a = 0; a < nb.size(); ++a) {
    const auto d = (mesh.rest().col(nb[a]) - p).eval();
    omega[a] = mesh.vertex_volumes()[nb[a]] * kernel(d.norm(), r);
    VecM q;
    q << 1.0, d / r; // scaled for conditioning
    M += omega[a] * q * q.transpose();
  }
  Eigen::FullPivLU<MatM> lu(M);
  if (lu.rank() < D + 1 || std::abs(M.determinant()) < 1e-10 * std::pow(M.trace(), D + 1))
    return false;
  const VecM beta = lu.solve(VecM::Unit(0));
  w.resize(nb.size());
  for (size_t a = 0; a < nb.size(); ++a) {
    VecM q;
    q << 1.0, (mesh.rest().col(nb[a]) - p) / r;
    w[a] = omega[a] * beta.dot(q);
  }
  return true;
}

} // namespace

template <int D>
Binding<D> bind(const Mesh<D>& mesh, const SpatialGrid<D>& grid,
                const typename Simplex<D>::Points& points, const BindOptions& opt,
                const std::string& name) {
  using Vec = typename Simplex<D>::Vec;
  Binding<D> b;
  b.scheme = opt.scheme;
  b.radius = opt.radius_in_edges ? opt.radius * mesh.mean_edge_length() : opt.radius;
  const int n1 = int(points.cols());
  if (n1 < 2) throw Error(name + ": a spline needs at least 2 spline points");
  if (opt.scheme != Transfer::Barycentric && !(b.radius > 0))
    throw Error(name + ": transfer radius must be > 0");
  b.p0 = points;
  b.points.resize(n1);
  const auto& T = mesh.elements();
  // Containing elements: the barycentric operator, which B always is unless the scheme is
  // consistent (then B = W, so that the transfer is power-conserving).
  RowOperator<D> bary;
  for (int i = 0; i < n1; ++i) {
    auto& pb = b.points[i];
    const Vec p = points.col(i);
    pb.element = grid.locate(p, pb.bary);
    if (pb.element < 0) {
      if (!opt.snap_outside) {
        std::ostringstream os;
        os << name << ": spline point " << i << " at (" << p.transpose()
           << ") lies outside the mesh (move the spline inside, or set snap to true)";
        throw Error(os.str());
      }
      pb.element = grid.nearest(p, pb.bary);
      Vec q = Vec::Zero();
      for (int k = 0; k <= D; ++k) q += pb.bary[k] * mesh.rest().col(T(k, pb.element));
      pb.snapped = (q - p).norm();
      b.p0.col(i) = q;
    }
    for (int k = 0; k <= D; ++k) {
      bary.vertex.push_back(T(k, pb.element));
      bary.weight.push_back(pb.bary[k]);
    }
    bary.offset.push_back(int(bary.vertex.size()));
    pb.neighbourhood = D + 1;
  }
  b.l0.resize(n1 - 1);
  for (int i = 0; i + 1 < n1; ++i) {
    b.l0[i] = (b.p0.col(i + 1) - b.p0.col(i)).norm();
    if (!(b.l0[i] > 0)) {
      std::ostringstream os;
      os << name << ": spline points " << i << " and " << i + 1 << " coincide";
      throw Error(os.str());
    }
  }

  if (opt.scheme == Transfer::Barycentric) {
    b.B = bary;
    b.W = bary;
    b.E = bary;
    b.same_operator = true;
    return b;
  }

  RowOperator<D> W;
  std::vector<int> nb;
  std::vector<double> w;
  for (int i = 0; i < n1; ++i) {
    auto& pb = b.points[i];
    const Vec p = b.p0.col(i);
    nb.clear();
    grid.vertices_within(p, b.radius, nb);
    bool ok = int(nb.size()) >= D + 1;
    if (ok && opt.scheme == Transfer::Average) {
      double total = 0;
      for (int v : nb) total += mesh.vertex_volumes()[v];
      w.resize(nb.size());
      for (size_t a = 0; a < nb.size(); ++a) w[a] = mesh.vertex_volumes()[nb[a]] / total;
    } else if (ok) {
      ok = consistent_weights(mesh, p, b.radius, nb, w);
    }
    if (!ok) {
      pb.fallback = true;
      for (int k = bary.offset[i]; k < bary.offset[i + 1]; ++k) {
        W.vertex.push_back(bary.vertex[k]);
        W.weight.push_back(bary.weight[k]);
      }
      pb.neighbourhood = D + 1;
    } else {
      W.vertex.insert(W.vertex.end(), nb.begin(), nb.end());
      W.weight.insert(W.weight.end(), w.begin(), w.end());
      pb.neighbourhood = int(nb.size());
    }
    W.offset.push_back(int(W.vertex.size()));
  }
  b.W = W;
  b.same_operator = opt.scheme == Transfer::Consistent;
  b.B = b.same_operator ? W : bary;
  b.E = std::move(bary);
  return b;
}

template struct Binding<2>;
template struct Binding<3>;
template Binding<2> bind(const Mesh<2>&, const SpatialGrid<2>&, const Simplex<2>::Points&,
                         const BindOptions&, const std::string&);
template Binding<3> bind(const Mesh<3>&, const SpatialGrid<3>&, const Simplex<3>::Points&,
                         const BindOptions&, const std::string&);

} // namespace actspline
