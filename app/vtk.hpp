// Files for ParaView (and any VTK reader): a run's body and splines as VTK XML files, one pair
// per observed step, and a .pvd time series of each.
//
//   DIR/vtk/body_NNNNN.vtu     UnstructuredGrid: current positions, tetrahedra (triangles in
//                              2D, z = 0), point data displacement x - X0 [m], velocity [m/s],
//                              activation_force W^T f [N]; cell data energy_density [J/m^3],
//                              inverted (1 where det F <= 0), and with a skeleton bone (the
//                              index of the bone an element is part of, -1 for tissue).
//   DIR/vtk/splines_NNNNN.vtp  PolyData: the spline points p = B x, one line cell per segment;
//                              point data force f_i [N] (eq. 6); cell data alpha and spline (its
//                              index in the scene).
//   DIR/body.pvd, DIR/splines.pvd   Collections with one DataSet per file and its time [s].
// Data arrays are base64 binary inline (a UInt32 byte count, then the little-endian values) or
// ASCII. Everything is written from the snapshot the core hands out, plus the velocities.
#pragma once

#include "app/output_spec.hpp"
#include "app/schema.hpp"
#include "core/snapshot.hpp"

#include <string>
#include <utility>
#include <vector>

namespace actspline::app {

/// Elements of `s` with det F <= 0 (the signed measure of the current element has lost the sign
/// of the rest element's): 1, else 0.
template <int D> std::vector<unsigned char> inverted_flags(const Snapshot<D>& s);

/// The body of `s` with velocities `v` (D x #V) as a .vtu file.
template <int D>
void write_vtu(const std::string& path, const Snapshot<D>& s, const typename Simplex<D>::Points& v,
               bool ascii);

/// The splines of `s` as a .vtp file.
template <int D> void write_vtp(const std::string& path, const Snapshot<D>& s, bool ascii);

/// A ParaView collection: (time [s], file relative to the .pvd) per data set.
void write_pvd(const std::string& path, const std::vector<std::pair<double, std::string>>& sets);

/// The series a run writes (outputs.vtk): write() per observed step, finish() for the .pvd files.
template <int D> class VtkSeries {
public:
  VtkSeries(const VtkOutput& spec, std::string dir);
  void write(const Snapshot<D>& s, const typename Simplex<D>::Points& v);
  /// Writes the .pvd files; returns what was written (report["vtk"]).
  json finish();

private:
  VtkOutput spec_;
  std::string dir_;
  std::vector<std::pair<double, std::string>> body_, splines_;
  double ms_ = 0;
};

extern template class VtkSeries<2>;
extern template class VtkSeries<3>;

} // namespace actspline::app
