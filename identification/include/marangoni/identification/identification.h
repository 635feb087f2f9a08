// Offline parameter identification (seed §3.2): the reduced Problem (3.4),
// i.e. (3.4) with no process noise (nu = 0), fitted to one tracked
// experiment.
//
// The model: the laser program as measured (positions linear between
// frames, the power held from a frame to the next, p_L = p_L^max while on:
// beta absorbs the losses, footnote 4), any thermal model driven by it
// (3.1), the point-mass droplet (3.2) on the grid Gamma of (3.6)-(3.7): every
// frame interval split into `substeps` equal steps, so that the measurement
// times are nodes. Parameters (README "marangoni identify"):
//   gain      beta b_D  N/K   only the product is identifiable (§3.2): the field
//                             is linear in beta and the force in b_D
//   drag      c_D       kg/m (quadratic, 2.88) or kg/s (linear, 2.84)
//   radius    r_L       m     the beam's characteristic radius (2.13)
//   bias      delta     m     the point mass sits delta closer to the laser
//                             than the tracked droplet (3.5); d <- d + delta
//   velocity  z_0^v     m/s   the droplet's initial velocity (2 components)
//   position  z_0^x     m     the tracked droplet's position at the first frame
//                             (2 components; the seed fixes it to the first
//                             measurement, ẑ(0): free it when that frame is noisy)
// The cost (3.3): J_ID = 1/(M+1) sum_i |d(t_i) - d̂_i|^2 over the frames with
// a droplet, d the laser-droplet distance; or, with Residual::kPosition, the
// distance between the predicted and the tracked droplet, both coordinates.
//
// The solver: a derivative-free global stage (mpc::pattern_search, every poll
// one batch of simulations over threads) then bounded nonlinear least squares
// (Ceres, Levenberg-Marquardt) on the residuals per sample from the global
// stage's best points, the Jacobian by forward differences (one batch of n
// simulations; central, 2n, for the covariance). The covariance is
// s^2 (J^T J)^-1 with s^2 = RSS / (m - n) (the noise level estimated from
// the fit), the intervals are x +- z_{(1+c)/2} se_x in the scaled variables x
// (the logarithm of gain, drag and radius: log-symmetric), cut to the bounds; the singular values
// of the Jacobian in scaled parameters (each divided by its typical size, or
// the logarithm of the multiplicative ones) say which combinations the data
// determine.
#pragma once

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "marangoni/mpc/pattern_search.h"
#include "marangoni/solvers/droplet.h"
#include "marangoni/solvers/thermal_model.h"
#include "marangoni/solvers/types.h"

namespace marangoni::identification {

using solvers::Vec2;

// One tracked experiment (seed §3.1): frames at strictly increasing times.
struct Experiment {
  std::vector<double> time;      // t_i, s
  std::vector<Vec2> laser;       // the spot y^x(t_i), m
  std::vector<double> power;     // W emitted from t_i to t_{i+1} (0 or p_L^max)
  std::vector<Vec2> droplet;     // ẑ^x(t_i), m; (NaN, NaN): no droplet in that frame
  std::size_t size() const { return time.size(); }
  // Frames with a droplet.
  std::size_t valid_frames() const;
};

// The checks identify() makes before anything runs: lengths agree, times
// strictly increase, every laser and power value finite and >= 0, at least
// kMinFrames frames with a droplet, the first frame has one, the laser is on
// at some frame. False with *error saying which rule fails (frame index).
inline constexpr std::size_t kMinFrames = 10;
bool validate_experiment(const Experiment& experiment, std::string* error);

enum Parameter : int {
  kGain = 0,       // beta b_D, N/K
  kDrag,           // c_D
  kRadius,         // r_L, m
  kBias,           // delta, m
  kVelocityX,      // z_0^v, m/s
  kVelocityY,
  kPositionX,      // z_0^x, m
  kPositionY,
  kParameterCount
};
const char* parameter_name(int parameter);  // "gain", "drag", ..., "position_y"
const char* parameter_unit(int parameter);  // "N/K", ...
// The parameter named `name` (as parameter_name), or -1.
int parameter_from_name(const std::string& name);

using ParameterVector = std::array<double, kParameterCount>;

// What is fixed: the liquid (beta splits beta b_D into b_D = gain / beta for
// the models), the droplet's mass and drag law, the integrator, the profile.
struct ModelSetup {
  solvers::LiquidProperties liquid;
  double droplet_mass = 1.66e-5;  // m_D, kg
  solvers::DragLaw drag_law = solvers::DragLaw::kQuadratic;
  solvers::DropletIntegrator integrator = solvers::DropletIntegrator::kHeun;
  bool point_source = false;  // the beam radius is then not a parameter (r_L = 0)
  int substeps = 4;           // model steps per frame interval (3.6)-(3.7)
  // A thermal model at rest at time t_0 for a beam: empty means the exact
  // pulse sum (quadrature "left", as (2.46)). One call per simulation.
  std::function<std::unique_ptr<solvers::ThermalModel>(const solvers::LaserBeam&)> thermal;
};

// The model's prediction at the frame times.
struct Prediction {
  std::vector<Vec2> point_mass;  // z^x of the model, m
  std::vector<Vec2> droplet;     // the tracked droplet it stands for: z^x + delta e, m
  std::vector<double> distance;  // d + delta, m (3.5)
  bool finite = true;            // false when the state stopped being finite
};

// The forward model of Problem (3.4) with nu = 0 for one parameter vector
// (all eight; those not identified hold their fixed values).
Prediction simulate(const Experiment& experiment, const ModelSetup& setup, const ParameterVector& p);

enum class Residual { kDistance, kPosition };

struct IdentificationOptions {
  Residual residual = Residual::kDistance;
  // The identified parameters; the others keep their `initial` value. Default:
  // the seed's {beta b_D, c_D, r_L, delta, z_0^v}.
  std::array<bool, kParameterCount> free = {true, true, true, true, true, true, false, false};
  ParameterVector initial{};  // the guess (Tab. 3.3's role); position: the first frame
  ParameterVector lower{}, upper{};
  // Fitted as logarithms (gain, drag, radius by default): they keep their
  // sign, and a parameter known to a factor gets a log-symmetric interval.
  std::array<bool, kParameterCount> logarithmic = {true, true, true, false, false, false, false, false};
  // Typical size of each parameter: the unit of the scaled problem (mesh
  // sizes, differences, singular values; for a logarithmic one the unit of
  // its logarithm is 1 and the scale only fixes the origin).
  ParameterVector scale = {1e-6, 1e-5, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3};
  bool global_stage = true;
  // The global stage: pattern search in scaled units over the bounds.
  int global_evaluations = 600;     // at most
  double global_initial_mesh = 0.5; // Delta_0, scaled units
  double global_tol_mesh = 1e-3;
  // Ceres, from the global stage's best point and from up to local_starts - 1
  // further points it visited (the next best, each start_separation apart
  // in the scaled max norm from the others): the lowest J_ID is kept.
  int local_starts = 2;
  double start_separation = 0.3;
  int max_iterations = 200;
  double function_tolerance = 1e-10;
  double parameter_tolerance = 1e-10;
  double difference_step = 1e-5;    // central differences, scaled units
  double confidence = 0.95;         // of the intervals
  // The problem is singular when sigma_min / sigma_max of the scaled
  // Jacobian falls below this: some combination is not determined by the data.
  double singular_ratio = 1e-7;
  int threads = 0;                  // simulations in parallel; 0: all the process may use
  // Refused above this many model steps per simulation (the exact pulse sum
  // costs O(steps^2): 50 000 steps take ~1 s per simulation, an hour per fit).
  long max_model_steps = 50000;
  // Called now and then from the caller's thread: stage ("global", "ceres"),
  // simulations so far.
  std::function<void(const char* stage, long simulations)> progress;
};

// ParameterVectors for a guess from the scenario's droplet and beam: bounds
// wide enough for the seed's Tabs 3.3-3.4 (gain and drag within x/30 of the
// guess, radius 0.1-6 mm, bias -2 to 10 mm, velocity +-20 mm/s, position +-3 mm).
void default_bounds(const ParameterVector& initial, ParameterVector* lower, ParameterVector* upper);

struct StageSummary {
  long simulations = 0;
  double seconds = 0.0;   // wall
  double cost = 0.0;      // J_ID at the end of the stage
  int iterations = 0;
  std::string termination;
};

struct IdentificationSummary {
  enum class Status { kConverged, kNoConvergence, kSingular, kInvalidInput, kFailed };
  Status status = Status::kInvalidInput;
  std::string message;
  ParameterVector estimate{};
  ParameterVector standard_error{};  // 0 for a fixed parameter
  ParameterVector lower_interval{}, upper_interval{};
  std::vector<int> free_parameters;  // indices, in the order of covariance's rows
  Eigen::MatrixXd covariance;        // of the free parameters, SI units
  Eigen::MatrixXd correlation;
  // Identifiability: singular values of the Jacobian in scaled parameters,
  // largest first, the right singular vectors (columns, same order) and
  // sigma_max / sigma_min.
  Eigen::VectorXd singular_values;
  Eigen::MatrixXd singular_vectors;
  double condition = 0.0;
  std::string weakest_combination;   // e.g. "0.99 velocity_x - 0.10 bias"
  double initial_cost = 0.0;         // J_ID (3.3), m^2
  double cost = 0.0;
  double noise = 0.0;                // s = sqrt(RSS / (m - n)), m
  std::size_t residuals = 0;         // m
  StageSummary global, local;        // local: all starts together
  int local_starts = 0;
  Prediction prediction;             // at the estimate
  std::vector<double> residual;      // per sample, m (frame order; 2 per frame for kPosition)
  bool converged() const { return status == Status::kConverged; }
};
const char* to_string(IdentificationSummary::Status status);

// Fits the free parameters to the experiment. Never throws for bad input:
// Status::kInvalidInput with the reason (also a free parameter outside its
// bounds, bounds reversed, nothing free, fewer residuals than parameters).
IdentificationSummary identify(const Experiment& experiment, const ModelSetup& setup,
                               const IdentificationOptions& options);

// The cost (3.3) and residuals of one parameter vector (for tests and the
// validation mode's report).
double identification_cost(const Experiment& experiment, const Prediction& prediction,
                           Residual residual, std::vector<double>* residuals = nullptr);

// Validation (§3.2.2): the identified {gain, drag, radius} fixed, bias and
// initial velocity (and, if free, the position) fitted to another
// experiment; the prediction error over time.
struct ValidationSummary {
  IdentificationSummary fit;
  std::vector<double> position_error;  // |predicted droplet - ẑ| per frame, m (NaN: dropped)
  std::vector<double> distance_error;  // |d + delta - d̂| per frame, m
  // The first time from which the position error's running mean over
  // `window` s stays above `threshold`: the model's horizon (the seed: ~30 s).
  double horizon = 0.0;
};
struct ValidationOptions {
  double threshold = 1e-3;  // m
  double window = 2.0;      // s
};
ValidationSummary validate(const Experiment& experiment, const ModelSetup& setup,
                           IdentificationOptions options, const ValidationOptions& validation = {});

}  // namespace marangoni::identification
