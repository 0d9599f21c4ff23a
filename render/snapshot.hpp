// The snapshot render draws: the core's read-only view of a simulation (core/snapshot.hpp),
// with the short names the 2D figures use.
#pragma once

#include "core/snapshot.hpp"

namespace actspline::render {

using Points2 = Simplex<2>::Points;
using Vec2 = Simplex<2>::Vec;
using Snapshot2 = Snapshot<2>;
using SplineSnapshot2 = SplineSnapshot<2>;

} // namespace actspline::render
