#include <fmt/format.h>

#include <atomic>
#include <csignal>
#include <filesystem>

#include "commands.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/scenario.h"
#include "marangoni/mpc/simulation.h"
#include "progress.h"

namespace marangoni::app {
namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void on_signal(int) { g_interrupted = true; }

// Records every record_every-th step and a field snapshot every
// snapshot_interval seconds (and at the end).
class Recorder {
 public:
  explicit Recorder(const io::Scenario& s) : scenario_(s) {
    grid_.box = s.domain;
    grid_.nx = s.snapshot_nx;
    grid_.ny = s.snapshot_ny;
    if (s.snapshot_interval > 0.0) {
      for (std::size_t i = 0; i < grid_.nx; ++i) archive.snapshots.x.push_back(grid_.point(i, 0).x());
      for (std::size_t j = 0; j < grid_.ny; ++j) archive.snapshots.y.push_back(grid_.point(0, j).y());
    }
  }

  void observe(const solvers::Plant& plant) {
    const solvers::PlantState& s = plant.state();
    if (step_ % scenario_.record_every == 0) archive.series.append(s);
    ++step_;
    const double eps = 1e-9 * scenario_.step;
    if (scenario_.snapshot_interval > 0.0 && s.time + eps >= next_snapshot_) {
      snapshot(plant);
      next_snapshot_ += scenario_.snapshot_interval;
    }
    last_ = &plant;
  }

  // The final state is always recorded, whatever record_every says.
  void finish(const solvers::Plant& plant) {
    if (!archive.series.time.empty() && archive.series.time.back() != plant.state().time)
      archive.series.append(plant.state());
    if (scenario_.snapshot_interval > 0.0 &&
        (archive.snapshots.time.empty() || archive.snapshots.time.back() != plant.state().time))
      snapshot(plant);
  }

  io::Archive archive;

 private:
  void snapshot(const solvers::Plant& plant) {
    const std::size_t n = grid_.nx * grid_.ny;
    const std::size_t offset = archive.snapshots.temperature.size();
    archive.snapshots.temperature.resize(offset + n);
    plant.thermal().sample(grid_, std::span<double>(archive.snapshots.temperature).subspan(offset, n));
    archive.snapshots.time.push_back(plant.state().time);
  }

  const io::Scenario& scenario_;
  solvers::Grid grid_;
  long step_ = 0;
  double next_snapshot_ = 0.0;
  const solvers::Plant* last_ = nullptr;
};

}  // namespace

int run_simulate(const SimulateArgs& args, const std::string& command_line) {
  io::Scenario scenario;
  io::ScenarioError error;
  std::string text;
  if (!io::load_scenario(args.scenario, &scenario, &error, &text)) {
    fmt::print(stderr, "marangoni simulate: {}\n", error.what());
    return kExitBadInput;
  }
  const std::string output =
      args.output.empty() ? std::filesystem::path(args.scenario).stem().string() + ".h5" : args.output;
  const auto parent = std::filesystem::path(output).parent_path();
  if (!parent.empty() && !std::filesystem::is_directory(parent)) {
    fmt::print(stderr, "marangoni simulate: --output {}: the folder {} does not exist\n", output,
               parent.string());
    return kExitBadInput;
  }

  std::string warning;
  solvers::Plant plant = io::make_plant(scenario, &warning);
  if (!warning.empty() && !args.quiet) fmt::print(stderr, "marangoni simulate: warning: {}\n", warning);
  auto program = io::make_program(scenario);
  Recorder recorder(scenario);
  ProgressBar bar("simulate", !args.quiet && !args.no_progress);

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  mpc::SimulationOptions options;
  options.duration = scenario.duration;
  if (scenario.stop_at_boundary) options.droplet_bounds = scenario.domain;
  options.observe = [&recorder](const solvers::Plant& p) { recorder.observe(p); };
  options.progress = [&bar, &plant](double f) {
    bar.update(f, fmt::format("t = {:.2f} s", plant.state().time));
    return !g_interrupted.load();
  };
  const mpc::SimulationSummary summary = mpc::simulate(plant, *program, options);
  bar.finish();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (summary.termination == mpc::SimulationSummary::Termination::kStopped) {
    fmt::print(stderr, "marangoni simulate: interrupted at t = {:.3f} s; no archive written\n",
               summary.final_time);
    return kExitFailure;
  }
  recorder.finish(plant);

  io::Archive& archive = recorder.archive;
  archive.provenance = io::current_provenance(args.scenario, text, command_line);
  double peak_field = 0.0;
  for (double w : archive.snapshots.temperature) peak_field = std::max(peak_field, w);
  archive.summary = {{"steps", double(summary.steps)},
                     {"final_time", summary.final_time},
                     {"final_droplet_x", summary.final_position.x()},
                     {"final_droplet_y", summary.final_position.y()},
                     {"distance_travelled", summary.distance_travelled},
                     {"peak_temperature_at_droplet", summary.peak_temperature},
                     {"peak_temperature_in_snapshots", peak_field},
                     {"wall_time", summary.wall_time},
                     {"left_domain", summary.termination ==
                                         mpc::SimulationSummary::Termination::kLeftDomain ? 1.0 : 0.0}};
  std::string write_error;
  if (!io::write_archive(output, archive, &write_error)) {
    fmt::print(stderr, "marangoni simulate: {}\n", write_error);
    return kExitFailure;
  }
  if (!args.quiet) {
    const auto& s = plant.state();
    fmt::print("scenario        {}{}\n", args.scenario,
               scenario.name.empty() ? "" : " (" + scenario.name + ")");
    fmt::print("simulated       {:.3f} s in {} steps of {:.4g} ms\n", summary.final_time,
               summary.steps, 1e3 * scenario.step);
    fmt::print("droplet         ({:.3f}, {:.3f}) mm -> ({:.3f}, {:.3f}) mm, travelled {:.3f} mm\n",
               1e3 * scenario.droplet_position.x(), 1e3 * scenario.droplet_position.y(),
               1e3 * s.droplet.position.x(), 1e3 * s.droplet.position.y(),
               1e3 * summary.distance_travelled);
    fmt::print("final speed     {:.4f} mm/s\n", 1e3 * s.droplet.velocity.norm());
    fmt::print("peak rise       {:.4f} K at the droplet{}\n", summary.peak_temperature,
               peak_field > 0.0 ? fmt::format(", {:.4f} K in the field snapshots", peak_field) : "");
    fmt::print("wall time       {:.3f} s ({:.1f}x real time)\n", summary.wall_time,
               summary.final_time / std::max(summary.wall_time, 1e-9));
    if (summary.termination == mpc::SimulationSummary::Termination::kLeftDomain)
      fmt::print("note            the droplet left the domain at t = {:.3f} s; the run ends there\n",
                 summary.final_time);
    fmt::print("archive         {}\n", output);
  }
  return kExitOk;
}

}  // namespace marangoni::app
