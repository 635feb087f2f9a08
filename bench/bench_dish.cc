// The real dish (issue 17, results/fe.md "The real dish"): on the Gmsh meshes
// of the 90 mm dish graded to <= 0.2 mm along the path (scenarios/meshes/),
// the setup (read, assemble + CHOLMOD factor, eigenpairs by Spectra, the
// forecast's load table: time and memory), one plant step, and the MPC
// forecast per candidate and horizon step: the CHOLMOD forecast (K states by
// one multi-RHS solve per step) against the modal forecast (exact and
// interpolated loads, 200 and 800 modes), all in one run. The Eq. 4.55
// budget's dt_int is the forecast's time per candidate and step.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <map>
#include <memory>

#include "marangoni/kernels/float_env.h"
#include "marangoni/solvers/mesh2d.h"
#include "marangoni/solvers/mesh_fe_model.h"
#include "marangoni/solvers/modal_model.h"

namespace {

namespace ms = marangoni::solvers;
using ms::Vec2;
using Clock = std::chrono::steady_clock;

const ms::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};
const ms::LaserBeam kBeam{1.02e-3};
constexpr double kPower = 0.003;  // W, the MPC presets' p_L

struct DishCase {
  const char* file;
  const char* name;
  Vec2 droplet;  // m, on the path
};
const DishCase kDishes[] = {{"dish_sec45.msh", "dish_sec45 (14.0k nodes)", {-4.0e-3, -3.5e-3}},
                            {"dish_wall.msh", "dish_wall (18.8k nodes)", {41.5e-3, -3.0e-3}}};

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::shared_ptr<const ms::Mesh2D> read_mesh(int dish) {
  auto m = std::make_shared<ms::Mesh2D>();
  std::string error;
  if (!ms::read_gmsh(std::string(MARANGONI_SOURCE_DIR "/scenarios/meshes/") + kDishes[dish].file, 1e-3, m.get(), &error))
    throw std::runtime_error(error);
  return m;
}

// Models built once per dish and mode count (the eigenpairs cached on disk in
// $MARANGONI_CACHE or /tmp: BM_DishSetup measures them uncached).
struct Models {
  std::shared_ptr<const ms::Mesh2D> mesh;
  std::unique_ptr<ms::MeshFeThermalModel> fe;
  std::map<int, std::unique_ptr<ms::ModalThermalModel>> modal;
};

Models& models(int dish) {
  static std::map<int, Models> cache;
  Models& m = cache[dish];
  if (m.mesh) return m;
  m.mesh = read_mesh(dish);
  std::string error;
  m.fe = ms::MeshFeThermalModel::Create(kWater, kBeam, m.mesh, {}, &error);
  const ms::MeshSpace space(m.mesh, ms::WallCondition::kDirichlet);
  for (int modes : {200, 800}) {
    ms::ModalBasisOptions bo;
    bo.modes = std::size_t(modes);
    const char* dir = std::getenv("MARANGONI_CACHE");
    bo.cache_dir = dir && *dir ? dir : "/tmp/marangoni-bench-cache";
    auto basis = ms::compute_modal_basis(space, 0.0, bo, nullptr, &error);
    if (!basis) throw std::runtime_error(error);
    ms::ModalOptions mo;
    mo.truncation_estimate = false;
    mo.interpolated_forecast_load = true;
    m.modal[modes] = ms::ModalThermalModel::Create(kWater, kBeam, space, basis, mo, &error);
    m.modal[modes]->interpolated_modal_load(kDishes[dish].droplet);  // the table: setup
  }
  // A warm state: 2 s of the laser 1.5 mm behind the droplet.
  const Vec2 laser = kDishes[dish].droplet - Vec2(1.5e-3, 0.0);
  for (int k = 0; k < 200; ++k) {
    m.fe->step(0.01, laser, laser, kPower, kPower);
    for (auto& [n, model] : m.modal) model->step(0.01, laser, laser, kPower, kPower);
  }
  return m;
}

// Setup, uncached, once: read, assemble + factor, eigenpairs, load table.
void BM_DishSetup(benchmark::State& state) {
  const int dish = int(state.range(0));
  const auto modes = std::size_t(state.range(1));
  for (auto _ : state) {
    auto t = Clock::now();
    const auto mesh = read_mesh(dish);
    state.counters["read_ms"] = 1e3 * seconds_since(t);
    t = Clock::now();
    std::string error;
    auto fe = ms::MeshFeThermalModel::Create(kWater, kBeam, mesh, {}, &error);
    fe->step(0.01, kDishes[dish].droplet, kDishes[dish].droplet, kPower, kPower);  // factorises
    state.counters["assemble_factor_ms"] = 1e3 * seconds_since(t);
    state.counters["factor_MB"] = fe->factor_summary().factor_bytes / 1e6;
    state.counters["unknowns"] = double(fe->state().size());
    ms::ModalBasisOptions bo;
    bo.modes = modes;
    ms::ModalBasisSummary summary;
    const ms::MeshSpace space(mesh, ms::WallCondition::kDirichlet);
    auto basis = ms::compute_modal_basis(space, 0.0, bo, &summary, &error);
    if (!basis) {
      state.SkipWithError(error.c_str());
      return;
    }
    state.counters["eigen_s"] = summary.seconds;
    state.counters["restarts"] = double(summary.iterations);
    state.counters["modes_MB"] = summary.bytes / 1e6;
    state.counters["lambda_m"] = basis->lambda[basis->lambda.size() - 1];
    ms::ModalOptions mo;
    mo.interpolated_forecast_load = true;
    t = Clock::now();
    auto modal = ms::ModalThermalModel::Create(kWater, kBeam, space, basis, mo, &error);
    modal->interpolated_modal_load(kDishes[dish].droplet);
    state.counters["tables_s"] = seconds_since(t);
    // Phi, G_x Phi, G_y Phi and the load table.
    state.counters["model_MB"] = 4.0 * double(mesh->node_count()) * double(modes) * 8.0 / 1e6;
  }
  state.SetLabel(std::string(kDishes[dish].name) + " " + std::to_string(modes) + " modes");
}
BENCHMARK(BM_DishSetup)->Args({0, 200})->Args({0, 800})->Args({1, 800})->Iterations(1)->Unit(benchmark::kSecond);

// One plant step with a moving laser (a new load every step). range(1): 0 =
// CHOLMOD, else the modal model's mode count.
void BM_DishStep(benchmark::State& state) {
  const int dish = int(state.range(0)), modes = int(state.range(1));
  Models& m = models(dish);
  std::unique_ptr<ms::ThermalModel> model = modes == 0 ? m.fe->clone() : m.modal.at(modes)->clone();
  const marangoni::kernels::ScopedDenormalMode ftz(marangoni::kernels::kFlushDenormals);
  // The spot moves 10 um a step over 1 mm and back to its start (the same
  // places however many iterations the benchmark runs).
  const Vec2 start = kDishes[dish].droplet - Vec2(1.5e-3, 0.0);
  Vec2 x = start;
  long k = 0;
  for (auto _ : state) {
    const Vec2 next = start + Vec2(1e-5 * double(++k % 100), 0.0);
    model->step(0.01, x, next, kPower, kPower);
    x = next;
  }
  state.SetLabel(std::string(kDishes[dish].name) + (modes == 0 ? " CHOLMOD" : " modal " + std::to_string(modes)));
}
BENCHMARK(BM_DishStep)->Args({0, 0})->Args({0, 200})->Args({0, 800})->Args({1, 0})->Args({1, 800})
    ->Unit(benchmark::kMicrosecond);

// The floor of a plant step: CHOLMOD with the laser still (its load reused,
// as within a T_MPC of the closed loop): the stencil multiply and the solve.
// dt over it is the most any closed loop on this plant runs faster than real time.
void BM_DishStepStill(benchmark::State& state) {
  const int dish = int(state.range(0));
  Models& m = models(dish);
  std::unique_ptr<ms::ThermalModel> model = m.fe->clone();
  const marangoni::kernels::ScopedDenormalMode ftz(marangoni::kernels::kFlushDenormals);
  const Vec2 x = kDishes[dish].droplet - Vec2(1.5e-3, 0.0);
  model->step(0.01, x, x, kPower, kPower);
  for (auto _ : state) model->step(0.01, x, x, kPower, kPower);
  state.SetLabel(std::string(kDishes[dish].name) + " CHOLMOD, laser still");
}
BENCHMARK(BM_DishStepStill)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// The Gaussian load (2.65) at a new spot, fast and naive (range(1) = 1).
void BM_DishLoad(benchmark::State& state) {
  const int dish = int(state.range(0));
  const bool naive = state.range(1) != 0;
  Models& m = models(dish);
  const Vec2 start = kDishes[dish].droplet - Vec2(1.5e-3, 0.0);
  std::size_t entries = 0;
  long k = 0;
  for (auto _ : state) {
    const Vec2 x = start + Vec2(1e-5 * double(++k % 100), 0.0);  // 100 spots over 1 mm
    const ms::SparseLoad load = naive ? m.mesh->gaussian_load_quadrature_naive(x, kBeam.radius)
                                      : m.mesh->gaussian_load_quadrature(x, kBeam.radius);
    entries = load.size();
    benchmark::DoNotOptimize(load.data());
  }
  state.counters["entries"] = double(entries);
  state.SetLabel(std::string(kDishes[dish].name) + (naive ? " naive" : " fast"));
}
BENCHMARK(BM_DishLoad)->Args({0, 0})->Args({0, 1})->Args({1, 0})->Args({1, 1})->Unit(benchmark::kMicrosecond);

// The MPC forecast: one free trajectory, then batches of K = 8 candidates
// over N = 33 steps of 30 ms (T_horiz = 1 s), two probes per step (Heun).
// range(1): 0 = CHOLMOD, -1 = the local forecast (heat window + the beam's
// closed form), else modes; range(2): 1 = interpolated load.
// Reported: us per candidate and step (dt_int of Eq. 4.55), the free part
// apart.
void BM_DishForecast(benchmark::State& state) {
  const int dish = int(state.range(0)), modes = int(state.range(1));
  const bool interpolated = state.range(2) != 0;
  Models& m = models(dish);
  ms::ModalOptions mo;
  const ms::ThermalModel* model = m.fe.get();
  std::unique_ptr<ms::ModalThermalModel> exact;
  std::unique_ptr<ms::MeshFeThermalModel> local;
  if (modes < 0) {  // the FE model's local forecast on the same state
    std::string error;
    ms::MeshFeOptions lo;
    lo.forecast = ms::MeshFeForecastKind::kLocal;
    local = ms::MeshFeThermalModel::Create(kWater, kBeam, m.mesh, lo, &error);
    local->set_state(m.fe->state());
    model = local.get();
  }
  if (modes > 0) {
    model = m.modal.at(modes).get();
    if (!interpolated) {
      std::string error;
      mo.truncation_estimate = false;
      mo.interpolated_forecast_load = false;
      exact = ms::ModalThermalModel::Create(kWater, kBeam, m.modal.at(modes)->space(),
                                            m.modal.at(modes)->basis_ptr(), mo,
                                            &error);
      model = exact.get();
    }
  }
  const marangoni::kernels::ScopedDenormalMode ftz(marangoni::kernels::kFlushDenormals);
  constexpr int kCandidates = 8, kSteps = 33;
  ms::Horizon h{0.03, kSteps, {kPower}};
  h.focus = kDishes[dish].droplet;  // where the local forecast builds its window
  std::vector<Vec2> lasers, droplets(kCandidates), grad(kCandidates);
  std::vector<double> temp(kCandidates);
  for (int c = 0; c < kCandidates; ++c) {
    const double a = 6.283185307179586 * c / kCandidates;
    lasers.push_back(kDishes[dish].droplet - Vec2(1.5e-3, 0.0) + 0.5e-3 * Vec2(std::cos(a), std::sin(a)));
  }
  double free_seconds = 0.0, batch_seconds = 0.0;
  long forecasts = 0;
  for (auto _ : state) {
    const auto t = Clock::now();
    const auto f = model->forecast(h);
    free_seconds += seconds_since(t);
    ++forecasts;
    const auto tb = Clock::now();
    auto batch = f->begin(lasers);
    for (int k = 1; k <= kSteps; ++k) {
      for (int c = 0; c < kCandidates; ++c) droplets[std::size_t(c)] = kDishes[dish].droplet + Vec2(1e-5 * k, 0.0);
      batch->at_step(k, droplets, grad, temp);
      batch->probe(droplets, grad, temp);
    }
    benchmark::DoNotOptimize(grad.data());
    batch_seconds += seconds_since(tb);
  }
  state.counters["free_ms"] = 1e3 * free_seconds / double(forecasts);
  // The candidates' part alone: what each further candidate of a solve costs.
  state.counters["candidate_us"] = 1e6 * batch_seconds / double(forecasts) / double(kCandidates * kSteps);
  state.counters["dt_int_us"] = benchmark::Counter(double(kCandidates * kSteps) * 1e-6,
                                                   benchmark::Counter::kIsIterationInvariantRate |
                                                       benchmark::Counter::kInvert);
  state.SetLabel(std::string(kDishes[dish].name) +
                 (modes == 0  ? " CHOLMOD"
                  : modes < 0 ? " local"
                              : " modal " + std::to_string(modes) + (interpolated ? " interpolated" : " exact")));
}
BENCHMARK(BM_DishForecast)
    ->Args({0, 0, 0})->Args({0, -1, 0})->Args({0, 800, 0})->Args({0, 800, 1})->Args({0, 200, 1})
    ->Args({1, 0, 0})->Args({1, -1, 0})->Args({1, 800, 1})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
