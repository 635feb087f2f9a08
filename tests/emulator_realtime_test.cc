// The GRBL emulator against the real firmware's recording, where the test
// asserts a duration on the wall clock (the soft reset's 500 ms alarm delay,
// the homing cycle's answer at its end). Label realtime (`./run realtime`,
// not `./run test`): no test of the suite depends on wall-clock timing. The
// same durations are checked in simulated time in simulated_faults_test.cc.
#include <gtest/gtest.h>

#include "grbl_session.h"

namespace marangoni::hw {
namespace {

using namespace std::chrono_literals;
using namespace test;

// "g. soft reset": ALARM:3 while moving, the welcome ~0.6 s later, locked.
TEST(GrblFirmware, SoftResetWhileMovingAlarmsAndLocks) {
  Session s;
  EXPECT_EQ(s.send("G1 X5 F100\n"), Lines({"ok"}));
  ASSERT_TRUE(s.wait_state("Run"));
  const auto t0 = Clock::now();
  EXPECT_EQ(s.send("\x18", 300ms), Lines({"ALARM:3"}));
  const auto rest = s.lines(500ms);
  EXPECT_GE(Clock::now() - t0, 450ms);  // report_alarm_message()'s delay_ms(500)
  EXPECT_EQ(rest, Lines({"Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"}));
  const GrblStatus st = s.status();
  EXPECT_EQ(st.state, "Alarm");
  EXPECT_GT(st.machine.x(), 0.0);  // MPos survives the reset
  EXPECT_EQ(st.spindle, 0.0);
  EXPECT_EQ(s.send("G0 X0\n"), Lines({"error:9"}));
  EXPECT_EQ(s.send("$J=G91 X1 F100\n"), Lines({"error:8"}));
  EXPECT_EQ(s.send("$G\n").back(), "ok");
  EXPECT_EQ(s.send("$10=1\n"), Lines({"ok"}));
  EXPECT_EQ(s.send("$H\n"), Lines({"error:5"}));  // $22=0
  EXPECT_EQ(s.send("$X\n"), Lines({"[MSG:Caution: Unlocked]", "ok"}));
  EXPECT_EQ(s.status().state, "Idle");
}

// Homing: error:5 with $22=0; with $22=1 the answer comes at the end of the
// cycle: ok on a rig with switches; without (the recorded simulator) ALARM:9,
// ok, then the welcome and the lock message.
TEST(GrblFirmware, HomingAnswersAtTheEndOfTheCycle) {
  Session off;
  EXPECT_EQ(off.send("$H\n"), Lines({"error:5"}));
  EmulatorOptions o = firmware_defaults();
  o.settings = {{22, 1}};
  o.homing_seconds = 0.5;
  Session on(o);
  EXPECT_EQ(on.send("$H\n", 200ms), Lines({}));  // still homing
  EXPECT_EQ(on.lines(600ms), Lines({"ok"}));
  EXPECT_EQ(on.status().state, "Idle");
  o.homing_switches = false;
  Session none(o);
  EXPECT_EQ(none.send("$H\n", 200ms), Lines({}));
  EXPECT_EQ(none.lines(1200ms),
            Lines({"ALARM:9", "ok", "Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"}));
  EXPECT_EQ(none.status().state, "Alarm");
}

}  // namespace
}  // namespace marangoni::hw
