// marangoni estimate: a state estimator over tracked frames (README
// "marangoni estimate"). Thin: reading, the synthetic camera and the
// estimator run are in io/ (tracked_data.h, synthetic_experiment.h, estimate.h).
#include <fmt/format.h>

#include <filesystem>
#include <sys/stat.h>

#include "commands.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/estimate.h"
#include "marangoni/io/scenario.h"
#include "marangoni/io/synthetic_experiment.h"
#include "marangoni/io/tracked_data.h"

namespace marangoni::app {
namespace {

constexpr const char* kWho = "marangoni estimate";

bool exists(const std::string& path) {
  struct stat st {};
  return ::lstat(path.c_str(), &st) == 0;
}

}  // namespace

io::CameraOptions camera_options(double frame_rate, double noise, double drop, std::uint64_t seed) {
  io::CameraOptions camera;
  camera.frame_rate = frame_rate;
  camera.position_noise = noise;
  camera.drop_probability = drop;
  camera.seed = seed;
  return camera;
}

int run_estimate(const EstimateArgs& args, const std::string& command_line) {
  namespace est = marangoni::estimation;
  // ---- Options (CLI11 has checked their ranges and names) ----
  io::EstimateOptions options;
  options.estimator = args.estimator == "droplet-dual" ? io::EstimatorKind::kDropletDual
                      : args.estimator == "gantry-dual" ? io::EstimatorKind::kGantryDual
                      : args.estimator == "liquid-dual" ? io::EstimatorKind::kLiquidDual
                                                        : io::EstimatorKind::kDroplet;
  const bool gantry = options.estimator == io::EstimatorKind::kGantryDual;
  const bool liquid = options.estimator == io::EstimatorKind::kLiquidDual;
  // Joint by default: for the droplet the one-step regression of Algorithm 4
  // learns little at camera noise; for the gantry the separate filters of
  // Algorithm 2 (no cross-covariance) diverged on the MPC archive's saturated
  // currents (README "marangoni estimate").
  const std::string dual_mode = args.dual_mode.empty() ? "joint" : args.dual_mode;
  options.dual_mode = dual_mode == "separate" ? est::DualMode::kSeparate : est::DualMode::kJoint;
  options.prior_scale = args.prior_scale;
  options.report_rate = args.report_rate;
  options.report_noise = args.report_noise;
  options.seed = args.seed;
  options.modes = args.modes;
  if (args.process_noise >= 0.0) options.liquid_process_noise = args.process_noise;
  if (gantry && args.acceleration_noise >= 0.0) options.gantry_acceleration_noise = args.acceleration_noise;
  options.filter.input_model = args.input_model == "free" ? est::InputModel::kFree : est::InputModel::kRandomWalk;
  options.filter.discretisation = args.discretisation == "explicit-euler" ? est::DropletDiscretisation::kExplicitEuler
                                  : args.discretisation == "central"      ? est::DropletDiscretisation::kCentral
                                                                          : est::DropletDiscretisation::kSemiImplicitEuler;
  options.filter.kalman.gate_probability = args.gate;
  if (args.acceleration_noise >= 0.0) options.filter.acceleration_noise = args.acceleration_noise;
  if (args.input_noise >= 0.0) options.filter.input_noise = args.input_noise;

  // ---- The data ----
  io::TrackedData data;
  std::string error;
  if (!io::read_tracked(args.data, &data, &error)) {
    fmt::print(stderr, "{}: {}\n", kWho, error);
    return kExitBadInput;
  }
  if ((gantry || liquid) && data.source != io::TrackedSource::kSimulation) {
    fmt::print(stderr, "{}: {}: --estimator {} needs an archive of marangoni simulate or mpc (its plant steps and "
               "truth); this is {}; nothing written\n", kWho, args.data, args.estimator, io::to_string(data.source));
    return kExitBadInput;
  }
  // Every recorded plant step (gantry-dual runs on them, liquid-dual's model is driven by their laser).
  io::TrackedData dense;
  if (gantry || liquid) dense = data;
  const bool sampled = data.source == io::TrackedSource::kSimulation && !gantry;
  if (sampled) {
    // Every plant step of a simulation: film it at the camera's rate, truth kept.
    data.file = args.data;
    if (!io::film_simulation(camera_options(args.frame_rate, args.camera_noise, args.drop, args.seed), &data, &error)) {
      fmt::print(stderr, "{}: {}: the synthetic camera: {}\n", kWho, args.data, error);
      return kExitBadInput;
    }
  }
  // The filter's camera noise: --position-noise, else the synthetic camera's, else 1 px.
  options.filter.position_noise = args.position_noise >= 0.0 ? args.position_noise
                                  : sampled                  ? std::max(args.camera_noise, 1e-9)
                                                             : 90e-3 / 480.0;

  // ---- The scenario: --scenario, else the archive's own ----
  io::Scenario scenario;
  bool have_scenario = false;
  std::string scenario_text, scenario_path;
  io::ScenarioError se;
  if (!args.scenario.empty()) {
    if (!io::load_scenario(args.scenario, &scenario, &se, &scenario_text)) {
      fmt::print(stderr, "{}: {}\n", kWho, se.what());
      return kExitBadInput;
    }
    have_scenario = true;
    scenario_path = args.scenario;
  } else if (!data.scenario_text.empty()) {
    const std::string anchor = data.scenario_path.empty() ? args.data : data.scenario_path;
    if (!io::parse_scenario(data.scenario_text, anchor, &scenario, &se)) {
      fmt::print(stderr, "{}: {}: its /scenario/text does not load ({}); pass --scenario\n", kWho, args.data,
                 se.what());
      return kExitBadInput;
    }
    have_scenario = true;
    scenario_text = data.scenario_text;
    scenario_path = data.scenario_path;
  }

  // ---- The output, refused before any work ----
  const std::string output = args.output.empty()
                                 ? std::filesystem::path(args.data).stem().string() + "_estimate.h5"
                                 : args.output;
  std::vector<std::string> inputs{args.data};
  if (!args.scenario.empty()) {
    const auto more = io::scenario_inputs(scenario, args.scenario);
    inputs.insert(inputs.end(), more.begin(), more.end());
  }
  if (!io::check_output_path(output, inputs, &error)) {
    fmt::print(stderr, "{}: --output {}\n", kWho, error);
    return kExitBadInput;
  }
  if (!args.force && exists(output)) {
    fmt::print(stderr, "{}: --output {}: exists; --force replaces it\n", kWho, output);
    return kExitBadInput;
  }
  if ((gantry || liquid) && !have_scenario) {
    fmt::print(stderr, "{}: --estimator {} needs a scenario (--scenario, or an archive's /scenario/text); nothing "
               "written\n", kWho, args.estimator);
    return kExitBadInput;
  }
  if (gantry && !args.frames_csv.empty()) {
    fmt::print(stderr, "{}: --frames-csv: gantry-dual films no frames; nothing written\n", kWho);
    return kExitBadInput;
  }
  if (!args.frames_csv.empty()) {
    inputs.push_back(output);
    if (!io::check_output_path(args.frames_csv, inputs, &error)) {
      fmt::print(stderr, "{}: --frames-csv {}\n", kWho, error);
      return kExitBadInput;
    }
  }

  // ---- The estimator ----
  io::Archive archive;
  std::string report;
  const io::EstimateOutcome outcome =
      gantry   ? io::run_gantry_estimate(dense, scenario, options, &archive, &report, &error)
      : liquid ? io::run_liquid_estimate(data, dense, scenario, options, &archive, &report, &error)
               : io::run_estimate(data, have_scenario ? &scenario : nullptr, options, &archive, &report, &error);
  if (outcome != io::EstimateOutcome::kOk) {
    fmt::print(stderr, "{}: {}{}\n", kWho, error, "; nothing written");
    return outcome == io::EstimateOutcome::kBadInput ? kExitBadInput : kExitFailure;
  }
  archive.provenance = io::current_provenance(scenario_path, scenario_text, command_line);
  archive.summary["camera_sampled"] = sampled ? 1.0 : 0.0;
  if (sampled) {
    archive.summary["frame_rate"] = args.frame_rate;
    archive.summary["camera_noise"] = args.camera_noise;
    archive.summary["drop_probability"] = args.drop;
    archive.summary["seed"] = double(args.seed);
  }
  if (!io::validate_archive(archive, &error)) {
    fmt::print(stderr, "{}: runtime failure: the archive would be invalid: {}; nothing written\n", kWho, error);
    return kExitFailure;
  }
  if (!args.frames_csv.empty() && !io::write_tracked_csv(args.frames_csv, data, &error, "made by: " + command_line)) {
    fmt::print(stderr, "{}: {}\n", kWho, error);
    return kExitFailure;
  }
  if (!io::write_archive(output, archive, &error)) {
    fmt::print(stderr, "{}: {}\n", kWho, error);
    return kExitFailure;
  }
  if (!args.quiet) {
    fmt::print("data            {} ({}{})\n", args.data, io::to_string(data.source),
               sampled ? fmt::format(", filmed at {:.4g} fps, noise {:.4g} mm, drop {:.3g}, seed {}", args.frame_rate,
                                     1e3 * args.camera_noise, args.drop, args.seed)
                       : "");
    if (gantry)
      fmt::print("estimator       gantry-dual ({}), prior {} x the scenario's\n", dual_mode, args.prior_scale);
    else
      fmt::print("estimator       {} ({}, {}{}), position noise {:.4g} mm{}\n", args.estimator, args.input_model,
                 args.discretisation, args.estimator == "droplet-dual" ? ", " + dual_mode : "",
                 1e3 * options.filter.position_noise, args.gate > 0.0 ? fmt::format(", gate {:.4g}", args.gate) : "");
    fmt::print("{}", report);
    if (!args.frames_csv.empty()) fmt::print("frames          {}\n", args.frames_csv);
    fmt::print("archive         {}\n", output);
  }
  return kExitOk;
}

}  // namespace marangoni::app
