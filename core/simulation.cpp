#include "core/simulation.hpp"

#include <Eigen/Geometry>

#include <chrono>
#include <cmath>
#include <sstream>

namespace actspline {

namespace {

using Clock = std::chrono::steady_clock;

// Attributes wall time to the innermost running stage: entering a nested stage pauses the outer
// one, so the stage times add up to the step time without double counting.
template <class Timing> class StageScope {
public:
  StageScope(Timing& t, int& current, Clock::time_point& since, int stage)
      : t_(t), current_(current), since_(since), prev_(current) {
    switch_to(stage);
    ++t_.calls[stage];
  }
  ~StageScope() { switch_to(prev_); }

private:
  void switch_to(int s) {
    const auto now = Clock::now();
    if (current_ >= 0) t_.seconds[current_] += std::chrono::duration<double>(now - since_).count();
    since_ = now;
    current_ = s;
  }
  Timing& t_;
  int& current_;
  Clock::time_point& since_;
  int prev_;
};

thread_local int g_stage = -1;
thread_local Clock::time_point g_since;

template <int D> Eigen::Map<Eigen::VectorXd> flat(typename Simplex<D>::Points& X) {
  return {X.data(), X.size()};
}
template <int D> Eigen::Map<const Eigen::VectorXd> flat(const typename Simplex<D>::Points& X) {
  return {X.data(), X.size()};
}

} // namespace

#define ACTSPLINE_STAGE(name) StageScope<Timing> stage_scope_##name(timing_, g_stage, g_since, name)

template <int D>
Simulation<D>::Simulation(std::shared_ptr<const Mesh<D>> mesh, SimulationSpec<D> spec)
    : mesh_(std::move(mesh)), spec_(std::move(spec)), elastic_(*mesh_, spec_.material) {
  const int nv = mesh_->n_vertices();
  if (!(spec_.dt > 0)) throw Error("dt must be > 0");
  x_ = mesh_->rest();
  v_.setZero(D, nv);
  pinned_vertex_.assign(nv, 0);
  for (int p : spec_.pinned) {
    if (p < 0 || p >= nv)
      throw Error("pinned vertex " + std::to_string(p) + " does not exist (the mesh has " +
                  std::to_string(nv) + " vertices)");
    pinned_vertex_[p] = 1;
  }
  fixed_dof_.assign(size_t(D) * nv, 0);
  for (int j = 0; j < nv; ++j)
    for (int d = 0; d < D; ++d) fixed_dof_[D * j + d] = pinned_vertex_[j];
  mass_dof_ = elastic_.masses().replicate(1, D).transpose().reshaped();
  if (spec_.loads.cols() == 0)
    loads_.setZero(D, nv);
  else if (spec_.loads.cols() != nv)
    throw Error("loads must give one force per vertex");
  else
    loads_ = spec_.loads;
  gravity_force_ = spec_.gravity * elastic_.masses().transpose();
  has_external_ = loads_.squaredNorm() > 0 || spec_.gravity.squaredNorm() > 0;
  damping_ = spec_.material.rayleigh_mass > 0 || spec_.material.rayleigh_stiffness > 0;

  // Stage (a): bind every spline once, on the rest mesh.
  if (!spec_.splines.empty()) {
    const SpatialGrid<D> grid(*mesh_);
    for (int index = 0; index < int(spec_.splines.size()); ++index) try {
        const auto& ss = spec_.splines[index];
        SplineState st;
        st.name = ss.name;
        st.binding = bind(*mesh_, grid, ss.points, ss.bind, ss.name);
        const auto& l0 = st.binding.l0;
        const Eigen::Index n = l0.size();
        st.coef.l0 = l0;
        if (ss.raw) {
          st.coef.k.setConstant(n, ss.k);
          st.coef.c.setConstant(n, ss.c);
        } else {
          st.coef.k = ss.kappa * l0.cwiseInverse();
          st.coef.c = ss.eta * l0.cwiseInverse();
        }
        st.damped = st.coef.c.maxCoeff() > 0;
        st.off_when_inactive = ss.inactive == SplineSpec<D>::Inactive::Off;
        st.activation = ss.activation;
        st.control = ss.control;
        auto check_size = [&](const Eigen::VectorXd& a, const char* what) {
          if (a.size() != 1 && a.size() != n)
            throw Error(ss.name + ": " + what + " has " + std::to_string(a.size()) +
                        " values; give 1 or one per segment (" + std::to_string(n) + ")");
        };
        if (st.activation.kind == Activation::Kind::Constant)
          check_size(st.activation.alpha, "alpha");
        for (auto& k : st.activation.keys) check_size(k.alpha, "keyframe alpha");
        if (st.activation.kind == Activation::Kind::Keyframes && st.activation.keys.empty())
          throw Error(ss.name + ": keyframes need at least one key");
        st.s_mid.resize(n);
        double s = 0;
        for (Eigen::Index i = 0; i < n; ++i) st.s_mid[i] = s + 0.5 * l0[i], s += l0[i];
        st.activation.evaluate(0.0, st.s_mid, st.alpha);
        st.binding.B.apply(x_, st.p);
        st.vp.setZero(D, n + 1);
        st.f.setZero(D, n + 1);
        splines_.push_back(std::move(st));
      } catch (const SplineError&) {
        throw;
      } catch (const Error& e) {
        throw SplineError(index, e.what());
      }
  }
  // The spline Jacobian W^T H B is unsymmetric when W != B; it enters static solves always and
  // implicit steps when implicit_splines is on.
  const bool splines_in_matrix =
      spec_.integrator == Integrator::Static ||
      (spec_.integrator == Integrator::ImplicitEuler && spec_.implicit_splines);
  for (const auto& s : splines_)
    use_lu_ = use_lu_ || (splines_in_matrix && !s.binding.same_operator);

  // Energy guard: the scale of what this scene can supply (see SimulationSpec::energy_limit).
  const double size = (mesh_->upper() - mesh_->lower()).norm();
  work_scale_ = (loads_ + gravity_force_).colwise().norm().sum() * size;
  energy0_ = spline_energy();
  x_checked_ = x_;
  v_checked_ = v_;
}

template <int D> void Simulation<D>::set_alpha(int s, const Eigen::VectorXd& alpha) {
  if (s < 0 || s >= int(splines_.size()))
    throw Error("set_alpha: spline " + std::to_string(s) + " does not exist");
  auto& sp = splines_[s];
  const Eigen::Index n = sp.coef.l0.size();
  if (alpha.size() != 1 && alpha.size() != n)
    throw SplineError(s, sp.name + ": alpha has " + std::to_string(alpha.size()) +
                             " values; give 1 or one per segment (" + std::to_string(n) + ")");
  if (!alpha.allFinite() || alpha.minCoeff() <= 0)
    throw SplineError(s, sp.name + ": alpha must be finite and > 0");
  sp.activation.kind = Activation::Kind::External;
  if (alpha.size() == 1)
    sp.alpha.setConstant(n, alpha[0]);
  else
    sp.alpha = alpha;
}

template <int D> void Simulation<D>::add_force_field(std::shared_ptr<ForceField<D>> field) {
  if (!field) throw Error("add_force_field: null field");
  fields_.push_back(std::move(field));
  // What the field holds at the start (a prop thrown at the body) is initial energy too.
  const double E = total_energy();
  if (std::isfinite(E)) energy0_ = std::max(energy0_, E);
  fields_.back()->checkpoint();
  field_K_.assign(x_.cols(), S::Mat::Zero());
  field_C_.assign(x_.cols(), S::Mat::Zero());
}

template <int D> typename ForceField<D>::StepInfo Simulation<D>::step_info(bool implicit) const {
  return {*mesh_, elastic_, t_, spec_.dt, implicit};
}

template <int D> void Simulation<D>::set_state(const Points& x, const Points& v) {
  if (x.cols() != x_.cols() || v.cols() != v_.cols()) throw Error("set_state: wrong size");
  x_ = x;
  v_ = v;
  x_checked_ = x_, v_checked_ = v_, t_checked_ = t_, steps_checked_ = steps_;
  factor_valid_ = factor_valid_ && elastic_.is_linear();
  // The energy guard's "initial energy" includes a state given here (a body released squashed
  // or moving would otherwise trip the automatic bound at once).
  const double E = total_energy();
  if (std::isfinite(E)) energy0_ = std::max(energy0_, E);
  for (const auto& f : fields_) f->checkpoint(); // the guard's rollback point, with x_checked_
}

template <int D>
void Simulation<D>::compute_spline_forces(const Points& x, const Points& v, double t, Points& F) {
  for (auto& s : splines_) {
    if (!s.activation.constant_in_time()) {
      ACTSPLINE_STAGE(kActivation);
      s.activation.evaluate(t, s.s_mid, s.alpha);
    }
    // DESIGN.md §3: a relaxed muscle (alpha = 1, no damping) declared `off` costs nothing.
    s.active = !(s.off_when_inactive && !s.damped && (s.alpha.array() == 1.0).all());
    if (!s.active) {
      s.f.setZero(D, s.coef.l0.size() + 1);
      continue;
    }
    {
      ACTSPLINE_STAGE(kSplineForces);
      // The spline moves with the mesh: p = B x, v_p = B v.
      if (s.damped)
        s.binding.positions(x, s.p, v, s.vp);
      else
        s.binding.positions(x, s.p);
      spline_forces<D>(s.p, s.vp, s.coef, s.alpha, s.damped, s.f);
    }
    {
      ACTSPLINE_STAGE(kTransfer);
      s.binding.add_forces(s.f, F); // F_act = W^T f (eq. 7)
    }
  }
}

template <int D>
void Simulation<D>::total_force(const Points& x, const Points& v, double t, Points& F) {
  F = loads_;
  if (spec_.gravity.squaredNorm() > 0) F += gravity_force_;
  compute_spline_forces(x, v, t, F);
  if (!fields_.empty()) {
    ACTSPLINE_STAGE(kExternal);
    for (const auto& f : fields_) f->add_forces(x, v, F);
  }
  elastic_.add_forces(x, F);
  if (damping_) {
    const auto& m = spec_.material;
    if (m.rayleigh_mass > 0) F -= m.rayleigh_mass * v * elastic_.masses().asDiagonal();
    if (m.rayleigh_stiffness > 0) elastic_.add_stiffness_product(x, v, m.rayleigh_stiffness, F);
  }
}

template <int D>
std::pair<const RowOperator<D>&, const RowOperator<D>&>
Simulation<D>::jacobian_operators(const SplineState& s) const {
  // Static solves keep the exact Jacobian: Newton's quadratic convergence is what they are for.
  if (spec_.integrator == Integrator::ImplicitEuler &&
      spec_.spline_jacobian == SimulationSpec<D>::SplineJacobian::Local)
    return {s.binding.E, s.binding.E};
  return {s.binding.W, s.binding.B};
}

template <int D> void Simulation<D>::build_spline_slots() {
  // The spline springs couple every vertex that receives a segment's force (rows i, i+1 of W)
  // with every vertex that moves its end points (rows i, i+1 of B).
  std::vector<std::pair<int, int>> couplings;
  for (const auto& s : splines_) {
    const auto& [W, B] = jacobian_operators(s);
    for (int i = 0; i + 1 < B.rows(); ++i)
      for (int r = i; r <= i + 1; ++r)
        for (int a = W.offset[r]; a < W.offset[r + 1]; ++a)
          for (int c = i; c <= i + 1; ++c)
            for (int b = B.offset[c]; b < B.offset[c + 1]; ++b)
              couplings.emplace_back(W.vertex[a], B.vertex[b]);
  }
  A_ = std::make_unique<SystemMatrix<D>>(*mesh_, couplings);
  spline_slots_.clear();
  for (const auto& s : splines_) {
    SplineSlots sl;
    const auto& [W, B] = jacobian_operators(s);
    for (int i = 0; i + 1 < B.rows(); ++i) {
      for (int r = i; r <= i + 1; ++r)
        for (int a = W.offset[r]; a < W.offset[r + 1]; ++a)
          for (int c = i; c <= i + 1; ++c)
            for (int b = B.offset[c]; b < B.offset[c + 1]; ++b) {
              const int j = W.vertex[a], k = B.vertex[b];
              sl.coef.push_back(0.5 * W.weight[a] * B.weight[b] * (r == c ? 1.0 : -1.0));
              for (int p = 0; p < D; ++p)
                for (int q = 0; q < D; ++q) sl.slot.push_back(A_->index(D * j + p, D * k + q));
              for (int p = 0; p < D; ++p)
                for (int q = 0; q < D; ++q) sl.slot.push_back(A_->index(D * k + q, D * j + p));
            }
      sl.offset.push_back(int(sl.coef.size()));
    }
    spline_slots_.push_back(std::move(sl));
  }
}

template <int D>
void Simulation<D>::add_spline_stiffness_product(const Points& x, const Points& v, double scale,
                                                 Points& F) const {
  // F -= scale L^T H R v, with (L, R) the operators of the matrix's spline term.
  Points p, pv, q;
  for (const auto& s : splines_) {
    if (!s.active) continue;
    const auto& [L, R] = jacobian_operators(s);
    s.binding.B.apply(x, p);
    R.apply(v, pv);
    q.setZero(D, p.cols());
    for (int i = 0; i + 1 < int(p.cols()); ++i) {
      const Vec g =
          segment_hessian<D>(p.col(i + 1) - p.col(i), s.coef.l0[i], s.coef.k[i], s.alpha[i]) *
          (pv.col(i + 1) - pv.col(i));
      q.col(i + 1) += g;
      q.col(i) -= g;
    }
    q *= -scale;
    L.add_transpose(q, F);
  }
}

template <int D>
void Simulation<D>::assemble(const Points& x, double mass_scale, double elastic_scale,
                             double spline_k, double spline_c, bool with_splines, double field_k,
                             double field_c) {
  if (!A_) build_spline_slots();
  A_->set_zero();
  for (int e = 0; e < mesh_->n_elements(); ++e)
    A_->add_element(e, elastic_.element_stiffness(e, x), elastic_scale);
  A_->add_diagonal(mass_scale * mass_dof_);
  if (with_splines) {
    // Spline springs: -dF_act/dx = W^T H B (H the PSD-projected segment Hessians). Symmetric
    // when B = W (LDLT); otherwise the exact unsymmetric Jacobian goes to a sparse LU.
    Points p;
    for (size_t si = 0; si < splines_.size(); ++si) {
      const auto& s = splines_[si];
      if (!s.active) continue;
      const auto& sl = spline_slots_[si];
      s.binding.B.apply(x, p); // the segment geometry is always that of the true spline
      for (int i = 0; i + 1 < int(p.cols()); ++i) {
        const Vec d = p.col(i + 1) - p.col(i);
        typename S::Mat H = spline_k * segment_hessian<D>(d, s.coef.l0[i], s.coef.k[i], s.alpha[i]);
        if (s.damped && spline_c != 0) H += spline_c * segment_damping<D>(d, s.coef.c[i]);
        for (int e = sl.offset[i]; e < sl.offset[i + 1]; ++e) {
          const int* slot = &sl.slot[size_t(e) * 2 * D * D];
          if (use_lu_)
            for (int pq = 0; pq < D * D; ++pq)
              A_->add_at(slot[pq], 2 * sl.coef[e] * H(pq / D, pq % D));
          else
            for (int pq = 0; pq < D * D; ++pq) {
              const double v = sl.coef[e] * H(pq / D, pq % D);
              A_->add_at(slot[pq], v);
              A_->add_at(slot[D * D + pq], v);
            }
        }
      }
    }
  }
  if (field_jacobians_)
    for (int j = 0; j < int(x.cols()); ++j) {
      if (field_k != 0) A_->add_vertex_block(j, field_K_[j], field_k);
      if (field_c != 0) A_->add_vertex_block(j, field_C_[j], field_c);
    }
  A_->eliminate(fixed_dof_);
}

template <int D>
void Simulation<D>::add_field_stiffness_product(const Points& v, double scale, Points& F) const {
  if (!field_jacobians_) return;
  for (int j = 0; j < int(v.cols()); ++j) F.col(j) -= scale * (field_K_[j] * v.col(j));
}

template <int D> void Simulation<D>::factorize() {
  if (!pattern_analyzed_) {
    if (use_lu_)
      lu_->analyzePattern(A_->matrix());
    else
      ldlt_->analyzePattern(A_->matrix());
    pattern_analyzed_ = true;
  }
  bool ok;
  if (use_lu_) {
    lu_->factorize(A_->matrix());
    ok = lu_->info() == Eigen::Success;
  } else {
    ldlt_->factorize(A_->matrix());
    ok = ldlt_->info() == Eigen::Success;
  }
  ++timing_.factorizations;
  if (!ok) {
    std::ostringstream os;
    os << "step " << steps_ << ": the implicit system matrix could not be factorised";
    throw NumericalError(os.str());
  }
  factor_valid_ = true;
}

template <int D> void Simulation<D>::flatten_solve(const Points& rhs, Points& out) {
  Points r = rhs;
  for (int j = 0; j < int(r.cols()); ++j)
    if (pinned_vertex_[j]) r.col(j).setZero();
  out.resize(D, r.cols());
  if (use_lu_)
    flat<D>(out) = lu_->solve(flat<D>(r));
  else
    flat<D>(out) = ldlt_->solve(flat<D>(r));
  ++timing_.solves;
}

template <int D> void Simulation<D>::step_symplectic() {
  ACTSPLINE_STAGE(kIntegrate); // elastic forces and the update; spline stages nest inside
  const double h = spec_.dt;
  Points F;
  total_force(x_, v_, t_, F);
  v_ += h * F * elastic_.masses().cwiseInverse().asDiagonal();
  for (int j = 0; j < int(v_.cols()); ++j)
    if (pinned_vertex_[j]) v_.col(j).setZero();
  x_ += h * v_;
}

template <int D> void Simulation<D>::step_implicit() {
  ACTSPLINE_STAGE(kIntegrate);
  const double h = spec_.dt, t1 = t_ + h;
  const auto& m = spec_.material;
  // (M + h C + h^2 K) dv = h (f - h K v), with C = a_M M + b_K K.
  const double mass_scale = 1 + h * m.rayleigh_mass, stiff_scale = h * m.rayleigh_stiffness + h * h;
  bool any_active = false;
  for (const auto& s : splines_) any_active = any_active || s.active;
  const bool with_splines = spec_.implicit_splines && any_active;
  auto update_matrix = [&](const Points& x) {
    // The matrix M + h C + h^2 K of a linear material at a fixed dt never changes: reuse its
    // factor while nothing else (spline springs, force-field blocks) entered it.
    const bool plain = elastic_.is_linear() && !with_splines && !field_jacobians_;
    if (plain && factor_valid_ && factor_plain_ && factor_dt_ == h) return;
    assemble(x, mass_scale, stiff_scale, h * h, h, with_splines, h * h, h);
    factorize();
    factor_dt_ = h;
    factor_plain_ = plain;
  };
  Points F, rhs, dv;
  total_force(x_, v_, t1, F);
  rhs = F;
  elastic_.add_stiffness_product(x_, v_, h, rhs); // f - h K v, K the same stiffness as in A:
  if (with_splines) add_spline_stiffness_product(x_, v_, h, rhs); // elastic + spline springs
  add_field_stiffness_product(v_, h, rhs);                        // + force-field blocks
  update_matrix(x_);
  flatten_solve(h * rhs, dv);
  Points v1 = v_ + dv;
  ++timing_.newton_iterations;
  // Further Newton steps on r(v1) = M (v1 - v) - h f(x + h v1, v1).
  const double ref = h * F.norm() + 1e-300;
  Points g, gt;
  auto residual = [&](const Points& vt, Points& out) {
    total_force(x_ + h * vt, vt, t1, F);
    out = (vt - v_) * elastic_.masses().asDiagonal() - h * F;
    for (int j = 0; j < int(out.cols()); ++j)
      if (pinned_vertex_[j]) out.col(j).setZero();
    return out.norm();
  };
  // Line search: from `from` (residual norm r) along dv, keep the first of s = 1, 1/2, ... 1/128
  // whose residual is smaller (or the last); v1, g and r become the accepted point.
  bool have_g = false;
  double r = 0;
  auto search = [&](const Points& from, const Points& step) {
    double s = 1, rt = 0;
    for (int ls = 0;; ++ls) {
      rt = residual(from + s * step, gt);
      if (rt < r || ls == 7) break;
      s *= 0.5;
    }
    v1 = from + s * step, g = gt, r = rt, have_g = true;
  };
  if (spec_.newton_line_search) {
    r = residual(v_, g); // the residual at v1 = v, where the linearised first step starts
    search(v_, dv);
  }
  for (int it = 1; it < spec_.newton_iterations; ++it) {
    if (!have_g) r = residual(v1, g);
    if (r <= spec_.newton_tolerance * ref) break;
    update_matrix(x_ + h * v1);
    flatten_solve(-g, dv);
    ++timing_.newton_iterations;
    have_g = false;
    if (spec_.newton_line_search)
      search(Points(v1), dv);
    else
      v1 += dv;
  }
  v_ = v1;
  x_ += h * v_;
}

template <int D> void Simulation<D>::step_static() {
  ACTSPLINE_STAGE(kIntegrate);
  const double t1 = t_ + spec_.dt;
  // Newton on f(x) = 0 with the (warped) stiffness plus a tiny mass shift mu M that keeps the
  // matrix definite for free bodies; self-equilibrated spline forces have no component along the
  // rigid modes, so the shift does not move the solution.
  const double mu = 1e-10 * elastic_.element_stiffness(0, x_).diagonal().mean() /
                    (elastic_.masses().mean() + 1e-300);
  const Points zero = Points::Zero(D, x_.cols());
  Points F, dx, trial, Ft;
  auto free_norm = [&](Points G) {
    for (int j = 0; j < int(G.cols()); ++j)
      if (pinned_vertex_[j]) G.col(j).setZero();
    return G.norm();
  };
  total_force(x_, zero, t1, F);
  double r = free_norm(F);
  for (int it = 0; it < spec_.static_iterations; ++it) {
    // Converged when the residual is small against the applied forces (their W^T f is current).
    Points applied = loads_ + activation_forces();
    if (spec_.gravity.squaredNorm() > 0) applied += gravity_force_;
    const double ref = applied.norm() + 1e-12 * mesh_->mean_edge_length() * spec_.material.youngs;
    if (r <= spec_.newton_tolerance * ref) break;
    assemble(x_, mu, 1.0, 1.0, 0.0, true, 1.0, 0.0);
    factorize();
    flatten_solve(F, dx);
    ++timing_.newton_iterations;
    // Backtracking on the residual norm.
    double s = 1.0;
    for (int ls = 0; ls < 12; ++ls, s *= 0.5) {
      trial = x_ + s * dx;
      total_force(trial, zero, t1, Ft);
      if (free_norm(Ft) < r || ls == 11) break;
    }
    x_ = trial;
    F = Ft;
    r = free_norm(F);
  }
  v_.setZero();
}

template <int D> void Simulation<D>::check(const char* stage, const Points& x_good) const {
  // A diverging explicit step can grow for a long time before it overflows: a vertex farther
  // than 100 body sizes from its rest position counts as diverged too.
  // One pass over x and v (this runs every step): NaN fails every comparison, so a NaN in x
  // fails the distance test and v - v == 0 holds only for finite v.
  const double bound = 100 * (mesh_->upper() - mesh_->lower()).norm();
  const double *x = x_.data(), *r = mesh_->rest().data(), *v = v_.data();
  bool ok = true;
  for (Eigen::Index k = 0; k < x_.size(); ++k)
    ok &= (std::abs(x[k] - r[k]) <= bound) & (v[k] - v[k] == 0);
  if (ok) return;
  const bool finite = x_.allFinite() && v_.allFinite();
  std::ostringstream os;
  os << "step " << steps_ + 1 << " (t = " << t_ + spec_.dt << " s): stage " << stage
     << (finite ? " moved a vertex more than 100 body sizes (diverging)"
                : " produced a non-finite state");
  fail(os.str(), finite ? x_ : x_good);
}

template <int D> void Simulation<D>::fail(const std::string& what, const Points& x_diag) const {
  // Name the worst element (of the bad state if it is finite, else of the last good one) and
  // the most strained segment: where to look first.
  std::ostringstream os;
  os << what;
  const auto [e, det] = elastic_.worst_element(x_diag);
  os << "; smallest det F " << det << " in element " << e;
  double worst = 0;
  std::string where;
  for (const auto& s : splines_)
    for (Eigen::Index i = 0; i < s.coef.l0.size(); ++i) {
      const double l = (s.p.col(i + 1) - s.p.col(i)).norm();
      const double strain = std::abs(l / s.coef.l0[i] - 1);
      if (!(strain <= worst)) worst = strain, where = s.name + " segment " + std::to_string(i);
    }
  if (!where.empty()) os << "; largest spline strain " << worst << " in " << where;
  os << " (try a smaller dt or the implicit integrator)";
  throw NumericalError(os.str());
}

template <int D> void Simulation<D>::step() {
  x_good_ = x_, v_good_ = v_; // the state to restore if the step fails (storage reused)
  const Points& x_good = x_good_;
  const Points& v_good = v_good_;
  const bool implicit = spec_.integrator != Integrator::SymplecticEuler;
  try {
    if (!fields_.empty()) {
      ACTSPLINE_STAGE(kExternal);
      const auto info = step_info(implicit);
      for (const auto& f : fields_) f->begin_step(info, x_, v_);
      field_jacobians_ = false;
      if (implicit) {
        std::fill(field_K_.begin(), field_K_.end(), S::Mat::Zero());
        std::fill(field_C_.begin(), field_C_.end(), S::Mat::Zero());
        for (const auto& f : fields_)
          field_jacobians_ =
              f->add_vertex_jacobians(x_, v_, field_K_, field_C_) || field_jacobians_;
      }
    }
    switch (spec_.integrator) {
    case Integrator::SymplecticEuler:
      step_symplectic();
      break;
    case Integrator::ImplicitEuler:
      step_implicit();
      break;
    case Integrator::Static:
      step_static();
      break;
    }
    {
      ACTSPLINE_STAGE(kGuard);
      check("integrate", x_good);
    }
    if (!fields_.empty()) {
      ACTSPLINE_STAGE(kExternal);
      const auto info = step_info(implicit);
      for (const auto& f : fields_) f->end_step(info, x_good, v_good, x_, v_);
    }
  } catch (const NumericalError&) {
    x_ = x_good;
    v_ = v_good;
    throw;
  }
  t_ += spec_.dt;
  ++steps_;
  for (auto& s : splines_) s.inactive_steps += !s.active;
  if (spec_.energy_limit >= 0 && spec_.guard_every > 0 && steps_ % spec_.guard_every == 0) {
    ACTSPLINE_STAGE(kGuard);
    check_energy();
  }
}

template <int D> double Simulation<D>::energy_limit() const {
  if (spec_.energy_limit > 0) return spec_.energy_limit;
  return 1e3 * (energy0_ + capacity_max_ + work_scale_) + 1e-300;
}

template <int D> void Simulation<D>::check_energy() {
  // What the splines can store at their current activation: the most work they can do on a
  // body that starts at rest. The bound follows the largest activation seen so far.
  double capacity = 0;
  for (const auto& s : splines_)
    if (s.active)
      capacity +=
          0.5 * (s.coef.k.array() * ((1 - s.alpha.array()) * s.coef.l0.array()).square()).sum();
  capacity_max_ = std::max(capacity_max_, capacity);
  ++timing_.guard_checks;
  const double E = total_energy();
  const double limit = energy_limit();
  if (std::isfinite(E) && E <= limit) {
    x_checked_ = x_, v_checked_ = v_, t_checked_ = t_, steps_checked_ = steps_;
    for (const auto& f : fields_) f->checkpoint();
    return;
  }
  std::ostringstream os;
  os << "step " << steps_ << " (t = " << t_ << " s): stage guard: energy " << E
     << " J exceeds the bound " << limit << " J (growing without a source)";
  const Points x_bad = x_;
  // Keep the last state that passed the guard: that is what a failed run writes to disk.
  x_ = x_checked_, v_ = v_checked_, t_ = t_checked_, steps_ = steps_checked_;
  for (const auto& f : fields_) f->restore();
  fail(os.str(), x_bad.allFinite() ? x_bad : x_);
}

template <int D> typename Simulation<D>::Points Simulation<D>::spline_points(int s) const {
  Points p;
  splines_[s].binding.B.apply(x_, p);
  return p;
}

template <int D>
void Simulation<D>::current_spline_forces(int i, Points& p, Points& f,
                                          Eigen::VectorXd& alpha) const {
  const auto& s = splines_.at(i);
  Points vp;
  s.binding.positions(x_, p, v_, vp);
  if (s.activation.kind == Activation::Kind::External)
    alpha = s.alpha; // set by a controller: what the last step used
  else
    s.activation.evaluate(t_, s.s_mid, alpha);
  if (s.off_when_inactive && !s.damped && (alpha.array() == 1.0).all())
    f.setZero(D, p.cols()); // a relaxed muscle declared off exerts no force
  else
    spline_forces<D>(p, vp, s.coef, alpha, s.damped, f);
}

template <int D> typename Simulation<D>::Points Simulation<D>::activation_forces() const {
  Points F = Points::Zero(D, x_.cols());
  for (const auto& s : splines_) s.binding.W.add_transpose(s.f, F);
  return F;
}

template <int D> double Simulation<D>::total_energy() const {
  double E = kinetic_energy() + elastic_energy() + spline_energy();
  for (const auto& f : fields_) E += f->energy(x_);
  return E;
}

template <int D> double Simulation<D>::kinetic_energy() const {
  return 0.5 * v_.colwise().squaredNorm().dot(elastic_.masses().transpose());
}

template <int D> double Simulation<D>::spline_energy() const {
  double E = 0;
  for (int s = 0; s < int(splines_.size()); ++s)
    E += actspline::spline_energy<D>(spline_points(s), splines_[s].coef, splines_[s].alpha);
  return E;
}

template <int D> typename Simulation<D>::Vec Simulation<D>::linear_momentum() const {
  return v_ * elastic_.masses();
}

template <int D> Eigen::VectorXd Simulation<D>::angular_momentum() const {
  const auto& m = elastic_.masses();
  if constexpr (D == 2) {
    double L = 0;
    for (int j = 0; j < int(x_.cols()); ++j)
      L += m[j] * (x_(0, j) * v_(1, j) - x_(1, j) * v_(0, j));
    return Eigen::VectorXd::Constant(1, L);
  } else {
    Eigen::Vector3d L = Eigen::Vector3d::Zero();
    for (int j = 0; j < int(x_.cols()); ++j)
      L += m[j] * Eigen::Vector3d(x_.col(j)).cross(Eigen::Vector3d(v_.col(j)));
    return L;
  }
}

template <int D> double Simulation<D>::max_displacement() const {
  return (x_ - mesh_->rest()).colwise().norm().maxCoeff();
}

template <int D> int Simulation<D>::inverted_elements() const {
  int n = 0;
  for (int e = 0; e < mesh_->n_elements(); ++e) n += elastic_.det_F(e, x_) <= 0;
  return n;
}

template <int D> double Simulation<D>::spline_length(int s) const {
  const Points p = spline_points(s);
  double L = 0;
  for (int i = 0; i + 1 < int(p.cols()); ++i) L += (p.col(i + 1) - p.col(i)).norm();
  return L;
}

template <int D> std::vector<std::pair<std::string, std::string>> Simulation<D>::skipped() const {
  std::vector<std::pair<std::string, std::string>> s;
  if (splines_.empty()) {
    s.emplace_back("spline_forces", "the scene has no splines");
    s.emplace_back("transfer", "the scene has no splines");
  }
  bool any_varying = false, any_damped = false, any_external = false;
  for (const auto& sp : splines_) {
    any_varying = any_varying || !sp.activation.constant_in_time();
    any_damped = any_damped || sp.damped;
    any_external = any_external || sp.activation.kind == Activation::Kind::External;
  }
  if (!splines_.empty() && !any_varying && !any_external)
    s.emplace_back("activation", "alpha is constant in time: evaluated once at bind time");
  for (const auto& sp : splines_)
    if (sp.inactive_steps > 0) {
      std::ostringstream os;
      os << "spline " << sp.name << " was inactive (alpha = 1, off when inactive) in "
         << sp.inactive_steps << " of " << steps_ << " steps: no forces, transfer or matrix work";
      s.emplace_back("inactive_spline", os.str());
    }
  if (!splines_.empty() && !any_damped)
    s.emplace_back("spline_damping",
                   "eta = 0 for every spline: spline-point velocities not computed");
  if (!damping_) s.emplace_back("rayleigh_damping", "a_M = b_K = 0");
  if (!has_external_) s.emplace_back("external_forces", "no gravity and no loads");
  if (fields_.empty()) s.emplace_back("force_fields", "no ground friction and no contact");
  if (spec_.integrator == Integrator::ImplicitEuler && elastic_.is_linear() &&
      (splines_.empty() || !spec_.implicit_splines)) {
    std::ostringstream os;
    os << "linear material at fixed dt: the matrix was factorised " << timing_.factorizations
       << " time(s) for " << timing_.solves << " solve(s)";
    s.emplace_back("refactorisation", os.str());
  }
  return s;
}

template class Simulation<2>;
template class Simulation<3>;

} // namespace actspline
