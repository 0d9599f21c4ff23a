// actspline-arm-mesher: meshes the arm body of src3d/arm.hpp with Gmsh into a .msh file. Run
// by src3d::arm() when the mesh is not in the cache; not meant to be run by hand.
//
//   actspline-arm-mesher SIZE TORSO_SIZE BONE_SIZE OPTIMIZE_THRESHOLD OUT.msh
//
// Exit status 0, or 1 with one line on stderr.
#include "src3d/arm_gmsh.hpp"

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

// LeakSanitizer (the Debug build of .ci/setup --sanitize): Gmsh and OpenCASCADE keep
// allocations of their meshers until exit, which LSan would report as leaks and turn into exit
// status 1 of every meshing. Only those libraries are exempt. Unused in ordinary builds.
extern "C" const char* __lsan_default_suppressions() {
  return "leak:libgmsh.so\n"
         "leak:libTK\n";
}

int main(int argc, char** argv) {
  if (argc != 6) {
    std::fprintf(
        stderr,
        "usage: actspline-arm-mesher SIZE TORSO_SIZE BONE_SIZE OPTIMIZE_THRESHOLD OUT.msh\n");
    return 1;
  }
  try {
    actspline::src3d::ArmShape shape;
    shape.size = std::stod(argv[1]);
    shape.torso_size = std::stod(argv[2]);
    shape.bone_size = std::stod(argv[3]);
    shape.optimize_threshold = std::stod(argv[4]);
    actspline::src3d::mesh_arm_with_gmsh(shape, argv[5]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}
