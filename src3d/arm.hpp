// The cartoon upper body of the paper's Figure 1: a torso with a head, a shoulder, the upper
// arm, the elbow, the forearm and a simple hand, fused from primitives and tetrahedralised by
// Gmsh (its C++ API, OpenCASCADE kernel), with three bones as conforming sub-volumes: the
// shoulder girdle (fixed to the torso), the humerus and one forearm bone.
//
// Why Gmsh: it meshes the exact CAD shape (a boolean fusion of spheres, cones and ellipsoids)
// with the bones as conforming regions, is deterministic with one thread, and its mesh was the
// best of the three candidates measured on this body at about 7000 tets (1st-percentile
// dihedral angle 26 degrees against 19 for TetGen on Gmsh's own surface and 19-27 for CGAL
// Mesh_3 on the implicit union, which is deterministic only without its time limits and costs a
// 215 MB install; README, "The arm").
//
// Frame: metres, y up, the arm held out sideways along +x (a T pose), z forward. The body is
// symmetric about z = 0.
#pragma once

#include "src3d/generators.hpp"

#include <string>
#include <vector>

namespace actspline::src3d {

struct ArmShape {
  double size = 0.026;      ///< target element size in the arm and shoulder [m]
  double torso_size = 0.07; ///< target element size in the torso and head [m]
  double bone_size = 0.75;  ///< element size in and on the bones, as a fraction of `size`
  /// Gmsh's tetrahedral optimiser works on tets whose quality is below this (0..1).
  double optimize_threshold = 0.45;
};

/// Landmarks of the body (rest positions, metres) that the skeleton and the muscles use.
struct ArmLandmarks {
  Eigen::Vector3d shoulder{0.19, 0.22, 0.0}; ///< centre of the ball joint
  Eigen::Vector3d elbow{0.50, 0.22, 0.0};    ///< centre of the hinge
  Eigen::Vector3d elbow_axis{0.0, 0.0, 1.0}; ///< flexion turns +x towards +y (palm up)
  Eigen::Vector3d wrist{0.76, 0.22, 0.0};
  double girdle_x0 = 0.05, girdle_x1 = 0.12, girdle_y = 0.20, girdle_r = 0.018;
  double humerus_x0 = 0.215, humerus_x1 = 0.475, humerus_r = 0.016;
  double forearm_x0 = 0.525, forearm_x1 = 0.75, forearm_r = 0.013;
};

/// Quality of a tetrahedral mesh: dihedral angles between the faces at each of the six edges,
/// and the radius ratio 3 r_in / r_circ (1 for the regular tetrahedron, 0 for a flat one).
struct TetQuality {
  double min_dihedral = 0; ///< [deg]
  double p01_dihedral = 0; ///< 1st percentile [deg]
  double max_dihedral = 0; ///< [deg]
  double worst_radius_ratio = 0;
  int worst_tet = -1; ///< the tet with the worst radius ratio
};
TetQuality tet_quality(const TetMesh& mesh);
/// Throws Error naming the worst tet when a mesh is degenerate: radius ratio below 0.01 or a
/// dihedral angle below 1 degree.
void check_quality(const TetQuality& quality);

struct ArmMesh {
  TetMesh mesh;
  /// Per tet: 0 tissue, 1 shoulder girdle, 2 humerus, 3 forearm bone.
  std::vector<int> region;
  ArmLandmarks landmarks;
  TetQuality quality;
  double mesh_seconds = 0; ///< time Gmsh took (or reading the cache)
  bool from_cache = false;
  std::string cache_file; ///< where it was cached (empty: not cached)
};
inline constexpr const char* kArmRegions[] = {"tissue", "girdle", "humerus", "forearm"};

/// Meshes the body (about 7000 tets at the default sizes). The same shape gives the same mesh,
/// bit for bit. When `cache_dir` is not empty and meshing takes more than `cache_after_s`
/// seconds, the mesh is kept there as a Gmsh file named after a hash of the shape and read back
/// the next time (0: always keep it).
/// Throws Error on bad sizes, a Gmsh failure, or a degenerate tet (radius ratio below 0.01 or a
/// dihedral angle below 1 degree), naming the tet and suggesting another size.
ArmMesh arm(const ArmShape& shape = {}, const std::string& cache_dir = "",
            double cache_after_s = 1.0);

/// The default cache directory: $ACTSPLINE_CACHE, else $XDG_CACHE_HOME/actspline, else
/// ~/.cache/actspline (empty if none can be named).
std::string default_cache_dir();

} // namespace actspline::src3d
