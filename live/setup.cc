#include "marangoni/live/setup.h"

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

}  // namespace marangoni::live
