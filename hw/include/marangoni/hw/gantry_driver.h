// One API over the laser gantries the seed's rig and lab engravers use: GRBL
// 1.1 (generic laser engravers) and the EvoBot's Marlin fork (§3.1, Tab. 3.1).
//
// Safety lives here, not in the caller. A driver runs its own service thread
// that reads every reply, polls the position and enforces, whatever the
// caller does:
//   - no new target within `target_deadline` while the laser is on: a fault;
//   - no reply (ok or status) within `response_timeout`: a fault;
//   - the laser on for `max_still_on` without the gantry moving: a fault;
//   - an ALARM, a reset, an error reply, a feed hold from outside, a lost port: a fault;
//   - targets outside the work area are refused (or clamped) before sending.
// A fault latches. The laser is commanded off once, at once, by a command the
// controller accepts in whatever state it is in (GRBL: the 0x18 soft reset,
// the only input that darkens the laser at once in every state; Marlin: the
// laser-off line ahead of the queue). The driver then refuses targets and
// laser power until the caller recovers explicitly (unlock(), home(), or a new
// connection): retarget() never re-arms it. Each cause is recorded once.
// Every fault is recorded with the time it was seen and the time the laser
// was commanded off; every byte sent and received is logged with a timestamp.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "marangoni/hw/port.h"
#include "marangoni/hw/time_source.h"
#include "marangoni/solvers/types.h"

namespace marangoni::hw {

class GantryDriver;
class SimulatedGantry;
struct GantryConfig;
namespace internal {
// connect_gantry() on `clock`. With `step_world` set, the driver runs in
// simulated time: no service thread; every wait calls step_world() (which
// advances the clock, the link and the controller by one tick) and then
// services the driver once, until the wait's predicate holds or its timeout
// passes on `clock`. The Port's read(timeout) must advance the world itself.
std::unique_ptr<GantryDriver> connect_gantry(std::unique_ptr<Port> port, const GantryConfig& config,
                                             const TimeSource& clock, std::function<void()> step_world,
                                             std::string* error);
}  // namespace internal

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
  std::string state = "Unknown";  // GRBL: Idle, Run, Jog, Hold:0, Alarm, Home, ...; Marlin: Idle/Busy/Halted
  Vec2 position = Vec2::Zero();   // m, in the driver's frame
  Clock::time_point at{};         // when the position was reported
  bool laser_on = false;          // as last commanded
  double power = 0.0;             // W, as last commanded
  double reported_spindle = -1;   // GRBL: FS's spindle field (S units), -1 before a report
  int planner_free = -1, rx_free = -1;  // GRBL Bf
  std::string alarm;              // the last ALARM or error text
};

struct Fault {
  Clock::time_point seen{};
  Clock::time_point laser_off{};  // when the off command was written (or attempted)
  std::string cause;              // the class: one fault per cause ("error:9", "ALARM:1", "timeout", ...)
  std::string what;
  bool off_written = false;       // false: nothing could be written (port lost, already halted)
};

// Whether the laser is off, from the controller's own word.
struct LaserOffCheck {
  bool verified = false;
  std::string evidence;  // GRBL: the status report (FS:...,0 and the state); Marlin: the ok of the off line
};

struct LogEntry {
  Clock::time_point at{};
  bool sent = false;  // false: received
  std::string text;
};

class GantryDriver {
 public:
  // No virtual call from here: each dialect's destructor calls disconnect().
  virtual ~GantryDriver();
  // The homing cycle: waits for the controller's own answer (GRBL: the ok of
  // $H at the end of the cycle, error:5 with $22=0). Clears a latched fault.
  bool home(std::string* error);
  // Leaves the halted state after a fault or an alarm: GRBL $X (after a
  // reset if a critical alarm blocks it), then units and M5 again; Marlin
  // after kill() cannot be recovered without a reboot (false).
  bool unlock(std::string* error);
  // The laser spot's next target (m) at `feed` mm/min (0: the configuration's);
  // returns false when it is refused.
  // Refused while halted.
  bool retarget(const Vec2& target, std::string* error, double feed = 0.0);
  // Laser power (W, 0 = off); a power > 0 is refused while halted. The
  // dialect applies it in a state the controller accepts (GRBL: no G-code
  // while a jog is in flight; see grbl_driver.cc).
  bool set_laser(double watts, std::string* error);
  void laser_off();  // never fails: best effort on a lost port
  void emergency_stop();          // GRBL 0x18 soft reset; Marlin: laser off, then M112
  // After laser_off(): waits up to `timeout` for the controller to confirm
  // the laser is off (GRBL: a status report, requested after the off command
  // was executed, with FS:...,0; Marlin: the ok of the off line).
  LaserOffCheck verify_laser_off(Millis timeout);
  void disconnect();              // laser off (verified where it can be), then close
  // The protocol errors seen (replies error:N, also those absorbed such as
  // GRBL's error:8 at the Jog->Idle edge), by reply text.
  std::vector<std::pair<std::string, int>> error_counts() const;

  GantryStatus status() const;
  std::vector<Fault> faults() const;
  std::vector<LogEntry> log() const;
  bool healthy() const;  // not halted and the port not lost
  bool halted() const;
  Dialect dialect() const { return dialect_; }
  const GantryConfig& config() const { return config_; }
  // Whether target lies in the work area; *clamped gets the nearest point that does.
  bool in_work_area(const Vec2& target, Vec2* clamped) const;

 protected:
  GantryDriver(std::unique_ptr<Port> port, const GantryConfig& config, Dialect dialect);
  // Starts the service thread with the bytes received so far (the greeting),
  // then runs the dialect's handshake (settings, units, laser mode).
  bool start(const std::string& greeting, std::string* error);
  friend std::unique_ptr<GantryDriver> internal::connect_gantry(std::unique_ptr<Port>, const GantryConfig&,
                                                                const TimeSource&, std::function<void()>,
                                                                std::string*);
  friend class SimulatedGantry;
  // The dialect's parts; all are called with mutex_ held.
  virtual bool handshake(std::unique_lock<std::mutex>& lock, std::string* error) = 0;
  virtual void on_line(const std::string& line) = 0;
  virtual void poll_status() = 0;
  virtual void send_target(const Vec2& controller_mm) = 0;
  // The laser power the caller wants (fraction of full output, 0 = off).
  virtual void request_laser(double fraction) = 0;
  // A fault's laser-off: at once, by a command the controller accepts in any
  // state; returns whether it could be written.
  virtual bool send_fault_stop() = 0;
  virtual void send_emergency() = 0;
  virtual bool send_home(std::unique_lock<std::mutex>& lock, std::string* error) = 0;
  virtual bool send_unlock(std::unique_lock<std::mutex>& lock, std::string* error) = 0;
  virtual LaserOffCheck check_laser_off(std::unique_lock<std::mutex>& lock, Millis timeout) = 0;
  virtual void service_queue() {}  // send what waits for buffer room or a state
  virtual bool drained() const { return true; }  // everything sent was answered

  // Helpers for the dialects (mutex_ held).
  bool write_raw(const std::string& bytes);
  // Latches a fault of `cause` (recorded once per cause): the first one
  // commands the laser off by send_fault_stop().
  void record_fault(const std::string& cause, const std::string& what, bool command_off = true);
  void count_error(const std::string& reply) { ++error_counts_[reply]; }
  // Clears the latch after an explicit recovery (the record stays).
  void clear_halt() {
    halted_ = false;
    fault_causes_.clear();
  }
  // Waits (releasing the lock) until pred() or the timeout; false on timeout.
  // In simulated time it advances the world (link, controller, this
  // driver's service) tick by tick instead, until pred() or the timeout on clock_.
  template <class Pred>
  bool wait_for(std::unique_lock<std::mutex>& lock, Millis timeout, Pred pred) {
    if (!step_world_) return changed_.wait_for(lock, timeout, pred);
    const Clock::time_point end = now() + timeout;
    while (!pred()) {
      if (now() >= end) return false;
      lock.unlock();
      step_world_();
      service_step();
      lock.lock();
    }
    return true;
  }
  Clock::time_point now() const { return clock_->now(); }
  Vec2 to_controller(const Vec2& x) const;
  Vec2 from_controller(const Vec2& mm) const;
  void mark_reply() { last_reply_ = now(); }
  // Stops the service thread (no virtual calls): the base destructor's part.
  void stop_service();
  std::string halt_message() const;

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
  bool halted_ = false;          // after a fault: nothing but polls until unlock(), home() or reconnect
  bool long_operation_ = false;  // homing: the controller may be silent (GRBL sends no reports)
  long fault_events_ = 0;        // record_fault() calls, de-duplicated or not

 private:
  // Simulated time (before start()): the clock and the world's one-tick step.
  void simulate(const TimeSource* clock, std::function<void()> step_world);
  void service_loop();
  // One pass of the service at `now` over `bytes` read (ok: the port is not
  // lost); false once the port is lost (the service ends).
  bool service_once(const std::string& bytes, bool ok, const std::string& error, Clock::time_point now);
  void service_step();  // simulated time: reads what has arrived, then service_once()
  void handle_bytes(const std::string& bytes);
  void watchdog(Clock::time_point now);
  const TimeSource* clock_ = &wall_clock();
  std::function<void()> step_world_;  // set: simulated time (no thread)
  bool service_ended_ = false;        // simulated time: the port was lost
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::string partial_;
  std::vector<std::string> fault_causes_;
  std::map<std::string, int> error_counts_;
};

// A driver for the dialect that answers on `port`: the config's, or the one
// whose greeting arrives first (GRBL "Grbl 1.1…", Marlin "start" / "Marlin").
// A laser command the dialect lacks becomes its default (Marlin: M286 on the
// EvoBot's X/Z plane if the axes were left at X/Y; GRBL: M4).
std::unique_ptr<GantryDriver> connect_gantry(std::unique_ptr<Port> port, const GantryConfig& config,
                                             std::string* error);

const char* to_string(Dialect d);

}  // namespace marangoni::hw
