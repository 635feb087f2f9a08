#include "marangoni/live/setup.h"

#include <algorithm>

#include "marangoni/hw/protocol.h"
#include "marangoni/kernels/portable_random.h"

namespace marangoni::live {

io::Scenario controller_scenario(const io::Scenario& truth, const ModelMismatch& m, MismatchScales* scales) {
  io::Scenario model = truth;
  if (m.pulse_sum) model.thermal_model = io::ThermalModelType::kPulseSum;
  kernels::PortableRandom random(m.seed);
  auto scale = [&] { return random.uniform() < 0.5 ? 1.0 - m.fraction : 1.0 + m.fraction; };
  MismatchScales s;
  s.drag = scale();
  s.gain = scale();
  s.radius = scale();
  model.droplet.drag *= s.drag;
  model.droplet.thermal_gain *= s.gain;
  model.beam.radius *= s.radius;
  if (scales) *scales = s;
  return model;
}

solvers::Vec2 tool_to_world(const hw::AxisMap& axes, const Eigen::Vector3d& mm) {
  const double x = mm[hw::axis_index(axes.x)], y = mm[hw::axis_index(axes.y)];
  return {(x - axes.offset.x()) / axes.x_scale, (y - axes.offset.y()) / axes.y_scale};
}

hw::GantryConfig gantry_config(const io::HardwareSpec* hardware, const solvers::Box& work_area, hw::LaserCommand laser,
                               double full_power, hw::Dialect dialect, bool emulated_marlin) {
  hw::GantryConfig config;
  config.dialect = dialect;
  config.feed = 30000.0;  // mm/min: 0.5 m/s, the Tab. 4.1 speed limit
  config.work_area = work_area;
  config.laser = laser;  // becomes M286 on the EvoBot's X/Z plane if Marlin answers
  if (full_power > 0.0) config.max_power = full_power;
  if (!hardware) return config;
  config.work_area = hardware->work_area;
  config.clamp_targets = hardware->clamp_targets;
  if (!hardware->axes.empty()) {
    config.axes.x = hardware->axes[0];
    config.axes.y = hardware->axes[1];
  }
  config.axes.x_scale = hardware->axis_scale.x();
  config.axes.y_scale = hardware->axis_scale.y();
  config.axes.offset = hardware->axis_offset;
  if (hardware->laser == "m3") config.laser = hw::LaserCommand::kSpindleConstant;
  if (hardware->laser == "m4") config.laser = hw::LaserCommand::kSpindleDynamic;
  if (hardware->laser == "m42") config.laser = hw::LaserCommand::kM42;
  if (hardware->laser == "m286") config.laser = hw::LaserCommand::kM286;
  if (hardware->laser.empty() && emulated_marlin) config.laser = hw::LaserCommand::kM42;
  config.laser_pin = hardware->laser_pin;
  config.feed = hardware->feed;
  config.target_deadline = hw::Millis(long(1e3 * hardware->target_deadline));
  config.response_timeout = hw::Millis(long(1e3 * hardware->response_timeout));
  config.max_still_on = hw::Millis(long(1e3 * hardware->max_still_on));
  return config;
}

hw::EmulatorOptions emulator_options(double full_power) {
  hw::EmulatorOptions eo;
  eo.acceleration = 10000.0;  // mm/s^2
  eo.max_feed = 30000.0;      // mm/min
  if (full_power > 0.0) eo.laser_watts = full_power;
  return eo;
}

double default_camera_noise(const solvers::Box& domain) {
  const solvers::Vec2 extent = domain.upper - domain.lower;
  return std::max(extent.x() / 640.0, extent.y() / 480.0);
}

ScenarioParts scenario_parts(const io::Scenario& scenario, hw::GantryDriver* gantry, const hw::Emulator* emulator,
                             LoopClock* clock, const ModelMismatch& mismatch,
                             const SimulatedCameraOptions& camera_options, std::unique_ptr<Camera> camera) {
  ScenarioParts out;
  std::string warning;
  out.parts.model =
      std::make_unique<solvers::Plant>(io::make_plant(controller_scenario(scenario, mismatch, &out.scales), &warning));
  if (!camera) {
    const hw::AxisMap axes = gantry->config().axes;
    out.rig = std::make_unique<SimulatedRig>(io::make_plant(scenario, &warning), [emulator, axes, gantry] {
      if (emulator)
        return solvers::LaserCommand{tool_to_world(axes, emulator->position_mm()), emulator->laser_watts()};
      const hw::GantryStatus st = gantry->status();
      return solvers::LaserCommand{st.position, st.laser_on ? st.power : 0.0};
    });
    camera = std::make_unique<SimulatedCamera>(*out.rig, camera_options);
  }
  out.camera = std::move(camera);
  out.parts.gantry = gantry;
  out.parts.clock = clock;
  out.parts.camera = out.camera.get();
  out.parts.rig = out.rig.get();
  out.parts.path = io::make_path(scenario);
  out.parts.domain = scenario.domain;
  out.parts.mpc = io::make_mpc_options(scenario);
  return out;
}

LoopOptions scenario_loop_options(const io::Scenario& scenario, double camera_noise) {
  LoopOptions o;
  o.duration = scenario.duration;
  o.stop_at_path_end = scenario.mpc.stop_at_path_end;
  o.corridor = scenario.mpc.corridor;
  o.filter.position_noise = camera_noise;
  return o;
}

}  // namespace marangoni::live
