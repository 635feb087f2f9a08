// How the laser spot travels to a commanded position: the robot dynamics that
// the seed's §4.5.2 ends by asking the MPC to account for. The tracking MPC's
// prediction places candidate x_L where spot_after says during the first
// steps of the horizon (TrackingMpcOptions::motion).
#pragma once

#include "marangoni/solvers/gantry.h"
#include "marangoni/solvers/types.h"

namespace marangoni::mpc {

using solvers::Vec2;

enum class SpotMotion {
  kInstant,    // the seed: the spot at x_L at once
  kTrapezoid,  // GRBL/Marlin: straight line at `feed` with `acceleration` (from the start velocity
               // along the line, to rest at the target)
  kPControl,   // the simulated gantry: (4.56)-(4.57) with the plant's GantryParameters
};

struct SpotMotionOptions {
  SpotMotion model = SpotMotion::kInstant;
  // kTrapezoid: the speed s' along the line from x_0 to x_L (d = |x_L - x_0|)
  // obeys |s''| <= acceleration, s' <= feed, from
  //   s'(0) = min(max(0, v_0 . (x_L - x_0) / d), feed, sqrt(2 acceleration d))
  // (GRBL's planner: a reversing junction starts at rest, and no entry is faster
  // than the block can stop from) to s'(T) = 0 at s(T) = d, time-optimally.
  double feed = 0.5;           // m/s (GRBL $110 / 60e3, Marlin F)
  double acceleration = 10.0;  // m/s^2 (GRBL $120 / 1e3)
  // Steps of dt_MPC predicted with the moving spot; beyond, the spot is at its
  // target (and no more than block 0's steps with power: TrackingMpcOptions::transit_steps).
  int max_transit_steps = 4;
  // kPControl: the plant's step dt (s) and kappa of (4.56) (1/s; 0: 1/dt).
  // Between the plant's steps the spot moves linearly (the plant's laser sweep).
  // TrackingMpcController sets both from its plant.
  double control_step = 0.01;
  double position_gain = 0.0;
};

// The spot's state `t` seconds after it was sent from `start` (position, velocity) to `target`.
solvers::GantryState spot_after(const SpotMotionOptions& motion,
                                const solvers::GantryParameters& gantry,
                                const solvers::GantryState& start, const Vec2& target, double t);

}  // namespace marangoni::mpc
