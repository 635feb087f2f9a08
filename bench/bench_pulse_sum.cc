// Pulse-sum engine benchmarks (results/pulse-sum.md): ns per pulse-term of
// the scalar reference, the direct and prepared SIMD kernels per ISA and exp,
// threads, batches of candidates, and compressed histories.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "marangoni/kernels/parallel_for.h"
#include "marangoni/kernels/pulse_simd.h"
#include "marangoni/solvers/pulse_sum_model.h"

namespace {

namespace mk = marangoni::kernels;
using marangoni::solvers::Vec2;

// A random-walk laser history of n pulses at dt = 10 ms (0.42 W, r_L = 1.02 mm).
struct History {
  std::vector<double> x, y, e, t;
  mk::PulseConstants c{0.6 / (997.0 * 4186.0), 997.0 * 4186.0, 70.7, 1.02e-3 * 1.02e-3};
  mk::PulseView view() const { return {x, y, e, t}; }
  double now = 0.0;
};

History make_history(std::size_t n) {
  History h;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> step(0.0, 1e-5);
  double x = 0.0, y = 0.0;
  for (std::size_t j = 0; j < n; ++j) {
    x += step(rng);
    y += step(rng);
    h.x.push_back(x);
    h.y.push_back(y);
    h.e.push_back(0.42 * 0.01);
    h.t.push_back(0.01 * double(j));
  }
  h.now = 0.01 * double(n);
  return h;
}

// Query points around the laser's last position, several buffers' worth.
std::vector<double> queries(std::size_t k, std::uint64_t seed, double centre) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-4e-3, 4e-3);
  std::vector<double> q(k);
  for (auto& v : q) v = centre + u(rng);
  return q;
}

void set_counters(benchmark::State& state, double terms_per_iteration) {
  state.counters["ns_per_term"] = benchmark::Counter(
      terms_per_iteration, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["terms_per_s"] =
      benchmark::Counter(terms_per_iteration, benchmark::Counter::kIsIterationInvariantRate);
}

// The scalar reference: one query, every term.
void BM_Naive(benchmark::State& state) {
  const auto h = make_history(std::size_t(state.range(0)));
  const auto qx = queries(64, 1, h.x.back()), qy = queries(64, 2, h.y.back());
  std::size_t i = 0;
  for (auto _ : state) {
    auto f = mk::pulse_sum_naive(h.view(), h.c, h.now, qx[i % 64], qy[i % 64]);
    benchmark::DoNotOptimize(f);
    ++i;
  }
  set_counters(state, double(state.range(0)));
}
BENCHMARK(BM_Naive)->Arg(6000);

// Direct SIMD, one query: args (pulses, isa, exp, threads).
void BM_Direct(benchmark::State& state) {
  const auto h = make_history(std::size_t(state.range(0)));
  const mk::KernelOptions options{mk::Isa(state.range(1)), mk::ExpKind(state.range(2)), int(state.range(3))};
  if (!mk::isa_available(options.isa)) {
    state.SkipWithError("ISA not available");
    return;
  }
  const auto qx = queries(64, 1, h.x.back()), qy = queries(64, 2, h.y.back());
  double w = 0, gx = 0, gy = 0;
  std::size_t i = 0;
  for (auto _ : state) {
    mk::pulse_sum_direct(h.view(), h.c, h.now, std::span(qx).subspan(i % 64, 1),
                         std::span(qy).subspan(i % 64, 1), {{&w, 1}, {&gx, 1}, {&gy, 1}}, options);
    benchmark::DoNotOptimize(w);
    ++i;
  }
  state.SetLabel(std::string(mk::isa_name(options.isa)) + (options.exp == mk::ExpKind::kLibmvec ? "/libmvec" : "/xsimd"));
  set_counters(state, double(state.range(0)));
}
BENCHMARK(BM_Direct)
    ->ArgNames({"pulses", "isa", "exp", "threads"})
    ->Args({6000, 1, 0, 1})->Args({6000, 2, 0, 1})->Args({6000, 3, 0, 1})->Args({6000, 3, 1, 1})
    ->Args({6000, 3, 0, 2})->Args({30000, 3, 0, 1})->Args({30000, 3, 0, 2})
    ->UseRealTime();

// Prepared SIMD over a batch of K candidate queries: args (pulses, K, isa, exp, threads).
void BM_Prepared(benchmark::State& state) {
  const auto h = make_history(std::size_t(state.range(0)));
  const std::size_t k = std::size_t(state.range(1));
  const mk::KernelOptions options{mk::Isa(state.range(2)), mk::ExpKind(state.range(3)), int(state.range(4))};
  if (!mk::isa_available(options.isa)) {
    state.SkipWithError("ISA not available");
    return;
  }
  mk::PreparedPulses prepared;
  mk::prepare_pulses(h.view(), h.c, h.now, &prepared, options);
  // Four query buffers so that the cache does not flatter.
  std::vector<std::vector<double>> qx, qy;
  for (std::uint64_t b = 0; b < 4; ++b) {
    qx.push_back(queries(k, 10 + b, h.x.back()));
    qy.push_back(queries(k, 20 + b, h.y.back()));
  }
  std::vector<double> w(k), gx(k), gy(k);
  std::size_t i = 0;
  for (auto _ : state) {
    mk::pulse_sum_prepared(prepared, qx[i % 4], qy[i % 4], {w, gx, gy}, options);
    benchmark::DoNotOptimize(w.data());
    ++i;
  }
  state.SetLabel(std::string(mk::isa_name(options.isa)) + (options.exp == mk::ExpKind::kLibmvec ? "/libmvec" : "/xsimd"));
  set_counters(state, double(state.range(0)) * double(k));
}
BENCHMARK(BM_Prepared)
    ->ArgNames({"pulses", "K", "isa", "exp", "threads"})
    // 1 and 2 threads back to back, so that the shared machine's noise hits both alike.
    ->Args({6000, 1024, 3, 0, 1})->Args({6000, 1024, 3, 0, 2})
    ->Args({6000, 64, 3, 0, 1})->Args({6000, 64, 3, 0, 2})
    ->Args({6000, 1, 3, 0, 1})->Args({6000, 8, 3, 0, 1})
    ->Args({6000, 1024, 0, 0, 1})->Args({6000, 1024, 1, 0, 1})->Args({6000, 1024, 2, 0, 1})
    ->Args({6000, 1024, 3, 1, 1})
    ->UseRealTime();

// Preparing a history for one evaluation time (division + log per pulse).
void BM_Prepare(benchmark::State& state) {
  const auto h = make_history(std::size_t(state.range(0)));
  mk::PreparedPulses prepared;
  for (auto _ : state) {
    mk::prepare_pulses(h.view(), h.c, h.now, &prepared, {mk::best_isa(), mk::ExpKind::kLibmvec, 1});
    benchmark::DoNotOptimize(prepared.l.data());
  }
  set_counters(state, double(state.range(0)));
}
BENCHMARK(BM_Prepare)->Arg(6000);

// The plant's query (direct kernel, one point) on exact and compressed
// histories: args (duration s, speed um/s, tolerance 1e-4 units; 0 = exact).
// Counters: terms in the sum, compression ratio, relative gradient error at
// a droplet 2-5 mm from the laser, and the derived bound relative to it.
void BM_History(benchmark::State& state) {
  const double duration = double(state.range(0)), speed = 1e-6 * double(state.range(1));
  const double tol = 1e-4 * double(state.range(2));
  marangoni::solvers::LiquidProperties liquid;
  marangoni::solvers::LaserBeam beam{1.02e-3};
  marangoni::solvers::PulseSumOptions o;
  o.compression_tolerance = tol;
  marangoni::solvers::PulseSumModel exact(liquid, beam), model(liquid, beam, o);
  std::mt19937_64 rng(99);
  std::normal_distribution<double> turn(0.0, 0.3);
  double heading = 0.0;
  Vec2 x(0, 0);
  for (long k = 0; k < std::lround(duration / 0.01); ++k) {
    heading += turn(rng);
    const Vec2 next = x + speed * 0.01 * Vec2(std::cos(heading), std::sin(heading));
    exact.step(0.01, x, next, 0.42, 0.42);
    model.step(0.01, x, next, 0.42, 0.42);
    x = next;
  }
  model.compress();
  std::vector<Vec2> droplets;
  double error = 0.0, scale = 0.0;
  for (int i = 0; i < 16; ++i) {
    const Vec2 d = x + (2e-3 + 0.2e-3 * i) * Vec2(std::cos(0.7 * i), std::sin(0.7 * i));
    droplets.push_back(d);
    const Vec2 g = exact.gradient_at(d);
    error = std::max(error, (model.gradient_at(d) - g).norm() / g.norm());
    scale = std::max(scale, g.norm());
  }
  std::size_t i = 0;
  for (auto _ : state) {
    auto g = model.gradient_at(droplets[i % droplets.size()]);
    benchmark::DoNotOptimize(g);
    ++i;
  }
  state.counters["terms"] = double(model.pulse_count());
  state.counters["ratio"] = double(exact.pulse_count()) / double(model.pulse_count());
  state.counters["rel_error_at_droplet"] = error;
  state.counters["bound_over_max_gradient"] = model.error_bound() / scale;
}
BENCHMARK(BM_History)
    ->ArgNames({"seconds", "speed_um_s", "tol_e4"})
    ->Args({10, 0, 0})->Args({60, 0, 0})->Args({300, 0, 0})
    ->Args({10, 0, 10})->Args({60, 0, 10})->Args({300, 0, 10})
    ->Args({60, 500, 10})->Args({60, 2000, 10})->Args({60, 2000, 30})->Args({60, 2000, 100})
    ->Args({300, 500, 10})->Args({300, 2000, 30});

// --dump-inputs FILE: the BM_Prepared inputs (6000 pulses, 64 queries) and
// this engine's results, for the NumPy peer (bench/peers/pulse_sum_numpy.py).
int dump_inputs(const char* path) {
  const auto h = make_history(6000);
  const std::vector<double> qx = queries(64, 10, h.x.back()), qy = queries(64, 20, h.y.back());
  mk::PreparedPulses prepared;
  mk::prepare_pulses(h.view(), h.c, h.now, &prepared);
  std::vector<double> w(64), gx(64), gy(64);
  mk::pulse_sum_prepared(prepared, qx, qy, {w, gx, gy});
  std::FILE* f = std::fopen(path, "wb");
  if (!f) return 1;
  const double header[8] = {6000, 64, h.now, h.c.diffusivity, h.c.heat_capacity, h.c.absorption,
                            h.c.beam_radius_squared, 0};
  std::fwrite(header, sizeof(double), 8, f);
  for (const std::vector<double>* v : std::initializer_list<const std::vector<double>*>{&h.x, &h.y, &h.e, &h.t}) std::fwrite(v->data(), sizeof(double), v->size(), f);
  for (const std::vector<double>* v : std::initializer_list<const std::vector<double>*>{&qx, &qy, &w, &gx, &gy}) std::fwrite(v->data(), sizeof(double), v->size(), f);
  return std::fclose(f) == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 3 && std::string(argv[1]) == "--dump-inputs") return dump_inputs(argv[2]);
  benchmark::AddCustomContext("isa_dispatched", mk::isa_name(mk::best_isa()));
  benchmark::AddCustomContext("compiler", std::string(__VERSION__));
  benchmark::AddCustomContext("threads_available", std::to_string(mk::max_threads()));
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
