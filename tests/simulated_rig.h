// The simulated-time gantry of the tests (simulated_gantry_test,
// simulated_faults_test): the wall-clock rig's settings (tests/hw_rig.h) on an
// in-memory line at the dialect's default speed, a 1 ms tick.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <string>

#include "marangoni/hw/simulated_gantry.h"

namespace marangoni::hw::test_sim {

using namespace std::chrono_literals;

inline double seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

inline SimulatedGantryOptions options_for(Dialect d) {
  SimulatedGantryOptions o;
  o.dialect = d;
  o.config.work_area = {{0.0, 0.0}, {0.1, 0.1}};
  if (d == Dialect::kMarlin) {
    o.config.axes.y = 'Z';  // the EvoBot's horizontal plane is Marlin X and Z
    o.config.laser = LaserCommand::kM42;
  } else {
    o.config.laser = LaserCommand::kSpindleConstant;  // M3: lit while still, so a stall leaves it on
  }
  o.config.target_deadline = 150ms;
  o.config.response_timeout = 50ms;
  o.config.status_interval = 10ms;
  o.config.feed = 6000.0;
  return o;
}

inline std::unique_ptr<SimulatedGantry> create(const SimulatedGantryOptions& o) {
  std::string error;
  auto g = SimulatedGantry::Create(o, &error);
  EXPECT_TRUE(g) << error;
  return g;
}

}  // namespace marangoni::hw::test_sim
