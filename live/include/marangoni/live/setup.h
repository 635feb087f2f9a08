// From a scenario to the live loop's parts: the controller's model (honest
// software in the loop: another thermal model and mismatched parameters) and
// where an emulator's tool puts the spot.
#pragma once

#include <cstdint>

#include "marangoni/hw/gantry_driver.h"
#include "marangoni/io/scenario.h"

namespace marangoni::live {

struct ModelMismatch {
  bool pulse_sum = false;  // the controller plans with the pulse-sum model (the truth keeps [thermal])
  double fraction = 0.0;   // each of c_D, b_D, r_L scaled by 1 +- fraction
  std::uint64_t seed = 1;  // the signs, one uniform draw each (c_D, b_D, r_L)
};

struct MismatchScales {
  double drag = 1.0, gain = 1.0, radius = 1.0;  // model / truth
};

// The scenario the controller's model is made of (io::make_plant); *scales
// gets the factors applied.
io::Scenario controller_scenario(const io::Scenario& truth, const ModelMismatch& mismatch, MismatchScales* scales);

// The spot (m, the scenario's frame) where a controller's tool is (mm on its
// X, Y, Z axes), by the driver's axis map.
solvers::Vec2 tool_to_world(const hw::AxisMap& axes, const Eigen::Vector3d& mm);

}  // namespace marangoni::live
