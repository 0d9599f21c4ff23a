// Activation: the per-segment contraction factors alpha_i(t) of a spline (DESIGN.md §1).
#pragma once

#include <Eigen/Core>

#include <vector>

namespace actspline {

struct Activation {
  enum class Kind {
    Constant,  ///< alpha fixed for the whole run
    Keyframes, ///< alpha piecewise linear in time between keys, held before the first/after the
               ///< last
    Wave,      ///< travelling wave alpha = 1 - A max(0, sin(2 pi (s / lambda - f t) + phase))
    External,  ///< set from outside between steps (Simulation::set_alpha: a controller)
  };
  Kind kind = Kind::Constant;
  /// Constant alpha: one value for every segment, or one per segment.
  Eigen::VectorXd alpha = Eigen::VectorXd::Ones(1);
  struct Key {
    double time;           ///< [s]
    Eigen::VectorXd alpha; ///< one value, or one per segment
  };
  std::vector<Key> keys;   ///< sorted by time
  double amplitude = 0.2;  ///< A [-]: alpha goes down to 1 - A
  double wavelength = 1.0; ///< lambda [m] of arc length
  double frequency = 1.0;  ///< f [Hz]
  double phase = 0.0;      ///< [rad]

  /// alpha_i at time t for segments whose mid-points lie at arc lengths s_mid (size n).
  void evaluate(double t, const Eigen::VectorXd& s_mid, Eigen::VectorXd& out) const;
  /// True if evaluate() never changes alpha during the run (External: the caller changes it).
  bool constant_in_time() const;
};

} // namespace actspline
