#include "core/snapshot.hpp"

namespace actspline {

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
    if (const auto* o = dynamic_cast<const HasOutlines<D>*>(f.get()))
      for (auto& outline : o->outlines()) s.outlines.push_back(std::move(outline));
  return s;
}

template Snapshot<2> snapshot(const Simulation<2>&, const std::string&);
template Snapshot<3> snapshot(const Simulation<3>&, const std::string&);

} // namespace actspline
