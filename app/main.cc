// marangoni: simulate, verify and control laser-driven droplets.
#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <malloc.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "commands.h"
#include "marangoni/config.h"

namespace {

// CLI::Range lets NaN through (every comparison with NaN is false): this one
// parses the value itself and wants a finite number in [lo, hi].
CLI::Validator finite_range(double lo, double hi) {
  return CLI::Validator(
      [lo, hi](std::string& text) -> std::string {
        double v = 0.0;
        std::size_t used = 0;
        try {
          v = std::stod(text, &used);
        } catch (...) {
          return "'" + text + "' is not a number";
        }
        if (used != text.size()) return "'" + text + "' is not a number";
        if (!std::isfinite(v)) return "'" + text + "' is not a finite number";
        if (v < lo || v > hi) return fmt::format("{} is out of range: must be in [{}, {}]", text, lo, hi);
        return "";
      },
      fmt::format("FINITE in [{} - {}]", lo, hi));
}

const char* const kCommands[] = {"simulate", "mpc", "ocp", "estimate", "identify", "budget", "gantry", "plot", "verify"};

}  // namespace

int main(int argc, char** argv) {
  using namespace marangoni::app;
  // Every MPC solve builds a forecast of a few MB and drops it: keep such
  // blocks on the heap instead of fresh mmaps, whose page faults (measured
  // ~10 us each on the shared VM) cost more than the forecast itself.
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  std::string command_line;
  for (int i = 0; i < argc; ++i) command_line += (i ? " " : "") + std::string(argv[i]);

  CLI::App app{"marangoni: moves droplets with light (thermocapillary laser control)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("marangoni ") + MARANGONI_VERSION);

  // simulate and mpc take the same arguments.
  auto run_command = [&app](const char* name, const char* what, const char* scenario_help,
                            SimulateArgs* args) {
    auto* sub = app.add_subcommand(name, what);
    sub->add_option("scenario", args->scenario, scenario_help)->required();
    sub->add_option("-o,--output", args->output, "Archive to write (default: <scenario>.h5)");
    sub->add_flag("-q,--quiet", args->quiet, "Print nothing but errors");
    sub->add_flag("--no-progress", args->no_progress, "No progress bar");
    sub->add_flag("--force", args->force,
                  "Run even when the resource estimate exceeds the limits (half the memory, one hour)");
    return sub;
  };
  SimulateArgs simulate, closed;
  closed.closed_loop = true;
  auto* sim = run_command("simulate", "Run an open-loop laser program and archive it (HDF5)",
                          "Scenario file (TOML) with [program]", &simulate);
  auto* mpc = run_command("mpc", "Run the scenario's reference-tracking MPC in closed loop and archive it",
                          "Scenario file (TOML) with [mpc] and [path]", &closed);
  mpc->add_flag("--require-tracking", closed.require_tracking,
                "Exit 1 when tracking failed (left the corridor mpc.corridor or the dish, or did not reach "
                "the path's end; hold: an error above mpc.corridor); the archive is still written");

  EstimateArgs estimate;
  auto* esti = app.add_subcommand("estimate", "Estimate droplet state and thermal gradient from tracked frames (Kalman filters)");
  esti->add_option("data", estimate.data,
                   "Tracked CSV (t,laser_x,laser_y,laser_on,droplet_x,droplet_y) or an archive (.h5) of "
                   "simulate, mpc or gantry run")->required();
  esti->add_option("--scenario", estimate.scenario,
                   "Scenario (TOML): the droplet's parameters and (dual) the thermal model (default: the archive's)");
  esti->add_option("--estimator", estimate.estimator,
                   "droplet (state and gradient), droplet-dual (also c/m, b/m), gantry-dual (Alg. 2: the gantry's "
                   "c_L/m_L, b_L/m_L) or liquid-dual (Alg. 5 on the droplet filter's gradient: alpha, beta/(rho c_p))")
      ->check(CLI::IsMember({"droplet", "droplet-dual", "gantry-dual", "liquid-dual"}))->capture_default_str();
  esti->add_option("--dual-mode", estimate.dual_mode,
                   "droplet-dual, gantry-dual: separate (Algorithms 4, 2 as printed) or joint (one EKF on state and "
                   "parameters)")
      ->check(CLI::IsMember({"separate", "joint"}))->default_str("joint");
  esti->add_option("--prior-scale", estimate.prior_scale,
                   "gantry-dual, liquid-dual: the prior parameters are the scenario's times this (sigma: half the prior)")
      ->check(finite_range(1e-3, 1e3))->capture_default_str();
  esti->add_option("--report-rate", estimate.report_rate, "Hz: gantry-dual's synthetic GRBL position reports")
      ->check(finite_range(0.01, 1e4))->capture_default_str();
  esti->add_option("--report-noise", estimate.report_noise,
                   "m: gantry-dual's report noise per axis, added before quantising to 0.001 mm")
      ->check(finite_range(0.0, 1.0))->capture_default_str();
  esti->add_option("--process-noise", estimate.process_noise,
                   "(K m)^2/s: liquid-dual's white heating-rate noise on the modes")
      ->check(finite_range(0.0, 1e6));
  esti->add_option("--modes", estimate.modes, "liquid-dual: keep the lowest N x N modes of the scenario's mesh")
      ->check(CLI::Range(std::size_t(1), std::size_t(1000000)))->capture_default_str();
  esti->add_option("--input-model", estimate.input_model, "The gradient: random-walk (EKF) or free (unknown input)")
      ->check(CLI::IsMember({"random-walk", "free"}))->capture_default_str();
  esti->add_option("--discretisation", estimate.discretisation, "semi-implicit, explicit-euler or central")
      ->check(CLI::IsMember({"semi-implicit", "explicit-euler", "central"}))->capture_default_str();
  esti->add_option("--position-noise", estimate.position_noise,
                   "m: the filter's camera noise per axis (default: --camera-noise on an archive, else 1 px = 0.1875 mm)")
      ->check(finite_range(0.0, 1.0));
  esti->add_option("--gate", estimate.gate, "Reject measurements whose NIS exceeds the chi-square quantile of P (0: off)")
      ->check(finite_range(0.0, 0.999999999))->capture_default_str();
  esti->add_option("--acceleration-noise", estimate.acceleration_noise, "m^2/s^3: white force noise of the droplet (gantry-dual: of the gantry)")
      ->check(finite_range(0.0, 1e6));
  esti->add_option("--input-noise", estimate.input_noise, "(K/m)^2/s: the gradient's random walk")
      ->check(finite_range(0.0, 1e12));
  esti->add_option("--camera-noise", estimate.camera_noise, "m: the synthetic camera's noise on a simulate archive")
      ->check(finite_range(0.0, 1.0))->capture_default_str();
  esti->add_option("--frame-rate", estimate.frame_rate, "fps: the synthetic camera's rate")
      ->check(finite_range(0.01, 1e4))->capture_default_str();
  esti->add_option("--seed", estimate.seed, "The synthetic camera's (gantry-dual: reports') random seed")->capture_default_str();
  esti->add_option("--drop", estimate.drop, "The synthetic camera's probability of a dropped frame")
      ->check(finite_range(0.0, 0.99))->capture_default_str();
  esti->add_option("--frames-csv", estimate.frames_csv, "Also write the frames fed to the estimator as a tracked CSV");
  esti->add_option("-o,--output", estimate.output, "Archive to write (default: <data>_estimate.h5)");
  esti->add_flag("--force", estimate.force, "Replace an existing output file");
  esti->add_flag("-q,--quiet", estimate.quiet, "Print nothing but errors");

  OcpArgs ocp_args;
  auto* ocp_cmd = app.add_subcommand("ocp", "Minimum-time trajectory (seed 4.3): MPC guess, then IPOPT on the transcribed OCP");
  ocp_cmd->add_option("scenario", ocp_args.scenario, "Scenario file (TOML) with [ocp], [mpc] and [path]")->required();
  ocp_cmd->add_option("-o,--output", ocp_args.output, "Archive to write (default: <scenario>.h5)");
  ocp_cmd->add_flag("--finite-differences", ocp_args.finite_difference,
                    "Give IPOPT the central-difference Jacobian instead of the analytic one (App. B)");
  ocp_cmd->add_flag("-q,--quiet", ocp_args.quiet, "Print nothing but errors");

  BudgetArgs budget;
  auto* bud = app.add_subcommand("budget", "Measure dt_int and print the Eq. 4.55 time budget of an MPC scenario");
  bud->add_option("scenario", budget.scenario, "Scenario file (TOML) with [mpc] and [path]")->required();
  bud->add_option("--warmup", budget.warmup, "Seconds of closed loop before measuring (a realistic history)")
      ->check(finite_range(0.0, 1e4))
      ->capture_default_str();
  bud->add_option("--repeats", budget.repeats, "Timed repetitions per measurement (the median is reported)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();

  GantryArgs gantry;
  auto* gan = app.add_subcommand("gantry", "Drive the laser gantry (GRBL 1.1 or Marlin/EvoBot), or its emulator");
  gan->require_subcommand(1);
  auto common = [&gantry](CLI::App* sub) {
    sub->add_option("--port", gantry.port, "Serial device of the controller (e.g. /dev/ttyUSB0)");
    sub->add_option("--baud", gantry.baud, "115200 (GRBL) or 250000 (Marlin) by default")->check(CLI::Range(1200, 4000000));
    sub->add_option("--dialect", gantry.dialect, "auto (from the greeting), grbl or marlin")->capture_default_str();
    sub->add_option("--emulate", gantry.emulate, "Talk to the grbl or marlin protocol emulator instead");
    sub->add_option("--emulate-setting", gantry.emulate_settings,
                    "N=V: the GRBL emulator's EEPROM setting $N (e.g. 22=1: homing enabled, boots in Alarm)");
  };
  auto* g_probe = gan->add_subcommand("probe", "Connect, print the dialect, state and position");
  auto* g_home = gan->add_subcommand("home", "Run the homing cycle ($H / G28) and wait for its end");
  auto* g_unlock = gan->add_subcommand("unlock", "Clear an alarm or a latched fault (GRBL $X)");
  auto* g_move = gan->add_subcommand("move", "Move the laser spot to X Y (mm)");
  g_move->add_option("x", gantry.x, "mm")->required()->check(finite_range(-1e6, 1e6));
  g_move->add_option("y", gantry.y, "mm")->required()->check(finite_range(-1e6, 1e6));
  g_move->add_option("--feed", gantry.feed, "mm/min (default: 30000)")->check(finite_range(0.0, 1e6));
  auto* g_laser = gan->add_subcommand("laser", "Switch the laser on at P watts for S seconds, then off");
  g_laser->add_option("power", gantry.power, "W")->required()->check(finite_range(0.0, 100.0));
  g_laser->add_option("--for", gantry.seconds, "seconds")->check(finite_range(0.0, 3600.0))->capture_default_str();
  auto* g_stream = gan->add_subcommand("stream", "Soak test: retarget along a circle every --period s for --for s, laser at P W");
  g_stream->add_option("power", gantry.power, "W (0: dark)")->check(finite_range(0.0, 100.0));
  g_stream->add_option("--for", gantry.seconds, "seconds")->check(finite_range(0.0, 86400.0))->capture_default_str();
  g_stream->add_option("--period", gantry.period, "s between targets")->check(finite_range(0.001, 10.0))->capture_default_str();
  g_stream->add_option("--radius", gantry.radius, "mm, the circle's radius about the work area's centre")
      ->check(finite_range(0.0, 1e4))->capture_default_str();
  auto* g_run = gan->add_subcommand("run", "Close the loop camera -> MPC -> gantry every T_MPC on a scenario");
  g_run->add_option("scenario", gantry.scenario, "Scenario file (TOML) with [mpc] and [path]")->required();
  g_run->add_option("-o,--output", gantry.output, "Archive to write (default: <scenario>_gantry.h5)");
  g_run->add_option("--camera", gantry.camera, "Droplet tracker source (device, video file, image folder)");
  g_run->add_option("--calibration", gantry.calibration, "CSV px,py,x,y: pixel -> m reference points (>= 3)");
  g_run->add_flag("--simulated-camera", gantry.simulated_camera,
                  "Film the simulated droplet instead of a camera (with a real controller: software in the loop)");
  g_run->add_option("--duration", gantry.duration, "s: run this long instead of the scenario's [time] duration")
      ->check(finite_range(0.0, 86400.0));
  g_run->add_flag("--legacy-loop", gantry.legacy_loop,
                  "The loop before the live library, for comparison: the solve inline, velocity by differences of "
                  "frames, no prediction ahead");
  g_run->add_flag("--simulated-time", gantry.simulated_time,
                  "With --emulate: run the emulator, the link, the world and the loop on a simulated clock "
                  "(deterministic: the same --seed gives the same archive)");
  g_run->add_option("--frame-rate", gantry.frame_rate, "fps of the camera (Tab. 3.1: 8)")
      ->check(finite_range(0.1, 1000.0))->capture_default_str();
  g_run->add_option("--camera-latency", gantry.camera_latency, "s from a frame's exposure to the estimator")
      ->check(finite_range(0.0, 1.0))->capture_default_str();
  g_run->add_option("--camera-noise", gantry.camera_noise,
                    "m per axis: the simulated camera's noise and the filter's measurement sigma (0: 1 px of a "
                    "640 x 480 view of the scenario's domain, the seed's camera)")
      ->check(finite_range(0.0, 1e-2))->capture_default_str();
  g_run->add_option("--drop-probability", gantry.drop_probability, "The simulated camera drops each frame with it")
      ->check(finite_range(0.0, 0.9))->capture_default_str();
  g_run->add_option("--seed", gantry.seed, "The simulated camera's noise and drops, and the mismatch's signs")
      ->capture_default_str();
  g_run->add_option("--mismatch", gantry.mismatch,
                    "Software in the loop: the controller's c_D, b_D and r_L each off by this fraction (signs from "
                    "--seed)")->check(finite_range(0.0, 0.9))->capture_default_str();
  g_run->add_option("--controller-model", gantry.controller_model,
                    "The controller's thermal model: auto (pulse-sum in software in the loop, the scenario's on a "
                    "rig), pulse-sum or scenario")
      ->check(CLI::IsMember({"auto", "pulse-sum", "scenario"}))->capture_default_str();
  g_run->add_option("--solve-budget", gantry.solve_budget,
                    "Fraction of T_MPC a solve may take; a later result is dropped and the last target stays")
      ->check(finite_range(0.05, 1.0))->capture_default_str();
  g_run->add_option("--transport", gantry.transport, "s from a retarget to the gantry acting on it")
      ->check(finite_range(0.0, 1.0))->capture_default_str();
  g_run->add_option("--solve-time", gantry.solve_time,
                    "With --simulated-time: the fraction of T_MPC each solve takes on the simulated clock")
      ->check(finite_range(0.0, 10.0))->capture_default_str();
  for (CLI::App* sub : {g_probe, g_home, g_unlock, g_move, g_laser, g_stream, g_run}) common(sub);
  for (CLI::App* sub : {g_probe, g_home, g_unlock, g_move, g_laser, g_stream})
    sub->add_option("--work-area", gantry.work_area, "x0 y0 x1 y1 in mm")
        ->expected(4)
        ->check(finite_range(-1e6, 1e6))
        ->capture_default_str();

  IdentifyArgs identify;
  auto* ident = app.add_subcommand("identify", "Identify the droplet and beam parameters from a tracked experiment (seed §3.2)");
  ident->add_option("data", identify.data,
                    "Tracked CSV (t,laser_x,laser_y,laser_on,droplet_x,droplet_y) or archive (.h5)")->required();
  ident->add_option("--scenario", identify.scenario,
                    "Scenario: the liquid, droplet mass, drag law, beam profile, thermal model and the guess "
                    "(default: the archive's own)");
  ident->add_option("--validate", identify.validate,
                    "Validation (§3.2.2): gain, drag and radius from this snippet of identify; fit bias and velocity");
  ident->add_option("--steady", identify.steady,
                    "START END (s): steady-state identification (3.12)-(3.16) of c_D/(b_D beta) on that segment")
      ->expected(2)->check(finite_range(0.0, 1e7));
  ident->add_flag("--point-source", identify.point_source, "--steady: (3.16) as printed (point source)");
  ident->add_option("--residual", identify.residual, "distance (the seed's 3.3) or position (both coordinates)")
      ->check(CLI::IsMember({"distance", "position"}))->capture_default_str();
  auto* ident_free = ident->add_option("--free", identify.free,
                    "Parameters to fit, comma-separated: gain, drag, radius, bias, velocity, position "
                    "(default: gain,drag,radius,bias,velocity)");
  ident->add_option("--bound", identify.bounds, "NAME=LOW:HIGH in SI units (repeatable), e.g. radius=0.5e-3:3e-3");
  ident->add_option("--bias-guess", identify.bias_guess, "m: the guess of delta (3.5)")
      ->check(finite_range(0.0, 0.01))->capture_default_str();
  ident->add_flag("--no-global", identify.no_global, "Skip the pattern-search stage (Ceres from the guess)");
  ident->add_option("--global-evaluations", identify.global_evaluations, "Simulations of the global stage, at most")
      ->check(CLI::Range(1, 100000))->capture_default_str();
  ident->add_option("--threads", identify.threads, "Simulations in parallel (0: all the process may use)")
      ->check(CLI::Range(0, 1024))->capture_default_str();
  ident->add_option("--camera-noise", identify.camera_noise, "m: the synthetic camera's noise on a simulate archive")
      ->check(finite_range(0.0, 0.01))->capture_default_str();
  ident->add_option("--frame-rate", identify.frame_rate, "fps: the synthetic camera's rate")
      ->check(finite_range(0.1, 1000.0))->capture_default_str();
  ident->add_option("--seed", identify.seed, "The synthetic camera's random seed")->capture_default_str();
  ident->add_option("--drop", identify.drop, "The synthetic camera's probability of a dropped frame")
      ->check(finite_range(0.0, 0.9))->capture_default_str();
  ident->add_option("-o,--output", identify.output, "Archive to write (default: <data>_identify.h5)");
  ident->add_option("--toml", identify.toml, "Snippet of the identified values (default: <data>_identified.toml)");
  ident->add_flag("--force", identify.force, "Replace existing output files");
  ident->add_flag("-q,--quiet", identify.quiet, "Print nothing but errors");
  ident->add_flag("--no-progress", identify.no_progress, "No progress bar");

  PlotArgs plot;
  auto* plt = app.add_subcommand("plot", "Write PNG figures of an archive (matplotlib)");
  plt->add_option("archive", plot.archive, "Archive written by simulate")->required();
  plt->add_option("-o,--output-dir", plot.output_dir, "Folder for the PNGs (default: <archive>_plots)");

  VerifyArgs verify;
  auto* ver = app.add_subcommand("verify", "Check the models against their analytic solutions (App. A)");
  ver->add_option("-o,--output-dir", verify.output_dir, "Folder for tables and figures")
      ->capture_default_str();
  ver->add_flag("-q,--quiet", verify.quiet, "No progress bar");
  ver->add_flag("--no-plots", verify.no_plots, "Tables only");

  // CLI11 answers an unknown first word with "A subcommand is required": name it.
  if (argc > 1 && argv[1][0] != '-' &&
      std::none_of(std::begin(kCommands), std::end(kCommands),
                   [&](const char* c) { return std::string(argv[1]) == c; })) {
    fmt::print(stderr, "marangoni: '{}' is not a command; the commands are: simulate, mpc, ocp, estimate, identify, "
               "budget, gantry, plot, verify\nRun 'marangoni --help' for the commands and their options.\n",
               argv[1]);
    return kExitBadInput;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    fmt::print(stderr, "marangoni: {}\nRun 'marangoni --help' for the commands and their options.\n",
               e.what());
    return kExitBadInput;
  }
  // An exception must unwind (the gantry driver's destructor switches the
  // laser off), so it is caught here rather than left to std::terminate.
  try {
    if (sim->parsed()) return run_simulate(simulate, command_line);
    if (mpc->parsed()) return run_simulate(closed, command_line);
    if (esti->parsed()) return run_estimate(estimate, command_line);
    if (ident->parsed()) {
      identify.free_given = ident_free->count() > 0;
      return run_identify(identify, command_line);
    }
    if (bud->parsed()) return run_budget(budget);
    if (ocp_cmd->parsed()) return run_ocp(ocp_args, command_line);
    if (gan->parsed()) {
      for (CLI::App* sub : {g_probe, g_home, g_unlock, g_move, g_laser, g_stream, g_run})
        if (sub->parsed()) gantry.action = sub->get_name();
      return run_gantry(gantry, command_line);
    }
    if (plt->parsed()) return run_plot(plot);
    if (ver->parsed()) return run_verify(verify);
  } catch (const std::exception& e) {
    fmt::print(stderr, "marangoni: runtime failure: {}\n", e.what());
    return kExitFailure;
  }
  return kExitBadInput;
}
