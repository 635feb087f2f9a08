// A host that speaks raw bytes to the GRBL emulator on a pseudo-terminal,
// as the recording of the firmware did (tests/emulator_test.cc and, for what
// asserts a duration on the wall clock, tests/emulator_realtime_test.cc).
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "marangoni/hw/emulator.h"
#include "marangoni/hw/port.h"
#include "marangoni/hw/protocol.h"

namespace marangoni::hw::test {

// GRBL's default motion settings ($110 = 500 mm/min, $120 = 10 mm/s^2), as recorded.
inline EmulatorOptions firmware_defaults() {
  EmulatorOptions o;
  o.max_feed = 500.0;
  o.acceleration = 10.0;
  return o;
}

class Session {
 public:
  explicit Session(EmulatorOptions o = firmware_defaults()) {
    std::string error;
    emulator_ = make_grbl_emulator(o, &error);
    EXPECT_TRUE(emulator_) << error;
    SerialOptions so;
    so.reset_on_open = false;
    port_ = open_serial(emulator_->device(), so, &error);
    EXPECT_TRUE(port_) << error;
    welcome = lines(Millis(300));
  }
  // Everything answered within `quiet` of the last byte received.
  std::vector<std::string> lines(Millis quiet = Millis(120)) {
    std::string error;
    auto last = Clock::now();
    while (Clock::now() - last < quiet) {
      std::string bytes;
      if (!port_->read(&bytes, Millis(5), &error)) break;
      if (!bytes.empty()) last = Clock::now();
      buffer_ += bytes;
    }
    std::vector<std::string> out;
    std::size_t at;
    while ((at = buffer_.find("\r\n")) != std::string::npos) {
      if (at > 0) out.push_back(buffer_.substr(0, at));
      buffer_.erase(0, at + 2);
    }
    return out;
  }
  std::vector<std::string> send(const std::string& bytes, Millis quiet = Millis(120)) {
    std::string error;
    EXPECT_TRUE(port_->write(bytes, &error)) << error;
    return lines(quiet);
  }
  GrblStatus status() {
    const auto got = send("?", Millis(60));
    GrblStatus s;
    for (const auto& l : got)
      if (l.front() == '<') {
        EXPECT_TRUE(parse_grbl_status(l, &s)) << l;
      }
    return s;
  }
  // Waits until the state reads `state` (polling as a host does).
  bool wait_state(const std::string& state, Millis timeout = Millis(3000)) {
    const auto end = Clock::now() + timeout;
    while (Clock::now() < end)
      if (status().state == state) return true;
    return false;
  }
  Emulator& emulator() { return *emulator_; }
  std::vector<std::string> welcome;

 private:
  std::unique_ptr<Emulator> emulator_;
  std::unique_ptr<Port> port_;
  std::string buffer_;
};

using Lines = std::vector<std::string>;

}  // namespace marangoni::hw::test
