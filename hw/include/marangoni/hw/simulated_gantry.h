// A gantry in simulated time: an emulator (GRBL 1.1h or Marlin 1.0) and a
// driver joined by an in-memory serial line, both stepped by the caller's
// thread. No threads, no sleeps, no pty: the same options and the same calls
// give the same driver log, bytes and times, bit for bit, and a minute of
// gantry time takes a fraction of a second.
//
// One tick of the world at t (t = now() + tick):
//   1. the clock moves to t;
//   2. the emulator reads the bytes that arrived by t, runs its main loop
//      and motion for the tick and puts its replies on the line;
//   3. the driver reads the bytes that arrived by t, polls, streams its
//      queue and runs its watchdogs at t.
// The driver's blocking calls (connect, home(), unlock(), verify_laser_off(),
// disconnect()) run ticks themselves until they are answered or time out in
// simulated time.
#pragma once

#include <memory>
#include <string>

#include "marangoni/hw/emulator.h"
#include "marangoni/hw/gantry_driver.h"
#include "marangoni/hw/time_source.h"

namespace marangoni::hw {

struct SimulatedGantryOptions {
  Dialect dialect = Dialect::kGrbl;  // kGrbl or kMarlin (kAuto refused)
  EmulatorOptions emulator;          // as for make_grbl_emulator / make_marlin_emulator
  GantryConfig config;               // config.dialect is set from `dialect`
  // 8N1 line speed; 0: 115200 (GRBL), 250000 (Marlin). A byte takes 10/baud s
  // on the line, each way; N bytes sent at once on an idle line arrive
  // N * 10 / baud after they were sent.
  int baud = 0;
  Millis tick{1};  // the step of simulated time (> 0)
};

namespace internal {
struct SerialLink;
}

class SimulatedGantry {
 public:
  // Boots the emulator, connects the driver (greeting, handshake) in
  // simulated time; nullptr with *error.
  static std::unique_ptr<SimulatedGantry> Create(const SimulatedGantryOptions& options,
                                                 std::string* error);
  // Disconnects the driver (laser off, verified, in simulated time): never hangs.
  ~SimulatedGantry();
  SimulatedGantry(const SimulatedGantry&) = delete;
  SimulatedGantry& operator=(const SimulatedGantry&) = delete;

  GantryDriver& driver() { return *driver_; }
  Emulator& emulator() { return *emulator_; }
  const SimulatedTime& clock() const { return clock_; }
  Clock::time_point now() const { return clock_.now(); }
  // Runs the link, the emulator (bytes, motion, replies) and the driver's
  // service (reading, polls, queue, watchdogs) tick by tick until `t` (the
  // last step shorter if `t` is off the tick grid); nothing if t <= now().
  void advance_to(Clock::time_point t);

 private:
  SimulatedGantry() = default;
  // Steps 1-2 of a tick ending at t (the driver services itself).
  void step_world(Clock::time_point t);

  SimulatedGantryOptions options_;
  SimulatedTime clock_;
  std::unique_ptr<internal::SerialLink> link_;
  std::unique_ptr<Emulator> emulator_;
  std::unique_ptr<GantryDriver> driver_;
};

}  // namespace marangoni::hw
