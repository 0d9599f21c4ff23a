#include "core/activation.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace actspline {

namespace {
void broadcast(const Eigen::VectorXd& v, Eigen::Index n, Eigen::VectorXd& out) {
  if (v.size() == 1)
    out.setConstant(n, v[0]);
  else
    out = v;
}
} // namespace

void Activation::evaluate(double t, const Eigen::VectorXd& s_mid, Eigen::VectorXd& out) const {
  const Eigen::Index n = s_mid.size();
  switch (kind) {
  case Kind::Constant:
    broadcast(alpha, n, out);
    return;
  case Kind::External:
    if (out.size() != n) broadcast(alpha, n, out); // otherwise: what the controller set
    return;
  case Kind::Keyframes: {
    if (t <= keys.front().time) return broadcast(keys.front().alpha, n, out);
    if (t >= keys.back().time) return broadcast(keys.back().alpha, n, out);
    const auto hi = std::upper_bound(keys.begin(), keys.end(), t,
                                     [](double x, const Key& k) { return x < k.time; });
    const auto lo = hi - 1;
    const double w = (t - lo->time) / (hi->time - lo->time);
    Eigen::VectorXd a, b;
    broadcast(lo->alpha, n, a);
    broadcast(hi->alpha, n, b);
    out = (1 - w) * a + w * b;
    return;
  }
  case Kind::Wave: {
    out.resize(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      const double arg = 2 * std::numbers::pi * (s_mid[i] / wavelength - frequency * t) + phase;
      out[i] = 1.0 - amplitude * std::max(0.0, std::sin(arg));
    }
    return;
  }
  }
}

bool Activation::constant_in_time() const {
  switch (kind) {
  case Kind::Constant:
  case Kind::External:
    return true;
  case Kind::Keyframes:
    return keys.size() == 1;
  case Kind::Wave:
    return amplitude == 0 || frequency == 0;
  }
  return false;
}

} // namespace actspline
