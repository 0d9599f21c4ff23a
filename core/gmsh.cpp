#include "core/gmsh.hpp"
#include "core/text.hpp"

#include <Eigen/Dense>

#include <array>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace actspline {

namespace {

/// The file as a sequence of non-blank lines, each split into whitespace-separated tokens,
/// with the line number kept for error messages.
class Lines {
public:
  explicit Lines(const std::string& path) : path_(path), in_(open(path)) {
    if (!in_) throw Error("cannot open mesh file '" + path + "'");
    std::error_code ec;
    size_ = std::filesystem::file_size(path, ec);
    if (ec) size_ = 0;
  }
  std::uintmax_t file_size() const { return size_; }
  /// Opens only regular files: a FIFO or a device would block or never end.
  static std::ifstream open(const std::string& path) {
    std::error_code ec;
    const auto st = std::filesystem::status(path, ec);
    if (!ec && std::filesystem::exists(st) && !std::filesystem::is_regular_file(st))
      throw Error("mesh file '" + path +
                  "' is not a regular file (a directory, FIFO or device); give a .msh file");
    return std::ifstream(path);
  }

  /// Advances to the next non-blank line; false at end of file.
  bool next() {
    while (std::getline(in_, text_)) {
      ++number_;
      if (!text_.empty() && text_.back() == '\r') text_.pop_back();
      split();
      if (!tokens_.empty()) return true;
    }
    tokens_.clear();
    text_.clear();
    return false;
  }

  /// Advances to the next line, which must exist (`what` names what it should hold).
  void need(const std::string& what) {
    if (!next())
      throw Error(path_ + ":" + std::to_string(number_) + ": expected " + what +
                  ", got end of file");
  }

  const std::vector<std::string_view>& tokens() const { return tokens_; }
  std::string_view trimmed() const { return tokens_.empty() ? std::string_view{} : whole_; }
  int number() const { return number_; }
  const std::string& path() const { return path_; }

  [[noreturn]] void fail_at(int line, const std::string& what) const {
    // Every message quotes the file's text escaped: it stays one line whatever the file holds.
    throw Error(path_ + ":" + std::to_string(line) + ": " + printable(what, what.size()));
  }
  [[noreturn]] void fail(const std::string& what) const { fail_at(number_, what); }
  /// "expected <what>, got '<line>'".
  [[noreturn]] void expected(const std::string& what) const {
    fail("expected " + what + ", got '" + printable(whole_) + "'");
  }

  long long integer(size_t i, const std::string& what) const {
    long long v = 0;
    if (i >= tokens_.size()) expected(what);
    const auto t = tokens_[i];
    const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (r.ec != std::errc() || r.ptr != t.data() + t.size()) expected(what);
    return v;
  }
  double real(size_t i, const std::string& what) const {
    double v = 0;
    if (i >= tokens_.size()) expected(what);
    const auto t = tokens_[i];
    const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (r.ec != std::errc() || r.ptr != t.data() + t.size() || !std::isfinite(v)) expected(what);
    return v;
  }
  /// The line must have exactly n tokens (at least n when `at_least`).
  void count(size_t n, const std::string& what, bool at_least = false) const {
    if (at_least ? tokens_.size() < n : tokens_.size() != n) expected(what);
  }

private:
  std::uintmax_t size_ = 0;
  void split() {
    tokens_.clear();
    const std::string_view s(text_);
    size_t i = 0;
    while (i < s.size()) {
      while (i < s.size() && (s[i] == ' ' || s[i] == '\t')) ++i;
      const size_t b = i;
      while (i < s.size() && s[i] != ' ' && s[i] != '\t') ++i;
      if (i > b) tokens_.push_back(s.substr(b, i - b));
    }
    whole_ =
        tokens_.empty()
            ? std::string_view{}
            : std::string_view(tokens_.front().data(),
                               static_cast<size_t>(tokens_.back().data() + tokens_.back().size() -
                                                   tokens_.front().data()));
  }

  std::string path_;
  std::ifstream in_;
  std::string text_;
  std::vector<std::string_view> tokens_;
  std::string_view whole_;
  int number_ = 0;
};

struct Node {
  double x[3];
  int line;
};

template <int D> struct RawElement {
  long long tag;
  std::array<long long, D + 1> nodes;
  int line;
  long long region; ///< physical tag (2.x: the first tag); 4.1: the entity tag until resolved
};

/// Element dimension of the Gmsh element types up to 31 (-1 if unknown): points (15), lines
/// (1, 8, 26-28), triangles and quads (2, 3, 9, 10, 16, 20-25), volumes (4-7, 11-14, 17-19,
/// 29-31).
int element_dim(long long type) {
  static constexpr std::array<int, 32> kDim{-1, 1, 2, 2, 3, 3, 3, 3, 1, 2, 2, 3, 3, 3, 3, 0,
                                            2,  3, 3, 3, 2, 2, 2, 2, 2, 2, 1, 1, 1, 3, 3, 3};
  return type >= 0 && type < 32 ? kDim[static_cast<size_t>(type)] : -1;
}

template <int D> struct Parser {
  static constexpr long long kType = D == 2 ? 2 : 4;
  static constexpr const char* kName = D == 2 ? "3-node triangles" : "4-node tetrahedra";

  explicit Parser(Lines& lines) : in(lines) {}

  Lines& in;
  bool v4 = false;
  std::vector<Node> nodes;
  std::unordered_map<long long, int> node_index;
  std::vector<RawElement<D>> elements;
  std::array<long long, 3> lower{}; ///< skipped elements of dimension 0, 1, 2 (< D)

  /// An element of another type than kType: lower-dimensional ones (boundary points, lines and,
  /// in 3D, faces, which Gmsh writes with every mesh) are counted and skipped; anything else
  /// would silently drop part of the body, so it is an error.
  void other(long long tag, long long type) {
    const int dim = element_dim(type);
    if (dim >= 0 && dim < D) {
      ++lower[size_t(dim)];
      return;
    }
    if (dim < 0)
      in.fail("element " + std::to_string(tag) + " has Gmsh type " + std::to_string(type) +
              ", which this reader does not know (it reads " + kName + ", type " +
              std::to_string(kType) + ")");
    if (dim > D)
      in.fail("element " + std::to_string(tag) + " is " + std::to_string(dim) + "D (Gmsh type " +
              std::to_string(type) + ") in a " + std::to_string(D) + "D scene; set dimension to " +
              std::to_string(dim) + " to read this mesh");
    in.fail("element " + std::to_string(tag) + " has Gmsh type " + std::to_string(type) + ", a " +
            std::to_string(D) + "D element other than " + kName +
            " (quads or higher order are not supported; re-mesh with first-order simplices)");
  }
  /// 4.1 $Entities: the first physical tag of each entity of dimension D.
  std::unordered_map<long long, long long> entity_physical;

  void add_node(long long tag, const double* x, int line) {
    if (!node_index.emplace(tag, static_cast<int>(nodes.size())).second)
      in.fail_at(line, "node " + std::to_string(tag) + " is defined twice");
    nodes.push_back({{x[0], x[1], x[2]}, line});
  }

  void end_section(const std::string& name) {
    in.need("$End" + name);
    if (in.trimmed() != "$End" + name) in.expected("$End" + name);
  }

  void read_nodes() {
    if (!v4) {
      in.need("the number of nodes");
      in.count(1, "the number of nodes");
      const long long n = in.integer(0, "the number of nodes");
      if (n < 0) in.expected("a non-negative number of nodes");
      for (long long i = 0; i < n; ++i) {
        in.need("a node 'tag x y z'");
        const char* what = "a node 'tag x y z'";
        in.count(4, what);
        const double x[3] = {in.real(1, what), in.real(2, what), in.real(3, what)};
        add_node(in.integer(0, what), x, in.number());
      }
    } else {
      const char* head = "'numEntityBlocks numNodes minNodeTag maxNodeTag'";
      in.need(head);
      in.count(4, head);
      const long long blocks = in.integer(0, head), total = in.integer(1, head);
      if (blocks < 0 || total < 0) in.expected(head);
      long long seen = 0;
      for (long long b = 0; b < blocks; ++b) {
        const char* bh = "a node block 'entityDim entityTag parametric numNodesInBlock'";
        in.need(bh);
        in.count(4, bh);
        const long long n = in.integer(3, bh);
        if (n < 0) in.expected(bh);
        // A node takes at least two lines of 2 bytes or more: a count the file cannot hold is an
        // error before anything is allocated for it.
        if (double(n) * 4 > double(in.file_size()))
          in.fail("the node block announces " + std::to_string(n) + " nodes, more than the file (" +
                  std::to_string(in.file_size()) + " bytes) can hold");
        std::vector<long long> tags;
        for (long long i = 0; i < n; ++i) {
          in.need("a node tag");
          in.count(1, "a node tag");
          tags.push_back(in.integer(0, "a node tag"));
        }
        for (long long t : tags) {
          const char* what = "node coordinates 'x y z'";
          in.need(what);
          in.count(3, what, true);
          const double x[3] = {in.real(0, what), in.real(1, what), in.real(2, what)};
          add_node(t, x, in.number());
        }
        seen += n;
      }
      if (seen != total)
        in.fail("$Nodes announces " + std::to_string(total) + " nodes but its blocks hold " +
                std::to_string(seen));
    }
    end_section("Nodes");
  }

  void add_element(long long tag, size_t first, int line, long long region) {
    RawElement<D> e{tag, {}, line, region};
    for (int k = 0; k <= D; ++k)
      e.nodes[static_cast<size_t>(k)] = in.integer(first + static_cast<size_t>(k), "a node tag");
    elements.push_back(e);
  }

  void read_elements() {
    if (!v4) {
      in.need("the number of elements");
      in.count(1, "the number of elements");
      const long long n = in.integer(0, "the number of elements");
      if (n < 0) in.expected("a non-negative number of elements");
      for (long long i = 0; i < n; ++i) {
        const char* what = "an element 'tag type ntags tags... nodes...'";
        in.need(what);
        in.count(3, what, true);
        const long long tag = in.integer(0, what), type = in.integer(1, what);
        const long long ntags = in.integer(2, what);
        if (ntags < 0) in.expected(what);
        if (type == kType) {
          const size_t want = 3 + static_cast<size_t>(ntags) + D + 1;
          if (in.tokens().size() != want)
            in.expected(std::string("an element of type ") + std::to_string(kType) + " with " +
                        std::to_string(ntags) + " tags and " + std::to_string(D + 1) + " nodes");
          add_element(tag, 3 + static_cast<size_t>(ntags), in.number(),
                      ntags > 0 ? in.integer(3, "a physical tag") : 0);
        } else {
          other(tag, type);
        }
      }
    } else {
      const char* head = "'numEntityBlocks numElements minElementTag maxElementTag'";
      in.need(head);
      in.count(4, head);
      const long long blocks = in.integer(0, head), total = in.integer(1, head);
      if (blocks < 0 || total < 0) in.expected(head);
      long long seen = 0;
      for (long long b = 0; b < blocks; ++b) {
        const char* bh = "an element block 'entityDim entityTag elementType numElementsInBlock'";
        in.need(bh);
        in.count(4, bh);
        const long long entity = in.integer(1, bh);
        const long long type = in.integer(2, bh), n = in.integer(3, bh);
        if (n < 0) in.expected(bh);
        for (long long i = 0; i < n; ++i) {
          const char* what = "an element 'tag nodes...'";
          in.need(what);
          if (type == kType) {
            in.count(D + 2,
                     std::string("an element 'tag") + (D == 2 ? " n1 n2 n3'" : " n1 n2 n3 n4'"));
            add_element(in.integer(0, what), 1, in.number(), entity);
          } else {
            other(in.integer(0, what), type);
          }
        }
        seen += n;
      }
      if (seen != total)
        in.fail("$Elements announces " + std::to_string(total) + " elements but its blocks hold " +
                std::to_string(seen));
    }
    end_section("Elements");
  }

  // 4.1: 'numPoints numCurves numSurfaces numVolumes', then one line per entity: points 'tag x
  // y z numPhysicalTags tags...', others 'tag minX minY minZ maxX maxY maxZ numPhysicalTags
  // tags... numBoundingEntities tags...'. Only the physical tags of dimension-D entities matter.
  void read_entities() {
    const char* head = "'numPoints numCurves numSurfaces numVolumes'";
    in.need(head);
    in.count(4, head);
    long long count[4];
    for (int d = 0; d < 4; ++d) {
      count[d] = in.integer(static_cast<size_t>(d), head);
      if (count[d] < 0) in.expected(head);
    }
    for (int d = 0; d < 4; ++d)
      for (long long i = 0; i < count[d]; ++i) {
        const char* what = "an entity 'tag ... numPhysicalTags physicalTags...'";
        in.need(what);
        const size_t at = d == 0 ? 4 : 7; // where numPhysicalTags stands
        in.count(at + 1, what, true);
        const long long np = in.integer(at, what);
        if (np < 0 || in.tokens().size() < at + 1 + static_cast<size_t>(np)) in.expected(what);
        if (d == D && np > 0) entity_physical[in.integer(0, what)] = in.integer(at + 1, what);
      }
    end_section("Entities");
  }

  void skip_section(const std::string& name) {
    const std::string end = "$End" + name;
    const int start = in.number();
    while (in.next())
      if (in.trimmed() == end) return;
    in.fail_at(start, "section $" + name + " has no " + end); // fail_at escapes
  }

  void read_format() {
    if (!in.next() || in.trimmed() != "$MeshFormat") {
      if (in.tokens().empty()) in.fail("expected $MeshFormat, got an empty file");
      in.expected("$MeshFormat (is this a Gmsh .msh file?)");
    }
    const char* what = "'version file-type data-size'";
    in.need(what);
    in.count(3, what, true);
    const double version = in.real(0, what);
    const long long file_type = in.integer(1, what);
    if (file_type == 1)
      throw Error(in.path() + ": binary Gmsh files are not supported; save as ASCII");
    if (file_type != 0) in.expected("file-type 0 (ASCII) in " + std::string(what));
    if (version >= 2.0 && version < 3.0) {
      v4 = false;
    } else if (in.tokens()[0] == "4.1") {
      v4 = true;
    } else {
      in.fail("unsupported Gmsh format version " + std::string(in.tokens()[0]) +
              " (supported: 2.2 and 4.1)");
    }
    end_section("MeshFormat");
  }

  void parse() {
    read_format();
    while (in.next()) {
      const std::string_view t = in.trimmed();
      if (t.empty() || t.front() != '$' || in.tokens().size() != 1)
        in.expected("a section header such as $Nodes or $Elements");
      const std::string name(t.substr(1));
      if (name == "Nodes") {
        read_nodes();
      } else if (name == "Elements") {
        read_elements();
      } else if (name == "Entities" && v4) {
        read_entities();
      } else if (name.rfind("End", 0) == 0) {
        in.fail("unexpected " + std::string(t) + " outside its section");
      } else {
        skip_section(name);
      }
    }
  }
};

} // namespace

template <int D> GmshMesh<D> read_gmsh(const std::string& path) {
  Lines in(path);
  Parser<D> p(in);
  p.parse();

  if (p.elements.empty()) {
    std::string msg = path + ": no elements of dimension " + std::to_string(D) + " (" +
                      Parser<D>::kName + ", Gmsh type " + std::to_string(Parser<D>::kType) + ")";
    throw Error(msg);
  }

  // Mark the used nodes, then number them in file order.
  std::vector<int> new_index(p.nodes.size(), -1);
  for (const auto& e : p.elements)
    for (long long tag : e.nodes) {
      const auto it = p.node_index.find(tag);
      if (it == p.node_index.end())
        in.fail_at(e.line, "element " + std::to_string(e.tag) + " uses node " +
                               std::to_string(tag) + ", which $Nodes does not define");
      new_index[static_cast<size_t>(it->second)] = 0;
    }
  int nv = 0;
  double scale = 0.0;
  for (size_t i = 0; i < p.nodes.size(); ++i)
    if (new_index[i] == 0) {
      new_index[i] = nv++;
      for (double c : p.nodes[i].x) scale = std::max(scale, std::abs(c));
    }

  GmshMesh<D> mesh;
  for (int d = 0; d < D; ++d) mesh.skipped[size_t(d)] = p.lower[size_t(d)];
  mesh.X.resize(D, nv);
  for (size_t i = 0; i < p.nodes.size(); ++i) {
    if (new_index[i] < 0) continue;
    const Node& n = p.nodes[i];
    if (D == 2 && std::abs(n.x[2]) > 1e-12 * std::max(scale, 1e-300)) {
      long long tag = 0;
      for (const auto& [t, idx] : p.node_index)
        if (idx == static_cast<int>(i)) tag = t;
      std::ostringstream z;
      z << n.x[2];
      in.fail_at(n.line, "node " + std::to_string(tag) + " has z = " + z.str() +
                             ", but a 2D mesh must lie in the plane z = 0");
    }
    for (int d = 0; d < D; ++d) mesh.X(d, new_index[i]) = n.x[d];
  }

  using Mat = typename Simplex<D>::Mat;
  mesh.T.resize(D + 1, static_cast<Eigen::Index>(p.elements.size()));
  for (size_t k = 0; k < p.elements.size(); ++k) {
    const auto& e = p.elements[k];
    Eigen::Matrix<int, D + 1, 1> t;
    for (int v = 0; v <= D; ++v)
      t[v] = new_index[static_cast<size_t>(p.node_index.at(e.nodes[static_cast<size_t>(v)]))];
    Mat J;
    double h = 0.0;
    for (int v = 1; v <= D; ++v) {
      J.col(v - 1) = mesh.X.col(t[v]) - mesh.X.col(t[0]);
      for (int w = 0; w < v; ++w) h = std::max(h, (mesh.X.col(t[v]) - mesh.X.col(t[w])).norm());
    }
    const double det = J.determinant();
    if (!(std::abs(det) > 1e-12 * std::pow(h, D)))
      in.fail_at(e.line, "element " + std::to_string(e.tag) + " is degenerate (zero " +
                             (D == 2 ? "area" : "volume") + ")");
    if (det < 0.0) {
      std::swap(t[1], t[2]);
      ++mesh.flipped;
    }
    mesh.T.col(static_cast<Eigen::Index>(k)) = t;
  }
  mesh.region.resize(p.elements.size());
  for (size_t k = 0; k < p.elements.size(); ++k) {
    long long r = p.elements[k].region;
    if (p.v4) {
      const auto it = p.entity_physical.find(r);
      if (it != p.entity_physical.end()) r = it->second;
    }
    mesh.region[k] = static_cast<int>(r);
  }
  return mesh;
}

template GmshMesh<2> read_gmsh<2>(const std::string& path);
template GmshMesh<3> read_gmsh<3>(const std::string& path);

} // namespace actspline
