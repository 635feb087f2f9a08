#include "marangoni/io/resources.h"

#include <fmt/format.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>

namespace marangoni::io {
namespace {

// Costs per unit of work on one core, measured on the 2-core AMD EPYC CI host
// (results/fe.md, results/pulse-sum.md, results/mpc.md) and rounded up.
constexpr double kPulseTermSeconds = 1.5e-9;   // one pulse at one probe (2.16)
constexpr double kProbesPerStep = 3.0;         // Heun: the gradient twice, the rise once
constexpr double kModeSeconds = 3e-9;          // one modal coefficient, one step
constexpr double kFactorNonzeroSeconds = 3e-9; // one nonzero of L, one CN step (two solves)
constexpr double kCompressedTerms = 2000.0;    // pulses a compressed history keeps, at most
constexpr double kRecordBytes = 20 * 8.0;      // one time-series row
constexpr double kSolveRecordBytes = 30 * 8.0; // one /mpc/solves row
constexpr double kBaseBytes = 64e6;            // the program, its libraries and buffers

double mesh_count(double extent, double h) { return std::max(1.0, std::round(extent / h)); }

std::string bytes_text(double b) {
  if (b < 1e6) return fmt::format("{:.0f} kB", b / 1e3);
  if (b < 1e9) return fmt::format("{:.0f} MB", b / 1e6);
  if (b < 1e12) return fmt::format("{:.1f} GB", b / 1e9);
  return fmt::format("{:.2g} TB", b / 1e12);
}

std::string seconds_text(double s) {
  if (s < 120) return fmt::format("{:.2g} s", s);
  if (s < 7200) return fmt::format("{:.0f} min", s / 60);
  if (s < 2 * 86400) return fmt::format("{:.1f} h", s / 3600);
  if (s < 3e7) return fmt::format("{:.0f} days", s / 86400);
  return fmt::format("{:.2g} years", s / 3.15e7);
}

double cgroup_memory_max() {
  std::ifstream in("/sys/fs/cgroup/memory.max");
  std::string v;
  if (!(in >> v) || v == "max") return INFINITY;
  try {
    return std::stod(v);
  } catch (...) {
    return INFINITY;
  }
}

}  // namespace

std::string ResourceEstimate::text() const {
  std::string s = fmt::format("{:.3g} steps", steps);
  if (unknowns > 0) s += fmt::format(", {:.3g} unknowns", unknowns);
  if (history_terms > 0) s += fmt::format(", {:.3g} pulses of history", history_terms);
  if (snapshots > 0) s += fmt::format(", {:.3g} snapshots", snapshots);
  if (mpc_solves > 0) s += fmt::format(", {:.3g} MPC solves", mpc_solves);
  return s + fmt::format("; ~{} of memory, ~{} on one core", bytes_text(memory_bytes),
                         seconds_text(seconds));
}

ResourceLimits default_resource_limits() {
  double available = INFINITY;
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  if (pages > 0 && page > 0) available = double(pages) * double(page);
  available = std::min(available, cgroup_memory_max());
  for (int resource : {RLIMIT_AS, RLIMIT_DATA}) {
    rlimit r{};
    if (getrlimit(resource, &r) == 0 && r.rlim_cur != RLIM_INFINITY)
      available = std::min(available, double(r.rlim_cur));
  }
  ResourceLimits limits;
  limits.memory_bytes = std::isfinite(available) ? 0.5 * available : 8e9;
  return limits;
}

ResourceEstimate estimate_resources(const Scenario& s) {
  ResourceEstimate e;
  e.steps = s.duration / s.step;
  const double records = e.steps / double(std::max(1L, s.record_every));
  double step_seconds = 0.0;  // mean cost of one plant step
  double model_bytes = 0.0;
  double mpc_step_seconds = 0.0;  // one candidate, one forecast step
  double setup_seconds = 0.0;     // building the model
  const Vec2 extent = s.domain.upper - s.domain.lower;
  std::string model_key = "time.step";
  switch (s.thermal_model) {
    case ThermalModelType::kPulseSum: {
      e.history_terms = e.steps;
      const double mean_terms = s.compression_tolerance > 0.0
                                    ? std::min(0.5 * e.steps, kCompressedTerms)
                                    : 0.5 * e.steps;
      step_seconds = kProbesPerStep * kPulseTermSeconds * mean_terms;
      model_bytes = 7 * 8.0 * e.history_terms;
      mpc_step_seconds = kProbesPerStep * kPulseTermSeconds *
                         (mean_terms + (s.has_mpc ? s.mpc.horizon / s.mpc.step : 0.0));
      break;
    }
    case ThermalModelType::kModal: {
      model_key = s.domain_shape == DomainShape::kRectangle ? "thermal.element_size" : "thermal.modes";
      const double n = double(s.mesh ? s.mesh->node_count() : 1);
      e.unknowns = n;
      const double m = s.modes == 0 ? n : double(s.modes);
      model_bytes = 8.0 * n * m + 8.0 * 40 * n;
      // A moving laser's load (~600 nodes within 4 r_L) and a probe (~20 mode rows).
      step_seconds = kModeSeconds * m * 60;
      mpc_step_seconds = kModeSeconds * m * 22;
      // The eigensolve: dense O(n^3), or Lanczos O(n (2m)^2) (results/fe.md).
      setup_seconds = s.modes == 0 ? 2e-9 * n * n * n : 2e-9 * n * 4 * m * m;
      break;
    }
    case ThermalModelType::kFe:
    case ThermalModelType::kSpectral: {
      model_key = "thermal.element_size";
      const double nx = mesh_count(extent.x(), s.fe.element_size);
      const double ny = mesh_count(extent.y(), s.fe.element_size);
      e.unknowns = std::max(1.0, nx - 1) * std::max(1.0, ny - 1);
      if (s.mesh) {
        model_key = s.domain_shape == DomainShape::kRectangle ? "thermal.element_size" : "domain";
        e.unknowns = double(s.mesh->node_count());
      }
      if (s.thermal_model == ThermalModelType::kFe) {
        // Nested-dissection fill of a 2D grid: nnz(L) ~ n log2 n (4x, results/fe.md).
        const double nnz = 4.0 * e.unknowns * std::max(1.0, std::log2(e.unknowns));
        model_bytes = 16.0 * nnz + 40 * 8.0 * e.unknowns;
        step_seconds = kFactorNonzeroSeconds * nnz;
        // Assembly, and the factorisation: ~nnz^1.5 (37.9 s at 6.55e7, results/fe.md).
        setup_seconds = 1e-6 * e.unknowns + 7e-11 * std::pow(nnz, 1.5);
        mpc_step_seconds = 30e-6 * e.unknowns / 2028.0;  // results/mpc.md, Tab. 4.5 mesh
      } else {
        double modes = e.unknowns;
        if (s.modes_x > 0 && s.modes_y > 0)
          modes = std::min(nx - 1, double(s.modes_x)) * std::min(ny - 1, double(s.modes_y));
        // Mode shapes along each axis (nx^2 + ny^2) and a few fields of n nodes.
        model_bytes = 8.0 * (2 * (nx * nx + ny * ny) + 12 * e.unknowns);
        step_seconds = kModeSeconds * modes + kModeSeconds * (nx + ny) * kProbesPerStep * 4;
        mpc_step_seconds = 4 * kModeSeconds * std::sqrt(modes) * kProbesPerStep;
        // Mode shapes and the load and gradient tables (measured: 1.1 s at 2.5e6 nodes).
        setup_seconds = 400e-9 * e.unknowns + 8e-9 * (nx * nx + ny * ny);
      }
      break;
    }
  }
  if (s.snapshot_interval > 0.0) {
    e.snapshots = std::floor(s.duration / s.snapshot_interval) + 2;
  }
  const double snapshot_bytes = e.snapshots * double(s.snapshot_nx) * double(s.snapshot_ny) * 8.0;
  double mpc_seconds = 0.0;
  double mpc_bytes = 0.0;
  if (s.has_mpc) {
    e.mpc_solves = s.duration / s.mpc.period;
    const double evaluations =
        std::min(double(s.mpc.max_function_evaluations),
                 double(s.mpc.max_iterations) * (s.mpc.optimize_power ? 7.0 : 5.0)) +
        double(s.mpc.search_points) + 4.0;
    const double horizon_steps = s.mpc.horizon / s.mpc.step;
    mpc_seconds = e.mpc_solves * evaluations * horizon_steps * mpc_step_seconds;
    // The forecast: a few values per horizon step and candidate batch.
    mpc_bytes = e.mpc_solves * kSolveRecordBytes + 64 * 8.0 * horizon_steps * 64;
  }
  const double snapshot_seconds = e.snapshots * double(s.snapshot_nx) * double(s.snapshot_ny) *
                                  (s.thermal_model == ThermalModelType::kPulseSum
                                       ? kPulseTermSeconds * e.history_terms
                                       : 20e-9);
  e.memory_bytes = kBaseBytes + model_bytes + records * kRecordBytes + snapshot_bytes + mpc_bytes;
  e.seconds = setup_seconds + e.steps * step_seconds + mpc_seconds + snapshot_seconds + e.steps * 50e-9;

  // Which key to blame: the largest term.
  const double terms_memory[] = {model_bytes, records * kRecordBytes, snapshot_bytes, mpc_bytes};
  const char* keys_memory[] = {model_key.c_str(), "time.step", "output.snapshot_interval", "mpc.step"};
  e.memory_key = keys_memory[std::max_element(std::begin(terms_memory), std::end(terms_memory)) -
                             std::begin(terms_memory)];
  if (e.memory_key == std::string("output.snapshot_interval") &&
      double(s.snapshot_nx) * double(s.snapshot_ny) > 1e5)
    e.memory_key = "output.snapshot_grid";
  const double terms_time[] = {e.steps * step_seconds + setup_seconds, mpc_seconds, snapshot_seconds};
  const char* keys_time[] = {model_key.c_str(), "mpc.search.max_function_evaluations",
                             "output.snapshot_interval"};
  e.time_key = keys_time[std::max_element(std::begin(terms_time), std::end(terms_time)) -
                         std::begin(terms_time)];
  if (e.time_key == std::string("thermal.element_size") && e.steps > 1e6) e.time_key = "time.step";
  if (e.time_key == std::string("mpc.search.max_function_evaluations") && e.mpc_solves > 1e4)
    e.time_key = "mpc.period";
  return e;
}

bool check_resources(const Scenario& scenario, const std::string& file, const ResourceLimits& limits,
                     ResourceEstimate* estimate, ScenarioError* error) {
  const ResourceEstimate e = estimate_resources(scenario);
  if (estimate) *estimate = e;
  if (!(e.memory_bytes <= limits.memory_bytes)) {
    *error = {file, 0, e.memory_key,
              fmt::format("the run would need about {} of memory, more than the {} allowed "
                          "(half of what this process may use); estimate: {}. Use a coarser "
                          "setting, or --force to run anyway",
                          bytes_text(e.memory_bytes), bytes_text(limits.memory_bytes), e.text())};
    return false;
  }
  if (!(e.seconds <= limits.seconds)) {
    *error = {file, 0, e.time_key,
              fmt::format("the run would take about {} on one core, more than the {} allowed; "
                          "estimate: {}. Use a coarser setting, or --force to run anyway",
                          seconds_text(e.seconds), seconds_text(limits.seconds), e.text())};
    return false;
  }
  return true;
}

}  // namespace marangoni::io
