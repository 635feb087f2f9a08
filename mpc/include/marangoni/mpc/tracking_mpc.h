// Reference-tracking MPC (seed §4.1 Problem TMPC, §4.4 with the pulse-sum
// model, §4.5 with the FE model): every T_MPC the controller chooses the laser
// for the horizon and applies its first part for T_MPC.
//
// Control parametrisations (TrackingMpcOptions::parametrisation):
//   kSingle: the seed's one x_L for the horizon (4.50), fired at p_L for the
//     first `laser_on` seconds and then off ((4.51); the analytical strategy's
//     N_L* pulses are laser_on = N_L* dt_MPC);
//   kBlocks: move blocking, N_c positions x_L^(j) held over consecutive blocks
//     of the horizon (the laser on throughout each block, optionally at a power
//     fraction u_j per block); with gantry dynamics block j must lie within the
//     reach (4.48) of block j-1 over one block (enforced by projection).
// Every candidate is one batch entry of the thermal model's Forecast (DESIGN.md:
// one free response per solve plus each candidate's own response); a block
// schedule is the superposition of one forecast per block minus N_c - 1 free
// responses (the models are linear in the laser).
//
// The spot's transit (TrackingMpcOptions::motion, §4.5.2's robot dynamics):
// with a moving-spot model candidate c fires during horizon step
// k < K_t = min(max_transit_steps, steps with power of block 0) at
// spot_after(start.spot -> x_c, (k + 1/2) h), the midpoint of the step, and at
// x_c from step K_t on. By the same superposition: one forecast per transit
// step (power only in step k) plus the schedule with steps < K_t dark, minus
// as many free responses as the forecasts are, less one. kBlocks: block 0's
// approach only (later blocks as without transit).
//
// Each solve is anytime: a global stage first evaluates one batch spread over
// the admissible region (rings around the droplet, points behind, ahead of and
// beside it in the path's frame, the previous optimum shifted by T_MPC, the
// current spot), then the pattern search refines the best few (multi-start);
// the solve stops at a deadline on the controller's clock with the best point.
//
// Prediction of candidate c over N_MPC = T_horiz / dt_MPC steps of h = dt_MPC:
//   z_k = droplet step of the plant's integrator with grad w(t_k) from the batch,
//   xi_k = Heun (4.37)-(4.38) on the reference path (or the projection near s_k),
//   J = M(s_N) + omega_n h/2 sum_k (n_k^2 + n_{k+1}^2)                        (4.39)
//       + omega_c h sum_k max(0, |n_k| - (n_max - margin))  corridor (exact penalty)
//       + omega_v h sum_k max(0, sdot_k - v_ref(s_k))^2   speed reference
//       + omega_u h sum_k max(0, v_ref(s_k) - sdot_k)^2   pace
//       + omega_N max(0, sdot_N - v_ref(s_N))^2           terminal speed
//       + omega_psi h sum_k ndot_k^2                      heading (lateral speed)
//       + omega_T h sum_k max(0, w_k - w_max)^2 + omega_D h sum_k d_out(z_k)^2,
// with M(s) = -s (4.39), (s - L)^2 / l (4.8) or l log cosh((s - L) / l) (4.9).
// The seed writes (4.8) and (4.9) without the length scale l, i.e. with l = 1 m,
// which makes them unit-inconsistent with the running cost; l = 1 mm by default.
// v_ref(s) is the SpeedProfile of the path: no faster than sqrt(a_lat / kappa)
// in a bend and slow enough before it to brake in time (model predictive
// contouring control: Lam, Manzie & Good 2010; Liniger, Domahidi & Morari 2015).
// The lag error of MPCC is identically zero here: s is the droplet's own
// projection, not a virtual progress variable.
// The hold objective (kHold) replaces the path terms by the distance to a point:
//   J = omega_n h/2 sum_k (|z_k - p|^2 + |z_{k+1} - p|^2) + omega_v h sum_k |v_k|^2
//       + omega_N |v_N|^2 (+ the temperature and domain terms).
#pragma once

#include <functional>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "marangoni/kernels/parallel_for.h"
#include "marangoni/mpc/controller.h"
#include "marangoni/mpc/pattern_search.h"
#include "marangoni/mpc/reference_path.h"
#include "marangoni/mpc/spot_motion.h"
#include "marangoni/solvers/gantry.h"
#include "marangoni/solvers/thermal_model.h"

namespace marangoni::mpc {

enum class TrackingObjective {
  kProgress,         // M = -s_N: as far along the path as possible (4.39)
  kTargetQuadratic,  // M = (s_N - L)^2 / l (4.8)
  kTargetLogCosh,    // M = l log cosh((s_N - L) / l) (4.9)
  kHold,             // bring the droplet to hold_point and keep it there
};

enum class ControlParametrisation {
  kSingle,  // one x_L for the horizon (4.50)-(4.51), as the seed
  kBlocks,  // move blocking: N_c positions (and optionally powers) over the horizon
};

enum class CurvilinearUpdate {
  kHeun,        // (4.37)-(4.38), as the seed
  kProjection,  // the closest point of every predicted position (near the last one)
};

enum class LaserBoundsRule {
  kDomain,   // the domain only
  kPathBox,  // the path's bounding box grown by bounds_margin (§4.4.2)
  // (4.48) (§4.5.2) over T_MPC (x_L* is held that long): with gantry dynamics
  // from the gantry's state; with instant positioning from rest at the laser
  // (a rate limit).
  kReach,
};

struct TrackingCostOptions {
  TrackingObjective objective = TrackingObjective::kProgress;
  double lateral_weight = 3.33e4;  // omega_n, 1/(m s) (Tabs 4.4, 4.6)
  double target = -1.0;            // L, m (< 0: the path's length)
  double target_scale = 1e-3;      // l, m
  // Soft limit on the temperature rise at the droplet (the seed's biological
  // caveat, end of §2.2): omega_T, m/(K^2 s), and w_max, K.
  double temperature_limit = std::numeric_limits<double>::infinity();
  double temperature_weight = 0.0;
  // Penalty on predicted positions outside the domain: omega_D, 1/(m s).
  double domain_weight = 0.0;
  // Corridor |n| <= n_max as an exact (L1) penalty: omega_c, 1/s, and n_max, m.
  // While the droplet is farther than n_max (an off-path start) the bound is
  // its distance at the solve, so the approach may never widen it.
  double corridor = 1e-3;
  double corridor_weight = 0.0;
  // m: the penalty starts this much inside n_max, a margin for model error.
  double corridor_margin = 0.0;
  // Speed above the reference v_ref(s) (SpeedProfile): omega_v, s/m, and at the
  // horizon's end omega_N, s^2/m. kHold: on |v|^2 instead.
  double speed_weight = 0.0;
  double terminal_speed_weight = 0.0;
  // Speed below the reference: omega_u, s/m (progress at the reference pace,
  // where -s_N alone is outweighed by the lateral term on a curved path).
  double slow_weight = 0.0;
  // Lateral speed ndot^2 (the droplet's heading against the path's): omega_psi, s/m.
  double heading_weight = 0.0;
  Vec2 hold_point = Vec2::Zero();  // kHold: p, m
};

// The global stage of each solve: one batch of candidates spread over the
// admissible laser region before the pattern search.
struct GlobalStageOptions {
  bool enabled = false;
  int rings = 4;            // rings around the droplet
  int angles = 12;          // points per ring (alternate rings rotated by half a step)
  double inner_radius = 0.5e-3;  // m, the first ring
  double outer_radius = 3e-3;    // m, the last ring (geometric spacing between)
  int starts = 2;           // the best this many distinct points start a pattern search each
  bool operator==(const GlobalStageOptions&) const = default;
};

struct TrackingMpcOptions {
  double horizon = 1.0;   // T_horiz, s
  double step = 0.03;     // dt_MPC, s
  double period = 0.03;   // T_MPC, s
  double power = 0.42;    // p_L, W
  // false: the seed's parametrisation, x_L only, always at p_L (4.50)-(4.51).
  // true: a third variable u in [0, 1] fires u p_L, so the MPC can dim or
  // switch off a laser whose heat would push the droplet off the path.
  bool optimize_power = false;
  double laser_on = 0.03; // s from the solve; (4.51) uses T_MPC
  solvers::DropletIntegrator integrator = solvers::DropletIntegrator::kHeun;
  // Heun and the trapezoids probe every step twice (the predictor point and
  // the new position). true: take the new position's gradient from the
  // predictor point, one probe per step; the error is O(h^2) per step, the
  // scheme stays second order.
  bool reuse_corrector_gradient = false;
  CurvilinearUpdate curvilinear = CurvilinearUpdate::kHeun;
  TrackingCostOptions cost;
  LaserBoundsRule bounds = LaserBoundsRule::kPathBox;
  double bounds_margin = 2e-3;  // m, kPathBox
  // The first incumbent is the droplet (seed: "works better"); the previous
  // solution and the current laser position are tried in the first batch too.
  bool warm_start = true;
  PatternSearchOptions search;
  // The most prediction threads (candidates split between them); the count
  // used per batch is chosen adaptively up to it (kernels::ThreadChooser).
  int threads = 1;

  ControlParametrisation parametrisation = ControlParametrisation::kSingle;
  int blocks = 3;              // N_c (kBlocks)
  double block_length = 0.0;   // s per block (0: T_horiz / N_c, the whole horizon)
  bool block_power = false;    // kBlocks: a power fraction u_j in [0, 1] per block
  GlobalStageOptions global;
  SpeedProfileOptions speed;   // v_ref(s) of the speed terms
  // How the spot travels to a candidate (kInstant: at once, the seed).
  SpotMotionOptions motion;
  // Anytime stop: the solve ends at deadline * T_MPC after it started, on
  // `clock` (seconds; empty: the steady wall clock). 0: no deadline.
  double deadline = 0.0;
  std::function<double()> clock;
  double progress_window = 2e-3;  // m, ProgressTracker's window (closed, self-crossing paths)
  // m, how far below the furthest abscissa reached s may go back (acute
  // corners; ProgressTracker), in the tracker and in the predictions.
  double progress_backtrack = std::numeric_limits<double>::infinity();

  int steps() const;     // N_MPC
  int on_steps() const;  // horizon steps with the laser on (kSingle)
  int control_blocks() const;  // 1 (kSingle) or N_c
  int block_steps() const;     // steps per block (kBlocks)
  // Decision variables: 2 per block, plus a power fraction per block (kBlocks
  // with block_power) or one (kSingle with optimize_power).
  int variables() const;
  // K_t: the first steps of the horizon predicted with the spot in transit
  // (0 with kInstant; no more than block 0's steps with power).
  int transit_steps() const;
};

// The cost of candidate laser positions for one solve: the batch objective.
class TrackingPredictor {
 public:
  struct Start {
    solvers::DropletState droplet;
    Vec2 gradient = Vec2::Zero();  // grad w(t0, z0^x), K/m
    double temperature = 0.0;      // K
    Curvilinear xi;
    double s_floor = -std::numeric_limits<double>::infinity();  // m, the tracker's floor
    // Where the spot is, and its velocity, at the start of the horizon
    // (options.motion other than kInstant).
    solvers::GantryState spot{};
  };
  struct Trajectory {
    std::vector<solvers::DropletState> droplet;  // k = 0..N
    std::vector<Curvilinear> xi;
    std::vector<double> temperature;             // K at the droplet
    double cost = 0.0;
  };

  // `gantry` drives options.motion's kPControl.
  TrackingPredictor(const ReferencePath& path, const solvers::DropletParameters& droplet,
                    const solvers::Box& domain, const TrackingMpcOptions& options,
                    const solvers::GantryParameters& gantry = {});
  // The forecast of `model`'s current state (one per solve). prepare, costs
  // and trajectory run with subnormals flushed (FTZ/DAZ, kernels/float_env.h)
  // and restore the caller's mode.
  void prepare(const solvers::ThermalModel& model, const Start& start);
  // J of every candidate (the pattern search's objective), over options.threads.
  // laser holds control_blocks() positions per candidate (candidate-major);
  // power_fraction the same count of fractions of p_L (empty: all 1).
  void costs(std::span<const Vec2> laser, std::span<const double> power_fraction,
             std::span<double> cost) const;
  Trajectory trajectory(std::span<const Vec2> laser, std::span<const double> power_fraction = {}) const;
  Trajectory trajectory(const Vec2& laser, double power_fraction = 1.0) const;
  const solvers::Horizon& horizon() const { return horizons_.front(); }
  const SpeedProfile& speed_profile() const { return speed_; }
  double target() const;
  int blocks() const { return int(horizons_.size()); }
  int transit_steps() const { return int(transit_.size()); }
  // The threads the last batch used.
  int threads_used() const { return last_threads_; }

 private:
  void evaluate(std::span<const Vec2> laser, std::span<const double> fraction,
                std::span<double> cost, Trajectory* record) const;
  double terminal_cost(double s) const;
  const ReferencePath& path_;
  solvers::DropletParameters droplet_;
  solvers::Box domain_;
  TrackingMpcOptions options_;
  SpeedProfile speed_;
  solvers::GantryParameters gantry_;
  std::vector<solvers::Horizon> horizons_;  // one per block
  // Block 0 with its transit steps dark (empty when no power is left: then
  // block 0 has no forecast of its own).
  solvers::Horizon held_;
  std::vector<solvers::Horizon> transit_;  // transit step k: power in step k only
  std::vector<std::unique_ptr<solvers::Forecast>> forecasts_;  // one per block (null: none)
  std::vector<std::unique_ptr<solvers::Forecast>> transit_forecasts_;
  std::unique_ptr<solvers::Forecast> free_;  // the free response (more than one forecast)
  int superposed_ = 1;                       // forecasts summed per candidate
  bool separate_ = false;                    // their own responses (Forecast::begin_own) plus free_
  Start start_;
  // Threads per batch, chosen from the timings of past batches (never slower
  // than one thread on a busy host; results/threads.md); one for the run.
  mutable kernels::ThreadChooser chooser_;
  mutable int last_threads_ = 1;
};

// One MPC solve, as archived.
struct SolveRecord {
  double time = 0.0;            // t*, s
  Vec2 laser = Vec2::Zero();    // x_L*, m
  double power = 0.0;           // u* p_L, W
  solvers::Box bounds;          // on x_L, m
  Curvilinear xi;               // of the droplet at t*
  double cost = 0.0;            // J of x_L*, m
  double predicted_s = 0.0;     // s_N of x_L*, m
  int iterations = 0;
  int evaluations = 0;
  int objective_calls = 0;
  PatternSearchSummary::Termination termination = PatternSearchSummary::Termination::kMaxIterations;
  double wall_time = 0.0;       // s
  bool fitted = false;          // wall_time <= T_MPC
  bool deadline_hit = false;    // the anytime stop cut the solve
  int global_evaluations = 0;   // candidates of the global stage
  int threads = 1;              // prediction threads used
  std::vector<Vec2> plan;       // x_L of every block (kBlocks), m
};

// Tracking quality as the run goes (the droplet's tracked progress, not a
// global projection: closed and self-crossing paths).
struct TrackingStatus {
  bool approached = false;      // |n| <= n_max reached once (the approach is over)
  double approach_time = -1.0;  // s, when (-1: not yet)
  double approach_s = 0.0;      // m, the abscissa then
  double max_abs_n = 0.0;       // m, after the approach
  bool lost = false;            // |n| > n_max after the approach
  double lost_time = -1.0;      // s, the first time
  double lost_n = 0.0;          // m, n then
};

// Watches a droplet's progress along the path (by its tracked abscissa, so
// closed and self-crossing paths work) and whether it stays in the corridor
// |n| <= n_max once it has first been inside: the loud-failure check of a run.
class TrackingMonitor {
 public:
  TrackingMonitor(const ReferencePath& path, double corridor, double window = 2e-3,
                  double backtrack = std::numeric_limits<double>::infinity());
  // The droplet at time t (call every step: the window must exceed a step's travel).
  Curvilinear update(double t, const Vec2& droplet);
  const TrackingStatus& status() const { return status_; }
  double progress() const { return tracker_.s(); }
  bool reached_end() const { return tracker_.s() >= path_->length(); }

 private:
  const ReferencePath* path_;
  double corridor_;
  ProgressTracker tracker_;
  TrackingStatus status_;
};

// The closed-loop controller. It reads the plant's own thermal model (full
// state feedback: the simulated rig has no estimation error).
class TrackingMpcController final : public Controller {
 public:
  TrackingMpcController(const solvers::Plant& plant, const ReferencePath& path,
                        const solvers::Box& domain, const TrackingMpcOptions& options);
  solvers::LaserCommand command(double t, const solvers::PlantState& state) override;

  const std::vector<SolveRecord>& solves() const { return solves_; }
  const ReferencePath& path() const { return path_; }
  const TrackingMpcOptions& options() const { return options_; }
  // The bounds on x_L for a solve at this plant state.
  solvers::Box laser_bounds(const solvers::PlantState& state) const;
  // The solve at this plant state (also what command() does every T_MPC).
  // `deadline` (on options.clock's scale; NaN: options.deadline * T_MPC after
  // the solve starts) ends the anytime search at a given time: a live loop's
  // deadline counts from the launch, not from when its thread got to run.
  SolveRecord solve(const solvers::PlantState& state,
                    double deadline = std::numeric_limits<double>::quiet_NaN());
  // The droplet's curvilinear coordinates by its tracked progress (updated by
  // every command, which must come at least every progress_window of travel).
  Curvilinear track(const Vec2& droplet) { return tracker_.update(droplet); }

 private:
  void global_candidates(const solvers::PlantState& state, const Curvilinear& xi,
                         const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                         std::vector<Eigen::VectorXd>* out) const;
  Eigen::VectorXd shifted_solution(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper) const;
  void unpack(const Eigen::VectorXd& x, std::span<Vec2> laser, std::span<double> fraction) const;
  const solvers::Plant& plant_;
  ReferencePath path_;
  solvers::Box domain_;
  TrackingMpcOptions options_;
  TrackingPredictor predictor_;
  std::vector<SolveRecord> solves_;
  ProgressTracker tracker_;
  Vec2 block_reach_ = Vec2::Constant(std::numeric_limits<double>::infinity());
  double next_solve_ = 0.0;
  bool have_solution_ = false;
  Eigen::VectorXd solution_;  // the last solve's variables (its warm start)
  double evaluation_seconds_ = 0.0;  // the last global stage's time per candidate
  Vec2 laser_ = Vec2::Zero();
  double power_ = 0.0;
  double solved_at_ = 0.0;
};

}  // namespace marangoni::mpc
