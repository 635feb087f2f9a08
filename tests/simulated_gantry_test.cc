// The gantry in simulated time (SimulatedGantry): an emulator and a driver
// on an in-memory serial line, stepped by this thread. Every expected figure
// below is computed here from first principles (8N1 byte time, the
// trapezoidal velocity profile, the watchdog's deadline), not read from the
// code under test. No test reads the wall clock.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "marangoni/hw/simulated_gantry.h"
#include "simulated_rig.h"
// The line itself is private to marangoni_hw; its closed form is tested here.
#include "../hw/serial_link.h"

namespace marangoni::hw {
namespace {

using namespace std::chrono_literals;

using test_sim::create;
using test_sim::seconds;
using test_sim::options_for;

int default_baud(Dialect d) { return d == Dialect::kGrbl ? 115200 : 250000; }

// ---- the clock ---------------------------------------------------------------

TEST(SimulatedTime, StartsOneSecondAfterTheEpochAndNeverRunsBackwards) {
  SimulatedTime t;
  EXPECT_EQ(t.now(), Clock::time_point{} + 1s);
  t.advance_to(t.now() + 250ms);
  EXPECT_EQ(t.now(), Clock::time_point{} + 1250ms);
  t.advance_to(Clock::time_point{} + 10ms);
  EXPECT_EQ(t.now(), Clock::time_point{} + 1250ms);
}

TEST(SimulatedGantry, RefusesAutoDialectAndZeroTick) {
  std::string error;
  SimulatedGantryOptions o = options_for(Dialect::kGrbl);
  o.dialect = Dialect::kAuto;
  EXPECT_FALSE(SimulatedGantry::Create(o, &error));
  EXPECT_NE(error.find("grbl or marlin"), std::string::npos) << error;
  o = options_for(Dialect::kGrbl);
  o.tick = 0ms;
  EXPECT_FALSE(SimulatedGantry::Create(o, &error));
  EXPECT_NE(error.find("tick"), std::string::npos) << error;
}

// ---- the line ----------------------------------------------------------------

// 8N1 at 9600 baud: 10 bits a byte, 1/960 s. Byte k of a burst that found
// the wire idle at t0 arrives at t0 + k/960 s (to the nanosecond, rounded);
// bytes sent while the wire is busy queue behind (a FIFO); an idle wire
// starts a new burst.
TEST(SerialWire, BytesArriveTenBitTimesApartInOrder) {
  internal::SerialWire wire(9600);
  const Clock::time_point t0 = Clock::time_point{} + 1s;
  const auto at = [&](double s) {
    return t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
  };
  wire.send("abc", t0);
  wire.send("d", at(0.001));  // the wire is busy until t0 + 3/960 s: d is byte 4
  std::string got;
  wire.receive(at(1.0 / 960) - 1ns, &got);
  EXPECT_EQ(got, "");
  wire.receive(at(1.0 / 960) + 1ns, &got);
  EXPECT_EQ(got, "a");
  wire.receive(at(3.0 / 960) + 1ns, &got);
  EXPECT_EQ(got, "abc");
  wire.receive(at(4.0 / 960) - 1ns, &got);
  EXPECT_EQ(got, "abc");
  wire.receive(at(4.0 / 960) + 1ns, &got);
  EXPECT_EQ(got, "abcd");
  // Idle again: a burst at t1 = t0 + 1 s arrives from t1 on; 9600 bytes take 10 s exactly.
  const std::string many(9600, 'x');
  wire.send(many, t0 + 1s);
  std::string rest;
  wire.receive(t0 + 11s - 1ns, &rest);
  EXPECT_EQ(rest.size(), 9599u);
  wire.receive(t0 + 11s, &rest);
  EXPECT_EQ(rest.size(), 9600u);
}

class BothDialects : public ::testing::TestWithParam<Dialect> {};
INSTANTIATE_TEST_SUITE_P(SimulatedGantry, BothDialects,
                         ::testing::Values(Dialect::kGrbl, Dialect::kMarlin),
                         [](const auto& p) { return std::string(to_string(p.param)); });

TEST_P(BothDialects, ConnectsInSimulatedTimeWithTimestampsFromTheSimulatedClock) {
  auto g = create(options_for(GetParam()));
  ASSERT_TRUE(g);
  EXPECT_EQ(g->driver().dialect(), GetParam());
  EXPECT_TRUE(g->driver().healthy());
  const auto start = Clock::time_point{} + 1s;
  // The boot delay (50 ms) passed before the greeting, and the handshake
  // took simulated time; a wall-clock stamp would lie decades past this.
  EXPECT_GE(g->now(), start + 50ms);
  EXPECT_LT(g->now(), start + 5s);
  for (const LogEntry& e : g->driver().log()) {
    EXPECT_GE(e.at, start);
    EXPECT_LE(e.at, g->now());
  }
  for (const auto& [at, line] : g->emulator().received_lines()) {
    EXPECT_GE(at, start + 50ms) << line;
    EXPECT_LE(at, g->now()) << line;
  }
}

// ---- determinism --------------------------------------------------------------

struct Transcript {
  std::vector<LogEntry> log;
  std::vector<LaserEvent> laser;
  std::vector<std::pair<Clock::time_point, std::string>> lines;
  std::vector<Fault> faults;
};

// The laser on, then a target every 30 ms around a circle, garbled bytes
// (the emulator's seeded RNG) from 0.6 s to 0.9 s, the laser off at 1.2 s.
// (GRBL changes the power only between jogs: it is set before the first.)
Transcript scripted_run(Dialect d, std::uint64_t seed) {
  SimulatedGantryOptions o = options_for(d);
  o.emulator.seed = seed;
  o.emulator.rate = 0.05;
  o.config.target_deadline = 400ms;
  auto g = create(o);
  if (!g) return {};
  std::string error;
  g->driver().retarget({0.06, 0.05}, &error);  // to the circle, dark (78 mm: 0.8 s)
  g->advance_to(g->now() + 1200ms);
  const auto t0 = g->now();
  for (int k = 0; k <= 50; ++k) {
    const auto t = t0 + k * 30ms;
    g->advance_to(t);
    if (k == 0) g->driver().set_laser(0.2, &error);
    const double phase = 0.2 * k;
    g->driver().retarget({0.05 + 0.01 * std::cos(phase), 0.05 + 0.01 * std::sin(phase)}, &error);
    if (k == 20) g->emulator().inject(FaultKind::kGarble);
    if (k == 30) g->emulator().inject(FaultKind::kNone);
    if (k == 40) g->driver().set_laser(0.0, &error);
  }
  g->advance_to(t0 + 1800ms);
  return {g->driver().log(), g->emulator().laser_events(), g->emulator().received_lines(),
          g->driver().faults()};
}

bool same(const std::vector<LogEntry>& a, const std::vector<LogEntry>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].at != b[i].at || a[i].sent != b[i].sent || a[i].text != b[i].text) return false;
  return true;
}

TEST_P(BothDialects, TheSameOptionsAndCallsGiveTheSameLogBitForBit) {
  const Transcript a = scripted_run(GetParam(), 7), b = scripted_run(GetParam(), 7);
  ASSERT_GT(a.log.size(), 200u);  // polls every 10 ms for ~2 s, the jogs and their answers
  EXPECT_TRUE(same(a.log, b.log));
  ASSERT_EQ(a.laser.size(), b.laser.size());
  ASSERT_GE(a.laser.size(), 2u);  // lit, and dark again by the end
  EXPECT_EQ(a.laser.back().watts, 0.0);
  for (std::size_t i = 0; i < a.laser.size(); ++i) {
    EXPECT_EQ(a.laser[i].at, b.laser[i].at);
    EXPECT_EQ(a.laser[i].watts, b.laser[i].watts);
  }
  EXPECT_EQ(a.lines, b.lines);
  ASSERT_EQ(a.faults.size(), b.faults.size());
  for (std::size_t i = 0; i < a.faults.size(); ++i) {
    EXPECT_EQ(a.faults[i].seen, b.faults[i].seen);
    EXPECT_EQ(a.faults[i].cause, b.faults[i].cause);
  }
  // The seed is the only source of chance: another one garbles other bytes.
  const Transcript c = scripted_run(GetParam(), 8);
  EXPECT_FALSE(same(a.log, c.log));
}

// ---- byte timing ---------------------------------------------------------------

struct LineTiming {
  Dialect dialect;
  int baud;
};
class ByteTiming : public ::testing::TestWithParam<LineTiming> {};
INSTANTIATE_TEST_SUITE_P(
    SimulatedGantry, ByteTiming,
    ::testing::Values(LineTiming{Dialect::kGrbl, 9600}, LineTiming{Dialect::kGrbl, 115200},
                      LineTiming{Dialect::kMarlin, 19200}, LineTiming{Dialect::kMarlin, 250000}),
    [](const auto& p) {
      return std::string(to_string(p.param.dialect)) + std::to_string(p.param.baud);
    });

// A line of N bytes sent on an idle line reaches the controller's main loop
// N * 10 / B s later (8N1: 10 bits a byte), within one tick; its answer of M
// bytes reaches the driver M * 10 / B s after that, within one tick.
TEST_P(ByteTiming, ALineOfNBytesArrivesNTimesTenOverBaudLater) {
  SimulatedGantryOptions o = options_for(GetParam().dialect);
  o.baud = GetParam().baud;
  o.config.status_interval = 2000ms;  // no poll on the line
  o.config.response_timeout = 4000ms;
  o.config.greeting_timeout = 10000ms;
  auto g = create(o);
  ASSERT_TRUE(g);
  g->advance_to(g->now() + 500ms);  // the handshake's last answers and polls are off the line
  const std::size_t log_before = g->driver().log().size();
  const std::size_t lines_before = g->emulator().received_lines().size();
  std::string error;
  ASSERT_TRUE(g->driver().retarget({0.02, 0.03}, &error)) << error;
  g->advance_to(g->now() + 300ms);
  const auto log = g->driver().log();
  const auto lines = g->emulator().received_lines();
  ASSERT_GT(lines.size(), lines_before);
  // The move's line: the first sent entry after the retarget.
  std::size_t sent = log_before;
  while (sent < log.size() && !(log[sent].sent && log[sent].text.size() > 1)) ++sent;
  ASSERT_LT(sent, log.size());
  const std::string line = log[sent].text;
  const double byte_time = 10.0 / GetParam().baud;
  const double tick = 1e-3;
  const auto& received = lines[lines_before];
  EXPECT_EQ(received.second + "\n", line);
  const double travel = seconds(received.first - log[sent].at);
  EXPECT_GE(travel, double(line.size()) * byte_time - 1e-9) << line;
  EXPECT_LE(travel, double(line.size()) * byte_time + tick) << line;
  // Its answer: "ok\r\n" (GRBL) or "ok\n" (Marlin), complete in the driver's log.
  const std::string ok = GetParam().dialect == Dialect::kGrbl ? "ok\r\n" : "ok\n";
  std::string got;
  std::size_t r = sent + 1;
  for (; r < log.size() && got.size() < ok.size(); ++r)
    if (!log[r].sent) got += log[r].text;
  ASSERT_EQ(got, ok);
  const double answer = seconds(log[r - 1].at - received.first);
  EXPECT_GE(answer, double(ok.size()) * byte_time - 1e-9);
  EXPECT_LE(answer, double(ok.size()) * byte_time + tick);
}

// ---- host stall ------------------------------------------------------------------

// The caller stops retargeting at t_last with the laser on: the deadline
// watchdog sees it at t_last + target_deadline (strictly after: within a
// tick, plus a status interval), commands the laser off at once, and the
// controller's laser goes dark when the off command's bytes have arrived.
TEST_P(BothDialects, AHostStallTripsTheDeadlineInSimulatedTime) {
  const SimulatedGantryOptions o = options_for(GetParam());
  auto g = create(o);
  ASSERT_TRUE(g);
  std::string error;
  ASSERT_TRUE(g->driver().set_laser(0.2, &error)) << error;
  auto t = g->now();
  for (int k = 0; k < 20; ++k) {
    t += 30ms;
    g->advance_to(t);
    ASSERT_TRUE(g->driver().retarget({0.03 + 0.0005 * k, 0.04}, &error)) << error;
  }
  const auto t_last = g->now();
  g->advance_to(t_last + 100ms);
  ASSERT_GT(g->emulator().laser_watts(), 0.0);  // still lit, at rest on the last target
  g->advance_to(t_last + 600ms);
  const auto faults = g->driver().faults();
  ASSERT_FALSE(faults.empty());
  const Fault& f = faults.front();
  EXPECT_EQ(f.cause, "deadline");
  const double late = seconds(f.seen - (t_last + o.config.target_deadline));
  EXPECT_GT(late, 0.0);
  EXPECT_LE(late, seconds(o.tick + o.config.status_interval));
  EXPECT_TRUE(f.off_written);
  EXPECT_LE(f.laser_off - f.seen, 100ms);
  EXPECT_EQ(g->emulator().laser_watts(), 0.0);
  // The off command: the bytes the driver sent at laser_off. They arrive
  // after their own length on the line, and no later than everything sent in
  // the last 50 ms (the line's backlog) could take, plus a tick.
  const double byte_time = 10.0 / default_baud(GetParam());
  std::size_t off_bytes = 0, backlog = 0;
  for (const LogEntry& e : g->driver().log()) {
    if (!e.sent) continue;
    if (e.at == f.laser_off) off_bytes += e.text.size();
    if (e.at <= f.laser_off && e.at > f.laser_off - 50ms) backlog += e.text.size();
  }
  ASSERT_GT(off_bytes, 0u);
  const auto events = g->emulator().laser_events();
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.back().watts, 0.0);
  const double dark = seconds(events.back().at - f.laser_off);
  EXPECT_GE(dark, double(off_bytes) * byte_time - 1e-9);
  EXPECT_LE(dark, double(backlog) * byte_time + seconds(o.tick) + 1e-9);
}

// ---- motion ----------------------------------------------------------------------

// From rest to rest over D at feed v = F/60 with acceleration A:
//   t = D/v + v/A    when D >= v^2/A (trapezoid),
//   t = 2 sqrt(D/A)  otherwise (triangle).
double move_time(double distance_mm, double feed_mm_min, double acceleration) {
  const double v = feed_mm_min / 60.0;
  return distance_mm >= v * v / acceleration ? distance_mm / v + v / acceleration
                                             : 2.0 * std::sqrt(distance_mm / acceleration);
}

struct Move {
  Dialect dialect;
  double distance_mm;
};
class Motion : public ::testing::TestWithParam<Move> {};
INSTANTIATE_TEST_SUITE_P(SimulatedGantry, Motion,
                         ::testing::Values(Move{Dialect::kGrbl, 20.0}, Move{Dialect::kGrbl, 2.0},
                                           Move{Dialect::kMarlin, 20.0},
                                           Move{Dialect::kMarlin, 2.0}),
                         [](const auto& p) {
                           return std::string(to_string(p.param.dialect)) +
                                  (p.param.distance_mm > 5 ? "Trapezoid" : "Triangle");
                         });

// The controller's own arrival, within the status interval (20 ms). The
// emulator integrates the profile tick by tick (Emulator::advance: the speed
// moves by at most A dt, the step is taken at the new speed) and so arrives
// early: a replica of it in Python gives 9.0 ms early on the 20 mm move at
// dt = 1 ms, 3.1 ms at 0.1 ms, 1.0 ms at 0.01 ms (about 0.3 sqrt(dt s) s).
TEST_P(Motion, AMoveArrivesAtTheTrapezoidsTime) {
  SimulatedGantryOptions o = options_for(GetParam().dialect);
  o.config.status_interval = 20ms;
  o.emulator.acceleration = 500.0;  // mm/s^2
  const double feed = 3000.0;       // mm/min: v = 50 mm/s, v^2/A = 5 mm
  auto g = create(o);
  ASSERT_TRUE(g);
  const std::size_t lines_before = g->emulator().received_lines().size();
  const Eigen::Vector3d start = g->emulator().position_mm();
  const int y = GetParam().dialect == Dialect::kMarlin ? 2 : 1;  // Marlin: the plane is X/Z
  const double d = GetParam().distance_mm;
  const Vec2 target{(start.x() + d) / 1e3, start[y] / 1e3};
  std::string error;
  ASSERT_TRUE(g->driver().retarget(target, &error, feed)) << error;
  // Step by tick, watching the controller's own position.
  Clock::time_point arrived{};
  const auto end = g->now() + 3s;
  while (g->now() < end) {
    g->advance_to(g->now() + o.tick);
    if (arrived == Clock::time_point{} &&
        std::abs(g->emulator().position_mm().x() - (start.x() + d)) < 1e-9)
      arrived = g->now();
    g->driver().retarget(target, &error, feed);  // keep the target alive (the deadline)
  }
  ASSERT_NE(arrived, Clock::time_point{});
  // The move began when the controller executed its line.
  const auto lines = g->emulator().received_lines();
  ASSERT_GT(lines.size(), lines_before);
  std::size_t i = lines_before;
  while (i < lines.size() && lines[i].second.find('X') == std::string::npos) ++i;
  ASSERT_LT(i, lines.size());
  const double expected = move_time(d, feed, o.emulator.acceleration);
  const double took = seconds(arrived - lines[i].first);
  EXPECT_NEAR(took, expected, seconds(o.config.status_interval)) << lines[i].second;
  // What the driver reports: the controller's position (to its print
  // precision: GRBL 0.001 mm, Marlin's M114 0.01 mm), reported no later
  // than a status interval (and the report's bytes) after the arrival.
  const GantryStatus s = g->driver().status();
  const Eigen::Vector3d p = g->emulator().position_mm();
  const double precision = GetParam().dialect == Dialect::kGrbl ? 0.5e-6 : 5e-6;
  EXPECT_NEAR(s.position.x(), p.x() / 1e3, precision + 1e-12);
  EXPECT_NEAR(s.position.y(), p[y] / 1e3, precision + 1e-12);
  EXPECT_NEAR(s.position.x(), target.x(), precision + 1e-12);
  EXPECT_TRUE(g->driver().faults().empty());
}

TEST_P(Motion, TheDriverSeesTheArrivalWithinAStatusInterval) {
  SimulatedGantryOptions o = options_for(GetParam().dialect);
  o.config.status_interval = 20ms;
  o.emulator.acceleration = 500.0;
  const double feed = 3000.0;
  auto g = create(o);
  ASSERT_TRUE(g);
  const std::size_t lines_before = g->emulator().received_lines().size();
  const int y = GetParam().dialect == Dialect::kMarlin ? 2 : 1;
  const Eigen::Vector3d start = g->emulator().position_mm();
  const double d = GetParam().distance_mm;
  const Vec2 target{(start.x() + d) / 1e3, start[y] / 1e3};
  std::string error;
  ASSERT_TRUE(g->driver().retarget(target, &error, feed)) << error;
  Clock::time_point seen{};
  const auto end = g->now() + 3s;
  while (g->now() < end && seen == Clock::time_point{}) {
    g->advance_to(g->now() + o.tick);
    const GantryStatus s = g->driver().status();
    if (std::abs(s.position.x() - target.x()) < 1e-7) seen = s.at;
    g->driver().retarget(target, &error, feed);
  }
  ASSERT_NE(seen, Clock::time_point{});
  const auto lines = g->emulator().received_lines();
  std::size_t i = lines_before;
  while (i < lines.size() && lines[i].second.find('X') == std::string::npos) ++i;
  ASSERT_LT(i, lines.size());
  const double expected = move_time(d, feed, o.emulator.acceleration);
  const double took = seconds(seen - lines[i].first);
  // A poll every status interval, then the poll's and the report's bytes
  // (GRBL: "?" and ~70 bytes; Marlin: the M114 line and ~60 bytes) and a tick each way.
  const double byte_time = 10.0 / default_baud(GetParam().dialect);
  const double latency = seconds(o.config.status_interval) + 100 * byte_time + 3e-3;
  EXPECT_GE(took, expected - seconds(o.config.status_interval));
  EXPECT_LE(took, expected + latency);
}

// ---- a long session ----------------------------------------------------------------

// 60 s of gantry time with a target every 30 ms and the laser on: no fault,
// the controller follows (a fraction of a second of CPU: no sleeps).
TEST_P(BothDialects, SixtySecondsOfSimulatedTimeRunWithoutAFault) {
  auto g = create(options_for(GetParam()));
  ASSERT_TRUE(g);
  std::string error;
  ASSERT_TRUE(g->driver().set_laser(0.1, &error)) << error;
  const auto t0 = g->now();
  Vec2 target;
  for (int k = 0; k < 2000; ++k) {
    g->advance_to(t0 + k * 30ms);
    const double phase = 2.0 * M_PI * k / 400.0;  // one turn every 12 s
    target = {0.05 + 0.02 * std::cos(phase), 0.05 + 0.02 * std::sin(phase)};
    ASSERT_TRUE(g->driver().retarget(target, &error)) << error << " at k = " << k;
  }
  g->advance_to(t0 + 60s);
  EXPECT_GE(g->now(), t0 + 60s);
  EXPECT_TRUE(g->driver().faults().empty()) << g->driver().faults().front().what;
  EXPECT_GT(g->emulator().laser_watts(), 0.0);
  EXPECT_EQ(g->emulator().protocol_errors(),
            0);  // character counting kept GRBL's 127-byte RX ring from overflowing
  const int y = GetParam() == Dialect::kMarlin ? 2 : 1;
  const Eigen::Vector3d p = g->emulator().position_mm();
  EXPECT_NEAR(p.x(), 1e3 * target.x(), 0.05);
  EXPECT_NEAR(p[y], 1e3 * target.y(), 0.05);
  g->driver().laser_off();
  const LaserOffCheck check = g->driver().verify_laser_off(1000ms);
  EXPECT_TRUE(check.verified) << check.evidence;
  EXPECT_EQ(g->emulator().laser_watts(), 0.0);
}

// ---- blocking calls ------------------------------------------------------------------

// home() waits for the controller's own answer; in simulated time it runs the
// world until then: the homing cycle's homing_seconds pass on the clock.
TEST_P(BothDialects, HomingTakesItsSimulatedDuration) {
  SimulatedGantryOptions o = options_for(GetParam());
  o.emulator.settings = {{22, 1}};  // GRBL: homing enabled (boots in Alarm)
  o.emulator.homing_seconds = 2.0;
  auto g = create(o);
  ASSERT_TRUE(g);
  const auto before = g->now();
  std::string error;
  ASSERT_TRUE(g->driver().home(&error)) << error;
  EXPECT_GE(g->now() - before, 2000ms);
  EXPECT_LE(g->now() - before, 2300ms);
  EXPECT_TRUE(g->driver().healthy());
  EXPECT_NEAR(g->emulator().position_mm().norm(), 0.0, 1e-12);
}

// A controller that stops answering: the response watchdog fires on the
// simulated clock, and destruction does not hang.
TEST_P(BothDialects, ASilentControllerTimesOutInSimulatedTime) {
  const SimulatedGantryOptions o = options_for(GetParam());
  auto g = create(o);
  ASSERT_TRUE(g);
  g->emulator().inject(FaultKind::kSilent);
  const auto silent = g->now();
  g->advance_to(silent + 500ms);
  const auto faults = g->driver().faults();
  ASSERT_FALSE(faults.empty());
  // The last poll before the silence was answered; the next one (within a
  // status interval) waits response_timeout (strictly more), checked each tick.
  const auto limit = o.config.status_interval + o.config.response_timeout + 2 * o.tick;
  EXPECT_GT(faults.front().seen, silent);
  EXPECT_LE(faults.front().seen - silent, limit) << faults.front().what;
  g.reset();  // disconnect() against a silent controller: its waits time out in simulated time
}

TEST_P(BothDialects, ADisconnectedDeviceIsAFaultAndDestructionDoesNotHang) {
  auto g = create(options_for(GetParam()));
  ASSERT_TRUE(g);
  g->emulator().inject(FaultKind::kDisconnect);
  g->advance_to(g->now() + 20ms);
  EXPECT_FALSE(g->driver().healthy());
  const auto faults = g->driver().faults();
  ASSERT_FALSE(faults.empty());
  EXPECT_EQ(faults.front().cause, "port lost");
  EXPECT_EQ(faults.front().seen, g->emulator().fault_time() + 1ms);  // read on the next tick
}

}  // namespace
}  // namespace marangoni::hw
