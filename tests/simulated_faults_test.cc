// Fault injection in simulated time (SimulatedGantry): every FaultKind, both
// dialects, the in-Jog variants and the host stall, with the checks of the
// wall-clock run (tests/hw_realtime_test.cc, label realtime): the laser
// commanded off within 100 ms of the injection (of the detection for
// dropped or garbled bytes, which must come within 500 ms), the driver
// halted and refusing targets, one fault per cause, no storm, the device's
// laser dark where the link carries bytes intact, nothing sent outside the
// work area. Also the firmware's durations that emulator_test and hw_test
// asserted on the wall clock (the soft reset's alarm delay, the homing
// cycle). No test reads the wall clock: every time below is simulated, and
// a run gives the same figures bit for bit.
#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <vector>

#include "fault_cases.h"
#include "marangoni/hw/simulated_gantry.h"
#include "simulated_rig.h"

namespace marangoni::hw {
namespace {

using namespace std::chrono_literals;
using namespace test;

constexpr double mm = 1e-3;

using test_sim::create;
using test_sim::seconds;

// The wall-clock rig's settings on the dialect's default line speed (GRBL
// 115200, Marlin 250000 baud), a 1 ms tick, the greeting within 2 s.
SimulatedGantryOptions options_for(Dialect d) {
  SimulatedGantryOptions o = test_sim::options_for(d);
  o.config.greeting_timeout = 2000ms;
  return o;
}

// Runs the world in steps of `step` until pred() holds or `timeout` has
// passed in simulated time (the wall-clock eventually() polls every 2 ms).
template <class Pred>
bool run_until(SimulatedGantry& g, Pred pred, Millis timeout, Millis step = 2ms) {
  const auto end = g.now() + timeout;
  while (g.now() < end) {
    if (pred()) return true;
    g.advance_to(g.now() + step);
  }
  return pred();
}

int replies(const GantryDriver& d, const std::string& reply) {
  for (const auto& [r, n] : d.error_counts())
    if (r == reply) return n;
  return 0;
}

// ---- fault injection -----------------------------------------------------------

class SimulatedFaults : public ::testing::TestWithParam<FaultCase> {};

// The wall-clock test's script, step for step: the laser on, ten targets
// 20 ms apart (and, in Jog, a long jog 50 ms before the fault), the fault,
// then 40 targets 10 ms apart (every other one outside the work area) with
// the laser asked on again each time; the host stall instead waits 400 ms.
TEST_P(SimulatedFaults, LaserOffWithin100msLatchedOncePerCause) {
  const FaultCase c = GetParam();
  SimulatedGantryOptions o = options_for(c.dialect);
  o.emulator.rate = 0.3;
  auto g = create(o);
  ASSERT_TRUE(g);
  GantryDriver& driver = g->driver();
  Emulator& emulator = g->emulator();
  std::string error;
  ASSERT_TRUE(driver.set_laser(0.3, &error)) << error;
  ASSERT_TRUE(run_until(
      *g,
      [&] {
        driver.retarget({10 * mm, 10 * mm}, &error);
        return emulator.laser_watts() > 0.0;
      },
      2000ms))
      << "the laser never came on";
  Clock::time_point last_target;
  for (int i = 0; i < 10; ++i) {
    driver.retarget({(10 + i) * mm, 10 * mm}, &error);
    last_target = g->now();
    g->advance_to(g->now() + 20ms);
  }
  if (c.jogging) {
    driver.retarget({90 * mm, 10 * mm}, &error);  // ~0.8 s at 6000 mm/min
    last_target = g->now();
    g->advance_to(g->now() + 50ms);
  }
  const auto injected = g->now();
  if (c.fault != FaultKind::kNone) emulator.inject(c.fault);
  int accepted_after_halt = 0, tried_after_halt = 0;
  for (int i = 0; i < 40 && c.fault != FaultKind::kNone; ++i) {
    const bool halted = driver.halted();
    const bool accepted = driver.retarget({(20 + i) * mm, (i % 2 ? 200.0 : 10.0) * mm}, &error);
    if (halted && i % 2 == 0) {
      ++tried_after_halt;
      accepted_after_halt += accepted;
    }
    driver.set_laser(0.3, &error);
    g->advance_to(g->now() + 10ms);
  }
  if (c.fault == FaultKind::kNone) g->advance_to(g->now() + 400ms);
  const auto faults = driver.faults();
  ASSERT_FALSE(faults.empty()) << "no fault recorded for " << to_string(c.fault);
  if (corrupting(c)) {
    EXPECT_LT(seconds(faults.front().seen - injected), 0.5);
  }
  const auto reference = c.fault == FaultKind::kNone ? last_target + o.config.target_deadline
                         : corrupting(c)             ? faults.front().seen
                                                     : injected;
  const double latency = seconds(faults.front().laser_off - reference);
  print_fault_line(c, faults, latency);
  EXPECT_GE(latency, 0.0);
  EXPECT_LT(latency, 0.100);
  EXPECT_TRUE(driver.halted());
  EXPECT_FALSE(driver.status().laser_on);
  if (c.fault != FaultKind::kNone) {
    EXPECT_GT(tried_after_halt, 5);
    EXPECT_EQ(accepted_after_halt, 0);  // no re-arming by retarget()
  }
  expect_stop_written(driver.log(), faults.front());
  expect_one_fault_per_cause(faults);
  expect_no_storm(driver.log(), faults.front(), injected);
  if (link_intact(c)) {
    EXPECT_TRUE(run_until(
        *g, [&] { return emulator.laser_watts() == 0.0; }, 500ms))
        << "the device's laser stayed on";
    // In simulated time the device's own record can be read exactly: when
    // it went dark (not a parsed line: bench/report_hw.py reads the one above).
    const auto events = emulator.laser_events();
    ASSERT_FALSE(events.empty());
    EXPECT_EQ(events.back().watts, 0.0);
    std::printf("  device dark %.1f ms after the latency's origin\n",
                1e3 * seconds(events.back().at - reference));
    // (A dropped '$' turns "$J=..." into G-code: error:9 is the link's doing there.)
    EXPECT_EQ(replies(driver, "error:9"), 0);
  }
  expect_inside_work_area(driver.log());
}

INSTANTIATE_TEST_SUITE_P(Injected, SimulatedFaults, ::testing::ValuesIn(all_faults()),
                         fault_case_name);

// ---- the firmware's durations ----------------------------------------------------

// When the last byte of the first `text` the driver received at or after
// `from` was read (the log holds the bytes as read, tick by tick: within a
// tick of their arrival); the zero time_point if it never came.
Clock::time_point received_at(const std::vector<LogEntry>& log, const std::string& text,
                              Clock::time_point from) {
  std::string bytes;
  std::vector<Clock::time_point> at;
  for (const LogEntry& e : log) {
    if (e.sent || e.at < from) continue;
    if (e.text.rfind("fault: ", 0) == 0 || e.text.rfind("refused: ", 0) == 0) continue;  // notes
    for (char ch : e.text) {
      bytes.push_back(ch);
      at.push_back(e.at);
    }
  }
  const auto pos = bytes.find(text);
  return pos == std::string::npos ? Clock::time_point{} : at[pos + text.size() - 1];
}

// When the controller's main loop took `line` (its last byte had arrived).
Clock::time_point executed_at(const Emulator& e, const std::string& line) {
  for (const auto& [t, l] : e.received_lines())
    if (l == line) return t;
  return {};
}

constexpr double kGrblByte = 10.0 / 115200;  // s: 8N1, a byte is 10 bits
// report_init_message(): 28 bytes.
const std::string kWelcome = "\r\nGrbl 1.1h ['$' for help]\r\n";

// Ported from emulator_test's wall-clock GrblFirmware.SoftResetWhileMovingAlarmsAndLocks:
// a 0x18 from elsewhere in a jog gives ALARM:3 at once, then
// report_alarm_message()'s delay_ms(500) during which GRBL prints nothing,
// then the welcome: it is read 500 ms plus its 28 bytes less ALARM:3's 9
// after ALARM:3, within a tick of reading each way and a tick more where the
// controller's delay ends on the tick after the 500th.
TEST(SimulatedGrbl, SoftResetWhileMovingAlarmsThenGreetsAfterTheAlarmDelay) {
  const SimulatedGantryOptions o = options_for(Dialect::kGrbl);
  auto g = create(o);
  ASSERT_TRUE(g);
  std::string error;
  ASSERT_TRUE(g->driver().retarget({90 * mm, 10 * mm}, &error, 600.0)) << error;  // ~9 s
  ASSERT_TRUE(run_until(
      *g,
      [&] {
        g->driver().retarget({90 * mm, 10 * mm}, &error, 600.0);
        return g->driver().status().state == "Jog";
      },
      1000ms));
  const auto injected = g->now();
  g->emulator().inject(FaultKind::kSoftReset);
  g->advance_to(injected + 1500ms);
  const auto log = g->driver().log();
  const auto alarm = received_at(log, "ALARM:3\r\n", injected);
  const auto welcome = received_at(log, kWelcome, injected);
  ASSERT_NE(alarm, Clock::time_point{});
  ASSERT_NE(welcome, Clock::time_point{});
  EXPECT_NE(received_at(log, kWelcome + "[MSG:'$H'|'$X' to unlock]\r\n", injected),
            Clock::time_point{});
  const double tick = seconds(o.tick);
  const double expected = 0.5 + (28.0 - 9.0) * kGrblByte;
  EXPECT_GE(seconds(welcome - alarm), expected - tick) << seconds(welcome - alarm);
  EXPECT_LE(seconds(welcome - alarm), expected + 2 * tick) << seconds(welcome - alarm);
  EXPECT_EQ(g->driver().status().state, "Alarm");
  EXPECT_GT(g->emulator().position_mm().x(), 0.0);  // MPos survives the reset
  EXPECT_EQ(g->emulator().laser_watts(), 0.0);
  EXPECT_TRUE(g->driver().halted());
  ASSERT_TRUE(g->driver().unlock(&error)) << error;
  EXPECT_EQ(g->driver().status().state, "Idle");
}

// Ported from the wall-clock Grbl.HomeReportsTheFirmwaresAnswerAndWaitsForTheCycle
// (hw_test) and GrblFirmware.HomingAnswersAtTheEndOfTheCycle (emulator_test):
// $H is refused (error:5) with $22=0; with $22=1 its ok comes at the end of
// the cycle, homing_seconds after the controller took the line, plus the
// ok's 4 bytes, within a tick each way; without switches ALARM:9 comes then,
// and the ok, the welcome and the lock message after the alarm's 500 ms.
TEST(SimulatedGrbl, HomeReportsTheFirmwaresAnswerAndWaitsForTheCycle) {
  std::string error;
  {
    auto g = create(options_for(Dialect::kGrbl));
    ASSERT_TRUE(g);
    EXPECT_FALSE(g->driver().home(&error));
    EXPECT_NE(error.find("error:5"), std::string::npos) << error;
  }
  SimulatedGantryOptions o = options_for(Dialect::kGrbl);
  o.emulator.settings = {{22, 1}};
  o.emulator.homing_seconds = 0.6;
  const double tick = seconds(o.tick);
  {
    auto g = create(o);
    ASSERT_TRUE(g);
    const auto start = g->now();
    ASSERT_TRUE(g->driver().home(&error)) << error;
    EXPECT_GE(g->now() - start, 600ms);  // not before the cycle ended
    const auto took_line = executed_at(g->emulator(), "$H");
    ASSERT_NE(took_line, Clock::time_point{});
    const auto ok = received_at(g->driver().log(), "ok\r\n", took_line);
    ASSERT_NE(ok, Clock::time_point{});
    EXPECT_GE(seconds(ok - took_line), 0.6 + 4 * kGrblByte - tick);
    EXPECT_LE(seconds(ok - took_line), 0.6 + 4 * kGrblByte + 2 * tick);
    EXPECT_FALSE(g->driver().halted());  // homing clears the alarm at connect
    EXPECT_TRUE(run_until(
        *g, [&] { return g->driver().status().state == "Idle"; }, 200ms));
    EXPECT_TRUE(g->driver().retarget({10 * mm, 10 * mm}, &error)) << error;
  }
  o.emulator.homing_seconds = 0.5;
  o.emulator.homing_switches = false;
  auto g = create(o);
  ASSERT_TRUE(g);
  EXPECT_FALSE(g->driver().home(&error));
  g->advance_to(g->now() + 1500ms);
  const auto took_line = executed_at(g->emulator(), "$H");
  ASSERT_NE(took_line, Clock::time_point{});
  const auto log = g->driver().log();
  const auto alarm = received_at(log, "ALARM:9\r\n", took_line);
  const auto welcome = received_at(log, "ok\r\n" + kWelcome, took_line);
  ASSERT_NE(alarm, Clock::time_point{});
  ASSERT_NE(welcome, Clock::time_point{});
  EXPECT_GE(seconds(alarm - took_line), 0.5 + 9 * kGrblByte - tick);
  EXPECT_LE(seconds(alarm - took_line), 0.5 + 9 * kGrblByte + 2 * tick);
  const double expected = 0.5 + (4.0 + 28.0 - 9.0) * kGrblByte;
  EXPECT_GE(seconds(welcome - alarm), expected - tick) << seconds(welcome - alarm);
  EXPECT_LE(seconds(welcome - alarm), expected + 2 * tick) << seconds(welcome - alarm);
  EXPECT_EQ(g->driver().status().state, "Alarm");
}

}  // namespace
}  // namespace marangoni::hw
