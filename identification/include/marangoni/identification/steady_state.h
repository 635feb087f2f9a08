// Steady-state identification (seed §3.2.3, Eqs 3.8-3.16): a laser moving
// at constant speed v_ss with the droplet ahead of it at a constant distance
// xi_ss gives the ratio c_D / (b_D beta) directly.
//
// In steady state the droplet's force balance (3.10) fixes the gradient at
// the droplet, (3.12): w'_ss = (c_D / b_D) |v| v (quadratic drag; c_D v / b_D
// for linear drag), and the moving source fixes it too, (3.15). Dividing by
// beta (the field is linear in it):
//   c_D / (b_D beta) = g(xi, v) / (|v| v)     quadratic drag    (3.16)
//   c_D / (b_D beta) = g(xi, v) / v           linear drag
// with g = w'_ss / beta the steady gradient per unit absorption:
//   point source (3.11): g = -(v / 2 alpha) (p / 2 pi k) e^-sigma [K_1(|sigma|) sign sigma + K_0(|sigma|)],
//                        sigma = v xi / (2 alpha);
//   Gaussian beam (the same source spread as (2.13)): the moving pulse sum
//   integrated over the age a of the heat,
//     g = -(8 / pi) (p / rho c_p) int_0^inf (xi + v a) / s^2 exp(-2 (xi + v a)^2 / s) da,
//     s = 8 alpha a + r_L^2,
//   by Gauss-Legendre on geometrically growing age intervals (|relative
//   error| < 1e-10). r_L -> 0 gives back (3.11) (tested).
// The point mass sits delta closer to the laser than the tracked droplet
// (3.5): the model's distance is xi_ss - delta.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "marangoni/identification/identification.h"
#include "marangoni/solvers/droplet.h"
#include "marangoni/solvers/types.h"

namespace marangoni::identification {

// The steady gradient per unit beta, g = w'_ss / beta (K/m per 1/m = K),
// ahead of a source of power p (W) moving at v > 0 (m/s), at distance xi (m)
// along the motion (xi > 0: ahead; on the axis of motion). Radius 0: the point
// source (3.11).
double steady_gradient(const solvers::LiquidProperties& liquid, double power, double radius,
                       double speed, double xi);

// (3.16) and its linear-drag twin: c_D / (b_D beta), kg/(m N/K) (quadratic) or
// kg/(s N/K) (linear).
double steady_ratio(const solvers::LiquidProperties& liquid, double power, double radius,
                    solvers::DragLaw drag_law, double speed, double xi);

// The ratio the full identification implies: c_D / (beta b_D) = drag / gain.
inline double ratio_of(const ParameterVector& p) { return p[kDrag] / p[kGain]; }

struct SteadyStateOptions {
  double start = 0.0;   // s, the steady segment [start, end] of the experiment's time
  double end = 0.0;     // s
  double bias = 0.0;    // delta, m (3.5): from a full identification, or 0
  double radius = 0.0;  // r_L, m; 0: the point source (3.16) as printed
  solvers::DragLaw drag_law = solvers::DragLaw::kQuadratic;
  double power = 0.0;   // p_L, W; 0: the segment's (it must be on throughout)
  // Monte Carlo noise propagation: replicates of the segment with Gaussian
  // position noise of `noise` m per axis (0: the regression's residual scatter).
  int replicates = 2000;
  double noise = 0.0;
  std::uint64_t seed = 1;
  double confidence = 0.95;
  // The sensitivity map (Fig. 3.5): the ratio on a grid of speeds and distances
  // around the measured point, +- this fraction of each.
  double map_span = 0.5;
  int map_points = 41;
};

struct SteadyStateSummary {
  bool ok = false;
  std::string message;
  std::size_t frames = 0;
  double speed = 0.0;          // v_ss: the laser's speed from a line fit, m/s
  double droplet_speed = 0.0;  // the droplet's speed along the motion (should equal v_ss)
  double distance = 0.0;       // xi_ss: mean tracked droplet - laser along the motion, m
  double lateral = 0.0;        // mean offset across the motion, m (should be ~0)
  double distance_drift = 0.0; // d xi / dt over the segment, m/s (should be ~0)
  double noise = 0.0;          // position noise used by the Monte Carlo, m
  double ratio = 0.0;          // c_D / (b_D beta) at the measured point
  // d ln|ratio| / d ln v and / d ln xi at the measured point (Fig. 3.5's slopes).
  double elasticity_speed = 0.0, elasticity_distance = 0.0;
  // Monte Carlo: the ratios of the replicates, their median, interval, the
  // linearised standard deviation (delta method) and the sample skewness.
  std::vector<double> samples;
  double median = 0.0, lower = 0.0, upper = 0.0, linear_sigma = 0.0, skewness = 0.0;
  // The map: ratio[j * speeds.size() + i] at (speeds[i], distances[j]).
  std::vector<double> map_speeds, map_distances, map_ratio;
};

// From the experiment's frames in [start, end]: laser and droplet positions
// fitted by straight lines in time, the motion's direction from the laser's.
// Not ok (with the reason) for a segment of fewer than 5 frames with a
// droplet, a laser that is off or not moving, a droplet that does not keep
// pace (its speed along the motion or the distance's drift off by more than
// 10 % of v_ss), or a droplet behind the laser.
SteadyStateSummary steady_state_identify(const Experiment& experiment,
                                         const solvers::LiquidProperties& liquid,
                                         const SteadyStateOptions& options);

}  // namespace marangoni::identification
