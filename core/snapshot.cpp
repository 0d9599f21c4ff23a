#include "core/snapshot.hpp"

namespace actspline {

namespace {

// The boundary of bone b's region: the facets of its elements whose neighbour across is outside
// the bone (tissue, another bone or nothing), oriented outwards as Mesh::boundary_facets().
template <int D>
std::vector<std::array<int, D>> bone_facets(const Mesh<D>& mesh, const BoneSpec<D>& spec,
                                            const std::vector<char>& in) {
  std::vector<std::array<int, D>> out;
  const auto& T = mesh.elements();
  const auto& N = mesh.neighbours();
  for (int e : spec.elements)
    for (int k = 0; k <= D; ++k) {
      const int n = N(k, e);
      if (n >= 0 && in[n]) continue;
      std::array<int, D> f;
      for (int j = 0, m = 0; j <= D; ++j)
        if (j != k) f[m++] = T(j, e);
      const bool odd = (D - k) % 2 == 1; // as in Mesh: flip odd facets in 2D, even ones in 3D
      if (odd == (D == 2)) std::swap(f[0], f[1]);
      out.push_back(f);
    }
  return out;
}

} // namespace

template <int D> Snapshot<D> snapshot(const Simulation<D>& sim, const std::string& scene_name) {
  Snapshot<D> s;
  const Mesh<D>& mesh = sim.mesh();
  s.scene = scene_name;
  s.time = sim.time();
  s.steps = sim.steps();
  s.X0 = mesh.rest();
  s.x = sim.x();
  s.T = mesh.elements();
  s.boundary = mesh.boundary_facets();
  s.mean_edge = mesh.mean_edge_length();
  s.F_act.setZero(D, s.x.cols());
  for (int i = 0; i < int(sim.splines().size()); ++i) {
    const auto& st = sim.splines()[i];
    SplineSnapshot<D> sp;
    sp.name = st.name;
    sp.p0 = st.binding.p0;
    sim.current_spline_forces(i, sp.p, sp.f, sp.alpha);
    for (const auto& pb : st.binding.points) sp.element.push_back(pb.element);
    sp.W = st.binding.W;
    sp.control = st.control;
    sp.scheme = st.binding.scheme;
    sp.radius = st.binding.radius;
    sp.fallbacks = st.binding.fallbacks();
    st.binding.W.add_transpose(sp.f, s.F_act);
    s.splines.push_back(std::move(sp));
  }
  s.energy_density = sim.elasticity().energy_density(sim.x());
  for (const auto& f : sim.force_fields())
    if (const auto* o = dynamic_cast<const HasOutlines<D>*>(f.get())) {
      for (auto& outline : o->outlines()) s.outlines.push_back(std::move(outline));
      for (auto& outline : o->rest_outlines()) s.outlines0.push_back(std::move(outline));
    }
  if (const Skeleton<D>* sk = sim.skeleton()) {
    std::vector<char> in(mesh.n_elements(), 0);
    for (int b = 0; b < sk->n_bones(); ++b) {
      const BoneSpec<D>& spec = sk->spec(b);
      for (int e : spec.elements) in[e] = 1;
      BoneSnapshot<D> bs;
      bs.name = spec.name;
      bs.elements = spec.elements;
      bs.vertices = sk->vertices(b);
      bs.facets = bone_facets(mesh, spec, in);
      for (int e : spec.elements) in[e] = 0;
      bs.joint = name<D>(spec.joint.type);
      bs.pivot = sk->pivot(b);
      bs.axis = sk->hinge_axis(b);
      bs.R = sk->R(b);
      bs.t = sk->t(b);
      bs.pivot0 = bs.R.transpose() * (bs.pivot - bs.t); // the bone's own point at rest
      bs.axis0 = bs.R.transpose() * bs.axis;
      bs.parent = spec.parent;
      s.bones.push_back(std::move(bs));
    }
  }
  return s;
}

template Snapshot<2> snapshot(const Simulation<2>&, const std::string&);
template Snapshot<3> snapshot(const Simulation<3>&, const std::string&);

} // namespace actspline
