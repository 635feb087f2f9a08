// From a scenario to the live loop's parts: the controller's model (honest
// software in the loop: another thermal model and mismatched parameters) and
// where an emulator's tool puts the spot.
#pragma once

#include <cstdint>

#include "marangoni/hw/emulator.h"
#include "marangoni/hw/gantry_driver.h"
#include "marangoni/io/scenario.h"
#include "marangoni/live/camera.h"
#include "marangoni/live/loop.h"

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

// The driver's configuration: the scenario's [hardware] section (null: the
// defaults, `work_area`), the laser command `laser` unless [hardware] names
// one, the laser's full output `full_power` (W; 0: the default), and for an
// emulated Marlin board without a named laser its PWM output M42 (the
// EvoBot's M286 is on/off only, which a power fraction cannot drive).
hw::GantryConfig gantry_config(const io::HardwareSpec* hardware, const solvers::Box& work_area, hw::LaserCommand laser,
                               double full_power, hw::Dialect dialect, bool emulated_marlin);
// The emulators' gantry: the Tab. 4.1 one (0.5 m/s, b_L i_max / m_L = 10 m/s^2)
// with a laser of `full_power` W at full output (0: the default).
hw::EmulatorOptions emulator_options(double full_power);

// 1 px of a 640 x 480 camera that views the domain (the seed's camera on its
// dish, Tab. 3.1), m.
double default_camera_noise(const solvers::Box& domain);

// The loop's parts for an [mpc] scenario on a connected gantry: the
// controller's model (with `mismatch`), the path, the domain, the MPC options.
// Without a `camera` (software in the loop) a simulated world of the
// scenario's own plant, filmed by a SimulatedCamera with `camera_options`,
// the laser where `emulator`'s tool is at the power it emits (no emulator: a
// real controller, where the driver reports the spot).
struct ScenarioParts {
  LiveLoop::Parts parts;
  std::unique_ptr<SimulatedRig> rig;
  std::unique_ptr<Camera> camera;
  MismatchScales scales;
};
ScenarioParts scenario_parts(const io::Scenario& scenario, hw::GantryDriver* gantry, const hw::Emulator* emulator,
                             LoopClock* clock, const ModelMismatch& mismatch,
                             const SimulatedCameraOptions& camera_options, std::unique_ptr<Camera> camera = nullptr);

// The scenario's part of the loop's options: duration, corridor, stop at the
// path's end; the filter's measurement noise `camera_noise`.
LoopOptions scenario_loop_options(const io::Scenario& scenario, double camera_noise);

}  // namespace marangoni::live
