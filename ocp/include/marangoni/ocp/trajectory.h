// What surrounds the NLP: the initial guess (seed §4.3 "Initial guess": the
// reference-tracking MPC of §4.4 along the straight line to the target, then
// the robot's inverse dynamics, paper Eq. 28), the re-simulation of the
// optimal controls through the plant's own models (seed §4.3.2 "Results":
// the optimiser's states may slightly violate the dynamics, so the controls
// are integrated again), and the steady pushing optimum of paper Eq. 31.
#pragma once

#include <string>
#include <vector>

#include "marangoni/mpc/tracking_mpc.h"
#include "marangoni/ocp/min_time.h"

namespace marangoni::ocp {

// A guess x for `problem` (its N, scheme) from a laser path sampled at
// t_k = k T / N, k = 0..N: currents by the robot's inverse dynamics (paper
// Eq. 28, the exact inverse of the Euler gantry), clipped to +-max_current,
// then the states by Transcription::forward, so that the guess satisfies the
// dynamics of the scheme exactly (and follows the path approximately).
Eigen::VectorXd guess_from_laser_path(const Problem& problem, double final_time,
                                      const std::vector<Vec2>& laser_path);

struct MpcGuessOptions {
  mpc::TrackingMpcOptions mpc;  // the §4.4 controller (its prediction step, horizon, ...)
  double step = 0.05;           // plant step of the guess run, s (seed: 50 ms)
  double max_duration = 60.0;   // s; the target not reached by then -> failure
  // The run stops once the droplet is within this distance of the target, m.
  double arrival_tolerance = 0.1e-3;
  // N for the OCP: 0 takes round(T_guess / step) (seed §4.3.2: "the number of
  // nodes only after the generation of a guess").
  int nodes = 0;
};

struct MpcGuess {
  bool ok = false;
  std::string message;
  double final_time = 0.0;           // s, when the droplet arrived
  int nodes = 0;                     // N chosen
  std::vector<double> time;          // the MPC run, s
  std::vector<Vec2> laser, droplet;  // m
  Eigen::VectorXd x;                 // the guess for the OCP with `nodes`
  double wall_time = 0.0;            // s
};

// Runs the tracking MPC with an instantly placed laser on the pulse-sum plant
// of `problem` (left quadrature, Heun droplet) along the straight line from
// the droplet to the target, until arrival. `problem.nodes` is overridden by
// the N chosen (returned in `nodes`).
MpcGuess mpc_guess(const Problem& problem, const MpcGuessOptions& options);

// The controls of x integrated by solvers::gantry_step (4.43),
// solvers::PulseSumModel (midpoint quadrature) and solvers::droplet_step
// (Heun) with `substeps` plant steps per OCP interval: independent code, and
// finer in time than the transcription.
struct Resimulation {
  std::vector<double> time;  // s
  std::vector<Vec2> droplet_position, droplet_velocity, laser_position, laser_velocity, current;
  std::vector<double> temperature;    // K, rise at the droplet
  std::vector<Vec2> gradient;         // K/m, at the droplet
  double final_position_error = 0.0;  // |x_D(T) - target|, m
  double final_speed = 0.0;           // |v_D(T)|, m/s
};
Resimulation resimulate(const Problem& problem, const Eigen::VectorXd& x, int substeps);

// Paper Eq. 30-31: a continuous source of power p moving at constant speed
// u along x, in quasi-steady state, gives at distance xi ahead of the spot
//   g(xi, u) = -(8/pi) beta p / (rho c_p) int_0^inf (xi + u a) / s(a)^2
//              exp(-2 (xi + u a)^2 / s(a)) da,   s(a) = 8 alpha a + r_L^2
// (the pulse kernel integrated over the ages a). A droplet there moving with
// the spot satisfies 0 = b_D g(xi, u) - c_D |u| u (31). The optimum is the
// xi that maximises that u.
struct SteadyPushing {
  double offset = 0.0;    // xi*, m (droplet ahead of the spot)
  double speed = 0.0;     // u*, m/s
  double gradient = 0.0;  // g(xi*, u*), K/m
};
double steady_gradient(const Problem& problem, double offset, double speed);
// The u solving (31) at offset xi (0 when the field does not push there).
double steady_speed(const Problem& problem, double offset);
SteadyPushing steady_pushing_optimum(const Problem& problem);

}  // namespace marangoni::ocp
