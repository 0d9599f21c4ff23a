// No heap allocation inside Simulation::step() once a run is warm (issue 12), and results that do
// not depend on the thread count.
//
// This executable replaces the global operator new/delete (counted as `news`) and interposes the
// C allocator (malloc, calloc, realloc and the aligned variants, counted as `mallocs`): Eigen's
// dynamic matrices, CHOLMOD, OpenBLAS and the OpenMP runtime allocate through malloc, not
// operator new, so counting operator new alone would miss most of them. Both live in this test
// binary only (each tests/test_*.cpp is its own executable), so no other test is affected.
// Set ACTSPLINE_ALLOC_TRACE=1 to print a backtrace of every allocation counted (to find one).
#include "core/simulation.hpp"
#include "support.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <execinfo.h>
#include <malloc.h>
#include <new>
#include <unistd.h>

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace {

std::atomic<bool> g_counting{false};
std::atomic<long> g_mallocs{0}, g_news{0};
thread_local bool g_in_trace = false;

void counted(std::atomic<long>& c) {
  if (!g_counting.load(std::memory_order_relaxed)) return;
  ++c;
  static const bool trace = std::getenv("ACTSPLINE_ALLOC_TRACE") != nullptr;
  if (trace && !g_in_trace) {
    g_in_trace = true; // backtrace() may allocate on its first call
    void* frames[24];
    const int n = backtrace(frames, 24);
    const char line[] = "--- allocation inside the counted window:\n";
    (void)!write(2, line, sizeof line - 1);
    backtrace_symbols_fd(frames, n, 2);
    g_in_trace = false;
  }
}

} // namespace

// The C allocator, counted, forwarding to glibc's own.
extern "C" {
void* malloc(size_t n) {
  counted(g_mallocs);
  return __libc_malloc(n);
}
void* calloc(size_t n, size_t m) {
  counted(g_mallocs);
  return __libc_calloc(n, m);
}
void* realloc(void* p, size_t n) {
  counted(g_mallocs);
  return __libc_realloc(p, n);
}
void* memalign(size_t a, size_t n) {
  counted(g_mallocs);
  return __libc_memalign(a, n);
}
void* aligned_alloc(size_t a, size_t n) {
  counted(g_mallocs);
  return __libc_memalign(a, n);
}
int posix_memalign(void** p, size_t a, size_t n) {
  counted(g_mallocs);
  *p = __libc_memalign(a, n);
  return *p ? 0 : ENOMEM;
}
void free(void* p) {
  __libc_free(p);
}
}

// operator new and delete, counted, on glibc's allocator (not through malloc above: counted once).
void* operator new(std::size_t n) {
  counted(g_news);
  if (void* p = __libc_malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  return operator new(n);
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  counted(g_news);
  return __libc_malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept {
  return operator new(n, t);
}
void* operator new(std::size_t n, std::align_val_t a) {
  counted(g_news);
  if (void* p = __libc_memalign(size_t(a), n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return operator new(n, a);
}
void operator delete(void* p) noexcept {
  __libc_free(p);
}
void operator delete[](void* p) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  __libc_free(p);
}

using namespace actspline;

namespace {

struct Counts {
  long mallocs = 0, news = 0;
};

template <class F> Counts count_allocations(F&& f) {
  g_mallocs = 0, g_news = 0;
  g_counting = true;
  f();
  g_counting = false;
  return {g_mallocs.load(), g_news.load()};
}

// The perf3d cantilever, smaller: a 1 m x 0.1 m x 0.1 m box of 16 x 3 x 3 cells (864 tets),
// x = 0 pinned, gravity along -y.
SimulationSpec<3> cantilever(const Mesh<3>& mesh, ElasticModel model, int threads) {
  SimulationSpec<3> spec;
  spec.material.model = model;
  spec.gravity = Eigen::Vector3d(0, -9.81, 0);
  spec.integrator = Integrator::ImplicitEuler;
  spec.dt = 1.0 / 60;
  spec.threads = threads;
  for (int j = 0; j < mesh.n_vertices(); ++j)
    if (mesh.rest()(0, j) < 1e-9) spec.pinned.push_back(j);
  return spec;
}

} // namespace

TEST_CASE("allocation counter counts") {
  double sum = 1;
  const Counts c = count_allocations([&] {
    Eigen::VectorXd v(100);
    v.setZero();
    auto* p = new int(3);
    sum = v.sum() + *p - 3;
    delete p;
  });
  CHECK(sum == 0);
  CHECK(c.mallocs == 1); // Eigen's dynamic vector: malloc
  CHECK(c.news == 1);
}

// Excluded: the numeric factorisation (LinearSolver::factorize, in the steps where the adaptive
// policy refactorises). Both libraries allocate inside it on every call, and neither lets the
// caller provide that memory: CHOLMOD's cholmod_factorize_p builds the permuted transpose of A
// (cholmod_ptranspose) afresh each time (and a supernodal factorisation also allocates its
// update workspace), and Eigen's SimplicialLDLT::factorize rebuilds the permuted matrix P A P^T
// (operator new[] in its CompressedStorage) and its work vectors. The test therefore checks
// that every step without a factorisation allocates nothing, and that a step with one
// allocates no more than one factorisation of its matrix does on its own (measured here with a
// fresh solver; CHOLMOD's supernodal factorisation allocates a libgomp team for each of the
// OpenMP regions it opens, one per supernode, even when they run on one thread).
TEST_CASE("3D co-rotational implicit steps allocate nothing once warm") {
  for (const auto solver : {LinearSolver::Kind::Cholmod, LinearSolver::Kind::EigenLDLT})
    for (const int threads : {1, 2}) {
      const auto mesh = test::bar<3>(1.0, 0.1, 0.1, 16, 3);
      auto spec = cantilever(*mesh, ElasticModel::Corotational, threads);
      spec.solver = solver;
      Simulation<3> sim(mesh, spec);
      for (int i = 0; i < 20; ++i) sim.step(); // warm: factor, CG, a refactorisation
      Counts plain, factoring;
      long plain_steps = 0, factoring_steps = 0, cg_solves = 0, most = 0;
      for (int i = 0; i < 40; ++i) {
        const auto before = sim.timing();
        const Counts c = count_allocations([&] { sim.step(); });
        const bool factorised = sim.timing().factorizations > before.factorizations;
        cg_solves += sim.timing().cg_solves - before.cg_solves;
        Counts& sum = factorised ? factoring : plain;
        sum.mallocs += c.mallocs, sum.news += c.news;
        ++(factorised ? factoring_steps : plain_steps);
        if (factorised) most = std::max(most, c.mallocs + c.news);
      }
      MESSAGE(std::string(name(solver)), ", ", threads, " thread(s): ", plain_steps,
              " steps without a factorisation (", cg_solves, " CG solves): ", plain.mallocs,
              " mallocs, ", plain.news, " operator new; ", factoring_steps,
              " steps with one: ", factoring.mallocs, " mallocs, ", factoring.news,
              " operator new (at most ", most, " in a step)");
      CHECK(cg_solves > 0); // the window saw both kinds of step
      CHECK(factoring_steps > 0);
      CHECK(plain.news == 0);
      CHECK(plain.mallocs == 0);
      // One factorisation alone, after its symbolic analysis.
      LinearSolver alone(solver);
      const auto& A = *sim.system_matrix();
      REQUIRE(alone.factorize(A));
      const Counts once = count_allocations([&] { REQUIRE(alone.factorize(A)); });
      MESSAGE("one factorisation alone: ", once.mallocs + once.news, " allocations");
      CHECK(most <= once.mallocs + once.news);
    }
}

TEST_CASE("3D linear implicit steps with the reused factor allocate nothing") {
  for (const auto solver : {LinearSolver::Kind::Cholmod, LinearSolver::Kind::EigenLDLT}) {
    const auto mesh = test::bar<3>(1.0, 0.1, 0.1, 16, 3);
    auto spec = cantilever(*mesh, ElasticModel::Linear, 1);
    spec.solver = solver;
    Simulation<3> sim(mesh, spec);
    for (int i = 0; i < 3; ++i) sim.step();
    const Counts c = count_allocations([&] {
      for (int i = 0; i < 40; ++i) sim.step();
    });
    CHECK(sim.timing().factorizations == 1);
    CHECK(c.news == 0);
    CHECK(c.mallocs == 0);
  }
}

TEST_CASE("3D co-rotational steps are bit-identical with 1 and 2 threads") {
  const auto mesh = test::bar<3>(1.0, 0.1, 0.1, 16, 3);
  auto run = [&](int threads) {
    Simulation<3> sim(mesh, cantilever(*mesh, ElasticModel::Corotational, threads));
    for (int i = 0; i < 60; ++i) sim.step();
    return std::make_pair(sim.x(), sim.v());
  };
  const auto one = run(1), two = run(2);
  CHECK(one.first.cwiseNotEqual(two.first).count() == 0);
  CHECK(one.second.cwiseNotEqual(two.second).count() == 0);
  CHECK((one.first - mesh->rest()).norm() > 0.01); // it moved
}
