// The in-memory serial line of a SimulatedGantry (private to marangoni_hw):
// what the pty and the UART are in wall-clock mode, in simulated time.
#pragma once

#include <deque>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "marangoni/hw/emulator.h"
#include "marangoni/hw/time_source.h"

namespace marangoni::hw::internal {

// One direction of an 8N1 line at `baud`: a byte is 10 bits (start, 8 data,
// stop), so it takes 10/baud s. Bytes leave in order (a FIFO): byte k of a
// burst that found the wire idle at t0 arrives at
//   t0 + k * 10 / baud                                      (k = 1, 2, ...)
// computed from k, not summed, so that N bytes take N * 10 / baud to the
// nanosecond however long the burst.
class SerialWire {
 public:
  explicit SerialWire(int baud) : baud_(baud) {}
  void send(std::string_view bytes, Clock::time_point now);
  // Appends the bytes that have arrived by `now`.
  void receive(Clock::time_point now, std::string* out);
  void clear() { transit_.clear(); }
  int baud() const { return baud_; }

 private:
  int baud_;
  Clock::time_point burst_start_{}, free_at_{};  // the current burst; when its last byte arrives
  long long burst_bytes_ = 0;
  std::deque<std::pair<Clock::time_point, char>> transit_;  // (arrival, byte)
};

struct SerialLink {
  explicit SerialLink(int baud) : to_device(baud), to_host(baud) {}
  SerialWire to_device, to_host;
  bool host_open = false;      // a Port is open on the host end (the board resets on open)
  bool device_closed = false;  // the device went away (kDisconnect, Emulator::stop())
};

// What an emulator runs on in simulated time: the device end of `link`, the
// clock; no thread, no pty (SimulatedGantry steps it).
struct SimulatedDevice {
  SerialLink* link = nullptr;
  const TimeSource* clock = nullptr;
};

std::unique_ptr<Emulator> make_simulated_grbl_emulator(const EmulatorOptions& options,
                                                       const SimulatedDevice& device);
std::unique_ptr<Emulator> make_simulated_marlin_emulator(const EmulatorOptions& options,
                                                         const SimulatedDevice& device);

}  // namespace marangoni::hw::internal
