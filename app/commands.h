// The marangoni subcommands. Exit codes: 0 success, 1 runtime failure,
// 2 bad input (scenario, data file, CLI argument).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "marangoni/io/synthetic_experiment.h"

namespace marangoni::app {

constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;
constexpr int kExitBadInput = 2;

// The synthetic camera of estimate and identify (--frame-rate, --camera-noise, --drop, --seed).
io::CameraOptions camera_options(double frame_rate, double noise, double drop, std::uint64_t seed);

// The median of a sample (0 for an empty one).
double median(std::vector<double> v);

struct SimulateArgs {
  std::string scenario;
  std::string output;  // empty: <scenario stem>.h5 in the working directory
  bool quiet = false;
  bool no_progress = false;
  bool closed_loop = false;  // marangoni mpc: the scenario's [mpc] controller
  bool force = false;        // run even when the resource estimate exceeds the limits
  // mpc: exit 1 (the archive still written) when tracking failed: the droplet
  // left the corridor or the dish, or did not reach the path's end.
  bool require_tracking = false;
};
// `simulate` (open loop, [program]) and `mpc` (closed loop, [mpc]).
int run_simulate(const SimulateArgs& args, const std::string& command_line);

struct PlotArgs {
  std::string archive;
  std::string output_dir;  // empty: beside the archive, <stem>_plots/
};
int run_plot(const PlotArgs& args);

struct VerifyArgs {
  std::string output_dir = "results/verify";
  bool quiet = false;
  bool no_plots = false;
};
int run_verify(const VerifyArgs& args);

struct EstimateArgs {
  std::string data;      // tracked CSV or archive (.h5)
  std::string scenario;  // empty: the archive's /scenario/text
  std::string estimator = "droplet";          // droplet, droplet-dual, gantry-dual, liquid-dual
  std::string dual_mode;                      // separate, joint; empty: joint
  double prior_scale = 1.0;                   // the duals' prior on p~: the scenario's times this
  double report_rate = 10.0;                  // gantry-dual: Hz of the synthetic GRBL reports
  double report_noise = 0.0;                  // gantry-dual: m per axis, before quantising to 0.001 mm
  std::size_t modes = 32;                     // liquid-dual: modes x modes kept
  double process_noise = -1.0;                // liquid-dual: (K m)^2/s on the modes; < 0: the default
  std::string input_model = "random-walk";    // random-walk, free
  std::string discretisation = "semi-implicit";  // semi-implicit, explicit-euler, central
  double position_noise = -1.0;      // m; < 0: the camera's (sampled archive) or 1 px
  double gate = 0.0;                 // chi-square gate probability; 0: off
  double acceleration_noise = -1.0;  // m^2/s^3; < 0: the filter's default
  double input_noise = -1.0;         // (K/m)^2/s; < 0: the filter's default
  // The synthetic camera on a simulate/mpc archive.
  double camera_noise = 90e-3 / 480.0;  // m
  double frame_rate = 8.0;              // fps
  std::uint64_t seed = 1;
  double drop = 0.0;                    // probability of a dropped frame
  std::string frames_csv;  // also write the frames fed to the estimator (tracked CSV)
  std::string output;      // empty: <data stem>_estimate.h5
  bool force = false;      // replace an existing output
  bool quiet = false;
};
// `estimate`: a state estimator over tracked frames, archived (HDF5).
int run_estimate(const EstimateArgs& args, const std::string& command_line);

struct IdentifyArgs {
  std::string data;      // tracked CSV or archive (.h5)
  std::string scenario;  // empty: the archive's /scenario/text
  std::string validate;  // a snippet of identified values: validation mode (§3.2.2)
  std::vector<double> steady;  // START END, s: steady-state identification (3.16) on that segment
  bool point_source = false;   // --steady: (3.16) as printed, for a point source
  std::string residual = "distance";  // distance (3.3) or position
  std::string free;      // comma-separated parameter names (default: gain,drag,radius,bias,velocity)
  bool free_given = false;  // --free was on the command line (an empty list is an error)
  std::vector<std::string> bounds;  // NAME=LOW:HIGH
  double bias_guess = 0.5e-3;       // m
  bool no_global = false;
  int global_evaluations = 600;
  int threads = 0;
  // The synthetic camera on a simulate/mpc archive.
  double camera_noise = 90e-3 / 480.0;  // m
  double frame_rate = 8.0;              // fps
  std::uint64_t seed = 1;
  double drop = 0.0;
  std::string output;  // empty: <data stem>_identify.h5
  std::string toml;    // empty: <data stem>_identified.toml
  bool force = false;
  bool quiet = false;
  bool no_progress = false;
};
// `identify`: parameter identification (seed §3.2), archived (HDF5) with a TOML snippet.
int run_identify(const IdentifyArgs& args, const std::string& command_line);
struct OcpArgs {
  std::string scenario;
  std::string output;              // empty: <scenario stem>.h5 in the working directory
  bool finite_difference = false;  // IPOPT on the finite-difference Jacobian (the twin)
  bool quiet = false;
};
// `ocp`: the minimum-time optimal control problem (seed §4.3) on IPOPT.
// Exit 0 converged, 1 IPOPT failed (its status printed), 2 bad input.
int run_ocp(const OcpArgs& args, const std::string& command_line);

struct BudgetArgs {
  std::string scenario;
  double warmup = 1.0;  // s of closed loop before measuring
  int repeats = 20;
};
// Eq. 4.55: measures dt_int and prints the budget for the scenario and the seed's example.
int run_budget(const BudgetArgs& args);

struct GantryArgs {
  std::string action;    // probe, home, unlock, move, laser, stream, run
  std::string port;      // serial device
  int baud = 0;          // 0: 115200 (GRBL) or 250000 (Marlin)
  std::string dialect = "auto";
  std::string emulate;   // grbl or marlin: the protocol emulator on a pty
  std::vector<std::string> emulate_settings;  // "N=V": the GRBL emulator's EEPROM
  std::string camera;       // run on a rig: the tracker's frames (device, video, image folder)
  std::string calibration;  // run on a rig: CSV px,py,x,y (pixels; m), >= 3 points
  bool simulated_camera = false;  // run: film the simulated plant (implied by --emulate)
  double duration = 0.0;          // run: s, 0 = the scenario's
  // run: the live loop (live/): camera, model mismatch, solver timing.
  bool legacy_loop = false;       // the loop before live/ (inline solve, differences)
  bool simulated_time = false;    // --emulate on the simulated clock (deterministic)
  double frame_rate = 8.0;        // fps (Tab. 3.1)
  double camera_latency = 0.03;   // s from exposure to the estimator
  double camera_noise = 0.0;      // m per axis (simulated camera; the filter's R); 0: 1 px of 640 x 480 on the domain
  double drop_probability = 0.0;  // simulated camera
  std::uint64_t seed = 1;         // simulated camera noise, drops and mismatch signs
  double mismatch = 0.2;          // software in the loop: c_D, b_D, r_L of the model off by this fraction
  std::string controller_model = "auto";  // auto, pulse-sum, scenario
  double solve_budget = 1.0;      // fraction of T_MPC
  double transport = 0.0;         // s
  double solve_time = 0.5;        // simulated time: fraction of T_MPC per solve
  double x = 0.0, y = 0.0;   // move, mm
  double feed = 0.0;         // move, mm/min (0: the driver's)
  double power = 0.0;        // laser, W
  double seconds = 1.0;      // laser, stream --for
  double period = 0.03;      // stream: s between targets (T_MPC)
  double radius = 5.0;       // stream: mm
  std::vector<double> work_area{0.0, 0.0, 100.0, 100.0};  // mm: x0 y0 x1 y1 (probe..laser)
  std::string scenario;  // run
  std::string output;    // run: the archive
};
int run_gantry(const GantryArgs& args, const std::string& command_line);

// Runs share/marangoni/<script> (or the build or source tree's copy) with
// Debian's /usr/bin/python3 (or $MARANGONI_PYTHON); returns its exit code.
int run_python_script(const std::string& script, const std::vector<std::string>& args);

}  // namespace marangoni::app
