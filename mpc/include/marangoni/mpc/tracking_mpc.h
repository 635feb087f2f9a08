// Reference-tracking MPC (seed §4.1 Problem TMPC, §4.4 with the pulse-sum
// model, §4.5 with the FE model): every T_MPC the controller chooses one
// laser position x_L for the horizon (4.50), fired at power p_L for the first
// `laser_on` seconds and then off ((4.51); the analytical strategy's N_L*
// pulses are laser_on = N_L* dt_MPC), by a pattern search over x_L whose every
// poll is one batch through the thermal model's Forecast (DESIGN.md: one
// free response per solve plus each candidate's own response, never a copy
// of the state per candidate).
//
// Prediction of candidate c over N_MPC = T_horiz / dt_MPC steps of h = dt_MPC:
//   z_k = droplet step of the plant's integrator with grad w(t_k) from the batch,
//   xi_k = Heun (4.37)-(4.38) on the reference path (or the exact projection),
//   J = M(s_N) + omega_n h/2 sum_k (n_k^2 + n_{k+1}^2)                       (4.39)
//       + omega_T h sum_k max(0, w_k - w_max)^2 + omega_D h sum_k d_out(z_k)^2,
// with M(s) = -s (4.39), (s - L)^2 / l (4.8) or l log cosh((s - L) / l) (4.9).
// The seed writes (4.8) and (4.9) without the length scale l, i.e. with l = 1 m,
// which makes them unit-inconsistent with the running cost; l = 1 mm by default.
#pragma once

#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "marangoni/mpc/controller.h"
#include "marangoni/mpc/pattern_search.h"
#include "marangoni/mpc/reference_path.h"
#include "marangoni/solvers/thermal_model.h"

namespace marangoni::mpc {

enum class TrackingObjective {
  kProgress,         // M = -s_N: as far along the path as possible (4.39)
  kTargetQuadratic,  // M = (s_N - L)^2 / l (4.8)
  kTargetLogCosh,    // M = l log cosh((s_N - L) / l) (4.9)
};

enum class CurvilinearUpdate {
  kHeun,        // (4.37)-(4.38), as the seed
  kProjection,  // the closest point of every predicted position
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
  int threads = 1;  // prediction threads (candidates split between them)
  int steps() const;     // N_MPC
  int on_steps() const;  // horizon steps with the laser on
};

// The cost of candidate laser positions for one solve: the batch objective.
class TrackingPredictor {
 public:
  struct Start {
    solvers::DropletState droplet;
    Vec2 gradient = Vec2::Zero();  // grad w(t0, z0^x), K/m
    double temperature = 0.0;      // K
    Curvilinear xi;
  };
  struct Trajectory {
    std::vector<solvers::DropletState> droplet;  // k = 0..N
    std::vector<Curvilinear> xi;
    std::vector<double> temperature;             // K at the droplet
    double cost = 0.0;
  };

  TrackingPredictor(const ReferencePath& path, const solvers::DropletParameters& droplet,
                    const solvers::Box& domain, const TrackingMpcOptions& options);
  // The forecast of `model`'s current state (one per solve). prepare, costs
  // and trajectory run with subnormals flushed (FTZ/DAZ, kernels/float_env.h)
  // and restore the caller's mode.
  void prepare(const solvers::ThermalModel& model, const Start& start);
  // J of every candidate (the pattern search's objective), over options.threads;
  // power_fraction[c] scales p_L for candidate c (empty: all 1).
  void costs(std::span<const Vec2> laser, std::span<const double> power_fraction,
             std::span<double> cost) const;
  Trajectory trajectory(const Vec2& laser, double power_fraction = 1.0) const;
  const solvers::Horizon& horizon() const { return horizon_; }
  double target() const;

 private:
  void evaluate(std::span<const Vec2> laser, std::span<const double> fraction,
                std::span<double> cost, Trajectory* record) const;
  double terminal_cost(double s) const;
  const ReferencePath& path_;
  solvers::DropletParameters droplet_;
  solvers::Box domain_;
  TrackingMpcOptions options_;
  solvers::Horizon horizon_;
  std::unique_ptr<solvers::Forecast> forecast_;
  Start start_;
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
  SolveRecord solve(const solvers::PlantState& state);

 private:
  const solvers::Plant& plant_;
  ReferencePath path_;
  solvers::Box domain_;
  TrackingMpcOptions options_;
  TrackingPredictor predictor_;
  std::vector<SolveRecord> solves_;
  double next_solve_ = 0.0;
  bool have_solution_ = false;
  Eigen::VectorXd solution_;  // the last solve's variables (its warm start)
  Vec2 laser_ = Vec2::Zero();
  double power_ = 0.0;
  double solved_at_ = 0.0;
};

}  // namespace marangoni::mpc
