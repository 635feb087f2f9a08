// The gantry drivers against the protocol emulators on pseudo-terminals:
// transcripts from the protocols' documentation, conformance and streaming.
// Fault injection (laser off within 100 ms by a command the state accepts,
// latched, one fault per cause, nothing outside the work area) is asserted in
// simulated time in simulated_faults_test.cc; its wall-clock run, and every
// other latency or duration asserted on the wall clock, in
// hw_realtime_test.cc (label realtime). The emulators' own fidelity to the
// firmware is tested in emulator_test.cc.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <thread>

#include <fmt/format.h>

#include "hw_rig.h"
#include "marangoni/hw/emulator.h"
#include "marangoni/hw/gantry_driver.h"
#include "marangoni/hw/protocol.h"

namespace marangoni::hw {
namespace {

using namespace std::chrono_literals;
using namespace test;

// ---- Documentation transcripts ------------------------------------------------

TEST(Protocol, GrblStatusReportsFromTheInterfaceDocumentation) {
  // gnea/grbl wiki, "Grbl v1.1 Interface", real-time status reports.
  GrblStatus s;
  ASSERT_TRUE(parse_grbl_status("<Idle|MPos:0.000,0.000,0.000|FS:0,0|WCO:0.000,0.000,0.000>", &s));
  EXPECT_EQ(s.state, "Idle");
  EXPECT_TRUE(s.has_work_offset);
  ASSERT_TRUE(parse_grbl_status("<Run|MPos:-5.000,2.500,0.000|Bf:15,128|FS:500,8000|Pn:XZ>", &s));
  EXPECT_EQ(s.state, "Run");
  EXPECT_DOUBLE_EQ(s.machine.x(), -5.0);
  EXPECT_DOUBLE_EQ(s.machine.y(), 2.5);
  EXPECT_EQ(s.planner_free, 15);
  EXPECT_EQ(s.rx_free, 128);
  EXPECT_DOUBLE_EQ(s.feed, 500.0);
  EXPECT_DOUBLE_EQ(s.spindle, 8000.0);
  EXPECT_EQ(s.pins, "XZ");
  // WPos with the last WCO: MPos = WPos + WCO.
  ASSERT_TRUE(parse_grbl_status("<Jog|WPos:1.000,2.000,3.000|Bf:14,120|F:600>", &s, {10.0, 20.0, 0.0}));
  EXPECT_DOUBLE_EQ(s.machine.x(), 11.0);
  EXPECT_DOUBLE_EQ(s.machine.y(), 22.0);
  EXPECT_EQ(s.state, "Jog");
  ASSERT_TRUE(parse_grbl_status("<Hold:0|MPos:1.000,1.000,0.000|FS:0,0>", &s));
  EXPECT_EQ(s.state, "Hold:0");
  EXPECT_FALSE(parse_grbl_status("<Idle|FS:0,0>", &s));  // no position
  EXPECT_FALSE(parse_grbl_status("Idle|MPos:0,0,0", &s));
  EXPECT_NE(grbl_error_text(9).find("alarm or jog"), std::string::npos);
  EXPECT_NE(grbl_alarm_text(1).find("Hard limit"), std::string::npos);
}

TEST(Protocol, MarlinChecksumsAndReplies) {
  // reprap.org/wiki/G-code, "Checking": "N3 T0*57".
  EXPECT_EQ(marlin_checksum("N3 T0"), 57);
  EXPECT_EQ(marlin_line(3, "T0"), "N3 T0*57");
  long n;
  std::string command;
  int cs;
  ASSERT_TRUE(parse_marlin_line("N3 T0*57", &n, &command, &cs));
  EXPECT_EQ(n, 3);
  EXPECT_EQ(command, "T0");
  EXPECT_EQ(cs, 57);
  EXPECT_FALSE(parse_marlin_line("G1 X1", &n, &command, &cs));
  Eigen::Vector3d count;
  ASSERT_TRUE(parse_marlin_m114("X:10.00 Y:0.00 Z:5.00 E:0.00 Count X: 10.00 Y:0.00 Z:5.00", &count));
  EXPECT_DOUBLE_EQ(count.x(), 10.0);
  EXPECT_DOUBLE_EQ(count.z(), 5.0);
  ASSERT_TRUE(parse_marlin_m114("X:0.00Y:1.50Z:2.00E:0.00 Count X: 0.00Y:1.50Z:2.00", &count));  // Marlin 1.0 spacing
  EXPECT_DOUBLE_EQ(count.y(), 1.5);
  EXPECT_FALSE(parse_marlin_m114("X:10.00 Y:0.00 Z:5.00 E:0.00", &count));
  EXPECT_EQ(parse_marlin_resend("Resend: 12"), 12);
  EXPECT_EQ(parse_marlin_resend("rs 7"), 7);
  EXPECT_EQ(parse_marlin_resend("ok"), -1);
}

// ---- Transport -----------------------------------------------------------------

TEST(Port, PseudoTerminalCarriesBytesAt115200And250000Baud) {
  for (int baud : {115200, 250000}) {
    PseudoTerminal pty;
    std::string error;
    ASSERT_TRUE(open_pseudo_terminal(&pty, &error)) << error;
    SerialOptions o;
    o.baud = baud;
    auto port = open_serial(pty.device, o, &error);
    ASSERT_TRUE(port) << error;
    auto master = port_from_fd(pty.master, "master");
    ASSERT_TRUE(port->write("G1 X1\n", &error)) << error;
    std::string got;
    for (int i = 0; i < 50 && got.size() < 6; ++i) master->read(&got, 10ms, &error);
    EXPECT_EQ(got, "G1 X1\n");
    ASSERT_TRUE(master->write("ok\r\n", &error));
    got.clear();
    for (int i = 0; i < 50 && got.size() < 4; ++i) port->read(&got, 10ms, &error);
    EXPECT_EQ(got, "ok\r\n");
    master.reset();  // the device side goes away: the port is lost
    for (int i = 0; i < 20 && !port->lost(); ++i) port->read(&got, 10ms, &error);
    EXPECT_TRUE(port->lost());
  }
  std::string error;
  EXPECT_FALSE(open_serial("/nonexistent/ttyUSB9", {}, &error));
  EXPECT_NE(error.find("cannot open"), std::string::npos);
  // One program per controller: a second open of the same device is refused.
  PseudoTerminal pty;
  ASSERT_TRUE(open_pseudo_terminal(&pty, &error)) << error;
  auto first = open_serial(pty.device, {}, &error);
  ASSERT_TRUE(first) << error;
  EXPECT_FALSE(open_serial(pty.device, {}, &error));
  EXPECT_NE(error.find("in use by another program"), std::string::npos) << error;
  first.reset();
  EXPECT_TRUE(open_serial(pty.device, {}, &error)) << error;
  ::close(pty.master);
}

// ---- Conformance ---------------------------------------------------------------

// The rig (config_for, connect, eventually, keep, ...): hw_rig.h.

TEST(Grbl, HandshakeSetsLaserModeAndStatusMaskThenUnitsAndLaserOff) {
  Rig r = connect(Dialect::kGrbl);
  ASSERT_TRUE(r.driver);
  EXPECT_EQ(r.driver->dialect(), Dialect::kGrbl);
  const auto lines = r.emulator->received_lines();
  ASSERT_GE(lines.size(), 5u);
  EXPECT_EQ(lines[0].second, "$$");
  EXPECT_EQ(lines[1].second, "$32=1");  // the emulator boots with the defaults ($32=0, $10=1)
  EXPECT_EQ(lines[2].second, "$10=3");
  EXPECT_EQ(lines[3].second, "G21 G90");
  EXPECT_EQ(lines[4].second, "M5");
  EXPECT_TRUE(r.driver->faults().empty());
  EXPECT_TRUE(r.driver->error_counts().empty());
}

// `gantry laser P --for S`: lit while the spot stands still ("G1 M3 S": M3 in
// a G1 motion mode; GRBL boots in G0, where laser mode keeps M3 dark), for
// the whole time, then dark, by the firmware's own report.
TEST(Grbl, LaserFiresWhileStillAndEndsDarkVerifiedByTheStatusReport) {
  Rig r = connect(Dialect::kGrbl);
  ASSERT_TRUE(r.driver);
  std::string error;
  const Vec2 here = r.driver->status().position;
  ASSERT_TRUE(r.driver->set_laser(0.21, &error)) << error;  // half of 0.42 W: S500 of $30 = 1000
  ASSERT_TRUE(eventually([&] { return std::abs(r.emulator->laser_watts() - 0.21) < 1e-9; }));
  EXPECT_TRUE(has_line(*r.emulator, "G1 F6000 M3 S500"));
  keep(*r.driver, here, 400ms);
  EXPECT_DOUBLE_EQ(r.driver->status().reported_spindle, 500.0);  // FS:0,500
  EXPECT_NEAR(r.emulator->laser_watts(), 0.21, 1e-12);
  r.driver->laser_off();
  const LaserOffCheck off = r.driver->verify_laser_off(1000ms);
  EXPECT_TRUE(off.verified) << off.evidence;
  EXPECT_EQ(r.emulator->laser_watts(), 0.0);
  EXPECT_TRUE(r.driver->faults().empty()) << r.driver->faults().front().what;
  EXPECT_TRUE(r.driver->error_counts().empty());
}

// The old driver's M4 S... and a zero-length jog: GRBL keeps M4 dark while
// still. The dynamic mode is for moving spots only.
TEST(Grbl, DynamicLaserStaysDarkWhileStillAndScalesWithSpeedInJogs) {
  GantryConfig c = config_for(Dialect::kGrbl);
  c.laser = LaserCommand::kSpindleDynamic;
  Rig r = connect(Dialect::kGrbl, {}, c);
  ASSERT_TRUE(r.driver);
  std::string error;
  ASSERT_TRUE(r.driver->set_laser(0.42, &error));
  EXPECT_TRUE(eventually([&] { return has_line(*r.emulator, "G1 F6000 M4 S1000"); }));
  std::this_thread::sleep_for(100ms);
  EXPECT_EQ(r.emulator->laser_watts(), 0.0);
  ASSERT_TRUE(r.driver->retarget({40 * mm, 0.0}, &error));
  keep(*r.driver, {40 * mm, 0.0}, 600ms);
  double lit = 0.0;
  for (const auto& e : r.emulator->laser_events()) lit = std::max(lit, e.watts);
  EXPECT_GT(lit, 0.0);         // on while jogging,
  EXPECT_LE(lit, 0.42 + 1e-12);
  EXPECT_EQ(r.emulator->laser_watts(), 0.0);  // dark again at rest
  r.driver->laser_off();
  EXPECT_TRUE(r.driver->verify_laser_off(1000ms).verified);
}

// Jogs carry the laser; power changes go between jogs; no G-code line ever
// reaches GRBL while it jogs (it would answer error:9).
TEST(Grbl, RetargetingWithPowerChangesNeverSendsGcodeDuringAJog) {
  Rig r = connect(Dialect::kGrbl);
  ASSERT_TRUE(r.driver);
  std::string error;
  ASSERT_TRUE(r.driver->set_laser(0.1, &error));
  for (int i = 0; i < 60; ++i) {
    const Vec2 target{(10.0 + 0.5 * i) * mm, (10.0 + 0.3 * (i % 7)) * mm};
    ASSERT_TRUE(r.driver->retarget(target, &error)) << error << " at " << i;
    ASSERT_TRUE(r.driver->set_laser(i % 3 == 0 ? 0.05 : 0.1, &error)) << error;
    std::this_thread::sleep_for(30ms);
  }
  keep(*r.driver, {39.5 * mm, 10 * mm}, 300ms);
  EXPECT_EQ(replies(*r.driver, "error:9"), 0);
  EXPECT_TRUE(r.driver->faults().empty()) << r.driver->faults().front().what;
  EXPECT_TRUE(has_line(*r.emulator, "G1 F6000 M3 S119"));  // 0.05 of 0.42 W
  EXPECT_TRUE(has_line(*r.emulator, "G1 F6000 M3 S238"));
  const auto p = r.emulator->position_mm();
  EXPECT_NEAR(p.x(), 39.5, 1e-9);
  // The laser was lit during the jogs (they carry M3 S), not only between them.
  bool lit_while_moving = false;
  for (const auto& e : r.emulator->laser_events()) lit_while_moving |= e.watts > 0.0;
  EXPECT_TRUE(lit_while_moving);
  r.driver->laser_off();
  EXPECT_TRUE(r.driver->verify_laser_off(1000ms).verified);
}

TEST(Grbl, TargetsOutsideTheWorkAreaAreRefusedBeforeSending) {
  Rig r = connect(Dialect::kGrbl);
  ASSERT_TRUE(r.driver);
  std::string error;
  ASSERT_TRUE(r.driver->retarget({25 * mm, 10 * mm}, &error, 1200.0)) << error;
  EXPECT_TRUE(eventually([&] { return has_line(*r.emulator, "$J=G53 G90 G21 X25.000 Y10.000 F1200"); }));
  EXPECT_FALSE(r.driver->retarget({25 * mm, 10 * mm}, &error, -5.0));
  EXPECT_FALSE(r.driver->retarget({0.2, 0.0}, &error));
  EXPECT_NE(error.find("outside the work area"), std::string::npos);
  EXPECT_FALSE(r.driver->retarget({std::nan(""), 0.0}, &error));
  for (const auto& [t, l] : r.emulator->received_lines()) EXPECT_EQ(l.find("X200"), std::string::npos);
}

// A controller that boots in Alarm ($22=1: homing enabled, HOMING_INIT_LOCK):
// the old driver crashed ("pure virtual method called") on the handshake's
// error:9. Now: connected, halted, nothing but $-commands sent; unlock works.
TEST(Grbl, AlarmAtConnectIsLatchedAndUnlockRecovers) {
  EmulatorOptions eo;
  eo.settings = {{22, 1}};
  Rig r = connect(Dialect::kGrbl, eo);
  ASSERT_TRUE(r.driver);
  EXPECT_TRUE(r.driver->halted());
  ASSERT_EQ(r.driver->faults().size(), 1u);
  EXPECT_EQ(r.driver->faults()[0].cause, "alarm at connect");
  std::string error;
  EXPECT_FALSE(r.driver->retarget({10 * mm, 10 * mm}, &error));
  EXPECT_NE(error.find("halted"), std::string::npos);
  EXPECT_FALSE(r.driver->set_laser(0.1, &error));
  for (const auto& [t, l] : r.emulator->received_lines()) EXPECT_EQ(l.front(), '$') << l;
  EXPECT_EQ(replies(*r.driver, "error:9"), 0);
  ASSERT_TRUE(r.driver->unlock(&error)) << error;
  EXPECT_EQ(r.driver->status().state, "Idle");
  EXPECT_FALSE(r.driver->halted());
  ASSERT_TRUE(r.driver->set_laser(0.1, &error)) << error;
  EXPECT_TRUE(eventually([&] { return r.emulator->laser_watts() > 0.0; }));
  r.driver->laser_off();
  EXPECT_TRUE(r.driver->verify_laser_off(1000ms).verified);
}

TEST(Grbl, DestroyingADriverInAlarmDoesNotCrash) {
  EmulatorOptions eo;
  eo.settings = {{22, 1}};
  for (int i = 0; i < 3; ++i) {
    Rig r = connect(Dialect::kGrbl, eo);
    ASSERT_TRUE(r.driver);
    r.driver.reset();  // the destructor: no virtual call from the base, the laser commanded off
    EXPECT_EQ(r.emulator->laser_watts(), 0.0);
  }
}

TEST(Grbl, AnExceptionMidJogLeavesTheLaserOff) {
  std::unique_ptr<Emulator> emulator;
  try {
    Rig r = connect(Dialect::kGrbl);
    ASSERT_TRUE(r.driver);
    emulator = std::move(r.emulator);
    std::string error;
    ASSERT_TRUE(r.driver->set_laser(0.3, &error));
    ASSERT_TRUE(eventually([&] { return emulator->laser_watts() > 0.0; }));
    ASSERT_TRUE(r.driver->retarget({90 * mm, 90 * mm}, &error, 600.0));  // a long, slow jog
    ASSERT_TRUE(eventually([&] { return r.driver->status().state == "Jog"; }));
    throw std::runtime_error("the caller failed mid-jog");
  } catch (const std::runtime_error&) {
  }
  ASSERT_TRUE(emulator);
  EXPECT_EQ(emulator->laser_watts(), 0.0);  // lit in the jog, and M3 stays lit after one: the driver darkened it
}

TEST(Marlin, HandshakeLineNumbersResendAndAxisMap) {
  Rig r = connect(Dialect::kMarlin);
  ASSERT_TRUE(r.driver);
  EXPECT_EQ(r.driver->dialect(), Dialect::kMarlin);
  const auto lines = r.emulator->received_lines();
  ASSERT_GE(lines.size(), 3u);
  EXPECT_EQ(lines[0].second, marlin_line(0, "M110 N0"));
  EXPECT_EQ(lines[1].second, marlin_line(1, "G21"));
  std::string error;
  ASSERT_TRUE(r.driver->retarget({30 * mm, 15 * mm}, &error)) << error;
  ASSERT_TRUE(r.driver->set_laser(0.42, &error)) << error;
  keep(*r.driver, {30 * mm, 15 * mm}, 800ms);
  // x on Marlin X, y on Marlin Z; the laser on M42 P9.
  EXPECT_TRUE(eventually([&] {
    const auto p = r.emulator->position_mm();
    return std::abs(p.x() - 30.0) < 1e-9 && std::abs(p.z() - 15.0) < 1e-9 && p.y() == 0.0;
  }));
  EXPECT_TRUE(eventually([&] { return (r.driver->status().position - Vec2(30 * mm, 15 * mm)).norm() < 1e-5; }));
  EXPECT_TRUE(has_line(*r.emulator, "G1 X30.000 Z15.000 F6000"));
  EXPECT_TRUE(has_line(*r.emulator, "M42 P9 S255"));
  EXPECT_GT(r.emulator->laser_watts(), 0.0);
  // One laser line per change, not per call.
  int laser_lines = 0;
  for (const auto& [t, l] : r.emulator->received_lines()) laser_lines += l.find("M42 P9 S255") != std::string::npos;
  EXPECT_EQ(laser_lines, 1);
  // Garbled bytes: Marlin asks for a resend, the driver rewinds, the stream goes on.
  r.emulator->inject(FaultKind::kGarble);
  for (int i = 0; i < 30; ++i) {
    r.driver->retarget({(30 + i) * mm, 15 * mm}, &error);
    std::this_thread::sleep_for(10ms);
  }
  r.emulator->inject(FaultKind::kNone);
  int resends = 0;
  for (const auto& e : r.driver->log())
    if (!e.sent && e.text.find("Resend:") != std::string::npos) ++resends;
  EXPECT_GT(r.emulator->protocol_errors() + resends, 0);
  r.driver->laser_off();
  const LaserOffCheck off = r.driver->verify_laser_off(1000ms);
  EXPECT_TRUE(off.verified || r.driver->halted()) << off.evidence;
  EXPECT_TRUE(eventually([&] { return r.emulator->laser_watts() == 0.0; }));
}

// Marlin's kill() (M112, or a firmware error) disables heaters and steppers
// only: an M42 output keeps its state. The emergency stop sends the laser-off
// line first; a kill from elsewhere with the laser on is reported as such.
TEST(Marlin, KillLeavesTheOutputsSoTheOffLineGoesFirst) {
  {
    Rig r = connect(Dialect::kMarlin);
    ASSERT_TRUE(r.driver);
    std::string error;
    ASSERT_TRUE(r.driver->set_laser(0.42, &error));
    ASSERT_TRUE(eventually([&] { return r.emulator->laser_watts() > 0.0; }));
    r.driver->emergency_stop();
    EXPECT_TRUE(eventually([&] { return has_line(*r.emulator, "M112"); }));
    EXPECT_EQ(r.emulator->laser_watts(), 0.0);
    const LaserOffCheck off = r.driver->verify_laser_off(500ms);
    EXPECT_TRUE(off.verified) << off.evidence;
    EXPECT_FALSE(r.driver->unlock(&error));  // only a reboot recovers kill()
  }
  Rig r = connect(Dialect::kMarlin);
  ASSERT_TRUE(r.driver);
  std::string error;
  ASSERT_TRUE(r.driver->retarget({10 * mm, 10 * mm}, &error));
  ASSERT_TRUE(r.driver->set_laser(0.42, &error));
  ASSERT_TRUE(eventually([&] { return r.emulator->laser_watts() > 0.0; }));
  r.emulator->inject(FaultKind::kAlarm);  // kill() from a firmware error
  ASSERT_TRUE(eventually([&] { return r.driver->halted(); }));
  EXPECT_GT(r.emulator->laser_watts(), 0.0);  // as on the board
  const LaserOffCheck off = r.driver->verify_laser_off(300ms);
  EXPECT_FALSE(off.verified);
  EXPECT_NE(r.driver->faults().front().what.find("cut its power"), std::string::npos);
}

// After a fault, unlock() recovers GRBL ($X after the soft reset's ALARM:3)
// and the laser can be lit again.
TEST(Grbl, UnlockAfterAResetInJog) {
  Rig r = connect(Dialect::kGrbl);
  ASSERT_TRUE(r.driver);
  std::string error;
  ASSERT_TRUE(r.driver->set_laser(0.3, &error));
  ASSERT_TRUE(r.driver->retarget({90 * mm, 10 * mm}, &error, 600.0));
  ASSERT_TRUE(eventually([&] { return r.driver->status().state == "Jog"; }));
  r.emulator->inject(FaultKind::kSoftReset);  // ALARM:3
  ASSERT_TRUE(eventually([&] { return r.driver->halted(); }));
  EXPECT_TRUE(eventually([&] { return r.driver->status().state == "Alarm"; }, 3000ms));
  EXPECT_FALSE(r.driver->retarget({20 * mm, 10 * mm}, &error));
  ASSERT_TRUE(r.driver->unlock(&error)) << error;
  ASSERT_TRUE(r.driver->retarget({20 * mm, 10 * mm}, &error)) << error;
  ASSERT_TRUE(r.driver->set_laser(0.3, &error)) << error;
  keep(*r.driver, {20 * mm, 10 * mm}, 300ms);
  EXPECT_GT(r.emulator->laser_watts(), 0.0);
  EXPECT_EQ(replies(*r.driver, "error:9"), 0);
  r.driver->laser_off();
  EXPECT_TRUE(r.driver->verify_laser_off(1000ms).verified);
}

}  // namespace
}  // namespace marangoni::hw

namespace marangoni::hw {
namespace {

// Ten minutes of targets at 30 ms (20 000 targets) streamed to the GRBL
// emulator, time accelerated 20x, with the laser on: no protocol errors but
// the error:8 the firmware gives at the Jog->Idle edge, each absorbed (no
// fault), and the retarget latency (retarget() to the $J= line arriving).
void stream(Retarget scheme, double minutes, int speedup, double step_mm = 0.0) {
  EmulatorOptions eo;
  eo.time_scale = speedup;
  std::string error;
  auto emulator = make_grbl_emulator(eo, &error);
  ASSERT_TRUE(emulator) << error;
  auto port = open_serial(emulator->device(), {}, &error);
  ASSERT_TRUE(port) << error;
  GantryConfig c = config_for(Dialect::kGrbl);
  c.retarget = scheme;
  c.response_timeout = 300ms;  // the sanitizer builds are slow; the fault tests use 50 ms
  c.target_deadline = 500ms;
  c.status_interval = 2ms;
  c.max_still_on = 60000ms;
  auto driver = connect_gantry(std::move(port), c, &error);
  ASSERT_TRUE(driver) << error;
  ASSERT_TRUE(driver->set_laser(0.1, &error)) << error;
  const int targets = int(minutes * 60.0 / 0.030);
  const auto interval = std::chrono::microseconds(30000 / speedup);
  std::vector<Clock::time_point> sent(static_cast<std::size_t>(targets));
  std::vector<Vec2> where(static_cast<std::size_t>(targets));
  auto next = Clock::now();
  for (int i = 0; i < targets; ++i) {
    // A 20 mm circle at 4 mm/s (simulated), or short hops of step_mm: distinct coordinates for every target.
    const double phase = 0.2 * 0.030 * i;
    where[std::size_t(i)] = step_mm > 0.0
        ? Vec2((20.0 + step_mm * (i % 200)) * mm, (50.0 + 0.001 * (i % 2)) * mm)
        : Vec2(50 * mm + 20 * mm * std::cos(phase), 50 * mm + 20 * mm * std::sin(phase));
    sent[std::size_t(i)] = Clock::now();
    ASSERT_TRUE(driver->retarget(where[std::size_t(i)], &error)) << error << " at target " << i;
    next += interval;
    std::this_thread::sleep_until(next);
  }
  // A held last target is reached exactly, a stranded jog woken if need be;
  // then the laser off, before the (slow, under sanitizers) analysis below
  // leaves the driver without targets past its deadline.
  keep(*driver, where.back(), 300ms);
  const auto p = emulator->position_mm();
  EXPECT_LT((Vec2(p.x(), p.y()) - 1e3 * where.back()).norm(), 1e-3);  // the jog line carries 3 decimals (mm)
  driver->laser_off();
  EXPECT_TRUE(driver->verify_laser_off(1000ms).verified);
  std::vector<double> latency;
  std::size_t k = 0;
  for (const auto& [t, line] : emulator->received_lines()) {
    if (line.rfind("$J=", 0) != 0) continue;
    // (A line that carries no target, such as a one-step wake jog, is skipped.)
    for (std::size_t j = k; j < where.size(); ++j) {
      const std::string expect = fmt::format("X{:.3f} Y{:.3f}", 1e3 * where[j].x(), 1e3 * where[j].y());
      if (line.find(expect) != std::string::npos) {
        latency.push_back(std::chrono::duration<double>(t - sent[j]).count());
        k = j;
        break;
      }
    }
  }
  ASSERT_GT(latency.size(), std::size_t(targets / 20));
  std::sort(latency.begin(), latency.end());
  const double median = latency[latency.size() / 2], worst = latency.back();
  std::printf("[ stream   ] %s%s: %d targets in %.1f simulated min (x%d), %zu jogs sent, protocol errors %d, "
              "error:8 absorbed %d, stranded jogs re-sent %d, error:9 %d, faults %zu; retarget latency median %.2f ms, 99%% %.2f ms, "
              "max %.2f ms (wall)\n",
              scheme == Retarget::kStream ? "stream" : "cancel", step_mm > 0 ? " (short hops)" : "", targets, minutes,
              speedup, latency.size(), emulator->protocol_errors(), replies(*driver, "error:8"),
              replies(*driver, "jog stranded at the Jog->Idle edge"),
              replies(*driver, "error:9"), driver->faults().size(), 1e3 * median,
              1e3 * latency[latency.size() * 99 / 100], 1e3 * worst);
  EXPECT_EQ(emulator->protocol_errors(), 0);
  EXPECT_EQ(replies(*driver, "error:9"), 0);
  for (const auto& [reply, n] : driver->error_counts())
    EXPECT_TRUE(reply == "error:8" || reply == "jog stranded at the Jog->Idle edge") << n << " x " << reply;
  EXPECT_TRUE(driver->faults().empty()) << driver->faults().front().what;
}

TEST(Streaming, TenMinutesOfTargetsAt30msWithoutProtocolErrors) { stream(Retarget::kStream, 10.0, 20); }

// Short hops that end before the next target: the Jog->Idle edge.
TEST(Streaming, ShortHopsAtTheJogIdleEdge) { stream(Retarget::kStream, 3.0, 20, 0.05); }

TEST(Streaming, CancelAndRejogForComparison) { stream(Retarget::kCancel, 1.0, 20); }

}  // namespace
}  // namespace marangoni::hw
