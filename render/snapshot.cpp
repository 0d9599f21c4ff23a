#include "render/snapshot.hpp"

namespace actspline::render {

Snapshot snapshot(const Simulation<2>& sim, const std::string& scene_name) {
  Snapshot s;
  const Mesh<2>& mesh = sim.mesh();
  s.scene = scene_name;
  s.time = sim.time();
  s.steps = sim.steps();
  s.X0 = mesh.rest();
  s.x = sim.x();
  s.T = mesh.elements();
  for (const auto& e : mesh.boundary_facets()) s.boundary.push_back({e[0], e[1]});
  s.mean_edge = mesh.mean_edge_length();
  s.F_act = Points2::Zero(2, s.x.cols());
  for (const auto& st : sim.splines()) {
    SplineSnapshot sp;
    sp.name = st.name;
    sp.p0 = st.binding.p0;
    Points2 vp;
    st.binding.B.apply(sim.x(), sp.p);
    st.binding.B.apply(sim.v(), vp);
    if (st.activation.kind == Activation::Kind::External)
      sp.alpha = st.alpha; // set by a controller: what the last step used
    else
      st.activation.evaluate(sim.time(), st.s_mid, sp.alpha);
    if (st.off_when_inactive && !st.damped && (sp.alpha.array() == 1.0).all())
      sp.f.setZero(2, sp.p.cols()); // a relaxed muscle declared off exerts no force
    else
      spline_forces<2>(sp.p, vp, st.coef, sp.alpha, st.damped, sp.f);
    for (const auto& pb : st.binding.points) sp.element.push_back(pb.element);
    sp.W = st.binding.W;
    sp.scheme = st.binding.scheme;
    sp.radius = st.binding.radius;
    sp.fallbacks = st.binding.fallbacks();
    st.binding.W.add_transpose(sp.f, s.F_act);
    s.splines.push_back(std::move(sp));
  }
  s.energy_density = sim.elasticity().energy_density(sim.x());
  for (const auto& f : sim.force_fields())
    if (const auto* o = dynamic_cast<const HasOutlines<2>*>(f.get()))
      for (auto& outline : o->outlines()) s.outlines.push_back(std::move(outline));
  return s;
}

} // namespace actspline::render
