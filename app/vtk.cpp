#include "app/vtk.hpp"

#include "app/outputs.hpp"
#include "app/run.hpp"

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>

namespace actspline::app {

namespace {

// One <DataArray> element: `values` (n_components per tuple) in VTK's type `type`.
template <class T>
void data_array(std::ostringstream& os, const char* type, const std::string& name, int components,
                const std::vector<T>& values, bool ascii) {
  os << "        <DataArray type=\"" << type << "\"";
  if (!name.empty()) os << " Name=\"" << name << "\"";
  if (components > 1) os << " NumberOfComponents=\"" << components << "\"";
  os << " format=\"" << (ascii ? "ascii" : "binary") << "\">\n          ";
  if (ascii) {
    char buf[40];
    for (size_t i = 0; i < values.size(); ++i) {
      if constexpr (std::is_floating_point_v<T>)
        std::snprintf(buf, sizeof buf, "%.17g", double(values[i]));
      else
        std::snprintf(buf, sizeof buf, "%lld", (long long)values[i]);
      os << buf << ((i + 1) % 9 == 0 && i + 1 < values.size() ? "\n          " : " ");
    }
  } else {
    // Uncompressed binary: base64 of a UInt32 byte count followed by the raw values (the
    // machines this runs on are little-endian, as the header says).
    const std::uint32_t bytes = std::uint32_t(values.size() * sizeof(T));
    std::string raw(sizeof bytes + bytes, '\0');
    std::memcpy(raw.data(), &bytes, sizeof bytes);
    if (bytes > 0) std::memcpy(raw.data() + sizeof bytes, values.data(), bytes);
    os << base64(raw);
  }
  os << "\n        </DataArray>\n";
}

// D x N columns as N x 3 tuples (z = 0 in 2D).
template <class M> std::vector<double> tuples3(const M& X) {
  std::vector<double> out(size_t(3 * X.cols()), 0.0);
  for (Eigen::Index j = 0; j < X.cols(); ++j)
    for (Eigen::Index d = 0; d < X.rows() && d < 3; ++d) out[size_t(3 * j + d)] = X(d, j);
  return out;
}

const char* header() {
  return "<?xml version=\"1.0\"?>\n";
}

std::string vtk_file(const char* type) {
  std::string s = "<VTKFile type=\"";
  s += type;
  s += "\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n";
  return s;
}

} // namespace

template <int D> std::vector<unsigned char> inverted_flags(const Snapshot<D>& s) {
  std::vector<unsigned char> out(size_t(s.T.cols()), 0);
  for (Eigen::Index e = 0; e < s.T.cols(); ++e) {
    typename Simplex<D>::Mat Dx, DX;
    for (int k = 0; k < D; ++k) {
      Dx.col(k) = s.x.col(s.T(k + 1, e)) - s.x.col(s.T(0, e));
      DX.col(k) = s.X0.col(s.T(k + 1, e)) - s.X0.col(s.T(0, e));
    }
    // det F = det(Dx) / det(DX).
    out[size_t(e)] = Dx.determinant() * DX.determinant() <= 0 ? 1 : 0;
  }
  return out;
}

template <int D>
void write_vtu(const std::string& path, const Snapshot<D>& s, const typename Simplex<D>::Points& v,
               bool ascii) {
  const Eigen::Index nv = s.x.cols(), ne = s.T.cols();
  std::ostringstream os;
  os << header() << vtk_file("UnstructuredGrid") << "  <UnstructuredGrid>\n"
     << "    <Piece NumberOfPoints=\"" << nv << "\" NumberOfCells=\"" << ne << "\">\n";
  os << "      <PointData Vectors=\"displacement\">\n";
  data_array(os, "Float64", "displacement", 3, tuples3(s.x - s.X0), ascii);
  data_array(os, "Float64", "velocity", 3, tuples3(v), ascii);
  if (s.F_act.cols() == nv)
    data_array(os, "Float64", "activation_force", 3, tuples3(s.F_act), ascii);
  os << "      </PointData>\n      <CellData Scalars=\"energy_density\">\n";
  if (s.energy_density.size() == ne) {
    std::vector<double> e(s.energy_density.data(), s.energy_density.data() + ne);
    data_array(os, "Float64", "energy_density", 1, e, ascii);
  }
  data_array(os, "UInt8", "inverted", 1, inverted_flags(s), ascii);
  if (!s.bones.empty()) { // which bone each element is part of, -1 for tissue
    std::vector<std::int32_t> bone(ne, -1);
    for (size_t b = 0; b < s.bones.size(); ++b)
      for (int e : s.bones[b].elements)
        if (e >= 0 && e < ne) bone[e] = std::int32_t(b);
    data_array(os, "Int32", "bone", 1, bone, ascii);
  }
  os << "      </CellData>\n      <Points>\n";
  data_array(os, "Float64", "", 3, tuples3(s.x), ascii);
  os << "      </Points>\n      <Cells>\n";
  std::vector<std::int32_t> conn, offsets;
  std::vector<std::uint8_t> types(size_t(ne), D == 3 ? 10 : 5); // VTK_TETRA, VTK_TRIANGLE
  for (Eigen::Index e = 0; e < ne; ++e) {
    for (int k = 0; k <= D; ++k) conn.push_back(s.T(k, e));
    offsets.push_back(std::int32_t(conn.size()));
  }
  data_array(os, "Int32", "connectivity", 1, conn, ascii);
  data_array(os, "Int32", "offsets", 1, offsets, ascii);
  data_array(os, "UInt8", "types", 1, types, ascii);
  os << "      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n";
  write_atomically(path, os.str());
}

template <int D> void write_vtp(const std::string& path, const Snapshot<D>& s, bool ascii) {
  Eigen::Index np = 0, nl = 0;
  for (const auto& sp : s.splines)
    np += sp.p.cols(), nl += std::max<Eigen::Index>(0, sp.p.cols() - 1);
  std::vector<double> points, force, alpha;
  std::vector<std::int32_t> conn, offsets, index;
  for (size_t k = 0; k < s.splines.size(); ++k) {
    const auto& sp = s.splines[k];
    const std::int32_t first = std::int32_t(points.size() / 3);
    const auto P = tuples3(sp.p), F = tuples3(sp.f);
    points.insert(points.end(), P.begin(), P.end());
    if (sp.f.cols() == sp.p.cols())
      force.insert(force.end(), F.begin(), F.end());
    else
      force.resize(points.size(), 0.0);
    for (Eigen::Index i = 0; i + 1 < sp.p.cols(); ++i) {
      conn.push_back(first + std::int32_t(i)), conn.push_back(first + std::int32_t(i) + 1);
      offsets.push_back(std::int32_t(conn.size()));
      alpha.push_back(i < sp.alpha.size() ? sp.alpha[i] : 1.0);
      index.push_back(std::int32_t(k));
    }
  }
  std::ostringstream os;
  os << header() << vtk_file("PolyData") << "  <PolyData>\n"
     << "    <Piece NumberOfPoints=\"" << np << "\" NumberOfVerts=\"0\" NumberOfLines=\"" << nl
     << "\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n";
  os << "      <PointData Vectors=\"force\">\n";
  data_array(os, "Float64", "force", 3, force, ascii);
  os << "      </PointData>\n      <CellData Scalars=\"alpha\">\n";
  data_array(os, "Float64", "alpha", 1, alpha, ascii);
  data_array(os, "Int32", "spline", 1, index, ascii);
  os << "      </CellData>\n      <Points>\n";
  data_array(os, "Float64", "", 3, points, ascii);
  os << "      </Points>\n      <Lines>\n";
  data_array(os, "Int32", "connectivity", 1, conn, ascii);
  data_array(os, "Int32", "offsets", 1, offsets, ascii);
  os << "      </Lines>\n    </Piece>\n  </PolyData>\n</VTKFile>\n";
  write_atomically(path, os.str());
}

void write_pvd(const std::string& path, const std::vector<std::pair<double, std::string>>& sets) {
  std::ostringstream os;
  os << header() << "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
     << "  <Collection>\n";
  char t[40];
  for (const auto& [time, file] : sets) {
    std::snprintf(t, sizeof t, "%.9g", time);
    os << "    <DataSet timestep=\"" << t << "\" group=\"\" part=\"0\" file=\"" << file << "\"/>\n";
  }
  os << "  </Collection>\n</VTKFile>\n";
  write_atomically(path, os.str());
}

template <int D>
VtkSeries<D>::VtkSeries(const VtkOutput& spec, std::string dir)
    : spec_(spec), dir_(std::move(dir)) {
  namespace fs = std::filesystem;
  fs::create_directories(dir_ + "/vtk");
  for (const auto& e : fs::directory_iterator(dir_ + "/vtk")) { // stale files of an older run
    const std::string n = e.path().filename().string();
    if (n.rfind("body_", 0) == 0 || n.rfind("splines_", 0) == 0) fs::remove(e.path());
  }
}

template <int D>
void VtkSeries<D>::write(const Snapshot<D>& s, const typename Simplex<D>::Points& v) {
  const auto t0 = std::chrono::steady_clock::now();
  char name[48];
  const bool ascii = spec_.encoding == "ascii";
  std::snprintf(name, sizeof name, "vtk/body_%05zu.vtu", body_.size());
  write_vtu(dir_ + "/" + name, s, v, ascii);
  body_.push_back({s.time, name});
  std::snprintf(name, sizeof name, "vtk/splines_%05zu.vtp", splines_.size());
  write_vtp(dir_ + "/" + name, s, ascii);
  splines_.push_back({s.time, name});
  ms_ += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

template <int D> json VtkSeries<D>::finish() {
  write_pvd(dir_ + "/body.pvd", body_);
  write_pvd(dir_ + "/splines.pvd", splines_);
  return {{"files", body_.size() + splines_.size() + 2},
          {"steps", body_.size()},
          {"every", spec_.every},
          {"encoding", spec_.encoding},
          {"series", {"body.pvd", "splines.pvd"}},
          {"ms_per_step", body_.empty() ? 0.0 : ms_ / double(body_.size())}};
}

template std::vector<unsigned char> inverted_flags(const Snapshot<2>&);
template std::vector<unsigned char> inverted_flags(const Snapshot<3>&);
template void write_vtu<2>(const std::string&, const Snapshot<2>&, const Simplex<2>::Points&, bool);
template void write_vtu<3>(const std::string&, const Snapshot<3>&, const Simplex<3>::Points&, bool);
template void write_vtp<2>(const std::string&, const Snapshot<2>&, bool);
template void write_vtp<3>(const std::string&, const Snapshot<3>&, bool);
template class VtkSeries<2>;
template class VtkSeries<3>;

} // namespace actspline::app
