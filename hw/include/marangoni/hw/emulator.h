// Protocol emulators of the two controllers on a pseudo-terminal: project
// code used by the tests and by `marangoni gantry --emulate`. They reproduce
// the documented byte-level behaviour (GRBL 1.1: welcome, 128-byte RX buffer
// and character counting, ok/error:N/ALARM:N, real-time bytes, status reports,
// $$ settings, $J= jogging and 0x85 cancel, laser mode; Marlin 1.0/EvoBot:
// "start", numbered checksummed lines, Resend, busy keepalives, M110, M114
// Count, M400, M112, M42/M286 outputs) with simulated motion at a feed and an
// acceleration, and inject faults on request.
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
#include "marangoni/solvers/types.h"

namespace marangoni::hw {

enum class FaultKind {
  kNone,
  kDropBytes,   // drop received bytes with probability `rate`
  kGarble,      // flip a bit in received bytes with probability `rate`
  kSilent,      // stop answering (and stop moving): a hung controller
  kDelayOk,     // answer every line `delay` late
  kAlarm,       // a spontaneous ALARM:1 (GRBL) / "Error:Printer halted" (Marlin)
  kReset,       // the board resets: welcome / "start" again, buffers cleared
  kDisconnect,  // the device goes away (the pty is closed)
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
  int time_scale = 1;            // simulated seconds per wall second (accelerated runs)
  // Like an Arduino board, the emulator resets when the device side is
  // opened and greets after this boot time (the EvoBot's Marlin: ~2 s).
  std::chrono::milliseconds boot_delay{50};
};

struct LaserEvent {
  Clock::time_point at{};
  double watts = 0.0;  // the emitted power from then on
};

class Emulator {
 public:
  virtual ~Emulator();
  // The device path a driver opens (a pty).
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
  Emulator(const EmulatorOptions& options, std::string* error);
  bool start();
  virtual void on_byte(char c) = 0;       // called for every received byte
  virtual void tick(double dt) = 0;       // simulated dt seconds of motion
  virtual void on_reset() = 0;            // kReset
  virtual void on_alarm() = 0;            // kAlarm
  virtual void greet() = 0;               // the boot message
  void reply(const std::string& text);    // write to the host (unless silent)
  void set_laser(double watts);
  void note_line(const std::string& line);

  // A move of the tool towards `target` (mm) at `feed` (mm/min).
  struct Block {
    Eigen::Vector3d target = Eigen::Vector3d::Zero();
    double feed = 0.0;
    bool jog = false;
  };
  // Advances position_ along the blocks with the acceleration limit; returns
  // true while moving.
  bool advance(std::deque<Block>* blocks, double dt);

  EmulatorOptions options_;
  PseudoTerminal pty_;
  mutable std::mutex mutex_;
  Eigen::Vector3d position_ = Eigen::Vector3d::Zero();  // mm
  double speed_ = 0.0;                                 // mm/s along the path
  std::atomic<int> protocol_errors_{0};
  FaultKind fault_ = FaultKind::kNone;
  Clock::time_point fault_time_{};
  bool closed_ = false;

 private:
  void loop();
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
};

std::unique_ptr<Emulator> make_grbl_emulator(const EmulatorOptions& options, std::string* error);
std::unique_ptr<Emulator> make_marlin_emulator(const EmulatorOptions& options, std::string* error);

}  // namespace marangoni::hw
