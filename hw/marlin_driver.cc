// Marlin 1.0 as the EvoBot runs it (DESIGN.md "Hardware"; reprap.org/wiki/G-code,
// the printcore host protocol): numbered, checksummed lines "N<n> <cmd>*<xor>",
// one in flight at a time; "ok" per line; "Resend: N" (after "Error:checksum
// mismatch" or "Error:Line Number is not Last Line Number+1") rewinds to N;
// "echo:busy: processing" keeps a long command alive; M110 resets the numbering;
// M114's Count fields give the position; the laser sits on a tool output.
#include <fmt/format.h>

#include <algorithm>
#include <map>

#include "marangoni/hw/gantry_driver.h"
#include "marangoni/hw/protocol.h"

namespace marangoni::hw {
namespace {

class MarlinDriver final : public GantryDriver {
 public:
  MarlinDriver(std::unique_ptr<Port> port, const GantryConfig& c)
      : GantryDriver(std::move(port), c, Dialect::kMarlin) {}

 private:
  void queue_command(const std::string& command) {
    queue_.push_back(command);
    send_next();
  }
  // One numbered line in flight (the printcore discipline): the next goes once
  // "ok" came. Only the laser-off line may overtake (Marlin buffers 4 lines).
  void send_next() {
    if (outstanding_ > 0 || queue_.empty() || halted_hard_) return;
    const std::string command = queue_.front();
    queue_.pop_front();
    const long n = ++line_number_;
    history_[n] = command;
    if (history_.size() > 64) history_.erase(history_.begin());
    write_line(n, command);
  }
  void write_line(long n, const std::string& command) {
    ++outstanding_;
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
      if (wait_for(lock, timeout, [&] { return acks_ > before && queue_.empty() && outstanding_ == 0; }))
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
      outstanding_ = std::max(0, outstanding_ - 1);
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
      outstanding_ = 0;
      if (!in_handshake_) record_fault("Marlin restarted (\"start\" mid-session)");
      return;
    }
    Eigen::Vector3d count;
    if (parse_marlin_m114(line, &count)) {
      awaiting_reply_ = false;
      const Vec2 mm(count[axis_index(config_.axes.x)], count[axis_index(config_.axes.y)]);
      last_mm_ = mm;
      if ((mm - sent_target_).norm() < 0.008) moving_ = false;  // arrived (M114 prints 0.01 mm)
      status_.position = from_controller(mm);
      status_.at = Clock::now();
      status_.state = moving_ ? "Busy" : "Idle";
    }
  }

  void poll_status() override {
    if (outstanding_ > 0 || !queue_.empty()) return;  // M114 waits its turn in the line stream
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
    if (outstanding_ > 0 && Clock::now() - sent_at_ > limit && !halted_ && Clock::now() - last_reply_ > limit) {
      record_fault(fmt::format("Marlin did not acknowledge '{}' within {} ms", in_flight_command_,
                               limit.count()));
      return;
    }
    // A new move only once the last one is (nearly) done: Marlin has no jog
    // cancel, and a planner full of moves would also delay the laser-off
    // line behind them. "Done": M114 within 0.5 mm of it, or its travel time
    // at the feed (plus 20 ms) elapsed.
    const bool last_done = !sent_once_ || (last_mm_ - sent_target_).norm() < 0.5 || Clock::now() >= move_done_at_;
    if (have_target_ && outstanding_ == 0 && queue_.empty() && !halted_ && last_done) {
      if ((target_ - sent_target_).norm() >= 1e-4 || !sent_once_) {
        queue_command(fmt::format("G1 {}{:.3f} {}{:.3f} F{:.0f}", config_.axes.x, target_.x(), config_.axes.y,
                                  target_.y(), feed_));
        const double travel = (target_ - (sent_once_ ? sent_target_ : last_mm_)).norm();  // mm
        move_done_at_ = Clock::now() + Millis(20 + long(60000.0 * travel / feed_));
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
    // Now, ahead of anything queued, even with a line in flight (Marlin buffers 4).
    const std::string off = config_.laser == LaserCommand::kM286 ? fmt::format("M286 D{} V0", config_.laser_pin)
                                                                 : fmt::format("M42 P{} S0", config_.laser_pin);
    // A laser command still queued would overtake this one: drop them all.
    std::erase_if(queue_, [](const std::string& c) { return c.rfind("M286", 0) == 0 || c.rfind("M42", 0) == 0; });
    if (outstanding_ >= 3 || halted_hard_) {
      queue_.push_front(off);
      return;
    }
    const long n = ++line_number_;
    history_[n] = off;
    write_line(n, off);
  }
  bool drained() const override { return outstanding_ == 0 && queue_.empty(); }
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
  int outstanding_ = 0;  // lines sent and not yet answered
  bool in_handshake_ = true, halted_hard_ = false, long_command_ = false;
  std::string in_flight_command_;
  Clock::time_point sent_at_{};
  Vec2 target_ = Vec2::Zero(), sent_target_ = Vec2::Zero(), last_mm_ = Vec2::Zero();
  Clock::time_point move_done_at_{};
  bool have_target_ = false, sent_once_ = false, moving_ = false;
};

}  // namespace

std::unique_ptr<GantryDriver> make_marlin_driver(std::unique_ptr<Port> port, const GantryConfig& c) {
  return std::unique_ptr<GantryDriver>(new MarlinDriver(std::move(port), c));
}

}  // namespace marangoni::hw
