// The GRBL emulator against the real firmware: every expected answer below
// was recorded from GRBL 1.1h itself (gnea/grbl bfb67f0 built as grbl-sim,
// run in real time on a pty; results/hw.md says how), byte for byte where
// the answer is text, by state and FS fields where it is a status report.
// Where the firmware refuses, the emulator must refuse the same way: it may
// never be more lenient than the device. What asserts a duration on the
// wall clock (the soft reset's alarm delay, the homing cycle) is in
// emulator_realtime_test.cc (label realtime) and, in simulated time, in
// simulated_faults_test.cc.
#include <gtest/gtest.h>

#include <thread>

#include "grbl_session.h"

namespace marangoni::hw {
namespace {

using namespace std::chrono_literals;
using namespace test;

TEST(GrblFirmware, BootsWithTheWelcomeAndLocksInAlarmWhenHomingIsEnabled) {
  Session plain;
  EXPECT_EQ(plain.welcome, Lines({"Grbl 1.1h ['$' for help]"}));
  EXPECT_EQ(plain.status().state, "Idle");
  EmulatorOptions o = firmware_defaults();
  o.settings = {{22, 1}};
  Session locked(o);
  EXPECT_EQ(locked.welcome, Lines({"Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"}));
  EXPECT_EQ(locked.status().state, "Alarm");
}

TEST(GrblFirmware, StatusReportFieldsFollowTheMask) {
  Session s;
  auto got = s.send("?");
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].rfind("<Idle|MPos:0.000,0.000,0.000|FS:0,0", 0), 0u) << got[0];  // $10=1
  EXPECT_EQ(s.send("$10=3\n"), Lines({"ok"}));
  got = s.send("?");
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].rfind("<Idle|MPos:0.000,0.000,0.000|Bf:15,128|FS:0,0", 0), 0u) << got[0];
  EXPECT_EQ(s.send("$10=2\n"), Lines({"ok"}));
  got = s.send("?");
  EXPECT_EQ(got[0].rfind("<Idle|WPos:0.000,0.000,0.000|Bf:15,128|FS:0,0", 0), 0u) << got[0];
}

// What a jog allows (recorded: "d. commands during a jog").
TEST(GrblFirmware, DuringAJogGcodeIsLockedOutAndIdleOnlyCommandsRefused) {
  Session s;
  EXPECT_EQ(s.send("$J=G91 X10 F100\n"), Lines({"ok"}));
  ASSERT_TRUE(s.wait_state("Jog"));
  for (const char* line : {"M5", "G1 X0 F100", "S0", "G4 P0"}) EXPECT_EQ(s.send(std::string(line) + "\n"), Lines({"error:9"})) << line;
  EXPECT_EQ(s.send("$J=G91 X1 F100\n"), Lines({"ok"}));  // queued behind the running jog
  EXPECT_EQ(s.send("$X\n"), Lines({"ok"}));               // no effect outside Alarm
  const auto gc = s.send("$G\n");
  ASSERT_EQ(gc.size(), 2u);
  EXPECT_EQ(gc[0].rfind("[GC:G0 G54 G17 G21 G90 G94 M5 M9", 0), 0u);
  EXPECT_EQ(gc[1], "ok");
  EXPECT_EQ(s.send("$$\n").back(), "ok");  // $$ is blocked in Run and Hold only
  for (const char* line : {"$#", "$10=1", "$32=1", "$I", "$N", "$C", "$H"})
    EXPECT_EQ(s.send(std::string(line) + "\n"), Lines({"error:8"})) << line;
  EXPECT_EQ(s.status().state, "Jog");
}

TEST(GrblFirmware, SoftResetInIdleOrCompletedHoldOnlyGreets) {
  Session s;
  EXPECT_EQ(s.send("\x18"), Lines({"Grbl 1.1h ['$' for help]"}));
  EXPECT_EQ(s.status().state, "Idle");
  s.send("!");
  EXPECT_EQ(s.status().state, "Hold:0");
  EXPECT_EQ(s.send("\x18"), Lines({"Grbl 1.1h ['$' for help]"}));
  EXPECT_EQ(s.status().state, "Idle");
}

// "c. laser mode": M4 dark while still, M3 lit while still in G1, G0 dark,
// jogs carry the spindle (M3 stays lit after the jog, M4 ends dark).
TEST(GrblFirmware, LaserModeRules) {
  Session s;
  EXPECT_EQ(s.send("$32=1\n"), Lines({"ok"}));
  EXPECT_EQ(s.send("G90 G21 G0 X0 Y0\n"), Lines({"ok"}));
  EXPECT_EQ(s.send("M4 S500\n"), Lines({"ok"}));
  EXPECT_EQ(s.status().spindle, 0.0);  // FS:0,0
  EXPECT_EQ(s.send("G1 X1 F100 S500 M4\n"), Lines({"ok"}));
  ASSERT_TRUE(s.wait_state("Run"));
  std::this_thread::sleep_for(250ms);
  const GrblStatus cruise = s.status();
  EXPECT_EQ(cruise.state, "Run");
  EXPECT_NEAR(cruise.spindle, 500.0, 1.0);  // FS:100,500 at the programmed feed
  ASSERT_TRUE(s.wait_state("Idle"));
  EXPECT_EQ(s.status().spindle, 0.0);
  EXPECT_EQ(s.send("M3 S500\n"), Lines({"ok"}));  // G1 is modal now
  EXPECT_EQ(s.status().spindle, 500.0);           // FS:0,500: lit while still
  EXPECT_EQ(s.send("S200\n"), Lines({"ok"}));
  EXPECT_EQ(s.status().spindle, 200.0);
  EXPECT_EQ(s.send("G0\n"), Lines({"ok"}));
  EXPECT_EQ(s.status().spindle, 0.0);  // G0: dark
  EXPECT_EQ(s.send("S300\n"), Lines({"ok"}));
  EXPECT_EQ(s.status().spindle, 0.0);  // still G0
  EXPECT_EQ(s.send("$J=G91 X2 F100\n"), Lines({"ok"}));
  ASSERT_TRUE(s.wait_state("Jog"));
  EXPECT_EQ(s.status().spindle, 300.0);  // the jog carries M3 S300
  ASSERT_TRUE(s.wait_state("Idle"));
  EXPECT_EQ(s.status().spindle, 300.0);  // M3 stays lit after the motion
  EXPECT_EQ(s.send("M5\n"), Lines({"ok"}));
  EXPECT_EQ(s.status().spindle, 0.0);
}

// "f. feed hold": in Jog it cancels the jog (the state reads Jog, then
// Idle); in Idle it holds, and lines wait unanswered until '~'.
TEST(GrblFirmware, FeedHoldCancelsAJogAndSuspendsLines) {
  Session s;
  EXPECT_EQ(s.send("$J=G91 X10 F100\n"), Lines({"ok"}));
  ASSERT_TRUE(s.wait_state("Jog"));
  std::this_thread::sleep_for(300ms);
  s.send("!", 20ms);
  EXPECT_EQ(s.status().state, "Jog");  // decelerating
  ASSERT_TRUE(s.wait_state("Idle"));
  const double stopped = s.status().machine.x();
  EXPECT_LT(stopped, 2.0);
  s.send("~");
  std::this_thread::sleep_for(200ms);
  EXPECT_EQ(s.status().machine.x(), stopped);  // the jog was flushed: ~ does nothing
  s.send("!");
  EXPECT_EQ(s.status().state, "Hold:0");
  EXPECT_EQ(s.send("G4 P0.1\n", 300ms), Lines({}));  // no answer in Hold
  EXPECT_EQ(s.send("~", 400ms), Lines({"ok"}));
  EXPECT_EQ(s.status().state, "Idle");
}

TEST(GrblFirmware, JogCancelActsInJogOnly) {
  Session s;
  s.send("\x85");
  EXPECT_EQ(s.status().state, "Idle");
  EXPECT_EQ(s.send("G1 X2 F120\n"), Lines({"ok"}));
  ASSERT_TRUE(s.wait_state("Run"));
  s.send("\x85");
  EXPECT_EQ(s.status().state, "Run");  // ignored during G1
  ASSERT_TRUE(s.wait_state("Idle", 3000ms));
  EXPECT_NEAR(s.status().machine.x(), 2.0, 1e-9);
  EXPECT_EQ(s.send("$J=G91 X10 F100\n"), Lines({"ok"}));
  ASSERT_TRUE(s.wait_state("Jog"));
  s.send("\x85", 10ms);
  // A jog sent at once is answered after the cancel completes (no error:8).
  EXPECT_EQ(s.send("$J=G91 X1 F100\n", 600ms), Lines({"ok"}));
  // A second cancel during the deceleration (recorded on the real firmware in
  // a gantry run): GRBL ends suspended in Idle and answers no line until '~'.
  ASSERT_TRUE(s.wait_state("Jog"));
  s.send("\x85", 10ms);
  s.send("\x85", 10ms);
  ASSERT_TRUE(s.wait_state("Idle"));
  EXPECT_EQ(s.send("M5\n", 300ms), Lines({}));
  EXPECT_EQ(s.status().state, "Idle");
  EXPECT_EQ(s.send("~", 200ms), Lines({"ok"}));
}

// "j. settings writes": refused with error:8 in Run and Jog, allowed in Alarm.
TEST(GrblFirmware, SettingsOnlyInIdleOrAlarm) {
  Session s;
  EXPECT_EQ(s.send("G1 X3 F100\n"), Lines({"ok"}));
  ASSERT_TRUE(s.wait_state("Run"));
  EXPECT_EQ(s.send("$10=1\n"), Lines({"error:8"}));
  EXPECT_EQ(s.send("$32=1\n"), Lines({"error:8"}));
  EXPECT_EQ(s.send("$$\n"), Lines({"error:8"}));
  EXPECT_EQ(s.send("\x18", 800ms).front(), "ALARM:3");
  s.lines(300ms);
  EXPECT_EQ(s.send("$32=1\n"), Lines({"ok"}));
}

TEST(GrblFirmware, ParserErrors) {
  Session s;
  EXPECT_EQ(s.send("G1 X1\n"), Lines({"error:22"}));  // no feed rate yet
  EXPECT_EQ(s.send("G1 M3 S500\n"), Lines({"error:22"}));  // an explicit G1 needs one even without motion
  EXPECT_EQ(s.send("G1 F600 M3 S500\n"), Lines({"ok"}));
  EXPECT_EQ(s.send("$J=G91 X1\n"), Lines({"error:22"}));
  EXPECT_EQ(s.send("$J=G91 X1 F100 S5\n"), Lines({"error:36"}));
  EXPECT_EQ(s.send("$J=M3 X1 F100\n"), Lines({"error:16"}));
  EXPECT_EQ(s.send("G0 G1 X1\n"), Lines({"error:21"}));
  EXPECT_EQ(s.send("G99\n"), Lines({"error:20"}));
  EXPECT_EQ(s.send("X1 X2\n"), Lines({"error:25"}));
  EXPECT_EQ(s.send("$J\n"), Lines({"error:3"}));
  EXPECT_EQ(s.send("$999=1\n"), Lines({"error:3"}));
  EXPECT_EQ(s.send("\n"), Lines({"ok"}));
  EXPECT_EQ(s.send("\r\n"), Lines({"ok", "ok"}));  // each of \r and \n ends a line
  EXPECT_EQ(s.send(std::string(90, 'G') + "\n"), Lines({"error:11"}));
}

// A hard-limit alarm blocks every line (no answer) until a reset.
TEST(GrblFirmware, CriticalAlarmBlocksLinesUntilReset) {
  Session s;
  s.emulator().inject(FaultKind::kAlarm);
  EXPECT_EQ(s.lines(), Lines({"ALARM:1", "[MSG:Reset to continue]"}));
  EXPECT_EQ(s.send("$X\n", 200ms), Lines({}));
  EXPECT_EQ(s.send("?", 200ms), Lines({}));  // not even a status report
  const auto after = s.send("\x18", 300ms);
  ASSERT_FALSE(after.empty());
  EXPECT_EQ(after.back(), "[MSG:'$H'|'$X' to unlock]");
  EXPECT_EQ(s.send("$X\n"), Lines({"[MSG:Caution: Unlocked]", "ok"}));
}

}  // namespace
}  // namespace marangoni::hw
