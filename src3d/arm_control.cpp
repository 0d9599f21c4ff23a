#include "src3d/arm_control.hpp"

#include "core/skeleton.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <set>

namespace actspline::src3d {

namespace {
constexpr double kDeg = 180 / 3.14159265358979323846;
} // namespace

ArmController::ArmController(std::shared_ptr<const Mesh<3>> mesh, SimulationSpec<3> spec,
                             std::vector<JointControl> joints, ArmControlOptions options)
    : joints_(std::move(joints)), options_(options) {
  if (joints_.empty()) throw Error("arm control: no joints to control");
  if (!(options_.alpha_min > 0 && options_.alpha_min < 1))
    throw Error("arm control: alpha_min must be in (0, 1)");
  spec.integrator = Integrator::ImplicitEuler;
  spec.material.rayleigh_mass += options_.extra_damping;
  const int n_splines = static_cast<int>(spec.splines.size());
  sim_ = std::make_unique<Simulation<3>>(std::move(mesh), std::move(spec));
  const Skeleton<3>* sk = sim_->skeleton();
  if (!sk) throw Error("arm control: the scene has no bones");
  std::set<int> used;
  for (const JointControl& j : joints_) {
    if (j.bone < 0 || j.bone >= sk->n_bones()) throw Error("arm control: no such bone");
    if (j.angle == JointControl::Angle::Hinge &&
        sk->spec(j.bone).joint.type != JointSpec<3>::Type::Hinge)
      throw Error("arm control: bone " + sk->spec(j.bone).name + " has no hinge angle");
    for (int s : {j.agonist, j.antagonist}) {
      if (s < 0 || s >= n_splines) throw Error("arm control: no such muscle spline");
      if (!used.insert(s).second)
        throw Error("arm control: spline " + sim_->splines()[s].name + " drives two joints");
    }
  }
}

std::vector<double> ArmController::angles() const {
  const Skeleton<3>& sk = *sim_->skeleton();
  Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  if (sim_->spec().gravity.norm() > 0) up = -sim_->spec().gravity.normalized();
  std::vector<double> out;
  for (const JointControl& j : joints_) {
    if (j.angle == JointControl::Angle::Hinge) {
      out.push_back(sk.angle(j.bone) * kDeg);
    } else {
      const Eigen::Vector3d axis = sk.bone_axis(j.bone);
      out.push_back(std::asin(std::clamp(axis.normalized().dot(up), -1.0, 1.0)) * kDeg);
    }
  }
  return out;
}

bool ArmController::relax(const std::vector<double>& drive) {
  for (std::size_t k = 0; k < joints_.size(); ++k) {
    const double u = std::clamp(drive[k], -1.0, 1.0);
    const double a = 1 - std::abs(u) * (1 - options_.alpha_min);
    sim_->set_alpha(joints_[k].agonist, Eigen::VectorXd::Constant(1, u > 0 ? a : 1.0));
    sim_->set_alpha(joints_[k].antagonist, Eigen::VectorXd::Constant(1, u < 0 ? a : 1.0));
  }
  int slow = 0;
  for (int i = 0; i < options_.max_settle_steps; ++i) {
    sim_->step();
    ++steps_;
    double vmax = 0;
    for (const auto& t : sim_->bone_velocities()) vmax = std::max(vmax, t.lin.norm());
    vmax = std::max(vmax, sim_->v().colwise().norm().maxCoeff());
    // Settled: three steps in a row below the speed (one slow step can be a turning point).
    slow = vmax < options_.settle_speed ? slow + 1 : 0;
    if (slow >= 3 && i >= 5) return true;
  }
  return false;
}

ArmControlResult ArmController::solve(const std::vector<double>& target_deg) {
  const int n = static_cast<int>(joints_.size());
  if (static_cast<int>(target_deg.size()) != n)
    throw Error("arm control: one target per controlled joint");
  ArmControlResult res;
  res.target = target_deg;
  const Eigen::Map<const Eigen::VectorXd> target(target_deg.data(), n);
  auto measure = [&](const Eigen::VectorXd& u, bool& settled) {
    settled = relax(std::vector<double>(u.data(), u.data() + n));
    ++res.iterations;
    const std::vector<double> a = angles();
    return Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(a.data(), n));
  };
  const long steps0 = steps_;

  // The first equilibrium: no drive; then a finite-difference Jacobian, one probe per joint.
  Eigen::VectorXd u = Eigen::VectorXd::Zero(n);
  bool settled = true;
  Eigen::VectorXd theta = measure(u, settled);
  Eigen::MatrixXd J(n, n);
  for (int k = 0; k < n; ++k) {
    Eigen::VectorXd up = u;
    up[k] += options_.probe;
    bool s = true;
    J.col(k) = (measure(up, s) - theta) / options_.probe;
  }
  // The probes moved the state; the equilibrium of u is measured again from there (the
  // arm's equilibria are unique in practice, but the next step starts from a known one).
  theta = measure(u, settled);

  struct Best {
    double err = INFINITY;
    Eigen::VectorXd u, theta;
  } best;
  auto record = [&](const Eigen::VectorXd& uu, const Eigen::VectorXd& th) {
    const double err = (th - target).cwiseAbs().maxCoeff();
    res.max_error.push_back(err);
    if (err < best.err) {
      best.err = err, best.u = uu, best.theta = th;
    }
    return err;
  };
  double err = record(u, theta);
  for (int it = 0; it < options_.max_iterations && !(err <= options_.tolerance && settled); ++it) {
    // Newton step on the secant Jacobian; a singular one falls back to its diagonal.
    Eigen::FullPivLU<Eigen::MatrixXd> lu(J);
    Eigen::VectorXd du =
        lu.isInvertible()
            ? Eigen::VectorXd(lu.solve(target - theta))
            : Eigen::VectorXd(
                  (target - theta).cwiseQuotient(J.diagonal().cwiseAbs().cwiseMax(1e-6)));
    Eigen::VectorXd un = (u + du).cwiseMax(-1.0).cwiseMin(1.0);
    du = un - u;
    if (du.norm() < 1e-9) break; // clamped: the target is out of reach
    const Eigen::VectorXd th = measure(un, settled);
    // Broyden's update: J du = d theta from now on.
    J += ((th - theta) - J * du) * du.transpose() / du.squaredNorm();
    u = un, theta = th;
    err = record(u, theta);
  }
  // The state ends at the last equilibrium; return the best one (re-relaxed if it was earlier).
  if (best.err < err) {
    u = best.u;
    theta = measure(u, settled);
    err = record(u, theta);
  }
  res.drive.assign(u.data(), u.data() + n);
  res.angle.assign(theta.data(), theta.data() + n);
  res.alpha.clear();
  for (const auto& sp : sim_->splines()) res.alpha.push_back(sp.alpha);
  res.settled = settled;
  res.converged = settled && err <= options_.tolerance;
  res.steps = steps_ - steps0;
  return res;
}

} // namespace actspline::src3d
