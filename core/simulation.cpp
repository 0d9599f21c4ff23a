#include "core/simulation.hpp"

#include <Eigen/Geometry>

#include <omp.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <unordered_map>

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

// OpenMP (our element loops) with n threads; idle OpenMP threads otherwise spin on every core
// between parallel regions. The BLAS of CHOLMOD's supernodal factorisation stays on one thread:
// OpenBLAS splits its blocks by the thread count, which would make results depend on it (the
// 1-thread and 2-thread runs of tests/test_alloc.cpp differed in 766 of 768 coordinates).
void set_threads(int n) {
  omp_set_num_threads(n);
  LinearSolver::set_blas_threads(1);
}

thread_local int g_stage = -1;
thread_local Clock::time_point g_since;

} // namespace

#define ACTSPLINE_STAGE(name) StageScope<Timing> stage_scope_##name(timing_, g_stage, g_since, name)

template <int D>
Simulation<D>::Simulation(std::shared_ptr<const Mesh<D>> mesh, SimulationSpec<D> spec)
    : mesh_(std::move(mesh)), spec_(std::move(spec)), elastic_(*mesh_, spec_.material) {
  const int nv = mesh_->n_vertices();
  if (!(spec_.dt > 0)) throw Error("dt must be > 0");
  if (spec_.threads < 1) throw Error("threads must be >= 1");
  // (BDF2 extrapolates vertex positions; bone vertices follow their joints instead.)
  if (spec_.integrator == Integrator::BDF2 && !spec_.bones.empty())
    throw Error("the bdf2 integrator does not support bones yet: use implicit-euler");
  set_threads(spec_.threads);
  x_ = mesh_->rest();
  v_.setZero(D, nv);
  pinned_vertex_.assign(nv, 0);
  for (int p : spec_.pinned) {
    if (p < 0 || p >= nv)
      throw Error("pinned vertex " + std::to_string(p) + " does not exist (the mesh has " +
                  std::to_string(nv) + " vertices)");
    pinned_vertex_[p] = 1;
  }
  mass_ = elastic_.masses();
  if (!spec_.bones.empty()) {
    skeleton_ = std::make_unique<Skeleton<D>>(*mesh_, elastic_.weights(), spec_.bones);
    // A bone's own elements are in its rigid body (at the bone's density): their share of the
    // lumped masses goes. What remains at bone vertices is the tissue around them.
    const auto& T = mesh_->elements();
    const double rho = spec_.material.density;
    for (int e = 0; e < mesh_->n_elements(); ++e)
      if (skeleton_->bone_element()[e])
        for (int k = 0; k <= D; ++k) mass_[T(k, e)] -= rho * elastic_.weight(e) / (D + 1);
    for (int j = 0; j < nv; ++j)
      if (mass_[j] < 1e-12 * elastic_.masses()[j]) mass_[j] = 0;
    bone_vel_.assign(skeleton_->n_bones(), Twist{Vec::Zero(), Skeleton<D>::Ang::Zero()});
  }
  unknowns_ = std::make_unique<Unknowns<D>>(*mesh_, pinned_vertex_, skeleton_.get());
  // The elements the elastic pass visits: not those whose vertices are all fixed (they never
  // deform) nor, for rotation-invariant materials, those inside one bone (rigid: no strain).
  const bool invariant = spec_.material.model != ElasticModel::Linear;
  {
    const auto& T = mesh_->elements();
    const auto& u = *unknowns_;
    for (int e = 0; e < mesh_->n_elements(); ++e) {
      bool all_fixed = true, one_bone = u.bone(T(0, e)) >= 0;
      for (int k = 0; k <= D; ++k) {
        all_fixed = all_fixed && u.fixed(T(k, e));
        one_bone = one_bone && u.bone(T(k, e)) == u.bone(T(0, e));
      }
      if (!all_fixed && !(invariant && one_bone)) active_.push_back(e);
    }
  }
  if (spec_.loads.cols() == 0)
    loads_.setZero(D, nv);
  else if (spec_.loads.cols() != nv)
    throw Error("loads must give one force per vertex");
  else
    loads_ = spec_.loads;
  gravity_force_ = spec_.gravity * mass_.transpose();
  has_external_ = loads_.squaredNorm() > 0 || spec_.gravity.squaredNorm() > 0;
  damping_ = spec_.material.rayleigh_mass > 0 || spec_.material.rayleigh_stiffness > 0;
  if (spec_.integrator != Integrator::SymplecticEuler)
    tangent_ = spec_.tangent.value_or(spec_.integrator == Integrator::Static ? Tangent::Exact
                                                                             : Tangent::Warped);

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
  const bool splines_in_matrix = spec_.integrator == Integrator::Static ||
                                 (implicit_dynamics(spec_.integrator) && spec_.implicit_splines);
  for (const auto& s : splines_)
    use_lu_ = use_lu_ || (splines_in_matrix && !s.binding.same_operator);
  solver_ = LinearSolver(use_lu_ ? LinearSolver::Kind::LU : spec_.solver);

  // Energy guard: the scale of what this scene can supply (see SimulationSpec::energy_limit).
  const double size = (mesh_->upper() - mesh_->lower()).norm();
  work_scale_ = (loads_ + gravity_force_).colwise().norm().sum() * size;
  if (skeleton_)
    for (int b = 0; b < skeleton_->n_bones(); ++b)
      work_scale_ += skeleton_->mass(b) * spec_.gravity.norm() * size;
  energy0_ = spline_energy();
  u_.setZero(unknowns_->size());
  use_warp_ = spec_.material.model == ElasticModel::Corotational;
  if (use_warp_) {
    elem_rot_.assign(active_.size(), S::Mat::Identity());
    vert_rot_.assign(nv, S::Mat::Identity());
    vert_rot_f_ = warp_q_ = vert_rot_;
    vert_weight_.setZero(nv);
    for (int j = 0; j < nv; ++j)
      if (const int o = unknowns_->offset(j); o >= 0) warp_free_.emplace_back(j, o);
    const auto& T = mesh_->elements();
    for (int e : active_)
      for (int k = 0; k <= D; ++k) vert_weight_[T(k, e)] += elastic_.weight(e);
    if (skeleton_)
      bone_rot_f_ = bone_q_ =
          std::vector<typename S::Mat>(skeleton_->n_bones(), S::Mat::Identity());
  }
  save(checked_);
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

template <int D> void Simulation<D>::save(Checkpoint& c) const {
  c.x = x_, c.v = v_, c.t = t_, c.steps = steps_;
  if (skeleton_) c.q = skeleton_->state(), c.bone_vel = bone_vel_;
}

template <int D> void Simulation<D>::restore(const Checkpoint& c) {
  x_ = c.x, v_ = c.v, t_ = c.t, steps_ = c.steps;
  if (skeleton_) skeleton_->set_state(c.q), bone_vel_ = c.bone_vel;
  have_prev_ = false; // BDF2 restarts with a backward-Euler step
}

template <int D> void Simulation<D>::set_state(const Points& x, const Points& v) {
  if (x.cols() != x_.cols() || v.cols() != v_.cols()) throw Error("set_state: wrong size");
  x_ = x;
  v_ = v;
  have_prev_ = false; // BDF2 restarts with a backward-Euler step
  if (skeleton_) {
    skeleton_->place(x_);
    const auto& X = x_;
    for (int j = 0; j < int(x_.cols()); ++j)
      if (const int b = unknowns_->bone(j); b >= 0) {
        const Vec c = skeleton_->centre_of_mass(b);
        v_.col(j) = bone_vel_[b].lin + Skeleton<D>::spin(bone_vel_[b].ang, Vec(X.col(j) - c));
      }
  }
  save(checked_);
  factor_valid_ = factor_valid_ && elastic_.is_linear();
  // The energy guard's "initial energy" includes a state given here (a body released squashed
  // or moving would otherwise trip the automatic bound at once).
  const double E = total_energy();
  if (std::isfinite(E)) energy0_ = std::max(energy0_, E);
  for (const auto& f : fields_) f->checkpoint(); // the guard's rollback point, with checked_
}

template <int D>
void Simulation<D>::set_skeleton_state(const typename Skeleton<D>::State& q,
                                       const std::vector<Twist>& velocities) {
  if (!skeleton_) throw Error("set_skeleton_state: the scene has no bones");
  if (int(velocities.size()) != skeleton_->n_bones())
    throw Error("set_skeleton_state: give one velocity per bone");
  skeleton_->set_state(q);
  bone_vel_ = velocities;
  set_state(x_, v_);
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
void Simulation<D>::total_force(const Points& x, const Points& v, double t, Points& F,
                                bool rayleigh, double k_scale) {
  F = loads_;
  if (spec_.gravity.squaredNorm() > 0) F += gravity_force_;
  compute_spline_forces(x, v, t, F);
  if (!fields_.empty()) {
    ACTSPLINE_STAGE(kExternal);
    for (const auto& f : fields_) f->add_forces(x, v, F);
  }
  const auto& m = spec_.material;
  typename Elasticity<D>::Pass pass;
  pass.forces = &F;
  if (rayleigh && m.rayleigh_stiffness > 0) pass.V = &v, pass.kv_scale = m.rayleigh_stiffness;
  if (k_scale != 0) {
    // The reduction of a bone element uses the joint twists at the start of the step, with the
    // positions x_ they belong to.
    pass.stiffness = [&](int k, const typename S::Blocks& K) {
      A_->add_element(k, K, k_scale, x_);
    };
    if (use_warp_) pass.rotations = elem_rot_.data(), pass.warm = rotations_warm_;
    rotations_warm_ = use_warp_;
  }
  pass.tangent = tangent_;
  pass.project = project_;
  pass.threads = spec_.threads;
  pass.work = &pass_work_;
  const auto t0 = Clock::now();
  if (elastic_.is_linear()) {
    // The linear model's force is -K (x - X) with a constant K: one product with the stored
    // stiffness instead of an element pass (the same sum, in another order: equal to
    // round-off), and Rayleigh's -b K v in the same product. The pass then only hands the
    // element blocks to the matrix, when it is assembled.
    if (K_linear_.rows() == 0) build_linear_stiffness();
    const double kv = pass.V ? pass.kv_scale : 0.0; // Rayleigh's b, before the pass drops V
    if (k_scale != 0) {
      pass.forces = nullptr, pass.V = nullptr;
      elastic_.pass(x, active_, pass);
    }
    const Eigen::Index n = x.size();
    lin_w_ = Eigen::Map<const Eigen::VectorXd>(x.data(), n) -
             Eigen::Map<const Eigen::VectorXd>(mesh_->rest().data(), n);
    if (kv != 0) lin_w_ += kv * Eigen::Map<const Eigen::VectorXd>(v.data(), n);
    LinearSolver::symmetric_product(K_linear_, lin_w_, lin_f_);
    Eigen::Map<Eigen::VectorXd>(F.data(), n) -= lin_f_;
  } else {
    elastic_.pass(x, active_, pass);
  }
  timing_.elements_s += std::chrono::duration<double>(Clock::now() - t0).count();
  if (rayleigh && m.rayleigh_mass > 0) F -= m.rayleigh_mass * v * mass_.asDiagonal();
}

template <int D> void Simulation<D>::build_linear_stiffness() {
  // K = sum_e K_e over the elastic pass's elements, over all vertices (upper triangle).
  const auto& T = mesh_->elements();
  std::vector<Eigen::Triplet<double>> trip;
  typename Elasticity<D>::Pass pass;
  pass.stiffness = [&](int k, const typename S::Blocks& K) {
    const int e = active_[size_t(k)];
    for (int a = 0; a <= D; ++a)
      for (int b = 0; b <= a; ++b) {
        const typename S::Mat& Kab = K[S::block(a, b)]; // block (a, b); (b, a) is its transpose
        const int ra = D * T(a, e), rb = D * T(b, e);
        for (int p = 0; p < D; ++p)
          for (int q = 0; q < D; ++q) {
            const int r = ra + p, c = rb + q; // entry (r, c) = Kab(p, q), and (c, r)
            if (a == b && r > c) continue;    // a diagonal block's lower half
            if (r <= c)
              trip.emplace_back(r, c, Kab(p, q));
            else
              trip.emplace_back(c, r, Kab(p, q));
          }
      }
  };
  elastic_.pass(mesh_->rest(), active_, pass);
  const int n = D * mesh_->n_vertices();
  K_linear_.resize(n, n);
  K_linear_.setFromTriplets(trip.begin(), trip.end());
  lin_w_.resize(n);
  lin_f_.resize(n);
}

template <int D>
std::pair<const RowOperator<D>&, const RowOperator<D>&>
Simulation<D>::jacobian_operators(const SplineState& s) const {
  // Static solves keep the exact Jacobian: Newton's quadratic convergence is what they are for.
  if (implicit_dynamics(spec_.integrator) &&
      spec_.spline_jacobian == SimulationSpec<D>::SplineJacobian::Local)
    return {s.binding.E, s.binding.E};
  return {s.binding.W, s.binding.B};
}

template <int D> void Simulation<D>::build_matrix() {
  // The spline springs couple every vertex that receives a segment's force (rows i, i+1 of W)
  // with every vertex that moves its end points (rows i, i+1 of B): one pair term per distinct
  // (j, k), shared by all the entries that write it.
  std::vector<std::pair<int, int>> pairs;
  std::unordered_map<long long, int> pair_of;
  std::unordered_map<int, int> entry_of; // pair term -> entry of the current segment
  // Per spline and segment: the (coefficient, pair term) entries of W^T H B.
  struct Entries {
    std::vector<int> offset{0}; // entries of segment i: offset[i] .. offset[i+1]
    std::vector<double> coef;   // 0.5 w_rj b_ck (+1 if r == c else -1)
    std::vector<int> pair;      // pair term of (j, k) in A_
  };
  std::vector<Entries> entries;
  for (const auto& s : splines_) {
    Entries sl;
    const auto& [W, B] = jacobian_operators(s);
    for (int i = 0; i + 1 < B.rows(); ++i) {
      for (int r = i; r <= i + 1; ++r)
        for (int a = W.offset[r]; a < W.offset[r + 1]; ++a)
          for (int c = i; c <= i + 1; ++c)
            for (int b = B.offset[c]; b < B.offset[c + 1]; ++b) {
              const int j = W.vertex[a], k = B.vertex[b];
              const long long key = (long long)j * x_.cols() + k;
              auto [it, fresh] = pair_of.try_emplace(key, int(pairs.size()));
              if (fresh) pairs.emplace_back(j, k);
              // One entry per distinct pair of the segment: a vertex in both rows' sets meets
              // its partners up to four times.
              const double coef = 0.5 * W.weight[a] * B.weight[b] * (r == c ? 1.0 : -1.0);
              auto [at, first] = entry_of.try_emplace(it->second, int(sl.pair.size()));
              if (first) {
                sl.coef.push_back(coef);
                sl.pair.push_back(it->second);
              } else {
                sl.coef[size_t(at->second)] += coef;
              }
            }
      sl.offset.push_back(int(sl.coef.size()));
      entry_of.clear();
    }
    entries.push_back(std::move(sl));
  }
  A_ = std::make_unique<ReducedMatrix<D>>(
      *unknowns_, *mesh_, active_,
      use_lu_ ? ReducedMatrix<D>::Storage::Full : ReducedMatrix<D>::Storage::Upper, pairs);
  spline_groups_.assign(entries.size(), {});
  for (size_t si = 0; si < entries.size(); ++si) {
    const Entries& sl = entries[si];
    for (size_t i = 0; i + 1 < sl.offset.size(); ++i)
      spline_groups_[si].push_back(
          A_->make_group(sl.pair, sl.coef, sl.offset[i], sl.offset[i + 1]));
  }
  // CG's coarse space: the free vertices' rigid translations, one group per direction.
  translations_.of.assign(size_t(A_->size()), -1);
  translations_.count = D;
  for (int j = 0; j < int(x_.cols()); ++j)
    if (const int o = unknowns_->offset(j); o >= 0)
      for (int d = 0; d < D; ++d) translations_.of[size_t(o + d)] = d;
  // A bone hung from the world by a free joint translates with its linear rates (its first D;
  // its descendants follow it).
  if (skeleton_)
    for (int b = 0; b < skeleton_->n_bones(); ++b)
      if (skeleton_->spec(b).parent < 0 &&
          skeleton_->spec(b).joint.type == JointSpec<D>::Type::Free)
        for (int d = 0; d < D; ++d)
          translations_.of[size_t(unknowns_->joint_offset() + skeleton_->chain(b)[0] + d)] = d;
  translations_.update();
}

template <int D>
void Simulation<D>::add_spline_product(const Points& x, const Points& v, double scale, double k_w,
                                       double c_w, Points& F) const {
  // F -= scale L^T (k_w H + c_w C) R v, with (L, R) the operators of the matrix's spline term.
  auto& p = const_cast<Points&>(p_);
  auto& pv = const_cast<Points&>(pv_);
  auto& q = const_cast<Points&>(q_);
  for (const auto& s : splines_) {
    if (!s.active || (k_w == 0 && !s.damped)) continue;
    const auto& [L, R] = jacobian_operators(s);
    s.binding.positions(x, p);
    R.apply(v, pv);
    q.setZero(D, p.cols());
    for (int i = 0; i + 1 < int(p.cols()); ++i) {
      const Vec d = p.col(i + 1) - p.col(i);
      typename S::Mat H = S::Mat::Zero();
      if (k_w != 0) H += k_w * segment_hessian<D>(d, s.coef.l0[i], s.coef.k[i], s.alpha[i]);
      if (c_w != 0 && s.damped) H += c_w * segment_damping<D>(d, s.coef.c[i]);
      const Vec g = H * (pv.col(i + 1) - pv.col(i));
      q.col(i + 1) += g;
      q.col(i) -= g;
    }
    q *= -scale;
    L.add_transpose(q, F);
  }
}

template <int D>
void Simulation<D>::assemble_rest(const Points& x, double mass_scale, double spline_k,
                                  double spline_c, bool with_splines, double field_k,
                                  double field_c) {
  const auto t0 = Clock::now();
  // Reductions through bones use the joint twists of the start of the step, with the positions
  // x_ they belong to; x gives the springs' geometry.
  const int nv = int(x.cols());
  // Each vertex's block once: its mass and the force fields' stiffness and damping.
  const bool fields = field_jacobians_ && (field_k != 0 || field_c != 0);
  for (int j = 0; j < nv; ++j) {
    if (!(mass_[j] > 0) && !fields) continue;
    typename S::Mat M = (mass_scale * mass_[j]) * S::Mat::Identity();
    if (fields) M += field_k * field_K_[j] + field_c * field_C_[j];
    A_->add_vertex(j, M, x_);
  }
  if (skeleton_) {
    Eigen::VectorXd unit = Eigen::VectorXd::Zero(unknowns_->n_joint());
    Eigen::MatrixXd Mr = Eigen::MatrixXd::Zero(unit.size(), unit.size());
    for (int b = 0; b < skeleton_->n_bones(); ++b)
      for (int d : skeleton_->chain(b))
        for (int e : skeleton_->chain(b))
          Mr(d, e) += skeleton_->mass_product(b, skeleton_->twist(d), skeleton_->twist(e));
    A_->add_joints(mass_scale * Mr);
  }
  if (with_splines) {
    // Spline springs: -dF_act/dx = W^T H B (H the PSD-projected segment Hessians, or the exact
    // ones in a static solve's first try: see step_static). Symmetric
    // when B = W (Cholesky); otherwise the exact unsymmetric Jacobian goes to a sparse LU.
    for (size_t si = 0; si < splines_.size(); ++si) {
      const auto& s = splines_[si];
      if (!s.active) continue;
      const auto& groups = spline_groups_[si];
      s.binding.positions(x, p_); // the segment geometry is always that of the true spline
      for (int i = 0; i + 1 < int(p_.cols()); ++i) {
        const Vec d = p_.col(i + 1) - p_.col(i);
        typename S::Mat H =
            spline_k * segment_hessian<D>(d, s.coef.l0[i], s.coef.k[i], s.alpha[i], project_);
        if (s.damped && spline_c != 0) H += spline_c * segment_damping<D>(d, s.coef.c[i]);
        A_->add_group(groups[size_t(i)], H, x_);
      }
    }
  }
  A_->finish();
  timing_.assembly_s += std::chrono::duration<double>(Clock::now() - t0).count();
}

template <int D>
void Simulation<D>::add_field_damping_product(const Points& v, double scale, Points& F) const {
  if (!field_jacobians_) return;
  for (int j = 0; j < int(v.cols()); ++j) F.col(j) -= scale * (field_C_[j] * v.col(j));
}

template <int D> bool Simulation<D>::factorize(bool may_fail) {
  const auto t0 = Clock::now();
  const bool ok = solver_.factorize(A_->matrix());
  timing_.factor_s += std::chrono::duration<double>(Clock::now() - t0).count();
  ++timing_.factorizations;
  if (!ok) {
    factor_valid_ = factor_current_ = false;
    if (may_fail) return false;
    std::ostringstream os;
    os << "step " << steps_ << ": the implicit system matrix could not be factorised";
    throw NumericalError(os.str());
  }
  factor_valid_ = true;
  factor_current_ = true;
  refactor_next_ = false;
  cycle_cost_ = factor_cost_ = solver_.factor_cost_in_iterations(A_->matrix());
  cycle_steps_ = 0;
  if (use_warp_) {
    // The rotations the factor was made at: CG later undoes what turned since.
    vert_rot_f_ = vert_rot_;
    if (skeleton_)
      for (int b = 0; b < skeleton_->n_bones(); ++b) bone_rot_f_[b] = skeleton_->R(b);
  }
  return ok;
}

template <int D> void Simulation<D>::update_warp() {
  // Each free vertex turns with the volume-weighted mean rotation of its elements (from the
  // element pass just made); Q = R_now R_factor^T is what turned since the factorisation.
  const auto& T = mesh_->elements();
  const int nv = int(vert_rot_.size());
  if constexpr (D == 2) {
    // In 2D a rotation is its first column (c, s), and a weighted sum of rotations is
    // [C -S; S C]: two sums per vertex, not four; the second column follows.
    for (auto& R : vert_rot_) R.col(0).setZero();
    for (size_t k = 0; k < active_.size(); ++k) {
      const int e = active_[k];
      const double w = elastic_.weight(e);
      for (int a = 0; a <= D; ++a) vert_rot_[size_t(T(a, e))].col(0) += w * elem_rot_[k].col(0);
    }
    for (auto& R : vert_rot_) R.col(1) << -R(1, 0), R(0, 0);
  } else {
    for (auto& R : vert_rot_) R.setZero();
    for (size_t k = 0; k < active_.size(); ++k) {
      const int e = active_[k];
      for (int a = 0; a <= D; ++a) vert_rot_[T(a, e)] += elastic_.weight(e) * elem_rot_[k];
    }
  }
  // Each vertex on its own: the same result on any number of threads. (No parallel region at
  // all for one thread: libgomp allocates a team for every one-thread region.)
  auto vertex = [&](int j) {
    if (vert_weight_[j] > 0)
      vert_rot_[j] = elastic_.rotation(vert_rot_[j]); // the mean's polar factor
    else
      vert_rot_[j].setIdentity();
    warp_q_[j] = vert_rot_[j] * vert_rot_f_[j].transpose();
  };
  if (spec_.threads > 1) {
#pragma omp parallel for num_threads(spec_.threads) schedule(dynamic, 256)
    for (int j = 0; j < nv; ++j) vertex(j);
  } else {
    for (int j = 0; j < nv; ++j) vertex(j);
  }
  if (skeleton_)
    for (int b = 0; b < skeleton_->n_bones(); ++b)
      bone_q_[b] = skeleton_->R(b) * bone_rot_f_[b].transpose();
}

template <int D> void Simulation<D>::Warp::apply(Eigen::VectorXd& v, bool transpose) const {
  const auto& u = *sim->unknowns_;
  const auto& Q = sim->warp_q_;
  if (transpose)
    for (const auto& [j, o] : sim->warp_free_) {
      const Vec y = v.template segment<D>(o);
      v.template segment<D>(o).noalias() = Q[size_t(j)].transpose() * y;
    }
  else
    for (const auto& [j, o] : sim->warp_free_) {
      const Vec y = v.template segment<D>(o);
      v.template segment<D>(o).noalias() = Q[size_t(j)] * y;
    }
  if (!sim->skeleton_) return;
  // Joint rates that are world-frame vectors (a ball's and a free joint's angular velocity, a
  // free joint's velocity) turn with their bone; a hinge's rate is a number.
  using Type = typename JointSpec<D>::Type;
  const auto& sk = *sim->skeleton_;
  const int jo = u.joint_offset();
  for (int b = 0; b < sk.n_bones(); ++b) {
    const auto type = sk.spec(b).joint.type;
    const auto& chain = sk.chain(b);
    if (chain.empty() || type == Type::Fixed || type == Type::Hinge) continue;
    const typename S::Mat& Q = sim->bone_q_[b];
    auto turn = [&](int first) {
      const Vec y = v.template segment<D>(first);
      v.template segment<D>(first) = transpose ? Vec(Q.transpose() * y) : Vec(Q * y);
    };
    const int own = type == Type::Ball ? Skeleton<D>::A : D + Skeleton<D>::A;
    const int first = chain[chain.size() - size_t(own)];
    if (type == Type::Free) turn(jo + first);
    if constexpr (D == 3) turn(jo + first + (type == Type::Free ? D : 0));
  }
}

template <int D>
void Simulation<D>::solve(const Eigen::VectorXd& b, Eigen::VectorXd& u, bool matrix_changed) {
  ++timing_.solves;
  const auto t0 = Clock::now();
  struct Timer { // the solve's time, less a factorisation it makes
    double& s;
    const double f0;
    const double& f;
    Clock::time_point t;
    ~Timer() { s += std::chrono::duration<double>(Clock::now() - t).count() - (f - f0); }
  } timer{timing_.solve_s, timing_.factor_s, timing_.factor_s, t0};
  if (matrix_changed && !factor_current_) {
    // A matrix that drifts a little from step to step: conjugate gradients preconditioned by the
    // last factor, unless they needed too many iterations last time.
    const bool cg = spec_.refactor == SimulationSpec<D>::Refactor::Adaptive && factor_valid_ &&
                    !refactor_next_ && !use_lu_ && implicit_dynamics(spec_.integrator);
    if (cg) {
      if (u.size() != b.size()) u.setZero(b.size());
      warp_.sim = this; // (a Simulation is movable: set where it is used)
      const auto res = solver_.pcg(A_->matrix(), b, u, spec_.cg_tolerance, spec_.cg_max_iterations,
                                   use_warp_ ? &warp_ : nullptr, &translations_);
      ++timing_.cg_solves;
      timing_.cg_iterations += res.iterations;
      if (res.converged) {
        // Refactorise when this solve's CG cost more than the average per solve since the
        // last factorisation, the factorisation included (when a lagged factor gets worse by
        // the step, that is the cheapest time to renew it), or more than cg_refactor
        // iterations.
        cycle_cost_ += res.iterations;
        ++cycle_steps_;
        if (res.iterations > spec_.cg_refactor ||
            (cycle_steps_ > 1 && res.iterations > cycle_cost_ / cycle_steps_))
          refactor_next_ = true;
        return;
      }
      ++timing_.cg_failures;
    }
    factorize();
  }
  solver_.solve(b, u);
}

template <int D>
void Simulation<D>::add_rigid_rhs(Eigen::VectorXd& rhs, double h, bool momentum) const {
  if (!skeleton_) return;
  const int jo = unknowns_->joint_offset();
  for (int b = 0; b < skeleton_->n_bones(); ++b) {
    // The bone's velocity field as a twist about the origin: V + Omega x x.
    const Vec c = skeleton_->centre_of_mass(b);
    const Twist w{bone_vel_[b].lin - Skeleton<D>::spin(bone_vel_[b].ang, c), bone_vel_[b].ang};
    for (int d : skeleton_->chain(b)) {
      const Twist& t = skeleton_->twist(d);
      if (momentum) rhs[jo + d] += skeleton_->mass_product(b, t, w);
      if (h != 0) rhs[jo + d] += h * skeleton_->gravity_work(b, t, spec_.gravity);
    }
  }
}

template <int D>
void Simulation<D>::add_rigid_product(const Eigen::VectorXd& u, double scale,
                                      Eigen::VectorXd& rhs) const {
  if (!skeleton_) return;
  const int jo = unknowns_->joint_offset();
  for (int b = 0; b < skeleton_->n_bones(); ++b) {
    const Twist w = skeleton_->bone_twist(b, u.tail(unknowns_->n_joint()));
    for (int d : skeleton_->chain(b))
      rhs[jo + d] += scale * skeleton_->mass_product(b, skeleton_->twist(d), w);
  }
}

template <int D> void Simulation<D>::update_bone_velocities(const Eigen::VectorXd& u) {
  if (!skeleton_) return;
  for (int b = 0; b < skeleton_->n_bones(); ++b) {
    const Twist w = skeleton_->bone_twist(b, u.tail(unknowns_->n_joint()));
    bone_vel_[b] = {w.lin + Skeleton<D>::spin(w.ang, skeleton_->centre_of_mass(b)), w.ang};
  }
}

template <int D> void Simulation<D>::move(const Eigen::VectorXd& u, double h, Points& x) {
  // Free vertices by h u; bone vertices by their joints (rigid to round-off, joints exact).
  const int nv = int(x_.cols());
  x = x_;
  for (int j = 0; j < nv; ++j)
    if (const int o = unknowns_->offset(j); o >= 0) x.col(j) += h * u.template segment<D>(o);
  if (skeleton_) {
    skeleton_->advance(u.tail(unknowns_->n_joint()), h);
    skeleton_->place(x);
  }
}

template <int D>
void Simulation<D>::enforce_limits(Eigen::VectorXd& u, double h, bool matrix_changed) {
  if (!skeleton_) return;
  // Limits c(q) <= 0 that the step h u would pass, as c + h g . u <= 0: u -= A^-1 G lambda with
  // lambda >= 0 (the stop pushes, never pulls), by a few rounds of an active set.
  const auto limits = skeleton_->limits(0.5);
  if (limits.empty()) return;
  const int jo = unknowns_->joint_offset(), n = int(u.size());
  limit_guess_.resize(size_t(2 * skeleton_->n_bones()));
  std::vector<Eigen::VectorXd> AinvG(limits.size());
  std::vector<char> active(limits.size(), 0);
  auto predicted = [&](size_t l, const Eigen::VectorXd& w) {
    return limits[l].c + h * limits[l].grad.dot(w.tail(n - jo));
  };
  const Eigen::VectorXd u0 = u;
  for (int round = 0; round < 4; ++round) {
    bool changed = false;
    for (size_t l = 0; l < limits.size(); ++l)
      if (!active[l] && predicted(l, u) > 1e-12) active[l] = 1, changed = true;
    if (!changed) break;
    std::vector<size_t> idx;
    for (size_t l = 0; l < limits.size(); ++l)
      if (active[l]) idx.push_back(l);
    for (size_t l : idx)
      if (AinvG[l].size() == 0) {
        Eigen::VectorXd g = Eigen::VectorXd::Zero(n);
        g.tail(n - jo) = limits[l].grad;
        // CG starts from this limit's answer of the last step (the matrix changed little).
        auto& guess = limit_guess_[size_t(limits[l].id)];
        if (guess.size() == n)
          AinvG[l] = guess;
        else
          AinvG[l].setZero(n);
        solve(g, AinvG[l], matrix_changed);
        guess = AinvG[l];
        ++timing_.limit_solves;
      }
    // S lambda = c / h + g^T u0, S = h g^T A^-1 g.
    const int m = int(idx.size());
    Eigen::MatrixXd Sm(m, m);
    Eigen::VectorXd rhs(m);
    for (int a = 0; a < m; ++a) {
      rhs[a] = predicted(idx[a], u0);
      for (int c = 0; c < m; ++c)
        Sm(a, c) = h * limits[idx[a]].grad.dot(AinvG[idx[c]].tail(n - jo));
    }
    const Eigen::VectorXd lambda = Sm.ldlt().solve(rhs);
    u = u0;
    for (int a = 0; a < m; ++a)
      if (lambda[a] > 0)
        u -= lambda[a] * AinvG[idx[a]];
      else
        active[idx[a]] = 0;
  }
}

template <int D> void Simulation<D>::step_symplectic() {
  ACTSPLINE_STAGE(kIntegrate); // elastic forces and the update; spline stages nest inside
  const double h = spec_.dt;
  total_force(x_, v_, t_, F_);
  // M_r u = P^T (M v + h F) + the bones' momentum and gravity: diagonal for free vertices, a
  // small dense system for the joint rates.
  G_ = v_ * mass_.asDiagonal();
  G_ += h * F_;
  unknowns_->restrict(G_, x_, b_);
  add_rigid_rhs(b_, h, true);
  u_.resize(b_.size());
  for (int j = 0; j < int(x_.cols()); ++j)
    if (const int o = unknowns_->offset(j); o >= 0)
      u_.template segment<D>(o) = b_.template segment<D>(o) / mass_[j];
  if (skeleton_) {
    const int nj = unknowns_->n_joint();
    Eigen::MatrixXd Mj = Eigen::MatrixXd::Zero(nj, nj);
    Eigen::Matrix<double, D, Eigen::Dynamic> Gj;
    for (int j = 0; j < int(x_.cols()); ++j)
      if (const int b = unknowns_->bone(j); b >= 0 && mass_[j] > 0) {
        unknowns_->bone_rows(b, x_.col(j), Gj);
        Mj.noalias() += mass_[j] * Gj.transpose() * Gj;
      }
    for (int b = 0; b < skeleton_->n_bones(); ++b)
      for (int d : skeleton_->chain(b))
        for (int e : skeleton_->chain(b))
          Mj(d, e) += skeleton_->mass_product(b, skeleton_->twist(d), skeleton_->twist(e));
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(Mj);
    u_.tail(nj) = ldlt.solve(b_.tail(nj));
    // Joint limits with the joints' mass matrix.
    const auto limits = skeleton_->limits(0.5);
    for (const auto& l : limits) {
      const double pred = l.c + h * l.grad.dot(u_.tail(nj));
      if (pred <= 0) continue;
      const Eigen::VectorXd Ag = ldlt.solve(l.grad);
      const double lambda = pred / (h * l.grad.dot(Ag));
      u_.tail(nj) -= lambda * Ag;
    }
  }
  unknowns_->prolong(u_, x_, v_);
  update_bone_velocities(u_);
  move(u_, h, xt_);
  x_ = xt_;
}

template <int D> void Simulation<D>::step_bdf2() {
  // BDF2 as a backward-Euler solve (see Integrator::BDF2): from the extrapolated state
  // (x^, v^) = ((4 x0 - x_-1)/3, (4 v0 - v_-1)/3) with the weight 2h/3, x1 = x^ + (2h/3) v1.
  // Pinned vertices stay where they are (x^ = x0 = x_-1, v^ = 0).
  const double h = spec_.dt;
  if (!have_prev_) {
    step_implicit(h, t_ + h);
    return;
  }
  x_ = (4 * x_ - prev_x_) / 3;
  v_ = (4 * v_ - prev_v_) / 3;
  step_implicit(2 * h / 3, t_ + h);
}

template <int D> void Simulation<D>::step_implicit(double h, double t1) {
  ACTSPLINE_STAGE(kIntegrate);
  const auto& m = spec_.material;
  // Backward Euler, linearised: (M + h C + h^2 K) v1 = M v0 + h (f0 + C v0), with f0 = f(x0, v0)
  // and C, K the damping and stiffness of the matrix (C = a_M M + b_K K + the spline springs'
  // and force fields' damping). The Rayleigh terms of f0 and C v0 cancel exactly, so the
  // elastic part of f0 is evaluated without them, in the same element pass that assembles K.
  // In reduced unknowns (core/unknowns.hpp): P^T A P u1 = P^T (M v0 + h (...)) + the bones'.
  const double mass_scale = 1 + h * m.rayleigh_mass, stiff_scale = h * m.rayleigh_stiffness + h * h;
  bool any_active = false;
  for (const auto& s : splines_) any_active = any_active || s.active;
  const bool with_splines = spec_.implicit_splines && any_active;
  if (!A_) build_matrix();
  // The matrix M + h C + h^2 K of a linear material at a fixed dt never changes: reuse its
  // factor while nothing else (spline springs, force-field blocks) entered it.
  const bool plain = elastic_.is_linear() && !with_splines && !field_jacobians_;
  const bool reuse = plain && factor_valid_ && factor_plain_ && factor_dt_ == h;
  if (!reuse) A_->set_zero(), factor_current_ = false;
  total_force(x_, v_, t1, F_, /*rayleigh=*/false, reuse ? 0.0 : stiff_scale);
  if (with_splines) add_spline_product(x_, v_, -1.0, 0.0, 1.0, F_); // + C_s v0
  add_field_damping_product(v_, -1.0, F_);                          // + C_f v0
  G_ = v_ * mass_.asDiagonal();
  G_ += h * F_;
  unknowns_->restrict(G_, x_, b_);
  add_rigid_rhs(b_, h, true);
  if (!reuse) assemble_rest(x_, mass_scale, h * h, h, with_splines, h * h, h);
  if (!reuse && use_warp_) update_warp();
  const long factorizations = timing_.factorizations;
  solve(b_, u_, !reuse);
  if (timing_.factorizations > factorizations) factor_plain_ = plain, factor_dt_ = h;
  enforce_limits(u_, h, !reuse);
  ++timing_.newton_iterations;

  // Further Newton steps on r(u) = P^T (M (P u - v0) - h f(x(u), P u)) + the bones' part.
  if (spec_.newton_iterations > 1 || spec_.newton_line_search) {
    const double ref = h * F_.norm() + 1e-300;
    // The residual's round-off floor, as in step_static: h f(x) computed from absolute positions
    // carries about eps h K_ii |x_i| per unknown, and M (v - v0) about eps m_i |v_i|. K_ii is
    // (A_ii - (1 + h a_M) m_i) / (h b_K + h^2) of the matrix assembled at the start of the step.
    // The spline springs' and force fields' damping blocks on that diagonal count as stiffness
    // there: they can only raise the floor (a friction coefficient load / regularize is of the
    // order of the elastic h K_ii in the crawling lessons).
    const double floor = round_off_floor(mass_scale, h / stiff_scale, true);
    const typename Skeleton<D>::State q0 =
        skeleton_ ? skeleton_->state() : typename Skeleton<D>::State{};
    auto residual = [&](const Eigen::VectorXd& u, Eigen::VectorXd& r, bool matrix) {
      move(u, h, xt_);
      if (skeleton_) skeleton_->set_state(q0);
      unknowns_->prolong(u, x_, vt_);
      if (matrix) A_->set_zero(), factor_current_ = false;
      total_force(xt_, vt_, t1, F_, true, matrix ? stiff_scale : 0.0);
      G_ = (vt_ - v_) * mass_.asDiagonal();
      G_ -= h * F_;
      unknowns_->restrict(G_, x_, r);
      if (skeleton_) {
        add_rigid_product(u, 1 + h * m.rayleigh_mass, r);
        Eigen::VectorXd p = Eigen::VectorXd::Zero(r.size());
        add_rigid_rhs(p, h, true);
        r -= p;
      }
      if (matrix) assemble_rest(xt_, mass_scale, h * h, h, with_splines, h * h, h);
      return r.norm();
    };
    double rn = 0;
    bool have_r = false;
    auto search = [&](const Eigen::VectorXd& from, const Eigen::VectorXd& step) {
      double s = 1, rt = 0;
      Eigen::VectorXd ut;
      for (int ls = 0;; ++ls) {
        ut = from + s * step;
        rt = residual(ut, r_, false);
        if (rt < rn || ls == 7) break;
        s *= 0.5;
      }
      u_ = ut, rn = rt, have_r = true;
    };
    if (spec_.newton_line_search) {
      // The search starts where the linearised step starts: the free vertices' velocities v0
      // (and the joints at rest: their residual is measured exactly either way).
      Eigen::VectorXd u0 = Eigen::VectorXd::Zero(u_.size());
      for (int j = 0; j < int(x_.cols()); ++j)
        if (const int o = unknowns_->offset(j); o >= 0) u0.template segment<D>(o) = v_.col(j);
      rn = residual(u0, r_, false);
      search(u0, Eigen::VectorXd(u_ - u0));
    }
    last_solve_ = {false, 1, 0};
    for (int it = 1;; ++it) {
      const bool update = !plain;
      if (!have_r || update) rn = residual(u_, r_, update && it < spec_.newton_iterations);
      last_solve_.iterations = it;
      last_solve_.residual = rn / ref;
      last_solve_.floor = floor / ref;
      if (rn <= std::max(spec_.newton_tolerance * ref, floor)) {
        last_solve_.converged = true;
        last_solve_.at_floor = rn > spec_.newton_tolerance * ref;
        break;
      }
      if (it >= spec_.newton_iterations) break;
      du_.setZero(u_.size());
      solve(Eigen::VectorXd(-r_), du_, update);
      if (update) factor_plain_ = false;
      ++timing_.newton_iterations;
      have_r = false;
      if (spec_.newton_line_search)
        search(Eigen::VectorXd(u_), du_);
      else
        u_ += du_;
      enforce_limits(u_, h, update); // the stops hold for every iterate
      have_r = have_r && !skeleton_;
    }
  }
  unknowns_->prolong(u_, x_, v_);
  update_bone_velocities(u_);
  move(u_, h, xt_);
  x_ = xt_;
}

template <int D>
double Simulation<D>::round_off_floor(double mass_scale, double k_scale, bool velocities) const {
  // eps |k_scale |A_ii - mass_scale m_i| |x_i| (+ m_i |v_i|)| over the free unknowns, from the
  // matrix as last assembled: a force computed from absolute positions carries an error of
  // about eps K_ii |x_i|, a momentum M v about eps m_i |v_i|.
  const Eigen::SparseMatrix<double>& A = A_->matrix();
  double sum = 0;
  for (int j = 0; j < int(x_.cols()); ++j)
    if (const int o = unknowns_->offset(j); o >= 0)
      for (int d = 0; d < D; ++d) {
        double e =
            k_scale * std::abs(A.coeff(o + d, o + d) - mass_scale * mass_[j]) * std::abs(x_(d, j));
        if (velocities) e += mass_[j] * std::abs(v_(d, j));
        sum += e * e;
      }
  return std::numeric_limits<double>::epsilon() * std::sqrt(sum);
}

template <int D> double Simulation<D>::potential(const Points& x, double* scale) {
  // Pi(x) = E_elastic(x) + sum of the splines' spring energies at p = B x - (loads + gravity)
  // . (x - X): its gradient is minus the static residual when W = B (see step_static).
  const double elastic = elastic_.energy(x);
  double springs = 0;
  Points p;
  for (const auto& s : splines_)
    if (s.active) {
      s.binding.positions(x, p);
      springs += actspline::spline_energy<D>(p, s.coef, s.alpha);
    }
  Points f = loads_;
  if (spec_.gravity.squaredNorm() > 0) f += gravity_force_;
  const double work = (f.array() * (x - mesh_->rest()).array()).sum();
  if (scale) *scale = std::abs(elastic) + std::abs(springs) + std::abs(work);
  return elastic + springs - work;
}

template <int D> void Simulation<D>::step_static() {
  ACTSPLINE_STAGE(kIntegrate);
  const double t1 = t_ + spec_.dt;
  if (!A_) build_matrix();
  // Newton on f(x) = 0 with the stiffness of spec_.tangent plus a tiny mass shift mu M that
  // keeps the matrix definite for free bodies; self-equilibrated spline forces have no
  // component along the rigid modes, so the shift does not move the solution.
  const double mu =
      1e-10 * elastic_.element_stiffness(0, x_).diagonal().mean() / (mass_.mean() + 1e-300);
  vt_.setZero(D, x_.cols());
  auto residual = [&](const Points& x, Eigen::VectorXd& r, bool matrix) {
    if (matrix) A_->set_zero(), factor_current_ = false;
    total_force(x, vt_, t1, F_, false, matrix ? 1.0 : 0.0);
    unknowns_->restrict(F_, x, r);
    add_rigid_rhs(r, 1.0, false); // gravity on the bones' volume
    if (matrix) assemble_rest(x, mu, 1.0, 0.0, true, 1.0, 0.0);
    return r.norm();
  };
  // The line search's merit: the potential energy where the residual is its gradient (no force
  // fields or bones, every spline with W = B), otherwise the residual norm. Energy is what a
  // Newton step with a positive definite matrix is sure to decrease; the residual norm is not.
  bool by_energy = fields_.empty() && !skeleton_;
  for (const auto& sp : splines_) by_energy = by_energy && sp.binding.same_operator;
  // The exact tangent: the true Hessian first (Newton converges quadratically where the body
  // is stable, though compressed elements have indefinite Hessians of their own); where its
  // factorisation fails (not positive definite) or its step does not descend, the Hessian
  // projected per element (positive semi-definite: a descent direction, linear convergence),
  // until a projected step is taken in full (Newton's basin: the true Hessian is tried again).
  // (Sparse LU factorises indefinite matrices: with it the projected Hessian is used throughout.)
  const bool exact = tangent_ == Tangent::Exact && !elastic_.is_linear() &&
                     solver_.kind() != LinearSolver::Kind::LU;
  // The residual's round-off floor: a force computed from absolute positions x carries an error
  // of about eps K_ii |x_i| per unknown (measured: the residual stagnates at 0.3-0.4 times this
  // on lesson 01's bar and lesson 08's cylinder). Known once the matrix is assembled.
  double floor = 0, rn = 0, ref = 0;
  int iterations = 0; // of the current attempt, over its load increments
  last_solve_ = {false, 0, 0};
  // One Newton solve at the current load, from x_, of at most `cap` steps: true when it
  // converged.
  auto newton = [&](int cap) {
    last_solve_.at_floor = false;
    rn = residual(x_, b_, false);
    double scale = 0, pi = by_energy ? potential(x_, &scale) : 0;
    bool try_true = exact;
    floor = 0;
    for (int it = 0;; ++it) {
      // Converged when the residual is small against the applied forces (their W^T f is
      // current).
      Points applied = loads_ + activation_forces();
      if (spec_.gravity.squaredNorm() > 0) applied += gravity_force_;
      ref = applied.norm() + 1e-12 * mesh_->mean_edge_length() * spec_.material.youngs;
      if (skeleton_)
        for (int b = 0; b < skeleton_->n_bones(); ++b)
          ref += skeleton_->mass(b) * spec_.gravity.norm();
      last_solve_.iterations = iterations + it;
      if (rn <= std::max(spec_.newton_tolerance * ref, floor)) {
        iterations += it;
        last_solve_.at_floor = rn > spec_.newton_tolerance * ref;
        return true;
      }
      if (it >= cap) {
        iterations += it;
        return false;
      }
      bool projected = false;
      for (bool project : {!try_true, true}) {
        project_ = projected = project;
        residual(x_, b_, true);
        floor = round_off_floor(0.0, 1.0, false);
        if (!factorize(/*may_fail=*/!project)) continue; // not positive definite: project
        if (project && exact) ++last_solve_.projected;
        factor_plain_ = false;
        du_.setZero(b_.size());
        solver_.solve(b_, du_);
        ++timing_.solves;
        // A descent direction of the potential: b . du > 0 (b is minus its gradient).
        if (!project && by_energy && !(b_.dot(du_) > 0)) continue;
        break;
      }
      project_ = true;
      enforce_limits(du_, 1.0, false);
      ++timing_.newton_iterations;
      // Backtracking: on the potential (Armijo) while its decrease is above its round-off, then
      // on the residual norm.
      const double slope = b_.dot(du_); // -dPi/ds at s = 0
      const bool energy = by_energy && slope > 1e-10 * scale;
      const typename Skeleton<D>::State q0 =
          skeleton_ ? skeleton_->state() : typename Skeleton<D>::State{};
      double s = 1.0, rt = 0, pt = pi;
      for (int ls = 0; ls < 12; ++ls, s *= 0.5) {
        if (skeleton_) skeleton_->set_state(q0);
        move(du_, s, xt_);
        rt = residual(xt_, r_, false);
        if (energy) {
          pt = potential(xt_, &scale);
          if (pt <= pi - 1e-4 * s * slope || ls == 11) break;
        } else if (rt < rn || ls == 11) {
          break;
        }
      }
      if (by_energy && !energy) pt = potential(xt_, &scale);
      try_true = exact && (!projected || s == 1.0);
      x_ = xt_;
      b_ = r_;
      rn = rt;
      pi = pt;
    }
  };
  // Load stepping (SimulationSpec::load_steps): the loads and gravity scaled by k / n, k = 1..n,
  // each increment solved from the last one's state (an increment that does not converge hands
  // on where it got; the solve counts as converged when the last, full one does). Automatic
  // (0): n = 1, and where that does not converge or fails numerically, again from the start
  // with n = 2, 4, 8, all tries together within 4 x static_iterations Newton steps.
  // Only the first step starts away from its loads (they are constant in time): a later static
  // step starts at the last one's state under the same loads, with nothing to step.
  const bool external =
      steps_ == 0 && (loads_.squaredNorm() > 0 || spec_.gravity.squaredNorm() > 0);
  last_solve_.load_steps = 1;
  if (!external) {
    last_solve_.converged = newton(spec_.static_iterations);
  } else {
    const Points loads_full = loads_, gravity_full = gravity_force_;
    const Vec g_full = spec_.gravity;
    auto set_load = [&](double lambda) {
      loads_ = lambda * loads_full;
      gravity_force_ = lambda * gravity_full;
      spec_.gravity = lambda * g_full;
    };
    const bool automatic = spec_.load_steps == 0;
    const Points x_start = x_;
    const typename Skeleton<D>::State q_start =
        skeleton_ ? skeleton_->state() : typename Skeleton<D>::State{};
    int n = automatic ? 1 : spec_.load_steps;
    int budget = 4 * spec_.static_iterations; // automatic: all tries' Newton steps together
    // Automatic: where no try converges, the one that came closest at the full load counts
    // (more increments are not sure to get closer).
    struct Best {
      double r = std::numeric_limits<double>::infinity();
      Points x;
      typename Skeleton<D>::State q;
      int n = 1, iterations = 0, projected = 0;
      double rn = 0, ref = 0, floor = 0;
    } best;
    bool failed = false;
    for (;;) {
      bool ok = false;
      failed = false;
      try {
        for (int k = 1; k <= n; ++k) {
          set_load(double(k) / n);
          ok = newton(automatic ? std::min(spec_.static_iterations, budget - iterations)
                                : spec_.static_iterations);
        }
      } catch (const NumericalError&) {
        set_load(1.0); // the scene's loads, whatever happens next
        if (!automatic || (n >= 8 && best.x.size() == 0)) throw;
        failed = true; // (a matrix that does not factorise: try smaller increments)
      } catch (...) {
        set_load(1.0);
        throw;
      }
      last_solve_.converged = ok && !failed;
      last_solve_.load_steps = n;
      budget -= iterations;
      if (automatic && !last_solve_.converged && !failed && rn / ref < best.r) {
        best.r = rn / ref, best.x = x_, best.n = n, best.iterations = iterations;
        best.projected = last_solve_.projected, best.rn = rn, best.ref = ref, best.floor = floor;
        if (skeleton_) best.q = skeleton_->state();
      }
      if (last_solve_.converged || !automatic || n >= 8 || budget <= 0) break;
      last_solve_.discarded_iterations += iterations;
      iterations = 0;
      last_solve_.projected = 0;
      x_ = x_start;
      if (skeleton_) skeleton_->set_state(q_start);
      n *= 2;
    }
    if (!last_solve_.converged && best.x.size() > 0 && (failed || best.r < rn / ref)) {
      // (every Newton step of the tries is counted: the best one's, and the others' discarded)
      last_solve_.discarded_iterations += iterations - best.iterations;
      iterations = best.iterations;
      last_solve_.iterations = best.iterations, last_solve_.load_steps = best.n;
      last_solve_.projected = best.projected, last_solve_.at_floor = false;
      x_ = best.x, rn = best.rn, ref = best.ref, floor = best.floor;
      if (skeleton_) skeleton_->set_state(best.q);
    }
    set_load(1.0); // (the last increment's factor is 1 already: exactly the scene's loads)
  }
  last_solve_.residual = rn / ref;
  last_solve_.floor = floor / ref;
  v_.setZero();
  if (skeleton_)
    for (auto& w : bone_vel_) w.lin.setZero(), w.ang.setZero();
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
  // Advice that fits the integrator in use.
  switch (spec_.integrator) {
  case Integrator::SymplecticEuler:
    os << " (try a smaller dt or the implicit integrator)";
    break;
  case Integrator::ImplicitEuler:
  case Integrator::BDF2:
    os << " (try a smaller dt, or more Newton iterations per step: integrator/newton_iterations)";
    break;
  case Integrator::Static:
    os << " (try smaller load increments or a softer activation)";
    break;
  }
  throw NumericalError(os.str());
}

template <int D> void Simulation<D>::step() {
  save(good_); // the state to restore if the step fails (storage reused)
  const Points& x_good = good_.x;
  const Points& v_good = good_.v;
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
      step_implicit(spec_.dt, t_ + spec_.dt);
      break;
    case Integrator::BDF2:
      step_bdf2();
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
    restore(good_);
    throw;
  }
  t_ += spec_.dt;
  ++steps_;
  if (spec_.integrator == Integrator::BDF2) {
    prev_x_ = x_good, prev_v_ = v_good; // (storage reused after the first step)
    have_prev_ = true;
  }
  for (auto& s : splines_) s.inactive_steps += !s.active;
  if (spec_.energy_limit >= 0 && spec_.guard_every > 0 && steps_ % spec_.guard_every == 0) {
    ACTSPLINE_STAGE(kGuard);
    check_energy();
  }
}

template <int D> double Simulation<D>::energy_limit() const {
  if (spec_.energy_limit > 0) return spec_.energy_limit;
  // The floor: the elastic energy of the whole body at a uniform strain of 1e-3 (E eps^2 / 2 per
  // unit volume), so that a passive body at rest, whose energy is round-off, is not a failure.
  const double volume = mass_.sum() / spec_.material.density;
  const double floor = 0.5 * spec_.material.youngs * 1e-6 * volume;
  return 1e3 * (energy0_ + capacity_max_ + work_scale_) + floor;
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
    save(checked_);
    for (const auto& f : fields_) f->checkpoint();
    return;
  }
  std::ostringstream os;
  os << "step " << steps_ << " (t = " << t_ << " s): stage guard: energy " << E
     << " J exceeds the bound " << limit << " J (growing without a source)";
  const Points x_bad = x_;
  // Keep the last state that passed the guard: that is what a failed run writes to disk.
  restore(checked_);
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
  double E = 0.5 * v_.colwise().squaredNorm().dot(mass_.transpose());
  if (skeleton_)
    for (int b = 0; b < skeleton_->n_bones(); ++b) {
      const auto& w = bone_vel_[b];
      E += 0.5 * skeleton_->mass(b) * w.lin.squaredNorm() +
           0.5 * w.ang.dot(skeleton_->inertia(b) * w.ang);
    }
  return E;
}

template <int D> double Simulation<D>::spline_energy() const {
  double E = 0;
  for (int s = 0; s < int(splines_.size()); ++s)
    E += actspline::spline_energy<D>(spline_points(s), splines_[s].coef, splines_[s].alpha);
  return E;
}

template <int D> typename Simulation<D>::Vec Simulation<D>::linear_momentum() const {
  Vec p = v_ * mass_;
  if (skeleton_)
    for (int b = 0; b < skeleton_->n_bones(); ++b) p += skeleton_->mass(b) * bone_vel_[b].lin;
  return p;
}

template <int D> Eigen::VectorXd Simulation<D>::angular_momentum() const {
  const auto& m = mass_;
  typename Skeleton<D>::Ang L = Skeleton<D>::Ang::Zero();
  for (int j = 0; j < int(x_.cols()); ++j)
    L += m[j] * Skeleton<D>::torque(Vec(x_.col(j)), Vec(v_.col(j)));
  if (skeleton_)
    for (int b = 0; b < skeleton_->n_bones(); ++b)
      L +=
          skeleton_->mass(b) * Skeleton<D>::torque(skeleton_->centre_of_mass(b), bone_vel_[b].lin) +
          skeleton_->inertia(b) * bone_vel_[b].ang;
  return L;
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
  if (implicit_dynamics(spec_.integrator) && elastic_.is_linear() &&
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
