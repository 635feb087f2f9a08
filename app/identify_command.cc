// marangoni identify: fits the model's parameters to a tracked experiment
// (seed §3.2; README "marangoni identify"). Thin: the problem and its solver
// are in identification/, the data, snippet and archive glue in io/.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <utility>
#include <filesystem>
#include <fstream>
#include <sys/stat.h>

#include "commands.h"
#include "marangoni/identification/identification.h"
#include "marangoni/identification/steady_state.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/identification_io.h"
#include "marangoni/io/scenario.h"
#include "marangoni/io/synthetic_experiment.h"
#include "marangoni/io/tracked_data.h"
#include "progress.h"

namespace marangoni::app {
namespace {

namespace id = identification;
constexpr const char* kWho = "marangoni identify";

bool exists(const std::string& path) {
  struct stat st {};
  return ::lstat(path.c_str(), &st) == 0;
}

int bad(const std::string& what) {
  fmt::print(stderr, "{}: {}; nothing written\n", kWho, what);
  return kExitBadInput;
}

// "gain,drag,velocity" -> the free mask ("velocity" and "position" are both components).
bool parse_free(const std::string& list, std::array<bool, id::kParameterCount>* free, std::string* error) {
  free->fill(false);
  if (list.empty()) {
    *error = "--free: empty; name the parameters to fit, e.g. --free gain,drag,radius,bias,velocity";
    return false;
  }
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t comma = list.find(',', start);
    const std::string name = list.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (name == "velocity") {
      (*free)[id::kVelocityX] = (*free)[id::kVelocityY] = true;
    } else if (name == "position") {
      (*free)[id::kPositionX] = (*free)[id::kPositionY] = true;
    } else {
      const int k = id::parameter_from_name(name);
      if (k < 0) {
        *error = fmt::format("--free: '{}' is not a parameter; the parameters are gain, drag, radius, bias, "
                             "velocity (or velocity_x, velocity_y), position (or position_x, position_y)", name);
        return false;
      }
      (*free)[std::size_t(k)] = true;
    }
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return true;
}

// "radius=0.5e-3:3e-3" -> bounds of one parameter.
bool parse_bound(const std::string& text, id::ParameterVector* lower, id::ParameterVector* upper,
                 std::string* error) {
  const std::size_t eq = text.find('='), colon = text.find(':', eq == std::string::npos ? 0 : eq);
  if (eq == std::string::npos || colon == std::string::npos) {
    *error = fmt::format("--bound '{}': expected NAME=LOW:HIGH in SI units, e.g. radius=0.5e-3:3e-3", text);
    return false;
  }
  const int k = id::parameter_from_name(text.substr(0, eq));
  if (k < 0) {
    *error = fmt::format("--bound '{}': '{}' is not a parameter (gain, drag, radius, bias, velocity_x, velocity_y, "
                         "position_x, position_y)", text, text.substr(0, eq));
    return false;
  }
  try {
    std::size_t used = 0;
    const std::string lo = text.substr(eq + 1, colon - eq - 1), hi = text.substr(colon + 1);
    const double a = std::stod(lo, &used);
    if (used != lo.size()) throw std::invalid_argument(lo);
    const double b = std::stod(hi, &used);
    if (used != hi.size()) throw std::invalid_argument(hi);
    if (!std::isfinite(a) || !std::isfinite(b) || !(a < b)) throw std::invalid_argument(text);
    (*lower)[k] = a;
    (*upper)[k] = b;
  } catch (const std::exception&) {
    *error = fmt::format("--bound '{}': LOW and HIGH must be finite numbers with LOW < HIGH", text);
    return false;
  }
  return true;
}

void print_estimates(const id::IdentificationSummary& r, double confidence) {
  fmt::print("{:<11} {:>13} {:>11} {:>27}  {}\n", "parameter", "estimate", "std error",
             fmt::format("{:.0f} % interval", 100.0 * confidence), "unit");
  for (int k = 0; k < id::kParameterCount; ++k) {
    const bool free = std::find(r.free_parameters.begin(), r.free_parameters.end(), k) != r.free_parameters.end();
    if (free)
      fmt::print("{:<11} {:>13.5g} {:>11.3g} [{:>12.5g}, {:>12.5g}]  {}\n", id::parameter_name(k), r.estimate[k],
                 r.standard_error[k], r.lower_interval[k], r.upper_interval[k], id::parameter_unit(k));
    else
      fmt::print("{:<11} {:>13.5g} {:>11} {:>27}  {}\n", id::parameter_name(k), r.estimate[k], "fixed", "",
                 id::parameter_unit(k));
  }
}

void print_stages(const id::IdentificationSummary& r) {
  if (r.global.simulations > 0)
    fmt::print("global stage    pattern search: {} simulations in {:.2f} s ({:.0f}/s), J_ID {:.4g} -> {:.4g} m^2 ({})\n",
               r.global.simulations, r.global.seconds, double(r.global.simulations) / std::max(r.global.seconds, 1e-9),
               r.initial_cost, r.global.cost, r.global.termination);
  fmt::print("local stage     Ceres LM: {} iterations, {} simulations in {:.2f} s, J_ID {:.4g} m^2\n",
             r.local.iterations, r.local.simulations, r.local.seconds, r.cost);
  fmt::print("fit             residual noise {:.4g} mm over {} residuals; {}\n", 1e3 * r.noise, r.residuals,
             r.message);
  if (r.singular_values.size() > 0) {
    std::string sv;
    for (long j = 0; j < r.singular_values.size(); ++j) sv += fmt::format("{}{:.3g}", j ? " " : "", r.singular_values[j]);
    fmt::print("identifiability singular values (scaled) {}; condition {:.3g}\n", sv, r.condition);
    fmt::print("                the least determined combination: {}\n", r.weakest_combination);
    fmt::print("                beta and b_D act only as the product beta b_D (§3.2): 'gain' is that product\n");
  }
}

}  // namespace

int run_identify(const IdentifyArgs& args, const std::string& command_line) {
  // ---- The data ----
  io::TrackedData data;
  std::string error;
  if (!io::read_tracked(args.data, &data, &error)) return bad(error);
  const bool sampled = data.source == io::TrackedSource::kSimulation;
  // Every plant step of a simulation: film it at the camera's rate.
  data.file = args.data;
  if (!io::film_simulation(camera_options(args.frame_rate, args.camera_noise, args.drop, args.seed), &data, &error))
    return bad(fmt::format("{}: the synthetic camera: {}", args.data, error));

  // ---- The scenario: --scenario, else the archive's own ----
  io::Scenario scenario;
  std::string scenario_text, scenario_path;
  io::ScenarioError se;
  if (!args.scenario.empty()) {
    if (!io::load_scenario(args.scenario, &scenario, &se, &scenario_text)) return bad(se.what());
    scenario_path = args.scenario;
  } else if (!data.scenario_text.empty()) {
    const std::string anchor = data.scenario_path.empty() ? args.data : data.scenario_path;
    if (!io::parse_scenario(data.scenario_text, anchor, &scenario, &se))
      return bad(fmt::format("{}: its /scenario/text does not load ({}); pass --scenario", args.data, se.what()));
    scenario_text = data.scenario_text;
    scenario_path = data.scenario_path;
  } else {
    return bad(fmt::format("{}: a tracked CSV carries no liquid, droplet mass or guess: pass --scenario", args.data));
  }
  const id::Experiment experiment = io::to_experiment(data, scenario.max_power);
  if (!id::validate_experiment(experiment, &error)) return bad(fmt::format("{}: {}", args.data, error));
  const std::string scenario_name = scenario_path.empty() ? args.data + " (its /scenario/text)" : scenario_path;
  if (scenario.droplet.thermal_gain == 0.0)
    return bad(fmt::format("{}: droplet.thermal_gain = 0: the guess of beta b_D must be non-zero (the fit keeps "
                           "its sign; b_D < 0 pushes the droplet away from the laser)", scenario_name));
  // Laser and droplet in the dish: data outside the scenario's domain belong to another set-up (or units).
  const solvers::Box& dish = scenario.domain;
  for (std::size_t i = 0; i < experiment.size(); ++i) {
    const bool seen = std::isfinite(experiment.droplet[i].x());
    for (const auto& [what, at] : {std::pair<const char*, solvers::Vec2>{"laser", experiment.laser[i]},
                                   std::pair<const char*, solvers::Vec2>{"droplet", experiment.droplet[i]}}) {
      if (std::string(what) == "droplet" && !seen) continue;
      if (!dish.contains(at))
        return bad(fmt::format("{}: frame {} (t = {:.6g} s): the {} at ({:.6g}, {:.6g}) mm is outside the domain of "
                               "{} (x {:.6g} to {:.6g} mm, y {:.6g} to {:.6g} mm): positions are in m", args.data, i,
                               experiment.time[i], what, 1e3 * at.x(), 1e3 * at.y(), scenario_name,
                               1e3 * dish.lower.x(), 1e3 * dish.upper.x(), 1e3 * dish.lower.y(),
                               1e3 * dish.upper.y()));
    }
  }

  // ---- Options ----
  id::IdentificationOptions options;
  options.residual = args.residual == "position" ? id::Residual::kPosition : id::Residual::kDistance;
  if ((args.free_given || !args.free.empty()) && !parse_free(args.free, &options.free, &error)) return bad(error);
  options.initial = io::identification_guess(scenario, experiment, args.bias_guess);
  id::default_bounds(options.initial, &options.lower, &options.upper);
  for (const std::string& b : args.bounds)
    if (!parse_bound(b, &options.lower, &options.upper, &error)) return bad(error);
  // The velocity guess is computed from the first frames, not given: kept within its bounds.
  for (int k : {id::kVelocityX, id::kVelocityY})
    options.initial[k] = std::clamp(options.initial[k], options.lower[k], options.upper[k]);
  options.global_stage = !args.no_global;
  options.global_evaluations = args.global_evaluations;
  options.threads = args.threads;
  const bool validating = !args.validate.empty();
  io::IdentifiedValues identified;
  if (validating) {
    if (!io::read_identified(args.validate, &identified, &error)) return bad("--validate " + error);
    options.initial[id::kGain] = identified.gain();
    options.initial[id::kDrag] = identified.drag;
    if (!scenario.point_source) {
      if (!(identified.radius > 0.0))
        return bad(fmt::format("--validate {}: laser.radius must be given and > 0: the scenario's beam is Gaussian",
                               args.validate));
      options.initial[id::kRadius] = identified.radius;
    }
  }
  const bool steady = !args.steady.empty();
  if (args.point_source && !steady) return bad("--point-source applies to --steady only");
  if (!args.toml.empty() && (validating || steady))
    return bad("--toml: validation and --steady write no snippet (only the archive)");
  if (validating && steady) return bad("--validate and --steady are separate modes: use one");
  id::SteadyStateOptions steady_options;
  if (steady) {
    if (args.steady.size() != 2 || !(args.steady[1] > args.steady[0]))
      return bad("--steady: expected START END in s with START < END");
    steady_options.start = args.steady[0];
    steady_options.end = args.steady[1];
    steady_options.bias = args.bias_guess;
    steady_options.radius = args.point_source || scenario.point_source ? 0.0 : options.initial[id::kRadius];
    steady_options.drag_law = scenario.droplet.drag_law;
    steady_options.noise = sampled ? args.camera_noise : 0.0;
    steady_options.seed = args.seed;
  }

  // ---- The outputs, refused before any work ----
  const std::string stem = std::filesystem::path(args.data).stem().string();
  const std::string output = args.output.empty() ? stem + "_identify.h5" : args.output;
  const std::string toml = validating || steady ? "" : (args.toml.empty() ? stem + "_identified.toml" : args.toml);
  std::vector<std::string> inputs{args.data};
  if (!args.scenario.empty()) {
    const auto more = io::scenario_inputs(scenario, args.scenario);
    inputs.insert(inputs.end(), more.begin(), more.end());
  }
  if (validating) inputs.push_back(args.validate);
  if (!io::check_output_path(output, inputs, &error)) return bad("--output " + error);
  if (!args.force && exists(output)) return bad(fmt::format("--output {}: exists; --force replaces it", output));
  if (!toml.empty()) {
    std::error_code ec1, ec2;
    if (std::filesystem::weakly_canonical(toml, ec1) == std::filesystem::weakly_canonical(output, ec2))
      return bad(fmt::format("--toml {}: the same file as --output {}", toml, output));
    inputs.push_back(output);
    if (!io::check_output_path(toml, inputs, &error)) return bad("--toml " + error);
    if (!args.force && exists(toml)) return bad(fmt::format("--toml {}: exists; --force replaces it", toml));
  }

  // ---- The run ----
  io::Archive archive;
  archive.provenance = io::current_provenance(scenario_path, scenario_text, command_line);
  const id::ModelSetup setup = io::identification_setup(scenario, experiment);
  ProgressBar bar("identify", !args.quiet && !args.no_progress);
  const long budget = long(options.global_stage ? options.global_evaluations : 0) + 40L * 17L;
  options.progress = [&bar, budget](const char* stage, long simulations) {
    bar.update(std::min(0.99, double(simulations) / double(budget)), fmt::format("{} {} simulations", stage, simulations));
  };
  int status = kExitOk;
  id::IdentificationSummary fit;
  id::ValidationSummary validation;
  id::SteadyStateSummary steady_summary;
  if (steady) {
    steady_summary = id::steady_state_identify(experiment, scenario.liquid, steady_options);
    bar.finish();
    if (!steady_summary.ok) return bad(fmt::format("{}: --steady: {}", args.data, steady_summary.message));
    id::Prediction measured;
    measured.point_mass = experiment.droplet;
    for (auto& z : measured.point_mass)
      if (!std::isfinite(z.x())) z = experiment.droplet[0];
    io::identification_series(experiment, measured, &archive);
    io::add_steady_state(steady_summary, &archive);
  } else {
    if (validating) {
      validation = id::validate(experiment, setup, options);
      fit = validation.fit;
    } else {
      fit = id::identify(experiment, setup, options);
    }
    bar.finish();
    using Status = id::IdentificationSummary::Status;
    if (fit.status == Status::kInvalidInput) return bad(fmt::format("{}: {}", args.data, fit.message));
    if (fit.status == Status::kSingular) {
      print_stages(fit);
      return bad(fmt::format("{}: {}", args.data, fit.message));
    }
    if (fit.status == Status::kFailed) {
      fmt::print(stderr, "{}: runtime failure: {}; nothing written\n", kWho, fit.message);
      return kExitFailure;
    }
    if (fit.status == Status::kNoConvergence) status = kExitFailure;
    io::identification_series(experiment, fit.prediction, &archive);
    if (validating)
      io::add_validation(experiment, validation, &archive);
    else
      io::add_identification(experiment, fit, &archive);
  }
  archive.summary["camera_sampled"] = sampled ? 1.0 : 0.0;
  if (sampled) {
    archive.summary["frame_rate"] = args.frame_rate;
    archive.summary["camera_noise"] = args.camera_noise;
    archive.summary["seed"] = double(args.seed);
  }
  if (!io::validate_archive(archive, &error)) {
    fmt::print(stderr, "{}: runtime failure: the archive would be invalid: {}; nothing written\n", kWho, error);
    return kExitFailure;
  }
  if (!io::write_archive(output, archive, &error)) {
    fmt::print(stderr, "{}: {}\n", kWho, error);
    return kExitFailure;
  }
  if (!toml.empty()) {
    const std::string partial = toml + ".partial";
    {
      std::ofstream f(partial, std::ios::trunc);
      f << io::identified_toml(scenario, fit, args.data);
      if (!f.good()) {
        fmt::print(stderr, "{}: cannot write {}\n", kWho, partial);
        return kExitFailure;
      }
    }
    std::error_code ec;
    std::filesystem::rename(partial, toml, ec);
    if (ec) {
      fmt::print(stderr, "{}: cannot rename {} to {}: {}\n", kWho, partial, toml, ec.message());
      return kExitFailure;
    }
  }

  // ---- The report ----
  if (!args.quiet) {
    fmt::print("data            {} ({}{}), {} frames, {} with a droplet\n", args.data, io::to_string(data.source),
               sampled ? fmt::format(", filmed at {:.4g} fps, noise {:.4g} mm, seed {}", args.frame_rate,
                                     1e3 * args.camera_noise, args.seed)
                       : "",
               experiment.size(), experiment.valid_frames());
    if (steady) {
      const id::SteadyStateSummary& s = steady_summary;
      fmt::print("steady segment  {:.4g}-{:.4g} s, {} frames; v_ss {:.5g} mm/s (droplet {:.5g}), xi_ss {:.5g} mm "
                 "(drift {:.3g} mm/s, lateral {:.3g} mm)\n",
                 steady_options.start, steady_options.end, s.frames, 1e3 * s.speed, 1e3 * s.droplet_speed,
                 1e3 * s.distance, 1e3 * s.distance_drift, 1e3 * s.lateral);
      fmt::print("source          {}; bias delta {:.4g} mm\n",
                 steady_options.radius > 0.0 ? fmt::format("Gaussian beam, r_L {:.4g} mm", 1e3 * steady_options.radius)
                                             : std::string("point source (3.16)"),
                 1e3 * steady_options.bias);
      fmt::print("c_D/(b_D beta)  {:.5g} ({}); Monte Carlo ({} replicates, noise {:.3g} mm): median {:.5g}, 95 % "
                 "[{:.5g}, {:.5g}], skewness {:.2f}; linearised sd {:.3g}\n",
                 s.ratio, scenario.droplet.drag_law == solvers::DragLaw::kQuadratic ? "kg/m per N/K" : "kg/s per N/K",
                 s.samples.size(), 1e3 * s.noise, s.median, s.lower, s.upper, s.skewness, s.linear_sigma);
      fmt::print("sensitivity     d ln|ratio| / d ln v = {:.3g}, / d ln xi = {:.3g} (Fig. 3.5)\n", s.elasticity_speed,
                 s.elasticity_distance);
      fmt::print("the scenario's  c_D/(b_D beta) = {:.5g}\n",
                 scenario.droplet.drag / (scenario.droplet.thermal_gain * scenario.liquid.absorption));
    } else {
      fmt::print("model           {} thermal model, {} steps per frame, residual {}{}\n",
                 scenario.thermal_model == io::ThermalModelType::kPulseSum ? "pulse-sum"
                 : scenario.thermal_model == io::ThermalModelType::kFe     ? "FE"
                                                                           : "spectral",
                 setup.substeps, args.residual, validating ? ", validation (§3.2.2): gain, drag, radius from " + args.validate : "");
      print_estimates(fit, options.confidence);
      print_stages(fit);
      if (validating) {
        fmt::print("prediction error (|predicted - tracked droplet|, mm):");
        const double t0 = experiment.time.front();
        double next = 0.0;
        for (std::size_t i = 0; i < experiment.size(); ++i) {
          if (experiment.time[i] - t0 + 1e-9 < next || !std::isfinite(validation.position_error[i])) continue;
          fmt::print(" {:.0f} s: {:.3g}", experiment.time[i] - t0, 1e3 * validation.position_error[i]);
          next += 5.0;
        }
        fmt::print("\nhorizon         the prediction stays within 1 mm (2 s running mean) for {:.4g} s "
                   "(the seed: about 30 s)\n", validation.horizon);
      }
      if (status != kExitOk)
        fmt::print(stderr, "{}: runtime failure: Ceres did not converge ({}); the archive holds the last iterate\n",
                   kWho, fit.local.termination);
      if (!toml.empty()) fmt::print("parameters      {}\n", toml);
    }
    fmt::print("archive         {}\n", output);
  }
  return status;
}

}  // namespace marangoni::app
