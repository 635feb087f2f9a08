// Scenario files (TOML): every parameter of one run, in SI units. The format
// and each key's unit are documented in README.md ("Scenario format").
//
// Loading validates everything before anything runs: an unknown key (a typo
// must not be ignored), a missing required key, a value of the wrong type or
// out of range, a laser or droplet outside the domain: each yields one
// ScenarioError naming the file, the line, the key path and what is allowed.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "marangoni/mpc/laser_program.h"
#include "marangoni/mpc/observed_controller.h"
#include "marangoni/mpc/tracking_mpc.h"
#include "marangoni/solvers/droplet.h"
#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/gantry.h"
#include "marangoni/solvers/mesh2d.h"
#include "marangoni/solvers/mesh_fe_model.h"
#include "marangoni/solvers/modal_model.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "marangoni/solvers/spectral_model.h"

namespace marangoni::io {

using solvers::Vec2;

enum class ProgramType { kFixed, kLine, kWaypoints, kCsv };
enum class ThermalModelType { kPulseSum, kFe, kSpectral, kModal };
// [domain] shape: the rectangle x, y; a disc (in-project mesh); a Gmsh mesh file.
enum class DomainShape { kRectangle, kDisc, kMesh };

struct ProgramSpec {
  ProgramType type = ProgramType::kFixed;
  double power = 0.0;   // W (defaults to laser.max_power)
  double on = 0.0;      // s, laser switched on
  double off = std::numeric_limits<double>::infinity();  // s, switched off
  Vec2 position = Vec2::Zero();   // fixed: the spot, m
  Vec2 start = Vec2::Zero();      // line: the spot at t = 0, m
  Vec2 velocity = Vec2::Zero();   // line: m/s
  double stop = std::numeric_limits<double>::infinity();  // line: the spot stops, s
  std::vector<Vec2> points;       // waypoints, m
  double speed = 0.0;             // waypoints, m/s
  double start_time = 0.0;        // waypoints: leaves the first point, s
  std::string file;               // csv: as written (relative to the scenario file)
  std::vector<mpc::LaserSample> samples;  // csv: loaded rows
  bool operator==(const ProgramSpec&) const;
};

// [path]: the MPC's reference path (waypoints inline or from a CSV "x,y").
struct PathSpec {
  std::vector<Vec2> points;   // m
  std::string file;           // as written (relative to the scenario file); empty: inline
  double fillet_radius = 0.0; // m, 0 = sharp corners
  bool operator==(const PathSpec&) const = default;
};

enum class MpcStrategy { kAnalytical, kDirect };

// [mpc] and [mpc.search]: the reference-tracking MPC (seed §4.4, §4.5).
struct MpcSpec {
  MpcStrategy strategy = MpcStrategy::kDirect;
  int pulses = 1;                 // N_L*, analytical
  double horizon = 1.0;           // T_horiz, s
  double step = 0.03;             // dt_MPC, s
  double period = 0.03;           // T_MPC, s
  double power = 0.0;             // p_L, W
  bool optimize_power = false;    // u in [0, 1] as a third variable
  mpc::TrackingObjective objective = mpc::TrackingObjective::kProgress;
  double lateral_weight = 3.33e4; // omega_n, 1/(m s)
  double target = -1.0;           // L, m (< 0: the path's end)
  double target_scale = 1e-3;     // m
  double temperature_limit = std::numeric_limits<double>::infinity();  // K
  double temperature_weight = 0.0;  // m/(K^2 s)
  double domain_weight = 0.0;       // 1/(m s)
  mpc::LaserBoundsRule bounds = mpc::LaserBoundsRule::kPathBox;
  double bounds_margin = 2e-3;      // m
  bool warm_start = true;
  solvers::DropletIntegrator integrator = solvers::DropletIntegrator::kHeun;
  bool reuse_corrector_gradient = false;
  mpc::CurvilinearUpdate curvilinear = mpc::CurvilinearUpdate::kHeun;
  int threads = 0;                  // 0: all the process may use
  bool stop_at_path_end = true;
  // The spot's transit to a candidate (mpc::SpotMotionOptions).
  mpc::SpotMotion spot_motion = mpc::SpotMotion::kInstant;
  double spot_feed = 0.5;           // m/s (trapezoid)
  double spot_acceleration = 10.0;  // m/s^2 (trapezoid)
  int spot_transit_steps = 4;       // steps of dt_MPC (not instant)
  // [mpc.search]: MATLAB patternsearch options (Tab. 4.7 defaults).
  mpc::PollMethod poll = mpc::PollMethod::kGpsPositiveBasis2N;
  mpc::PollOrder poll_order = mpc::PollOrder::kConsecutive;
  bool complete_poll = true;
  mpc::SearchMethod search = mpc::SearchMethod::kNone;
  bool complete_search = true;
  int search_points = 0;
  double initial_mesh_size = 0.5e-3;  // m
  double tol_mesh = 1e-7;             // m
  double tol_x = 0.05e-3;             // m
  double tol_fun = 0.0;               // m
  int max_iterations = 200;
  int max_function_evaluations = 200;
  bool cache = false;
  // Path following (README "Path following"): the parametrisation, the global
  // stage, the anytime deadline and the MPCC-style cost terms.
  mpc::ControlParametrisation parametrisation = mpc::ControlParametrisation::kSingle;
  int blocks = 3;                   // N_c
  double block_length = 0.0;        // s (0: T_horiz / N_c)
  bool block_power = false;
  double deadline = 0.0;            // fraction of T_MPC (0: none)
  double corridor = 1e-3;           // n_max, m
  double corridor_weight = 0.0;     // omega_c, 1/s
  double corridor_margin = 0.0;     // m
  double speed_weight = 0.0;        // omega_v, s/m
  double terminal_speed_weight = 0.0;  // omega_N, s^2/m
  double slow_weight = 0.0;         // omega_u, s/m
  double heading_weight = 0.0;      // omega_psi, s/m
  Vec2 hold_point = Vec2::Zero();   // m (objective = "hold"; default the path's end)
  bool hold_point_given = false;
  double hold_from = -1.0;          // s, start of the reported hold interval (< 0: duration / 2)
  double progress_window = 2e-3;    // m
  double progress_backtrack = 1e-3;  // m
  mpc::GlobalStageOptions global;   // [mpc.global]
  mpc::SpeedProfileOptions speed;   // [mpc.speed]
  // [mpc.mismatch]: the controller's model against the plant, and the camera.
  bool has_mismatch = false;
  double drag_scale = 1.0;          // c_D of the model / c_D of the plant
  double gain_scale = 1.0;          // b_D likewise
  double radius_scale = 1.0;        // r_L likewise
  double position_noise = 0.0;      // sigma of the measured position, m
  std::uint64_t noise_seed = 1;
  double observer_position_gain = 0.5;  // alpha of the observer
  double observer_velocity_gain = 0.2;  // beta of the observer
  bool operator==(const MpcSpec&) const = default;
};

// [hardware]: how `marangoni gantry run` drives the rig (hw::GantryConfig).
struct HardwareSpec {
  std::string dialect = "auto";          // auto, grbl, marlin
  bool work_area_given = false;
  solvers::Box work_area;                // m (default: the domain)
  bool clamp_targets = false;            // false: refuse targets outside the work area
  std::string axes = "";                 // two letters, e.g. "XZ" (default: XY for GRBL, XZ for Marlin)
  Vec2 axis_scale = Vec2(1e3, 1e3);      // controller units per m (negative: flipped)
  Vec2 axis_offset = Vec2::Zero();       // controller units at x = y = 0
  std::string laser = "";                // m3, m4, m42, m286 (default: m3 for GRBL, m286 for Marlin)
  int laser_pin = 9;
  double feed = 30000.0;                 // mm/min
  double target_deadline = 0.15;         // s
  double response_timeout = 0.08;        // s
  double max_still_on = 5.0;             // s
  bool operator==(const HardwareSpec&) const = default;
};

// [ocp]: the minimum-time optimal control problem (seed §4.3, `marangoni ocp`).
// Needs [mpc] and [path] (the §4.4 controller and straight path that give the
// guess) and gantry.dynamics = true (the OCP has the robot's dynamics, 4.17).
struct OcpSpec {
  Vec2 target = Vec2::Zero();      // x_D(T), m (default: the path's end)
  bool final_velocity_zero = false;  // final_velocity = "zero" | "free"
  bool trapezoid = true;           // scheme = "trapezoid" | "euler" (4.20)
  int nodes = 0;                   // N; 0: round(T_guess / guess_step)
  double power = 0.0;              // p_L, W (default laser.max_power)
  double control_weight = 0.0;     // w_u, s/A^2 (paper Eq. 19)
  double velocity_weight = 0.0;    // w_v, s^3/m^2
  double max_laser_travel = 0.0;   // m per interval (default laser.radius; 0: none)
  double min_final_time = 1e-2;    // s
  double max_final_time = 100.0;   // s
  double guess_step = 0.05;        // s (seed: 50 ms)
  double guess_duration = 60.0;    // s, the MPC guess gives up after this
  double arrival_tolerance = 1e-4; // m
  int max_iterations = 300;        // Tab. 4.2
  double tolerance = 1e-3;         // Tab. 4.2 OptimalityTolerance
  double constraint_tolerance = 1e-9;  // scaled rows (mm, mm/s)
  double mu_init = 1e-2;
  int substeps = 10;               // re-simulation steps per OCP interval
  bool operator==(const OcpSpec&) const = default;
};

struct Scenario {
  std::string name;
  std::string description;
  solvers::LiquidProperties liquid;
  solvers::DropletParameters droplet;
  Vec2 droplet_position = Vec2::Zero();
  Vec2 droplet_velocity = Vec2::Zero();
  solvers::DropletIntegrator integrator = solvers::DropletIntegrator::kHeun;
  bool point_source = false;  // laser.profile = "point"
  solvers::LaserBeam beam;
  double max_power = 0.0;  // W
  bool gantry_dynamics = false;
  solvers::GantryParameters gantry;
  bool gantry_position_given = false;
  Vec2 gantry_position = Vec2::Zero();
  double position_gain = 0.0;  // 1/s, 0 = 1/dt
  solvers::Box domain;           // the rectangle, or the mesh's bounding box
  bool stop_at_boundary = true;  // end the run when the droplet leaves the domain
  DomainShape domain_shape = DomainShape::kRectangle;
  Vec2 disc_centre = Vec2::Zero();   // m
  double disc_radius = 0.0;          // m
  double disc_element_size = 0.0;    // m, h up to disc_fine_radius
  double disc_wall_element_size = 0.0;  // m, h at the wall (graded linearly)
  double disc_fine_radius = 0.0;     // m
  std::string mesh_file;             // as written (relative to the scenario file)
  std::string mesh_path;             // resolved
  double mesh_scale = 1e-3;          // m per mesh unit (Gmsh files in mm)
  solvers::WallCondition wall = solvers::WallCondition::kDirichlet;
  double wall_heat_transfer = 0.0;   // h_w, W/(m^2 K), robin
  // The mesh of a disc or mesh domain (built and validated when loading).
  std::shared_ptr<const solvers::Mesh2D> mesh;
  double duration = 0.0;  // s
  double step = 0.0;      // s
  ThermalModelType thermal_model = ThermalModelType::kPulseSum;
  solvers::PulseQuadrature quadrature = solvers::PulseQuadrature::kLeft;
  double compression_tolerance = 0.0;  // 0: exact pulse sum
  solvers::FeOptions fe;               // thermal.model = "fe" or "spectral"
  solvers::ModalStep modal_step = solvers::ModalStep::kCrankNicolson;  // "spectral"
  std::size_t modes_x = 0, modes_y = 0;                                 // "spectral", 0 = all
  std::size_t modes = 0;       // "modal": the lowest `modes` (0 = all)
  bool modal_cache = true;     // "modal": keep the eigenpairs on disk (modal_cache_dir())
  bool modal_forecast_load_interpolated = true;  // "modal": forecast_load = "interpolated" | "exact"
  // "fe" on a disc or mesh: forecast = "cholmod" (the multi-RHS reference) |
  // "local" (the heat window and the beam's closed form; MeshFeForecastKind).
  bool fe_local_forecast = false;
  solvers::HeatWindowOptions forecast_window;  // "local"
  ProgramSpec program;        // when has_mpc is false
  bool has_mpc = false;       // [mpc] instead of [program]
  MpcSpec mpc;
  PathSpec path;
  bool has_hardware = false;
  HardwareSpec hardware;
  bool has_ocp = false;
  OcpSpec ocp;
  double snapshot_interval = 0.0;  // s; 0: no field snapshots
  std::size_t snapshot_nx = 101, snapshot_ny = 101;
  long record_every = 1;
  bool operator==(const Scenario&) const;
};

struct ScenarioError {
  std::string file;
  int line = 0;     // 0 when unknown
  std::string key;  // dotted path, e.g. "droplet.mass"
  std::string message;
  std::string what() const;  // "file:line: key: message"
};

// Parses and validates `text`; `file` names it in messages and anchors a CSV
// program's relative path. Returns false and fills *error on bad input.
bool parse_scenario(const std::string& text, const std::string& file, Scenario* scenario,
                    ScenarioError* error);
bool load_scenario(const std::string& path, Scenario* scenario, ScenarioError* error,
                   std::string* text = nullptr);

// The files a run reads: the scenario and its CSV program or path (an output
// must be none of them).
std::vector<std::string> scenario_inputs(const Scenario& scenario, const std::string& file);

// The scenario as TOML that parse_scenario reads back to an equal Scenario.
std::string to_toml(const Scenario& scenario);

// Whether x lies in the scenario's domain (the rectangle, or inside the mesh).
bool in_domain(const Scenario& s, const Vec2& x);
// Where "modal" scenarios cache their eigenpairs: $MARANGONI_CACHE, else
// $XDG_CACHE_HOME/marangoni, else ~/.cache/marangoni.
std::string modal_cache_dir();

// The objects a scenario describes. make_thermal_model may set *warning
// (e.g. a mesh coarser than the beam).
std::unique_ptr<solvers::ThermalModel> make_thermal_model(const Scenario& s, std::string* warning = nullptr);
std::unique_ptr<mpc::Controller> make_program(const Scenario& s);
// The MPC's options and path (the scenario must have [mpc]; it was validated).
mpc::TrackingMpcOptions make_mpc_options(const Scenario& s);
mpc::ReferencePath make_path(const Scenario& s);
// The closed-loop controller of an [mpc] scenario on `plant`: the tracking MPC
// with full state feedback, or with [mpc.mismatch] the MPC on a model plant of
// the scaled parameters behind the noisy-camera observer. `tracker` is the MPC
// inside (for its solves and status); it lives as long as the controller.
struct ClosedLoop {
  std::unique_ptr<mpc::Controller> controller;
  mpc::TrackingMpcController* tracker = nullptr;
};
ClosedLoop make_closed_loop(const Scenario& s, const solvers::Plant& plant);
solvers::Plant make_plant(const Scenario& s, std::string* warning = nullptr);

}  // namespace marangoni::io
