// Byte transports to a gantry controller: POSIX serial ports (termios, raw
// 8N1, 115200 or 250000 baud, the Arduino reset on open) and pseudo-terminals
// for the tests and the emulators (`marangoni gantry --emulate`).
#pragma once

#include <chrono>
#include <memory>
#include <string>
#include <string_view>

namespace marangoni::hw {

using Clock = std::chrono::steady_clock;
using Millis = std::chrono::milliseconds;

class Port {
 public:
  virtual ~Port() = default;
  // Writes every byte (or fails: the port is then lost).
  virtual bool write(std::string_view bytes, std::string* error) = 0;
  // Appends what arrives within `timeout` (returns as soon as some bytes came);
  // false when the port is lost (EOF, EIO: the device went away).
  virtual bool read(std::string* out, Millis timeout, std::string* error) = 0;
  virtual void discard_input() = 0;
  virtual bool lost() const = 0;
  virtual const std::string& name() const = 0;
};

struct SerialOptions {
  int baud = 115200;  // 115200 (GRBL) or 250000 (Marlin/EvoBot); others as termios allows
  // Arduino boards reset when DTR rises on open; the greeting follows. Pulse DTR
  // and drop what the boot loader printed before waiting for the greeting.
  bool reset_on_open = true;
};

// Opens a serial device raw 8N1 without flow control; nullptr with *error.
std::unique_ptr<Port> open_serial(const std::string& path, const SerialOptions& options,
                                  std::string* error);

// A pseudo-terminal pair: the controller side (master, an fd) and the path
// of the device side that a driver opens like a serial port.
struct PseudoTerminal {
  int master = -1;
  std::string device;
};
bool open_pseudo_terminal(PseudoTerminal* pty, std::string* error);
// A Port over an fd the caller owns (closed by the Port).
std::unique_ptr<Port> port_from_fd(int fd, const std::string& name);

}  // namespace marangoni::hw
