// Marlin 1.0 as the EvoBot runs it (DESIGN.md "Hardware"; reprap.org/wiki/G-code,
// the printcore host protocol): numbered, checksummed lines "N<n> <cmd>*<xor>",
// one in flight at a time; "ok" per line; "Resend: N" (after "Error:checksum
// mismatch" or "Error:Line Number is not Last Line Number+1") rewinds to N;
// "echo:busy: processing" keeps a long command alive; M110 resets the numbering;
// M114's Count fields give the position; the laser sits on a tool output.
#include <fmt/format.h>

#include <map>

#include "marangoni/hw/gantry_driver.h"
#include "marangoni/hw/protocol.h"

namespace marangoni::hw {
namespace {

int axis_index(char a) { return a == 'X' ? 0 : a == 'Y' ? 1 : 2; }

class MarlinDriver final : public GantryDriver {
 public:
  MarlinDriver(std::unique_ptr<Port> port, const GantryConfig& c)
      : GantryDriver(std::move(port), c, Dialect::kMarlin) {}

 private:
  void queue_command(const std::string& command) {
    queue_.push_back(command);
    send_next();
  }
  // One numbered line in flight (the printcore discipline): the next goes once "ok" came.
  void send_next() {
    if (in_flight_ || queue_.empty() || halted_hard_) return;
    const std::string command = queue_.front();
    queue_.pop_front();
    const long n = ++line_number_;
    history_[n] = command;
    if (history_.size() > 64) history_.erase(history_.begin());
    write_line(n, command);
  }
  void write_line(long n, const std::string& command) {
    in_flight_ = true;
    in_flight_command_ = command;
    sent_at_ = Clock::now();
    write_raw(marlin_line(n, command) + "\n");
  }

  bool send_and_wait(std::unique_lock<std::mutex>& lock, const std::string& command, Millis timeout,
                     std::string* error) {
    const long before = acks_;
    queue_command(command);
    // "echo:busy" keepalives extend the wait: wait in slices while they come.
    while (true) {
      const auto slice_start = last_reply_;
      if (wait_for(lock, timeout, [&] { return acks_ > before && queue_.empty() && !in_flight_; }))
        return !port_->lost();
      if (port_->lost() || last_reply_ == slice_start) {
        *error = fmt::format("'{}': no answer from Marlin within {} ms", command, timeout.count());
        return false;
      }
    }
  }

  bool handshake(std::unique_lock<std::mutex>& lock, std::string* error) override {
    if (config_.laser == LaserCommand::kSpindleDynamic || config_.laser == LaserCommand::kSpindleConstant) {
      *error = "Marlin drives the laser on a tool output: laser must be m42 or m286";
      return false;
    }
    // M110 N0 sets the next line number to 1; it is sent as line 0 itself.
    line_number_ = -1;
    if (!send_and_wait(lock, "M110 N0", Millis(1000), error)) return false;
    if (!send_and_wait(lock, "G21", Millis(1000), error)) return false;
    if (!send_and_wait(lock, "G90", Millis(1000), error)) return false;
    send_laser_off();
    if (!send_and_wait(lock, "M114", Millis(1000), error)) return false;
    in_handshake_ = false;
    return true;
  }

  void on_line(const std::string& line) override {
    mark_reply();
    if (line.rfind("ok", 0) == 0) {
      ++acks_;
      in_flight_ = false;
      if (resend_from_ > 0) {
        // Rewind: resend from the asked line on, in order.
        for (long n = line_number_; n >= resend_from_; --n)
          if (history_.count(n)) queue_.push_front(history_[n]);
        line_number_ = resend_from_ - 1;
        resend_from_ = -1;
        ++resends_;
      }
      send_next();
      return;
    }
    if (const long n = parse_marlin_resend(line); n >= 0) {
      resend_from_ = n;
      return;
    }
    if (line.rfind("echo:busy", 0) == 0) return;  // keepalive: mark_reply above
    if (line.rfind("Error:", 0) == 0 || line.rfind("!!", 0) == 0) {
      if (line.find("checksum") != std::string::npos || line.find("Line Number") != std::string::npos ||
          line.find("No Line Number") != std::string::npos)
        return;  // a Resend follows
      status_.alarm = line;
      if (line.find("halted") != std::string::npos || line.find("kill") != std::string::npos) {
        halted_hard_ = true;
        record_fault("Marlin halted: " + line);
      } else if (!in_handshake_) {
        record_fault("Marlin " + line);
      }
      return;
    }
    if (line.rfind("start", 0) == 0) {  // the board rebooted
      queue_.clear();
      in_flight_ = false;
      if (!in_handshake_) record_fault("Marlin restarted (\"start\" mid-session)");
      return;
    }
    Eigen::Vector3d count;
    if (parse_marlin_m114(line, &count)) {
      awaiting_reply_ = false;
      const Vec2 mm(count[axis_index(config_.axes.x)], count[axis_index(config_.axes.y)]);
      status_.position = from_controller(mm);
      status_.at = Clock::now();
      status_.state = moving_ ? "Busy" : "Idle";
    }
  }

  void poll_status() override {
    if (in_flight_ || !queue_.empty()) return;  // M114 waits its turn in the line stream
    if (!awaiting_reply_) {
      awaiting_reply_ = true;
      awaiting_since_ = Clock::now();
    }
    queue_command("M114");
  }
  void service_queue() override {
    // A line is answered at once ("ok"), or kept alive by "echo:busy" (homing,
    // M400): silence beyond the response timeout is a fault. Homing gets longer.
    const Millis limit = long_command_ ? Millis(5000) : config_.response_timeout;
    if (in_flight_ && Clock::now() - sent_at_ > limit && !halted_ && Clock::now() - last_reply_ > limit) {
      record_fault(fmt::format("Marlin did not acknowledge '{}' within {} ms", in_flight_command_,
                               limit.count()));
      return;
    }
    if (have_target_ && !in_flight_ && queue_.empty() && !halted_) {
      if ((target_ - sent_target_).norm() >= 1e-4 || !sent_once_) {
        queue_command(fmt::format("G1 {}{:.3f} {}{:.3f} F{:.0f}", config_.axes.x, target_.x(), config_.axes.y,
                                  target_.y(), config_.feed));
        sent_target_ = target_;
        sent_once_ = true;
        moving_ = true;
      }
    }
    send_next();
  }
  void send_target(const Vec2& mm) override {
    target_ = mm;
    have_target_ = true;
    service_queue();
  }
  void send_laser(double fraction) override {
    if (config_.laser == LaserCommand::kM286)
      queue_command(fmt::format("M286 D{} V{}", config_.laser_pin, fraction > 0.0 ? 1 : 0));
    else
      queue_command(fmt::format("M42 P{} S{:.0f}", config_.laser_pin, 255.0 * fraction));
  }
  void send_laser_off() override {
    // Ahead of anything queued: the off command goes next.
    queue_.push_front(config_.laser == LaserCommand::kM286 ? fmt::format("M286 D{} V0", config_.laser_pin)
                                                           : fmt::format("M42 P{} S0", config_.laser_pin));
    if (in_flight_ && Clock::now() - sent_at_ > config_.response_timeout) {
      // The controller does not answer: write the off line now, out of turn.
      const long n = ++line_number_;
      history_[n] = queue_.front();
      write_raw(marlin_line(n, queue_.front()) + "\n");
      queue_.pop_front();
      return;
    }
    send_next();
  }
  void send_hold() override { have_target_ = false; }  // no new moves until a target arrives
  void send_emergency() override {
    write_raw(marlin_line(++line_number_, "M112") + "\n");  // kill(): Marlin halts
    halted_hard_ = true;
  }
  bool send_home(std::unique_lock<std::mutex>& lock, std::string* error) override {
    long_command_ = true;
    const bool ok = send_and_wait(lock, "G28", Millis(5000), error);
    long_command_ = false;
    return ok;
  }

  std::deque<std::string> queue_;
  std::map<long, std::string> history_;
  long line_number_ = 0, resend_from_ = -1, acks_ = 0, resends_ = 0;
  bool in_flight_ = false, in_handshake_ = true, halted_hard_ = false, long_command_ = false;
  std::string in_flight_command_;
  Clock::time_point sent_at_{};
  Vec2 target_ = Vec2::Zero(), sent_target_ = Vec2::Zero();
  bool have_target_ = false, sent_once_ = false, moving_ = false;
};

}  // namespace

std::unique_ptr<GantryDriver> make_marlin_driver(std::unique_ptr<Port> port, const GantryConfig& c) {
  return std::unique_ptr<GantryDriver>(new MarlinDriver(std::move(port), c));
}

}  // namespace marangoni::hw
