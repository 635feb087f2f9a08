// A gantry driver against a protocol emulator on a pseudo-terminal, on the
// wall clock: the rig of tests/hw_test.cc (protocol, conformance, streaming)
// and tests/hw_realtime_test.cc (fault latencies on the wall clock).
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <thread>

#include "marangoni/hw/emulator.h"
#include "marangoni/hw/gantry_driver.h"

namespace marangoni::hw::test {

inline constexpr double mm = 1e-3;

inline GantryConfig config_for(Dialect d) {
  GantryConfig c;
  c.dialect = d;
  c.work_area = {{0.0, 0.0}, {0.1, 0.1}};
  if (d == Dialect::kMarlin) {
    c.axes.y = 'Z';  // the EvoBot's horizontal plane is Marlin X and Z
    c.laser = LaserCommand::kM42;
  } else {
    c.laser = LaserCommand::kSpindleConstant;
  }
  c.target_deadline = Millis(150);
  c.response_timeout = Millis(50);
  c.status_interval = Millis(10);
  c.greeting_timeout = Millis(2000);
  c.feed = 6000.0;
  return c;
}

struct Rig {
  std::unique_ptr<Emulator> emulator;
  std::unique_ptr<GantryDriver> driver;
};

inline Rig connect(Dialect d, EmulatorOptions eo = {}, GantryConfig c = config_for(Dialect::kAuto),
                   bool expect = true) {
  Rig r;
  std::string error;
  r.emulator =
      d == Dialect::kGrbl ? make_grbl_emulator(eo, &error) : make_marlin_emulator(eo, &error);
  EXPECT_TRUE(r.emulator) << error;
  if (!r.emulator) return r;
  SerialOptions so;
  so.baud = d == Dialect::kGrbl ? 115200 : 250000;
  auto port = open_serial(r.emulator->device(), so, &error);
  EXPECT_TRUE(port) << error;
  if (c.dialect == Dialect::kAuto) c = config_for(d);
  c.dialect = Dialect::kAuto;  // detected from the greeting
  r.driver = connect_gantry(std::move(port), c, &error);
  if (expect) {
    EXPECT_TRUE(r.driver) << error;
  }
  return r;
}

template <class Pred>
bool eventually(Pred pred, Millis timeout = Millis(2000)) {
  const auto end = Clock::now() + timeout;
  while (Clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(Millis(2));
  }
  return pred();
}

inline bool has_line(const Emulator& e, const std::string& fragment) {
  for (const auto& [t, l] : e.received_lines())
    if (l.find(fragment) != std::string::npos) return true;
  return false;
}

inline int replies(const GantryDriver& d, const std::string& reply) {
  for (const auto& [r, n] : d.error_counts())
    if (r == reply) return n;
  return 0;
}

// Keeps a target alive (the deadline) for `time`.
inline void keep(GantryDriver& d, const Vec2& target, Millis time) {
  std::string error;
  const auto end = Clock::now() + time;
  while (Clock::now() < end) {
    d.retarget(target, &error);
    std::this_thread::sleep_for(Millis(10));
  }
}

}  // namespace marangoni::hw::test
