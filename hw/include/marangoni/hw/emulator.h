// Protocol emulators of the two controllers on a pseudo-terminal: project
// code used by the tests and by `marangoni gantry --emulate`. They are as
// strict as the firmware, read from its source (gnea/grbl 1.1h: protocol.c,
// system.c, gcode.c, jog.c, spindle_control.c, stepper.c, report.c; Marlin
// 1.0: Marlin_main.cpp), never more lenient:
//   GRBL 1.1h: the state machine Idle/Run/Hold:0|1/Jog/Home/Alarm/Check and
//   what each state accepts (G-code in Jog or Alarm -> error:9; $J= outside
//   Idle/Jog -> error:8; lines wait unanswered in Hold); laser mode ($32=1:
//   M4 dark when still, G0 dark, M3 on when still in G1/2/3, jogs carry the
//   spindle state, the laser off in Hold); spindle changes synchronise with
//   the planner; feed hold, resume, jog cancel with deceleration; soft reset
//   (ALARM:3 while moving, the 500 ms alarm report delay, the welcome,
//   "[MSG:'$H'|'$X' to unlock]"); $X, $H with and without $22; critical
//   alarms that block every line until a reset; the Jog->Idle race that turns
//   a late jog into Run (and the next $J= into error:8); 128-byte RX buffer,
//   15 planner blocks, 80-character lines, "\r" and "\n" each ending a line.
//   Marlin 1.0/EvoBot: "start", numbered checksummed lines, Resend, busy
//   keepalives, M110, M114 Count, M400, 4 buffered commands and a 128-byte
//   RX buffer, M112/kill() that halts for good and leaves M42/M286 outputs as
//   they were (kill() only disables heaters and steppers).
// Motion runs at a feed with an acceleration limit; faults are injected on request.
#pragma once

#include <atomic>
#include <chrono>
#include <deque>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "marangoni/hw/port.h"
#include "marangoni/hw/time_source.h"
#include "marangoni/solvers/types.h"

namespace marangoni::hw {

class SimulatedGantry;
namespace internal {
struct SerialLink;
struct SimulatedDevice;
}  // namespace internal

enum class FaultKind {
  kNone,
  kDropBytes,   // drop received bytes with probability `rate`
  kGarble,      // flip a bit in received bytes with probability `rate`
  kSilent,      // stop answering (and stop moving): a hung controller
  kDelayOk,     // answer every line `delay` late
  kAlarm,       // a hard-limit ALARM:1 (GRBL, blocks every line until a reset) / kill() (Marlin)
  kReset,       // the board reboots (power, reset button): welcome / "start" again, buffers cleared
  kDisconnect,  // the device goes away (the pty is closed)
  kSoftReset,   // GRBL: a 0x18 from elsewhere (another program, a pendant); Marlin: reboot
  kFeedHold,    // GRBL: the feed-hold button (its pin, Pn:H while pressed); Marlin: no such input (ignored)
  kForeignHold, // GRBL: a '!' byte from a second program on the port (no pin shows it)
};
const char* to_string(FaultKind f);

struct EmulatorOptions {
  double acceleration = 2000.0;  // mm/s^2
  double max_feed = 30000.0;     // mm/min
  double travel = 300.0;         // mm per axis (soft limits)
  double laser_watts = 0.42;     // at full output
  double rate = 0.02;            // kDropBytes, kGarble probability per byte
  std::chrono::milliseconds delay{300};  // kDelayOk
  std::uint64_t seed = 7;
  int time_scale = 1;            // simulated seconds per wall second (accelerated runs; also in simulated time)
  // Like an Arduino board, the emulator resets when the device side is
  // opened and greets after this boot time (the EvoBot's Marlin: ~2 s).
  std::chrono::milliseconds boot_delay{50};
  // GRBL's EEPROM settings that differ from its defaults (e.g. {22, 1}: homing
  // enabled, so it boots in Alarm; {32, 1}: laser mode already on).
  std::vector<std::pair<int, double>> settings;
  double homing_seconds = 1.0;  // GRBL $H / Marlin G28: the cycle's duration (simulated s)
  // GRBL: limit switches that end the homing search (the origin at the
  // switches); false, as in grbl-sim: the search runs out, ALARM:9.
  bool homing_switches = true;
};

struct LaserEvent {
  Clock::time_point at{};
  double watts = 0.0;  // the emitted power from then on
};

class Emulator {
 public:
  virtual ~Emulator();
  // The device path a driver opens (a pty; empty in simulated time).
  const std::string& device() const { return pty_.device; }
  void inject(FaultKind fault);  // from now on (kNone clears the fault)
  Clock::time_point fault_time() const;
  // Observations for the tests.
  Eigen::Vector3d position_mm() const;  // X, Y, Z
  double laser_watts() const;
  std::vector<LaserEvent> laser_events() const;
  std::vector<std::pair<Clock::time_point, std::string>> received_lines() const;
  int protocol_errors() const { return protocol_errors_; }  // RX overflows, bad lines
  void stop();

 protected:
  // On a pty with its own thread (simulated == nullptr), or on the device end
  // of a simulated link, stepped by step() (SimulatedGantry).
  Emulator(const EmulatorOptions& options, const internal::SimulatedDevice* simulated, std::string* error);
  bool start();
  Clock::time_point now() const { return clock_->now(); }
  virtual void on_byte(char c) = 0;       // called for every received byte
  virtual void tick(double dt) = 0;       // simulated dt seconds of motion
  virtual void on_reset() = 0;            // kReset
  virtual void on_alarm() = 0;            // kAlarm
  virtual void greet() = 0;               // the boot message
  virtual void on_fault(FaultKind) {}     // kSoftReset, kFeedHold
  void reply(const std::string& text);    // write to the host (unless silent)
  void set_laser(double watts);
  void note_line(const std::string& line);

  // A move of the tool towards `target` (mm) at `feed` (mm/min).
  struct Block {
    Eigen::Vector3d target = Eigen::Vector3d::Zero();
    double feed = 0.0;
    bool jog = false;
    int spindle = 5;       // GRBL: the block's spindle condition (3 CW, 4 CCW, 5 off)
    double spindle_s = 0;  // GRBL: its spindle speed (0 for G0 in laser mode)
  };
  // Advances position_ along the blocks with the acceleration limit; returns
  // true while moving.
  bool advance(std::deque<Block>* blocks, double dt);

  EmulatorOptions options_;
  PseudoTerminal pty_;
  internal::SerialLink* link_ = nullptr;  // simulated time: the device end (else the pty)
  const TimeSource* clock_ = &wall_clock();
  mutable std::mutex mutex_;
  Eigen::Vector3d position_ = Eigen::Vector3d::Zero();  // mm
  double speed_ = 0.0;                                 // mm/s along the path
  std::atomic<int> protocol_errors_{0};
  FaultKind fault_ = FaultKind::kNone;
  Clock::time_point fault_time_{};
  bool closed_ = false;

 private:
  friend class SimulatedGantry;
  void loop();
  // One pass of the board at `now`: the host side opened (reset, greeting),
  // the bytes received, the delayed replies, motion since the last pass.
  void pump(Clock::time_point now);
  void step(Clock::time_point now);  // pump() under mutex_ (simulated time)
  // The device side: the pty's master, or the simulated link's device end.
  bool host_side_open();
  void read_device(Clock::time_point now, std::string* bytes);
  void write_device(const std::string& text);
  void close_device();
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::mt19937_64 rng_;
  std::vector<LaserEvent> laser_;
  std::vector<std::pair<Clock::time_point, std::string>> lines_;
  double watts_ = 0.0;
  std::deque<std::pair<Clock::time_point, std::string>> delayed_;  // kDelayOk
  bool device_open_ = false;
  bool greet_pending_ = false;
  Clock::time_point greet_at_{};
  Clock::time_point last_pump_{};
};

std::unique_ptr<Emulator> make_grbl_emulator(const EmulatorOptions& options, std::string* error);
std::unique_ptr<Emulator> make_marlin_emulator(const EmulatorOptions& options, std::string* error);

}  // namespace marangoni::hw
