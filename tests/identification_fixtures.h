// Synthetic experiments for the identification tests: a scenario filmed at
// 8 fps without noise (the truth at the frames), its parameters in the
// identification's terms, and noisy replicates with a known bias delta.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <string>

#include "marangoni/identification/identification.h"
#include "marangoni/io/identification_io.h"
#include "marangoni/io/scenario.h"
#include "marangoni/io/synthetic_experiment.h"
#include "marangoni/kernels/portable_random.h"

namespace marangoni::testing {

namespace id = identification;

inline io::Scenario load_identification_scenario(const std::string& name) {
  io::Scenario s;
  io::ScenarioError error;
  const std::string path = std::string(MARANGONI_SOURCE_DIR) + "/scenarios/" + name + ".toml";
  EXPECT_TRUE(io::load_scenario(path, &s, &error)) << error.what();
  return s;
}

// The plant's truth at the 8 fps frames (no noise, no dropped frame).
inline io::TrackedData exact_frames(const io::Scenario& s) {
  io::SyntheticOptions o;
  o.camera.position_noise = 0.0;
  io::TrackedData frames;
  std::string error;
  EXPECT_TRUE(io::synthesize_experiment(s, o, &frames, &error)) << error;
  return frames;
}

// The scenario's droplet in the identification's parameters, with the tracked
// droplet `bias` farther from the laser than the point mass (3.5).
inline id::ParameterVector truth_of(const io::Scenario& s, const solvers::Vec2& laser0, double bias) {
  id::ParameterVector p{};
  p[id::kGain] = s.droplet.thermal_gain * s.liquid.absorption;
  p[id::kDrag] = s.droplet.drag;
  p[id::kRadius] = s.beam.radius;
  p[id::kBias] = bias;
  p[id::kVelocityX] = s.droplet_velocity.x();
  p[id::kVelocityY] = s.droplet_velocity.y();
  const solvers::Vec2 away = (s.droplet_position - laser0).normalized();
  p[id::kPositionX] = s.droplet_position.x() + bias * away.x();
  p[id::kPositionY] = s.droplet_position.y() + bias * away.y();
  return p;
}

// A replicate: the tracked droplet = point mass + bias e + N(0, sigma^2) per
// axis, e the unit vector from the laser to the point mass.
inline id::Experiment replicate(const io::TrackedData& exact, double max_power, double bias, double sigma,
                                std::uint64_t seed) {
  id::Experiment e = io::to_experiment(exact, max_power);
  kernels::PortableRandom rng(seed);
  for (std::size_t i = 0; i < e.size(); ++i) {
    const solvers::Vec2 pm = exact.true_position[i];
    const solvers::Vec2 away = (pm - e.laser[i]).normalized();
    const double nx = rng.normal(), ny = rng.normal();
    e.droplet[i] = pm + bias * away + sigma * solvers::Vec2(nx, ny);
  }
  return e;
}

// The guess the tests start from: the truth's gain x2, drag x0.5, radius
// x1.4, bias 0.5 mm, velocity from the first frames, position the first frame.
inline id::IdentificationOptions perturbed_start(const io::Scenario& s, const id::Experiment& e,
                                                 id::Residual residual) {
  id::IdentificationOptions o;
  o.residual = residual;
  o.initial = io::identification_guess(s, e, 0.5e-3);
  o.initial[id::kGain] *= 2.0;
  o.initial[id::kDrag] *= 0.5;
  o.initial[id::kRadius] *= 1.4;
  id::default_bounds(o.initial, &o.lower, &o.upper);
  return o;
}

inline constexpr double kCameraNoise = 90e-3 / 480.0;  // 1 px of Tab. 3.1's camera, m

}  // namespace marangoni::testing
