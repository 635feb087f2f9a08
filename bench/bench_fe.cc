// FE thermal model benchmarks (results/fe.md): one Crank-Nicolson step on
// CHOLMOD against the bare solve (the floor), multi-RHS per column, Eigen's
// SimplicialLLT as a baseline, the spectral step (full and truncated), and
// the factorisation's time and memory, on the seed's meshes and squares up to
// a 90 mm dish at 0.1 mm; the spectral step after a long decay, with and
// without the subnormal cut-off and FTZ/DAZ (issue 11).
#include <benchmark/benchmark.h>

#include <Eigen/SparseCholesky>
#include <fstream>
#include <random>

#include "marangoni/kernels/float_env.h"
#include "marangoni/kernels/pulse_simd.h"
#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/spectral_model.h"

namespace {

namespace ms = marangoni::solvers;
using ms::Vec2;

const ms::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};

// Meshes: 0 = Tab. 4.5 (16 x 12 mm, 0.3 mm), 1 = Tab. A.1 (50 x 20 mm, 0.2 mm),
// 2 = 45 mm square at 0.1 mm, 3 = the 90 mm dish's square at 0.1 mm.
struct MeshCase {
  ms::Box box;
  double h;
  const char* name;
};
const MeshCase kMeshes[] = {{{{0, 0}, {16e-3, 12e-3}}, 0.3e-3, "tab4.5 16x12mm h0.3"},
                            {{{0, -10e-3}, {50e-3, 10e-3}}, 0.2e-3, "tabA.1 50x20mm h0.2"},
                            {{{0, 0}, {45e-3, 45e-3}}, 0.1e-3, "45x45mm h0.1"},
                            {{{0, 0}, {90e-3, 90e-3}}, 0.1e-3, "90x90mm h0.1"}};

std::unique_ptr<ms::FeThermalModel> fe_model(int mesh, ms::CholeskyOptions::Ordering ordering =
                                                           ms::CholeskyOptions::Ordering::kAmd) {
  ms::FeOptions o;
  o.element_size = kMeshes[mesh].h;
  o.cholesky.ordering = ordering;
  std::string error;
  auto m = ms::FeThermalModel::Create(kWater, ms::LaserBeam{1.02e-3}, kMeshes[mesh].box, o, &error);
  const Vec2 centre = 0.5 * (kMeshes[mesh].box.lower + kMeshes[mesh].box.upper);
  for (int k = 0; k < 5; ++k) m->step(0.01, centre, centre, 0.42, 0.42);  // factorise, warm
  return m;
}

void factor_counters(benchmark::State& state, const ms::FeThermalModel& m) {
  const auto& f = m.summary().factor;
  state.counters["unknowns"] = double(m.summary().unknowns);
  state.counters["nnz_L"] = double(f.factor_nonzeros);
  state.counters["factor_MB"] = f.factor_bytes / 1e6;
  state.counters["analyse_ms"] = 1e3 * f.analyse_seconds;
  state.counters["factorise_ms"] = 1e3 * f.factorise_seconds;
  state.SetLabel(std::string(kMeshes[state.range(0)].name) + " " + f.ordering);
}

// The full step (2.71): sparse multiply, loads, one solve.
void BM_FeStep(benchmark::State& state) {
  auto m = fe_model(int(state.range(0)));
  const Vec2 c = 0.5 * (kMeshes[state.range(0)].box.lower + kMeshes[state.range(0)].box.upper);
  for (auto _ : state) m->step(0.01, c, c + Vec2(1e-5, 0), 0.42, 0.42);
  factor_counters(state, *m);
}
BENCHMARK(BM_FeStep)->DenseRange(0, 3)->Unit(benchmark::kMicrosecond);

// The same step with the spot held still (the MPC holds it for T_MPC): the
// load is computed once, the step is the stencil multiply and the solve.
void BM_FeStepFixedSpot(benchmark::State& state) {
  auto m = fe_model(int(state.range(0)));
  const Vec2 c = 0.5 * (kMeshes[state.range(0)].box.lower + kMeshes[state.range(0)].box.upper);
  for (auto _ : state) m->step(0.01, c, c, 0.42, 0.42);
  state.SetLabel(kMeshes[state.range(0)].name);
}
BENCHMARK(BM_FeStepFixedSpot)->DenseRange(0, 1)->Unit(benchmark::kMicrosecond);

// The floor: the solve alone, on the same factor.
void BM_FeBareSolve(benchmark::State& state) {
  auto m = fe_model(int(state.range(0)));
  const std::size_t n = m->state().size();
  std::vector<double> x(n, 0.0), loads(n, 0.0);
  std::vector<double> state_copy(m->state().begin(), m->state().end());
  // step_columns with zero loads is multiply + solve; isolate the solve via the factor.
  ms::CholeskyOptions o;
  std::string error;
  const Eigen::SparseMatrix<double> a =
      kWater.thickness * kWater.heat_capacity() * m->mesh().mass() +
      0.005 * kWater.thickness * kWater.conductivity * m->mesh().stiffness();
  auto chol = ms::SparseCholesky::Create(a, o, &error);
  for (auto _ : state) {
    chol->solve(state_copy.data(), x.data(), 1);
    benchmark::DoNotOptimize(x.data());
  }
  state.SetLabel(kMeshes[state.range(0)].name);
}
BENCHMARK(BM_FeBareSolve)->DenseRange(0, 3)->Unit(benchmark::kMicrosecond);

// Eigen's SimplicialLLT (AMD ordering) on the same matrix: the baseline.
void BM_EigenSimplicialLLT(benchmark::State& state) {
  ms::RectMesh mesh;
  std::string error;
  ms::RectMesh::Create(kMeshes[state.range(0)].box, kMeshes[state.range(0)].h, &mesh, &error);
  const Eigen::SparseMatrix<double> a = kWater.thickness * kWater.heat_capacity() * mesh.mass() +
                                        0.005 * kWater.thickness * kWater.conductivity * mesh.stiffness();
  Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> llt(a);
  Eigen::VectorXd b = Eigen::VectorXd::Random(a.rows()), x(a.rows());
  for (auto _ : state) {
    x = llt.solve(b);
    benchmark::DoNotOptimize(x.data());
  }
  state.SetLabel(kMeshes[state.range(0)].name);
}
BENCHMARK(BM_EigenSimplicialLLT)->DenseRange(0, 2)->Unit(benchmark::kMicrosecond);

// k states stepped together (one multi-RHS solve): time per column.
void BM_FeMultiRhs(benchmark::State& state) {
  auto m = fe_model(int(state.range(0)));
  const int k = int(state.range(1));
  const std::size_t n = m->state().size();
  std::vector<double> states(n * std::size_t(k), 1e-3), loads(n * std::size_t(k), 0.0);
  for (auto _ : state) m->step_columns(0.01, states, loads, k);
  state.counters["us_per_column"] = benchmark::Counter(
      double(k), benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.SetLabel(kMeshes[state.range(0)].name);
}
BENCHMARK(BM_FeMultiRhs)
    ->ArgsProduct({{0, 1}, {1, 4, 16, 64}})
    ->Unit(benchmark::kMicrosecond);

// Orderings on the Tab. A.1 mesh: nnz(L) and the step.
void BM_FeOrdering(benchmark::State& state) {
  auto m = fe_model(1, ms::CholeskyOptions::Ordering(state.range(0)));
  const Vec2 c(25e-3, 0.0);
  for (auto _ : state) m->step(0.01, c, c, 0.42, 0.42);
  factor_counters(state, *m);
  state.SetLabel(std::string(kMeshes[1].name) + " " + m->summary().factor.ordering);
}
BENCHMARK(BM_FeOrdering)->DenseRange(0, 2)->Unit(benchmark::kMicrosecond);

// The spectral step (all modes, or modes x modes), same mesh and dt.
void BM_SpectralStep(benchmark::State& state) {
  ms::SpectralOptions o;
  o.element_size = kMeshes[state.range(0)].h;
  o.modes_x = o.modes_y = std::size_t(state.range(1));
  std::string error;
  auto m = ms::SpectralThermalModel::Create(kWater, ms::LaserBeam{1.02e-3}, kMeshes[state.range(0)].box, o, &error);
  const Vec2 c = 0.5 * (kMeshes[state.range(0)].box.lower + kMeshes[state.range(0)].box.upper);
  Vec2 x = c;
  for (auto _ : state) {
    const Vec2 next = x + Vec2(1e-6, 0.0);  // a moving laser: a new load every step
    m->step(0.01, x, next, 0.42, 0.42);
    x = next;
  }
  state.counters["modes"] = double(m->modes_x() * m->modes_y());
  state.SetLabel(kMeshes[state.range(0)].name);
}
BENCHMARK(BM_SpectralStep)->Args({0, 0})->Args({0, 32})->Args({1, 0})->Args({1, 64})
    ->Unit(benchmark::kMicrosecond);

// Issue 11: the spectral step on the Tab. 4.5 mesh in the state that used to
// turn subnormal: 1 s at 0.42 W at the centre, then 80 s dark (then 1359 of
// the 2028 modes are subnormal without the cut-off). Every repetition steps a
// fresh copy of that state on for a fixed 2000 steps (20 s more of decay), so
// all variants time the same sequence of states:
//   0: the default (cut-off on), the MXCSR as the caller left it (FTZ/DAZ off);
//   1: the default with FTZ/DAZ forced;
//   2: the old behaviour: no cut-off (coefficient_cutoff = 0), FTZ/DAZ off;
//   3: no cut-off, FTZ/DAZ forced (the report's 3.46 us on the Xeon).
// Intel cores pay for subnormals in variant 2; the target: 0 <= 1.2 x 1.
constexpr int kDecayedSteps = 2000;
const ms::SpectralThermalModel& decayed_spectral(bool cutoff) {
  auto make = [](bool cut) {
    ms::SpectralOptions o;
    o.element_size = kMeshes[0].h;
    if (!cut) o.coefficient_cutoff = 0.0;
    std::string error;
    auto m =
        ms::SpectralThermalModel::Create(kWater, ms::LaserBeam{1.02e-3}, kMeshes[0].box, o, &error);
    const Vec2 c = 0.5 * (kMeshes[0].box.lower + kMeshes[0].box.upper);
    for (int k = 0; k < 100; ++k) m->step(0.01, c, c, 0.42, 0.42);
    for (int k = 0; k < 8000; ++k) m->step(0.01, c, c, 0.0, 0.0);
    return m;
  };
  static const auto with = make(true), without = make(false);
  return cutoff ? *with : *without;
}

void BM_SpectralStepDecayed(benchmark::State& state) {
  const int variant = int(state.range(0));
  const bool cutoff = variant < 2, flush = variant % 2 == 1;
  const auto& start = decayed_spectral(cutoff);
  auto copy = start.clone();
  const Vec2 c = 0.5 * (kMeshes[0].box.lower + kMeshes[0].box.upper);
  const std::size_t subnormal_at_start = marangoni::kernels::count_subnormal(start.modes());
  {
    const marangoni::kernels::ScopedDenormalMode mode(flush ? marangoni::kernels::kFlushDenormals
                                                            : 0u);
    for (auto _ : state) copy->step(0.01, c, c, 0.0, 0.0);
  }
  state.counters["subnormal_modes"] = double(subnormal_at_start);
  state.counters["modes"] = double(start.modes().size());
  static const char* const kLabels[] = {"cut-off, FTZ/DAZ off (default)", "cut-off, FTZ/DAZ forced",
                                        "no cut-off, FTZ/DAZ off (old)",
                                        "no cut-off, FTZ/DAZ forced"};
  state.SetLabel(kLabels[variant]);
}
BENCHMARK(BM_SpectralStepDecayed)
    ->DenseRange(0, 3)
    ->Iterations(kDecayedSteps)
    ->Unit(benchmark::kMicrosecond);

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  // The machine, for results/fe.md's subnormal section.
  benchmark::AddCustomContext("cpu_model", cpu_model());
  benchmark::AddCustomContext("compiler", "GCC " __VERSION__);
  benchmark::AddCustomContext("pulse_isa",
                              marangoni::kernels::isa_name(marangoni::kernels::best_isa()));
  // The ISA the spectral step's loop is compiled for (the project's flags; no -march).
#if defined(__AVX512F__)
  benchmark::AddCustomContext("spectral_step_isa", "avx512f");
#elif defined(__AVX2__)
  benchmark::AddCustomContext("spectral_step_isa", "avx2");
#elif defined(__SSE2__)
  benchmark::AddCustomContext("spectral_step_isa",
                              "sse2 (the x86-64 baseline: 2 doubles per vector)");
#else
  benchmark::AddCustomContext("spectral_step_isa", "scalar");
#endif
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
