// Fuzz target: the Gmsh reader (core/gmsh.cpp), as a 2D and as a 3D mesh. Every input must be
// read or refused with a one-line actspline::Error; what it reads must be a valid mesh.
#include "core/gmsh.hpp"
#include "tests/fuzz/fuzz_support.hpp"

namespace {

template <int D> void read(const std::string& path) {
  try {
    const auto m = actspline::read_gmsh<D>(path);
    // What the reader promises (core/gmsh.hpp): every element's vertices exist, one region per
    // element, finite coordinates.
    if (m.region.size() != size_t(m.T.cols()) || !m.X.allFinite()) std::abort();
    for (int e = 0; e < m.T.cols(); ++e)
      for (int a = 0; a <= D; ++a)
        if (m.T(a, e) < 0 || m.T(a, e) >= m.X.cols()) std::abort();
  } catch (const std::runtime_error& e) {
    actspline::fuzz::check_message(e);
  }
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static actspline::fuzz::MemoryFile file;
  const std::string& path = file.write(data, size);
  read<2>(path);
  read<3>(path);
  return 0;
}
