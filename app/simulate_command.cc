#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <optional>
#include <numeric>

#include "commands.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/resources.h"
#include "marangoni/io/scenario.h"
#include "marangoni/mpc/simulation.h"
#include "marangoni/mpc/tracking_mpc.h"
#include "progress.h"

namespace marangoni::app {

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

namespace {

using solvers::Vec2;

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

// The MPC's part of the archive: the path, (s, n) of every recorded step and
// one row per solve (README "Archive schema").
struct MpcStats {
  double final_s = 0.0, max_abs_n = 0.0, path_length = 0.0;
  double median_wall = 0.0, max_wall = 0.0, median_evaluations = 0.0, max_evaluations = 0.0;
  double fitted_fraction = 0.0, median_step_cost = 0.0;  // dt_int, s
  double deadline_fraction = 0.0;
  std::size_t solves = 0;
};

MpcStats archive_mpc(const mpc::TrackingMpcController& c, io::Archive* archive) {
  const mpc::ReferencePath& path = c.path();
  auto& d = archive->datasets;
  auto pairs = [](const std::vector<Vec2>& v) {
    std::vector<double> out;
    for (const Vec2& x : v) out.insert(out.end(), {x.x(), x.y()});
    return out;
  };
  const std::vector<Vec2> samples = path.sample(0.05e-3);
  d["mpc/path"] = {{samples.size(), 2}, pairs(samples), "m"};
  d["mpc/waypoints"] = {{path.waypoints().size(), 2}, pairs(path.waypoints()), "m"};
  MpcStats st;
  st.path_length = path.length();
  const auto& pos = archive->series.droplet_position;
  std::vector<double> s, n;
  // By the droplet's progress (closed and self-crossing paths), with a window
  // wider than the largest move between two records.
  double window = c.options().progress_window;
  for (std::size_t i = 2; i + 1 < pos.size(); i += 2)
    window = std::max(window, 2.0 * std::hypot(pos[i] - pos[i - 2], pos[i + 1] - pos[i - 1]));
  mpc::ProgressTracker progress(path, window, c.options().progress_backtrack);
  for (std::size_t i = 0; i + 1 < pos.size(); i += 2) {
    const mpc::Curvilinear xi = progress.update({pos[i], pos[i + 1]});
    s.push_back(xi.s);
    n.push_back(xi.n);
    st.max_abs_n = std::max(st.max_abs_n, std::abs(xi.n));
  }
  if (!s.empty()) st.final_s = s.back();
  d["mpc/s"] = {{s.size()}, s, "m"};
  d["mpc/n"] = {{n.size()}, n, "m"};

  const auto& solves = c.solves();
  const std::size_t k = solves.size();
  std::vector<double> t, laser, power, lower, upper, cost, ps, it, ev, calls, wall, fit, term, ss, nn, dt_int,
      dl, glob, thr;
  const double steps = c.options().steps();
  for (const auto& r : solves) {
    t.push_back(r.time);
    laser.insert(laser.end(), {r.laser.x(), r.laser.y()});
    power.push_back(r.power);
    lower.insert(lower.end(), {r.bounds.lower.x(), r.bounds.lower.y()});
    upper.insert(upper.end(), {r.bounds.upper.x(), r.bounds.upper.y()});
    cost.push_back(r.cost);
    ps.push_back(r.predicted_s);
    it.push_back(r.iterations);
    ev.push_back(r.evaluations);
    calls.push_back(r.objective_calls);
    wall.push_back(r.wall_time);
    fit.push_back(r.fitted ? 1.0 : 0.0);
    term.push_back(double(int(r.termination)));
    ss.push_back(r.xi.s);
    nn.push_back(r.xi.n);
    dt_int.push_back(r.wall_time / std::max(1.0, double(r.evaluations) * steps));
    dl.push_back(r.deadline_hit ? 1.0 : 0.0);
    glob.push_back(r.global_evaluations);
    thr.push_back(r.threads);
  }
  d["mpc/solves/t"] = {{k}, t, "s"};
  d["mpc/solves/laser"] = {{k, 2}, laser, "m"};
  d["mpc/solves/power"] = {{k}, power, "W"};
  d["mpc/solves/lower"] = {{k, 2}, lower, "m"};
  d["mpc/solves/upper"] = {{k, 2}, upper, "m"};
  d["mpc/solves/cost"] = {{k}, cost, "m"};
  d["mpc/solves/predicted_s"] = {{k}, ps, "m"};
  d["mpc/solves/s"] = {{k}, ss, "m"};
  d["mpc/solves/n"] = {{k}, nn, "m"};
  d["mpc/solves/iterations"] = {{k}, it, "1"};
  d["mpc/solves/evaluations"] = {{k}, ev, "1"};
  d["mpc/solves/objective_calls"] = {{k}, calls, "1"};
  d["mpc/solves/wall_time"] = {{k}, wall, "s"};
  d["mpc/solves/fitted"] = {{k}, fit, "1"};
  d["mpc/solves/termination"] = {{k}, term, "1"};
  d["mpc/solves/dt_int"] = {{k}, dt_int, "s"};
  d["mpc/solves/deadline_hit"] = {{k}, dl, "1"};
  d["mpc/solves/global_evaluations"] = {{k}, glob, "1"};
  d["mpc/solves/threads"] = {{k}, thr, "1"};
  st.deadline_fraction = k ? std::accumulate(dl.begin(), dl.end(), 0.0) / double(k) : 0.0;
  st.solves = k;
  st.median_wall = median(wall);
  st.max_wall = wall.empty() ? 0.0 : *std::max_element(wall.begin(), wall.end());
  st.median_evaluations = median(ev);
  st.max_evaluations = ev.empty() ? 0.0 : *std::max_element(ev.begin(), ev.end());
  double fitted = 0.0;
  for (double f : fit) fitted += f;
  st.fitted_fraction = k ? fitted / double(k) : 0.0;
  st.median_step_cost = median(dt_int);
  return st;
}

}  // namespace

int run_simulate(const SimulateArgs& args, const std::string& command_line) {
  const char* who = args.closed_loop ? "marangoni mpc" : "marangoni simulate";
  io::Scenario scenario;
  io::ScenarioError error;
  std::string text;
  if (!io::load_scenario(args.scenario, &scenario, &error, &text)) {
    fmt::print(stderr, "{}: {}\n", who, error.what());
    return kExitBadInput;
  }
  if (scenario.has_mpc != args.closed_loop) {
    fmt::print(stderr, "{}: {}: {}\n", who, args.scenario,
               args.closed_loop ? "has no [mpc] section (an open-loop [program]: use marangoni simulate)"
                                : "has an [mpc] section (a closed loop: use marangoni mpc)");
    return kExitBadInput;
  }
  const std::string output =
      args.output.empty() ? std::filesystem::path(args.scenario).stem().string() + ".h5" : args.output;
  // Everything that can refuse the run does so before any work.
  std::string output_error;
  if (!io::check_output_path(output, io::scenario_inputs(scenario, args.scenario), &output_error)) {
    fmt::print(stderr, "{}: --output {}\n", who, output_error);
    return kExitBadInput;
  }
  io::ResourceEstimate estimate;
  if (!io::check_resources(scenario, args.scenario,
                           args.force ? io::ResourceLimits{INFINITY, INFINITY} : io::default_resource_limits(),
                           &estimate, &error)) {
    fmt::print(stderr, "{}: {}\n", who, error.what());
    return kExitBadInput;
  }
  if (!args.quiet && estimate.seconds > 30.0)
    fmt::print(stderr, "{}: estimate: {}\n", who, estimate.text());

  std::string warning;
  solvers::Plant plant = io::make_plant(scenario, &warning);
  if (!warning.empty() && !args.quiet) fmt::print(stderr, "{}: warning: {}\n", who, warning);
  std::unique_ptr<mpc::Controller> program;
  mpc::TrackingMpcController* tracker = nullptr;
  if (scenario.has_mpc) {
    io::ClosedLoop loop = io::make_closed_loop(scenario, plant);
    tracker = loop.tracker;
    program = std::move(loop.controller);
  } else {
    program = io::make_program(scenario);
  }
  Recorder recorder(scenario);
  ProgressBar bar(args.closed_loop ? "mpc" : "simulate", !args.quiet && !args.no_progress);

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  mpc::SimulationOptions options;
  options.duration = scenario.duration;
  if (scenario.stop_at_boundary) options.droplet_bounds = scenario.domain;
  if (scenario.stop_at_boundary) options.droplet_mesh = scenario.mesh;
  // The truth's tracking (not the controller's estimate): loud failures, the hold error.
  const bool hold = scenario.mpc.objective == mpc::TrackingObjective::kHold;
  std::optional<mpc::TrackingMonitor> monitor;
  if (tracker)
    monitor.emplace(tracker->path(), scenario.mpc.corridor, scenario.mpc.progress_window, scenario.mpc.progress_backtrack);
  double hold_sum = 0.0, hold_max = 0.0;
  long hold_count = 0;
  options.observe = [&](const solvers::Plant& p) {
    recorder.observe(p);
    if (!monitor) return;
    monitor->update(p.state().time, p.state().droplet.position);
    if (hold && p.state().time + 1e-9 >= scenario.mpc.hold_from) {
      const double e = (p.state().droplet.position - scenario.mpc.hold_point).norm();
      hold_sum += e * e;
      hold_max = std::max(hold_max, e);
      ++hold_count;
    }
  };
  if (tracker && scenario.mpc.stop_at_path_end && !hold) {
    options.finished = [&monitor](const solvers::Plant&) { return monitor->reached_end(); };
    options.finished_message = "the droplet reached the end of the path";
  }
  options.progress = [&bar, &plant](double f) {
    bar.update(f, fmt::format("t = {:.2f} s", plant.state().time));
    return !g_interrupted.load();
  };
  const mpc::SimulationSummary summary = mpc::simulate(plant, *program, options);
  bar.finish();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (summary.termination == mpc::SimulationSummary::Termination::kStopped) {
    fmt::print(stderr, "{}: interrupted at t = {:.3f} s; no archive written\n", who,
               summary.final_time);
    return kExitFailure;
  }
  if (summary.termination == mpc::SimulationSummary::Termination::kNonFinite) {
    fmt::print(stderr, "{}: {}: {}; no archive written\n", who, args.scenario, summary.message);
    return kExitFailure;
  }
  recorder.finish(plant);
  for (double w : recorder.archive.snapshots.temperature) {
    if (!std::isfinite(w)) {
      fmt::print(stderr, "{}: {}: a field snapshot holds a non-finite temperature; no archive written\n",
                 who, args.scenario);
      return kExitFailure;
    }
  }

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
                     {"estimated_seconds", estimate.seconds},
                     {"estimated_memory", estimate.memory_bytes},
                     {"left_domain", summary.termination ==
                                         mpc::SimulationSummary::Termination::kLeftDomain ? 1.0 : 0.0}};
  MpcStats mpc_stats;
  // Tracking failure is loud: stderr and /summary/tracking_failed.
  const mpc::TrackingStatus st = monitor ? monitor->status() : mpc::TrackingStatus{};
  const bool left = summary.termination == mpc::SimulationSummary::Termination::kLeftDomain;
  const bool reached_end = monitor && monitor->reached_end();
  const double hold_rms = hold_count ? std::sqrt(hold_sum / double(hold_count)) : 0.0;
  std::vector<std::string> failures;
  if (tracker) {
    const double n_max = scenario.mpc.corridor;
    if (left) failures.push_back(fmt::format("the droplet left the dish at t = {:.3f} s", summary.final_time));
    if (hold) {
      if (hold_max > n_max)
        failures.push_back(fmt::format("the hold error reached {:.3f} mm after t = {:.3g} s (mpc.corridor = {:.3g} mm)",
                                       1e3 * hold_max, scenario.mpc.hold_from, 1e3 * n_max));
    } else {
      if (st.lost)
        failures.push_back(fmt::format("the droplet left the corridor |n| <= {:.3g} mm at t = {:.3f} s "
                                       "(n = {:.3f} mm; max |n| {:.3f} mm)",
                                       1e3 * n_max, st.lost_time, 1e3 * st.lost_n, 1e3 * st.max_abs_n));
      if (!st.approached)
        failures.push_back(fmt::format("the droplet never came within the corridor |n| <= {:.3g} mm of the path",
                                       1e3 * n_max));
      if (!reached_end && !left)
        failures.push_back(fmt::format("the droplet did not reach the path's end (s = {:.3f} of {:.3f} mm at t = {:.3f} s)",
                                       1e3 * monitor->progress(), 1e3 * tracker->path().length(), summary.final_time));
    }
  }
  const bool tracking_failed = !failures.empty();
  for (const std::string& f : failures) fmt::print(stderr, "{}: warning: {}: tracking failed: {}\n", who, args.scenario, f);
  if (tracker) {
    mpc_stats = archive_mpc(*tracker, &archive);
    archive.summary.insert({{"mpc_solves", double(mpc_stats.solves)},
                            {"mpc_final_s", mpc_stats.final_s},
                            {"mpc_max_abs_n", mpc_stats.max_abs_n},
                            {"mpc_path_length", mpc_stats.path_length},
                            {"mpc_median_solve_time", mpc_stats.median_wall},
                            {"mpc_max_solve_time", mpc_stats.max_wall},
                            {"mpc_median_evaluations", mpc_stats.median_evaluations},
                            {"mpc_max_evaluations", mpc_stats.max_evaluations},
                            {"mpc_fitted_fraction", mpc_stats.fitted_fraction},
                            {"mpc_median_dt_int", mpc_stats.median_step_cost},
                            {"reached_path_end", reached_end ? 1.0 : 0.0},
                            {"mpc_deadline_fraction", mpc_stats.deadline_fraction},
                            {"tracking_failed", tracking_failed ? 1.0 : 0.0},
                            {"tracking_lost", st.lost ? 1.0 : 0.0},
                            {"tracking_lost_time", st.lost_time},
                            {"tracking_max_abs_n", st.max_abs_n},
                            {"approach_s", st.approached ? st.approach_s : -1.0},
                            {"approach_time", st.approach_time}});
    if (hold)
      archive.summary.insert({{"hold_rms_error", hold_rms}, {"hold_max_error", hold_max}, {"hold_from", scenario.mpc.hold_from}});
  }
  std::string write_error;
  if (!io::write_archive(output, archive, &write_error)) {
    fmt::print(stderr, "{}: {}\n", who, write_error);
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
    if (tracker) {
      const double period = scenario.mpc.period;
      if (hold)
        fmt::print("holding         error after t = {:.3g} s: RMS {:.3f} mm, max {:.3f} mm\n", scenario.mpc.hold_from,
                   1e3 * hold_rms, 1e3 * hold_max);
      else
        fmt::print("tracking        s = {:.3f} of {:.3f} mm along the path, max |n| = {:.3f} mm ({:.3f} mm after "
                   "the approach, which ended at s = {:.3f} mm)\n",
                   1e3 * mpc_stats.final_s, 1e3 * mpc_stats.path_length, 1e3 * mpc_stats.max_abs_n,
                   1e3 * st.max_abs_n, 1e3 * st.approach_s);
      fmt::print("mpc solves      {} every {:.4g} ms: median {:.3f} ms, max {:.3f} ms; {:.1f}% within T_MPC, "
                 "{:.1f}% stopped by the deadline; {} threads\n",
                 mpc_stats.solves, 1e3 * period, 1e3 * mpc_stats.median_wall, 1e3 * mpc_stats.max_wall,
                 100.0 * mpc_stats.fitted_fraction, 100.0 * mpc_stats.deadline_fraction,
                 tracker->solves().empty() ? 0 : tracker->solves().back().threads);
      fmt::print("evaluations     median {:.0f}, max {:.0f} per solve; dt_int {:.3f} us per candidate step\n",
                 mpc_stats.median_evaluations, mpc_stats.max_evaluations, 1e6 * mpc_stats.median_step_cost);
      if (const auto* fe = dynamic_cast<const solvers::MeshFeThermalModel*>(&plant.thermal());
          fe && fe->options().forecast == solvers::MeshFeForecastKind::kLocal) {
        fmt::print("local forecast  {}\n", fe->local_counters().summary());
      }
    }
    if (summary.termination == mpc::SimulationSummary::Termination::kFinished)
      fmt::print("note            {} at t = {:.3f} s; the run ends there\n", summary.message,
                 summary.final_time);
    if (summary.termination == mpc::SimulationSummary::Termination::kLeftDomain)
      fmt::print("note            the droplet left the domain at t = {:.3f} s; the run ends there\n",
                 summary.final_time);
    fmt::print("archive         {}\n", output);
  }
  if (args.require_tracking && tracking_failed) {
    fmt::print(stderr, "{}: --require-tracking: tracking failed (see the warnings); archive {}\n", who, output);
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace marangoni::app
