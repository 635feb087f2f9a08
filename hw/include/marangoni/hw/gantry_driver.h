// One API over the laser gantries the seed's rig and lab engravers use: GRBL
// 1.1 (generic laser engravers) and the EvoBot's Marlin fork (§3.1, Tab. 3.1).
//
// Safety lives here, not in the caller. A driver runs its own service thread
// that reads every reply, polls the position and enforces, whatever the
// caller does:
//   - no new target within `target_deadline` while the laser is on: laser off, hold;
//   - no reply (ok or status) within `response_timeout`: laser off, hold;
//   - the laser on for `max_still_on` without the gantry moving: laser off;
//   - an ALARM, a reset, an error reply, a lost port: laser off (when writable);
//   - targets outside the work area are refused (or clamped) before sending.
// Every fault is recorded with the time it was seen and the time the laser
// was commanded off; every line sent and received is logged with a timestamp.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "marangoni/hw/port.h"
#include "marangoni/solvers/types.h"

namespace marangoni::hw {

using solvers::Vec2;

enum class Dialect { kAuto, kGrbl, kMarlin };

// How the driver's x and y (m, the scenario's frame) map onto the controller's
// axes (mm). The EvoBot moves its horizontal plane on Marlin X and Z.
struct AxisMap {
  char x = 'X', y = 'Y';
  double x_scale = 1e3, y_scale = 1e3;  // controller units per m (mm: 1e3; -1e3 flips)
  Vec2 offset = Vec2::Zero();           // controller units at x = y = 0
};

enum class LaserCommand {
  kSpindleDynamic,   // GRBL laser mode ($32=1): M4 S<s>, dark whenever motion stops
  kSpindleConstant,  // GRBL: M3 S<s>, on while still (the watchdogs still apply)
  kM42,              // Marlin: M42 P<pin> S<0..255>
  kM286,             // EvoBot fork: M286 D<pin> V<0|1> (on/off only)
};

enum class Retarget {
  kStream,  // GRBL: a new $J= only while fewer than two jog blocks are queued; blends, no stop
  kCancel,  // GRBL: 0x85 jog cancel, then the new $J= once the controller is idle (stops)
};

struct GantryConfig {
  Dialect dialect = Dialect::kAuto;
  solvers::Box work_area{{0.0, 0.0}, {0.1, 0.1}};  // m
  bool clamp_targets = false;  // false: refuse a target outside the work area
  AxisMap axes;
  double feed = 6000.0;        // mm/min for retargeting moves
  double max_power = 0.42;     // W at full laser output
  LaserCommand laser = LaserCommand::kSpindleDynamic;
  int laser_pin = 9;           // M42 / M286 output
  double spindle_max = 1000.0; // GRBL $30 (read from $$ on connect)
  Retarget retarget = Retarget::kStream;
  Millis target_deadline{150};   // a few T_MPC
  Millis response_timeout{80};
  Millis max_still_on{5000};
  double still_tolerance = 0.05e-3;  // m: "not moving"
  Millis status_interval{20};        // GRBL '?' / Marlin M114 polls
  Millis greeting_timeout{3000};     // after the reset on open (Marlin boards: ~2 s)
};

struct GantryStatus {
  std::string state = "Unknown";  // GRBL: Idle, Run, Jog, Hold:0, Alarm, Home, ...; Marlin: Idle/Busy
  Vec2 position = Vec2::Zero();   // m, in the driver's frame
  Clock::time_point at{};         // when the position was reported
  bool laser_on = false;          // as last commanded
  double power = 0.0;             // W, as last commanded
  int planner_free = -1, rx_free = -1;  // GRBL Bf
  std::string alarm;              // the last ALARM or error text
};

struct Fault {
  Clock::time_point seen{};
  Clock::time_point laser_off{};  // when the off command was written (or attempted)
  std::string what;
};

struct LogEntry {
  Clock::time_point at{};
  bool sent = false;  // false: received
  std::string text;
};

class GantryDriver {
 public:
  virtual ~GantryDriver();
  bool home(std::string* error);
  // The laser spot's next target (m) at `feed` mm/min (0: the configuration's);
  // returns false when it is refused.
  bool retarget(const Vec2& target, std::string* error, double feed = 0.0);
  // Laser power (W, 0 = off).
  bool set_laser(double watts, std::string* error);
  void laser_off();  // never fails: best effort on a lost port
  bool stop(std::string* error);  // hold motion, laser off
  void emergency_stop();          // GRBL 0x18 soft reset, Marlin M112
  void disconnect();              // laser off, then close

  GantryStatus status() const;
  std::vector<Fault> faults() const;
  std::vector<LogEntry> log() const;
  bool healthy() const;
  Dialect dialect() const { return dialect_; }
  const GantryConfig& config() const { return config_; }
  // Whether target lies in the work area; *clamped gets the nearest point that does.
  bool in_work_area(const Vec2& target, Vec2* clamped) const;

 protected:
  GantryDriver(std::unique_ptr<Port> port, const GantryConfig& config, Dialect dialect);
  // Starts the service thread with the bytes received so far (the greeting),
  // then runs the dialect's handshake (settings, units, laser mode).
  bool start(const std::string& greeting, std::string* error);
  friend std::unique_ptr<GantryDriver> connect_gantry(std::unique_ptr<Port>, const GantryConfig&,
                                                      std::string*);
  // The dialect's parts; all are called with mutex_ held.
  virtual bool handshake(std::unique_lock<std::mutex>& lock, std::string* error) = 0;
  virtual void on_line(const std::string& line) = 0;
  virtual void poll_status() = 0;
  virtual void send_target(const Vec2& controller_mm) = 0;
  virtual void send_laser(double fraction) = 0;
  virtual void send_laser_off() = 0;
  virtual void send_hold() = 0;
  virtual void send_emergency() = 0;
  virtual bool send_home(std::unique_lock<std::mutex>& lock, std::string* error) = 0;
  virtual void service_queue() {}  // send what waits for buffer room
  virtual bool drained() const { return true; }  // everything sent was answered

  // Helpers for the dialects (mutex_ held).
  bool write_raw(const std::string& bytes);
  void record_fault(const std::string& what);  // laser off now, hold, log
  // Waits (releasing the lock) until pred() or the timeout; false on timeout.
  template <class Pred>
  bool wait_for(std::unique_lock<std::mutex>& lock, Millis timeout, Pred pred) {
    return changed_.wait_for(lock, timeout, pred);
  }
  Vec2 to_controller(const Vec2& x) const;
  Vec2 from_controller(const Vec2& mm) const;
  void mark_reply() { last_reply_ = Clock::now(); }

  std::unique_ptr<Port> port_;
  GantryConfig config_;
  Dialect dialect_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  GantryStatus status_;
  std::vector<Fault> faults_;
  std::vector<LogEntry> log_;
  Clock::time_point last_target_{}, last_reply_{}, last_poll_{}, last_moved_{};
  Vec2 last_position_ = Vec2::Zero();
  double feed_ = 0.0;  // mm/min of the current target
  bool awaiting_reply_ = false;  // something was sent that must be answered
  Clock::time_point awaiting_since_{};
  bool halted_ = false;          // after a fault: no motion until the next target

 private:
  void service_loop();
  void handle_bytes(const std::string& bytes);
  void watchdog(Clock::time_point now);
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::string partial_;
};

// A driver for the dialect that answers on `port`: the config's, or the one
// whose greeting arrives first (GRBL "Grbl 1.1…", Marlin "start" / "Marlin").
// A laser command the dialect lacks becomes its default (Marlin: M286 on the
// EvoBot's X/Z plane if the axes were left at X/Y; GRBL: M4).
std::unique_ptr<GantryDriver> connect_gantry(std::unique_ptr<Port> port, const GantryConfig& config,
                                             std::string* error);

const char* to_string(Dialect d);

}  // namespace marangoni::hw
