// The Gmsh half of the arm generator (src3d/arm.hpp): builds the body from OpenCASCADE
// primitives, embeds the bones, meshes it and writes the mesh. It runs in its own program,
// actspline-arm-mesher (src3d/arm_mesher_main.cpp), so that the actspline command and the tests
// do not load Gmsh and OpenCASCADE (about 80 shared libraries, 0.2 s at every start) unless a
// mesh has to be made.
#include "src3d/arm_gmsh.hpp"

#include "core/simplex.hpp"

#include <gmsh.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace actspline::src3d {

namespace {

// The body's primitives (metres; see arm.hpp for the frame). Fixed: a cartoon man, not a
// parameter study; `ArmShape` changes the resolution.
struct Body {
  Eigen::Vector3d torso_centre{0, 0, 0}, torso_axes{0.17, 0.30, 0.11};
  Eigen::Vector3d head{0, 0.38, 0};
  double head_r = 0.10;
  Eigen::Vector3d shoulder{0.18, 0.22, 0};
  double shoulder_r = 0.075;
  double upper_r0 = 0.06, upper_r1 = 0.045; // cone from the shoulder to the elbow
  double elbow_r = 0.045;
  double fore_r0 = 0.045, fore_r1 = 0.032; // cone from the elbow to the wrist
  Eigen::Vector3d hand{0.81, 0.22, 0}, hand_axes{0.065, 0.035, 0.045};
};

// Builds the model in Gmsh and meshes it, with physical groups 1 (tissue) and 2-4 (the bones).
// Caller holds the lock and has initialised Gmsh.
void mesh_with_gmsh(const ArmShape& shape) {
  namespace occ = gmsh::model::occ;
  namespace field = gmsh::model::mesh::field;
  const Body B;
  const ArmLandmarks L;
  gmsh::model::add("arm");
  // The body: the union of the primitives.
  const int torso = occ::addSphere(0, 0, 0, 1.0);
  occ::dilate({{3, torso}}, 0, 0, 0, B.torso_axes.x(), B.torso_axes.y(), B.torso_axes.z());
  const int head = occ::addSphere(B.head.x(), B.head.y(), B.head.z(), B.head_r);
  const int shoulder = occ::addSphere(B.shoulder.x(), B.shoulder.y(), B.shoulder.z(), B.shoulder_r);
  const Eigen::Vector3d& E = L.elbow;
  const int upper = occ::addCone(B.shoulder.x(), B.shoulder.y(), B.shoulder.z(),
                                 E.x() - B.shoulder.x(), 0, 0, B.upper_r0, B.upper_r1);
  const int elbow = occ::addSphere(E.x(), E.y(), E.z(), B.elbow_r);
  const int fore =
      occ::addCone(E.x(), E.y(), E.z(), L.wrist.x() - E.x(), 0, 0, B.fore_r0, B.fore_r1);
  const int hand = occ::addSphere(0, 0, 0, 1.0);
  occ::dilate({{3, hand}}, 0, 0, 0, B.hand_axes.x(), B.hand_axes.y(), B.hand_axes.z());
  occ::translate({{3, hand}}, B.hand.x(), B.hand.y(), B.hand.z());
  gmsh::vectorpair out;
  std::vector<gmsh::vectorpair> map;
  occ::fuse({{3, torso}}, {{3, head}, {3, shoulder}, {3, upper}, {3, elbow}, {3, fore}, {3, hand}},
            out, map);
  if (out.size() != 1) throw Error("arm: the body's primitives did not fuse into one volume");
  const int body = out[0].second;
  // The bones: capsules along x, embedded as conforming sub-volumes by a fragment.
  auto capsule = [&](double x0, double x1, double y, double r) {
    const int c = occ::addCylinder(x0, y, 0, x1 - x0, 0, 0, r);
    const int a = occ::addSphere(x0, y, 0, r), b = occ::addSphere(x1, y, 0, r);
    gmsh::vectorpair o;
    std::vector<gmsh::vectorpair> m;
    occ::fuse({{3, c}}, {{3, a}, {3, b}}, o, m);
    return o.at(0).second;
  };
  const int bones[3] = {capsule(L.girdle_x0, L.girdle_x1, L.girdle_y, L.girdle_r),
                        capsule(L.humerus_x0, L.humerus_x1, L.shoulder.y(), L.humerus_r),
                        capsule(L.forearm_x0, L.forearm_x1, L.elbow.y(), L.forearm_r)};
  occ::fragment({{3, body}}, {{3, bones[0]}, {3, bones[1]}, {3, bones[2]}}, out, map);
  occ::synchronize();
  // map[0]: the body's fragments (tissue and the bones' copies), map[1..3]: each bone's.
  std::vector<int> bone_volume(3, -1);
  for (int b = 0; b < 3; ++b) {
    if (map.at(size_t(b) + 1).size() != 1)
      throw Error("arm: bone " + std::string(kArmRegions[b + 1]) + " is not inside the body");
    bone_volume[size_t(b)] = map[size_t(b) + 1][0].second;
  }
  std::vector<int> tissue;
  for (const auto& [dim, tag] : map.at(0))
    if (std::find(bone_volume.begin(), bone_volume.end(), tag) == bone_volume.end())
      tissue.push_back(tag);
  if (tissue.empty()) throw Error("arm: no tissue volume after embedding the bones");
  gmsh::model::addPhysicalGroup(3, tissue, 1);
  for (int b = 0; b < 3; ++b) gmsh::model::addPhysicalGroup(3, {bone_volume[size_t(b)]}, b + 2);

  // Sizes: `size` in the arm and shoulder (x > 0.03), `torso_size` elsewhere with a smooth
  // transition, and bone_size * size inside the bones (they are thin: 13-18 mm radius).
  const int box = field::add("Box");
  field::setNumber(box, "VIn", shape.size);
  field::setNumber(box, "VOut", shape.torso_size);
  field::setNumber(box, "XMin", 0.03);
  field::setNumber(box, "XMax", 1.0);
  field::setNumber(box, "YMin", -1);
  field::setNumber(box, "YMax", 1);
  field::setNumber(box, "ZMin", -1);
  field::setNumber(box, "ZMax", 1);
  field::setNumber(box, "Thickness", 0.15);
  const int fine = field::add("MathEval");
  field::setString(fine, "F", std::to_string(shape.bone_size * shape.size));
  const int in_bones = field::add("Restrict");
  field::setNumber(in_bones, "InField", fine);
  // The bones' volumes, and their surfaces and curves (meshed first, they set the bones'
  // resolution).
  gmsh::vectorpair bone_tags, surfaces, curves;
  for (int v : bone_volume) bone_tags.emplace_back(3, v);
  gmsh::model::getBoundary(bone_tags, surfaces, false, false, false);
  gmsh::model::getBoundary(surfaces, curves, false, false, false);
  auto tags_of = [](const gmsh::vectorpair& dt) {
    std::vector<double> t;
    for (const auto& p : dt) t.push_back(std::abs(p.second));
    return t;
  };
  field::setNumbers(in_bones, "VolumesList", tags_of(bone_tags));
  field::setNumbers(in_bones, "SurfacesList", tags_of(surfaces));
  field::setNumbers(in_bones, "CurvesList", tags_of(curves));
  const int both = field::add("Min");
  field::setNumbers(both, "FieldsList", {double(box), double(in_bones)});
  field::setAsBackgroundMesh(both);
  gmsh::option::setNumber("Mesh.MeshSizeExtendFromBoundary", 0);
  gmsh::option::setNumber("Mesh.MeshSizeFromPoints", 0);
  gmsh::option::setNumber("Mesh.MeshSizeFromCurvature", 0);
  gmsh::option::setNumber("Mesh.Algorithm", 6);   // Frontal-Delaunay surfaces
  gmsh::option::setNumber("Mesh.Algorithm3D", 1); // Delaunay (HXT is not repeatable)
  gmsh::option::setNumber("Mesh.Optimize", 1);
  gmsh::option::setNumber("Mesh.OptimizeThreshold", shape.optimize_threshold);
  gmsh::model::mesh::generate(3);
}

} // namespace

void mesh_arm_with_gmsh(const ArmShape& shape, const std::string& path) {
  gmsh::initialize(0, nullptr, false);
  try {
    gmsh::option::setNumber("General.Terminal", 0);
    gmsh::option::setNumber("General.Verbosity", 0);
    gmsh::option::setNumber("General.NumThreads", 1);
    mesh_with_gmsh(shape);
    gmsh::option::setNumber("Mesh.MshFileVersion", 2.2);
    gmsh::option::setNumber("Mesh.SaveAll", 0);
    gmsh::write(path);
  } catch (const std::string& what) {
    gmsh::finalize();
    throw Error("arm: Gmsh failed: " + what);
  } catch (...) {
    gmsh::finalize();
    throw;
  }
  gmsh::finalize();
}

} // namespace actspline::src3d
