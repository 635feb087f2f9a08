// The gantry drivers against the protocol emulators on pseudo-terminals, on
// the wall clock: what asserts a latency or a duration there (the laser off
// within 100 ms of a fault, the homing cycle's duration). Label realtime
// (`./run realtime`, not `./run test`): no test of the suite depends on
// wall-clock timing. The same fault cases and checks run in simulated time in
// tests/simulated_faults_test.cc, which is part of the suite.
#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "fault_cases.h"
#include "hw_rig.h"

namespace marangoni::hw {
namespace {

using namespace std::chrono_literals;
using namespace test;

class Faults : public ::testing::TestWithParam<FaultCase> {};

// Every fault: the laser commanded off within 100 ms, by a command the state
// accepts (GRBL: the soft reset, accepted in every state; never M5 in Jog or
// Alarm), the driver halted and refusing targets, one fault per cause, no storm.
TEST_P(Faults, LaserOffWithin100msLatchedOncePerCause) {
  const FaultCase c = GetParam();
  EmulatorOptions eo;
  eo.rate = 0.3;
  Rig r = connect(c.dialect, eo);
  ASSERT_TRUE(r.driver);
  std::string error;
  ASSERT_TRUE(r.driver->set_laser(0.3, &error)) << error;
  ASSERT_TRUE(eventually([&] {
    r.driver->retarget({10 * mm, 10 * mm}, &error);
    return r.emulator->laser_watts() > 0.0;
  })) << "the laser never came on";
  Clock::time_point last_target;
  for (int i = 0; i < 10; ++i) {
    r.driver->retarget({(10 + i) * mm, 10 * mm}, &error);
    last_target = Clock::now();
    std::this_thread::sleep_for(20ms);
  }
  if (c.jogging) {
    r.driver->retarget({90 * mm, 10 * mm}, &error);  // ~0.8 s at 6000 mm/min
    last_target = Clock::now();
    std::this_thread::sleep_for(50ms);
  }
  const auto injected = Clock::now();
  if (c.fault != FaultKind::kNone) r.emulator->inject(c.fault);
  // The host goes on retargeting (some of them outside the work area) unless it is the one that
  // stalls.
  int accepted_after_halt = 0, tried_after_halt = 0;
  for (int i = 0; i < 40 && c.fault != FaultKind::kNone; ++i) {
    const bool halted = r.driver->halted();
    const bool accepted = r.driver->retarget({(20 + i) * mm, (i % 2 ? 200.0 : 10.0) * mm}, &error);
    if (halted && i % 2 == 0) {
      ++tried_after_halt;
      accepted_after_halt += accepted;
    }
    r.driver->set_laser(0.3, &error);
    std::this_thread::sleep_for(10ms);
  }
  if (c.fault == FaultKind::kNone) std::this_thread::sleep_for(400ms);
  const auto faults = r.driver->faults();
  ASSERT_FALSE(faults.empty()) << "no fault recorded for " << to_string(c.fault);
  // On a corrupting link the detection itself must come within 500 ms.
  if (corrupting(c)) {
    EXPECT_LT(std::chrono::duration<double>(faults.front().seen - injected).count(), 0.5);
  }
  const auto reference = c.fault == FaultKind::kNone
                             ? last_target + r.driver->config().target_deadline
                         : corrupting(c) ? faults.front().seen
                                         : injected;
  const double latency =
      std::chrono::duration<double>(faults.front().laser_off - reference).count();
  print_fault_line(c, faults, latency);
  EXPECT_LT(latency, 0.100);
  EXPECT_TRUE(r.driver->halted());
  EXPECT_FALSE(r.driver->status().laser_on);
  if (c.fault != FaultKind::kNone) {
    EXPECT_GT(tried_after_halt, 5);
    EXPECT_EQ(accepted_after_halt, 0);  // no re-arming by retarget()
  }
  expect_stop_written(r.driver->log(), faults.front());
  expect_one_fault_per_cause(faults);
  expect_no_storm(r.driver->log(), faults.front(), injected);
  if (link_intact(c)) {
    EXPECT_TRUE(eventually([&] { return r.emulator->laser_watts() == 0.0; }, 500ms))
        << "the device's laser stayed on";
    // (A dropped '$' turns "$J=..." into G-code: error:9 is the link's doing there.)
    EXPECT_EQ(replies(*r.driver, "error:9"), 0);
  }
  expect_inside_work_area(r.driver->log());
}

INSTANTIATE_TEST_SUITE_P(Injected, Faults, ::testing::ValuesIn(all_faults()), fault_case_name);

// $H waits for the firmware's own answer: error:5 with $22=0 (the old driver
// took the ok of the preceding M5), the ok at the end of the cycle with $22=1.
TEST(Grbl, HomeReportsTheFirmwaresAnswerAndWaitsForTheCycle) {
  {
    Rig r = connect(Dialect::kGrbl);
    ASSERT_TRUE(r.driver);
    std::string error;
    EXPECT_FALSE(r.driver->home(&error));
    EXPECT_NE(error.find("error:5"), std::string::npos) << error;
  }
  EmulatorOptions eo;
  eo.settings = {{22, 1}};
  eo.homing_seconds = 0.6;
  Rig r = connect(Dialect::kGrbl, eo);
  ASSERT_TRUE(r.driver);
  std::string error;
  const auto start = Clock::now();
  ASSERT_TRUE(r.driver->home(&error)) << error;
  EXPECT_GE(Clock::now() - start, 550ms);  // not before the cycle ended
  EXPECT_FALSE(r.driver->halted());        // homing clears the alarm at connect
  EXPECT_TRUE(eventually([&] { return r.driver->status().state == "Idle"; }));
  EXPECT_TRUE(has_line(*r.emulator, "$H"));
  EXPECT_TRUE(r.driver->retarget({10 * mm, 10 * mm}, &error)) << error;
}

// An exception thrown in the middle of a jog with the laser on: the driver's
}  // namespace
}  // namespace marangoni::hw
