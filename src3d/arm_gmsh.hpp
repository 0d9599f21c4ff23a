// The Gmsh half of the arm generator: only the actspline-arm-mesher program links it.
#pragma once

#include "src3d/arm.hpp"

#include <string>

namespace actspline::src3d {

/// Meshes the arm body with Gmsh and writes it to `path` (MSH 2.2, ASCII, physical groups 1
/// tissue, 2 girdle, 3 humerus, 4 forearm bone). Throws Error on a Gmsh failure.
void mesh_arm_with_gmsh(const ArmShape& shape, const std::string& path);

} // namespace actspline::src3d
