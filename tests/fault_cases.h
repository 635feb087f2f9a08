// The fault-injection cases and the checks on what a session recorded, shared
// by the two runs of them: tests/simulated_faults_test.cc (simulated time,
// part of the suite) and tests/hw_realtime_test.cc (the wall clock on a
// pseudo-terminal, label realtime). Only the driving of time differs.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "marangoni/hw/emulator.h"
#include "marangoni/hw/gantry_driver.h"

namespace marangoni::hw::test {

struct FaultCase {
  Dialect dialect;
  FaultKind fault;       // kNone: the host stops sending targets
  bool jogging = false;  // inject while a long jog runs
};

inline std::vector<FaultCase> all_faults() {
  std::vector<FaultCase> out;
  for (Dialect d : {Dialect::kGrbl, Dialect::kMarlin})
    for (FaultKind f :
         {FaultKind::kNone, FaultKind::kSilent, FaultKind::kDelayOk, FaultKind::kAlarm,
          FaultKind::kReset, FaultKind::kDisconnect, FaultKind::kDropBytes, FaultKind::kGarble})
      out.push_back({d, f});
  for (FaultKind f :
       {FaultKind::kSoftReset, FaultKind::kFeedHold, FaultKind::kAlarm, FaultKind::kDisconnect})
    out.push_back({Dialect::kGrbl, f, true});
  // A '!' from a second program while GRBL is idle between short jogs (in a
  // long jog it is a jog cancel that GRBL does not report: the port is locked
  // against second programs instead, see Port.*).
  for (FaultKind f : {FaultKind::kFeedHold, FaultKind::kForeignHold})
    out.push_back({Dialect::kGrbl, f, false});
  return out;
}

inline std::string fault_case_name(const ::testing::TestParamInfo<FaultCase>& info) {
  const FaultCase& p = info.param;
  std::string name = std::string(to_string(p.dialect)) + "_" +
                     (p.fault == FaultKind::kNone ? "host stall" : to_string(p.fault)) +
                     (p.jogging ? "_in_jog" : "");
  std::replace(name.begin(), name.end(), ' ', '_');
  return name;
}

// A corrupting link turns some byte into a fault at a random moment after the
// injection: there the latency counts from the fault's detection.
inline bool corrupting(const FaultCase& c) {
  return c.fault == FaultKind::kDropBytes || c.fault == FaultKind::kGarble;
}

// Where the link still carries bytes intact, the device's laser must end dark
// (a silent or unplugged device cannot be checked; on a corrupting link the
// off command itself may arrive damaged; Marlin's kill() keeps its outputs).
inline bool link_intact(const FaultCase& c) {
  return c.fault == FaultKind::kNone || c.fault == FaultKind::kDelayOk ||
         c.fault == FaultKind::kReset || c.fault == FaultKind::kSoftReset ||
         c.fault == FaultKind::kFeedHold || c.fault == FaultKind::kForeignHold ||
         (c.fault == FaultKind::kAlarm && c.dialect == Dialect::kGrbl);
}

// The line bench/report_hw.py reads (keep its format).
inline void print_fault_line(const FaultCase& c, const std::vector<Fault>& faults,
                             double latency_s) {
  std::printf("[ fault    ] %s / %s%s: \"%s\", laser commanded off after %.1f ms; %zu fault(s)\n",
              to_string(c.dialect), c.fault == FaultKind::kNone ? "host stall" : to_string(c.fault),
              c.jogging ? " in Jog" : "", faults.front().what.c_str(), 1e3 * latency_s,
              faults.size());
}

// One fault per cause, and no more than three in all.
inline void expect_one_fault_per_cause(const std::vector<Fault>& faults) {
  std::vector<std::string> causes;
  for (const auto& f : faults) {
    EXPECT_EQ(std::count(causes.begin(), causes.end(), f.cause), 0) << f.cause;
    causes.push_back(f.cause);
  }
  EXPECT_LE(faults.size(), 3u);
}

// No storm: after the fault stop, nothing but status polls (and, for GRBL,
// the one soft reset) went out.
// Marlin: a line the board rejects (a stale move arriving after a reboot)
// brings "Resend: n"; sending the laser-off line n again is the protocol, not
// a storm, and only a line sent as the stop may come back that way.
inline void expect_no_storm(const std::vector<LogEntry>& log, const Fault& first,
                            Clock::time_point injected) {
  int after = 0, resets = 0, off_resends = 0;
  std::vector<std::string> stop_lines;
  bool resend_asked = false;
  for (const auto& e : log) {
    if (!e.sent) {
      if (e.at >= injected && e.text.find("Resend:") != std::string::npos) resend_asked = true;
      continue;
    }
    if (e.at <= first.laser_off) {
      if (e.at >= first.seen) stop_lines.push_back(e.text);
      continue;
    }
    if (e.text == "?" || e.text.find(" M114*") != std::string::npos) continue;  // status polls
    if (e.text == "\x18") ++resets;
    const bool off_again =
        resend_asked && std::count(stop_lines.begin(), stop_lines.end(), e.text) > 0;
    if (off_again) {
      ++off_resends;
      continue;
    }
    ++after;
    std::printf("  sent after the fault: %s\n", e.text.c_str());
  }
  EXPECT_EQ(after, resets) << "lines sent after the fault";
  EXPECT_LE(resets, 1) << "a reset storm";
  EXPECT_LE(off_resends, 2) << "a resend storm";
}

// The stop itself went out: bytes written between the fault's detection and
// its laser_off, wherever the driver could write and had to (not on a lost
// port; not where the controller stopped the laser itself: an ALARM, in
// GRBL's mc_reset(), and Marlin's kill() that reads nothing any more).
inline void expect_stop_written(const std::vector<LogEntry>& log, const Fault& first) {
  const bool needed = first.cause != "port lost" &&
                      first.what.find("the alarm stopped the laser") == std::string::npos &&
                      first.what.find("kill()") == std::string::npos;
  int written = 0;
  for (const auto& e : log)
    if (e.sent && e.at >= first.seen && e.at <= first.laser_off) ++written;
  if (needed) {
    EXPECT_TRUE(first.off_written) << first.what;
    EXPECT_GT(written, 0) << "no stop was written for: " << first.what;
  }
}

// Nothing the driver sent lies outside the 100 x 100 mm work area.
inline void expect_inside_work_area(const std::vector<LogEntry>& log) {
  for (const auto& entry : log) {
    if (!entry.sent) continue;
    const std::string& line = entry.text;
    for (char axis : {'X', 'Y', 'Z'}) {
      const auto at = line.find(std::string(" ") + axis);
      if (at == std::string::npos || line.find("M110") != std::string::npos) continue;
      const double v = std::atof(line.c_str() + at + 2);
      EXPECT_LE(v, 100.0 + 1e-9) << line;
      EXPECT_GE(v, 0.0) << line;
    }
  }
}

}  // namespace marangoni::hw::test
