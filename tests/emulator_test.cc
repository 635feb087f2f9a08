// The GRBL emulator against the real firmware: every expected answer below
// was recorded from GRBL 1.1h itself (gnea/grbl bfb67f0 built as grbl-sim,
// run in real time on a pty; results/hw.md says how), byte for byte where
// the answer is text, by state and FS fields where it is a status report.
// Where the firmware refuses, the emulator must refuse the same way: it may
// never be more lenient than the device.
#include <gtest/gtest.h>

#include <thread>

#include "marangoni/hw/emulator.h"
#include "marangoni/hw/port.h"
#include "marangoni/hw/protocol.h"

namespace marangoni::hw {
namespace {

using namespace std::chrono_literals;

// A host that speaks raw bytes to the emulator, as the recording did.
// GRBL's default motion settings ($110 = 500 mm/min, $120 = 10 mm/s^2), as recorded.
EmulatorOptions firmware_defaults() {
  EmulatorOptions o;
  o.max_feed = 500.0;
  o.acceleration = 10.0;
  return o;
}

class Session {
 public:
  explicit Session(EmulatorOptions o = firmware_defaults()) {
    std::string error;
    emulator_ = make_grbl_emulator(o, &error);
    EXPECT_TRUE(emulator_) << error;
    SerialOptions so;
    so.reset_on_open = false;
    port_ = open_serial(emulator_->device(), so, &error);
    EXPECT_TRUE(port_) << error;
    welcome = lines(300ms);
  }
  // Everything answered within `quiet` of the last byte received.
  std::vector<std::string> lines(Millis quiet = 120ms) {
    std::string error;
    auto last = Clock::now();
    while (Clock::now() - last < quiet) {
      std::string bytes;
      if (!port_->read(&bytes, 5ms, &error)) break;
      if (!bytes.empty()) last = Clock::now();
      buffer_ += bytes;
    }
    std::vector<std::string> out;
    std::size_t at;
    while ((at = buffer_.find("\r\n")) != std::string::npos) {
      if (at > 0) out.push_back(buffer_.substr(0, at));
      buffer_.erase(0, at + 2);
    }
    return out;
  }
  std::vector<std::string> send(const std::string& bytes, Millis quiet = 120ms) {
    std::string error;
    EXPECT_TRUE(port_->write(bytes, &error)) << error;
    return lines(quiet);
  }
  GrblStatus status() {
    const auto got = send("?", 60ms);
    GrblStatus s;
    for (const auto& l : got)
      if (l.front() == '<') {
        EXPECT_TRUE(parse_grbl_status(l, &s)) << l;
      }
    return s;
  }
  // Waits until the state reads `state` (polling as a host does).
  bool wait_state(const std::string& state, Millis timeout = 3000ms) {
    const auto end = Clock::now() + timeout;
    while (Clock::now() < end)
      if (status().state == state) return true;
    return false;
  }
  Emulator& emulator() { return *emulator_; }
  std::vector<std::string> welcome;

 private:
  std::unique_ptr<Emulator> emulator_;
  std::unique_ptr<Port> port_;
  std::string buffer_;
};

using Lines = std::vector<std::string>;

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
  EXPECT_EQ(none.lines(1200ms), Lines({"ALARM:9", "ok", "Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"}));
  EXPECT_EQ(none.status().state, "Alarm");
}

// The parser: what GRBL refuses, the emulator refuses with the same code.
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
