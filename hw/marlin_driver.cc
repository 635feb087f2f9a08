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
  ~MarlinDriver() override { disconnect(); }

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
    in_flight_numbers_.push_back(n);
    in_flight_command_ = command;
    sent_at_ = now();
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
    level_ = 0;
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
      if (!in_flight_numbers_.empty()) {
        const long n = in_flight_numbers_.front();
        in_flight_numbers_.pop_front();
        // The ok after a Resend answers a line Marlin rejected: not executed.
        if (resend_from_ < 0 && n == off_line_) off_acked_ = true;
      }
      if (resend_from_ > 0) {
        // Marlin executed everything before the asked line and discards every
        // line after it (each with its own Resend): nothing is in flight any
        // more. Rewind once: resend from the asked line on, in order. (A
        // corrupted newline merges two lines into one answer: counting the
        // answers would wait for an ok that never comes.)
        outstanding_ = 0;
        in_flight_numbers_.clear();
        if (resend_from_ <= line_number_) {
          for (long n = line_number_; n >= resend_from_; --n) {
            if (!history_.count(n)) continue;
            const std::string& c = history_[n];
            // Halted: never replay a move or a laser-on line that Marlin had not executed.
            const bool off = c.rfind("M42", 0) == 0 ? c.find(" S0") != std::string::npos
                                                    : c.rfind("M286", 0) == 0 && c.find(" V0") != std::string::npos;
            if (halted_ && (c.rfind("G", 0) == 0 || ((c.rfind("M42", 0) == 0 || c.rfind("M286", 0) == 0) && !off)))
              continue;
            queue_.push_front(c);
          }
          line_number_ = resend_from_ - 1;
        }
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
      if (line.find("hecksum") != std::string::npos || line.find("Line Number") != std::string::npos ||
          line.find("No Line Number") != std::string::npos)
        return;  // a Resend follows
      status_.alarm = line;
      if (line.find("halted") != std::string::npos || line.find("kill") != std::string::npos) {
        // kill() (Marlin_main.cpp) disables heaters and steppers and loops
        // until reset: it ignores every line, and M42/M286 outputs keep their state.
        halted_hard_ = true;
        lit_at_kill_ = !off_acked_ || laser_lit_;
        status_.state = "Halted";
        record_fault("kill", lit_at_kill_ ? "Marlin halted (" + line + "); kill() leaves M42/M286 outputs as they "
                                            "were and ignores every command: the laser may still be on, cut its power"
                                          : "Marlin halted (" + line + ") with the laser off (acknowledged before)",
                     /*command_off=*/false);
      } else if (!in_handshake_) {
        record_fault("error", "Marlin " + line);
      }
      return;
    }
    if (line.rfind("start", 0) == 0) {  // the board rebooted: it expects line 1 next, outputs low
      queue_.clear();
      history_.clear();
      line_number_ = 0;
      resend_from_ = -1;
      outstanding_ = 0;
      in_flight_numbers_.clear();
      laser_lit_ = false;  // a reboot resets the outputs
      off_acked_ = true;
      if (!in_handshake_) record_fault("restart", "Marlin restarted (\"start\" mid-session)");
      return;
    }
    Eigen::Vector3d count;
    if (parse_marlin_m114(line, &count)) {
      awaiting_reply_ = false;
      const Vec2 mm(count[axis_index(config_.axes.x)], count[axis_index(config_.axes.y)]);
      last_mm_ = mm;
      if ((mm - sent_target_).norm() < 0.008) moving_ = false;  // arrived (M114 prints 0.01 mm)
      status_.position = from_controller(mm);
      status_.at = now();
      status_.state = moving_ ? "Busy" : "Idle";
    }
  }

  void poll_status() override {
    if (outstanding_ > 0 || !queue_.empty()) return;  // M114 waits its turn in the line stream
    if (!awaiting_reply_) {
      awaiting_reply_ = true;
      awaiting_since_ = now();
    }
    queue_command("M114");
  }
  void service_queue() override {
    // A line is answered at once ("ok"), or kept alive by "echo:busy" (homing,
    // M400): silence beyond the response timeout is a fault. Homing gets longer.
    const Millis limit = long_command_ ? Millis(5000) : config_.response_timeout;
    if (outstanding_ > 0 && now() - sent_at_ > limit && !halted_ && now() - last_reply_ > limit) {
      record_fault("no ack", fmt::format("Marlin did not acknowledge '{}' within {} ms", in_flight_command_,
                               limit.count()));
      return;
    }
    // A new move only once the last one is (nearly) done: Marlin has no jog
    // cancel, and a planner full of moves would also delay the laser-off
    // line behind them. "Done": M114 within 0.5 mm of it, or its travel time
    // at the feed (plus 20 ms) elapsed.
    const bool last_done = !sent_once_ || (last_mm_ - sent_target_).norm() < 0.5 || now() >= move_done_at_;
    if (have_target_ && outstanding_ == 0 && queue_.empty() && !halted_ && last_done) {
      if ((target_ - sent_target_).norm() >= 1e-4 || !sent_once_) {
        queue_command(fmt::format("G1 {}{:.3f} {}{:.3f} F{:.0f}", config_.axes.x, target_.x(), config_.axes.y,
                                  target_.y(), feed_));
        const double travel = (target_ - (sent_once_ ? sent_target_ : last_mm_)).norm();  // mm
        move_done_at_ = now() + Millis(20 + long(60000.0 * travel / feed_));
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
  // M42/M286 act when Marlin parses them (not in step with the planner): a
  // power is sent once per change.
  void request_laser(double fraction) override {
    const int level = config_.laser == LaserCommand::kM286 ? (fraction > 0.0 ? 1 : 0)
                                                           : int(std::lround(255.0 * std::clamp(fraction, 0.0, 1.0)));
    if (level == level_ && !in_handshake_) return;
    level_ = level;
    if (level == 0) return send_laser_off();
    std::erase_if(queue_, [](const std::string& c) { return c.rfind("M286", 0) == 0 || c.rfind("M42", 0) == 0; });
    laser_lit_ = true;
    off_acked_ = false;
    if (config_.laser == LaserCommand::kM286)
      queue_command(fmt::format("M286 D{} V1", config_.laser_pin));
    else
      queue_command(fmt::format("M42 P{} S{}", config_.laser_pin, level));
  }
  bool send_fault_stop() override {
    if (halted_hard_) return false;  // kill(): nothing is read any more
    level_ = 0;
    send_laser_off();
    have_target_ = false;  // no new moves until recovered
    return true;
  }
  LaserOffCheck check_laser_off(std::unique_lock<std::mutex>& lock, Millis timeout) override {
    LaserOffCheck c;
    if (halted_hard_) {
      c.verified = !lit_at_kill_;
      c.evidence = lit_at_kill_ ? "Marlin is halted by kill() with the laser commanded on: its output keeps its state"
                                : "the laser-off line was acknowledged before Marlin halted";
      return c;
    }
    if (port_->lost()) {
      c.evidence = "the port is lost: the controller cannot be asked";
      return c;
    }
    wait_for(lock, timeout, [&] { return port_->lost() || halted_hard_ || (level_ == 0 && off_acked_); });
    c.verified = level_ == 0 && off_acked_ && !halted_hard_;
    c.evidence = c.verified ? fmt::format("Marlin acknowledged the laser-off line {} (Marlin 1.0 cannot report "
                                          "an output's state; M42/M286 act when parsed)", off_line_)
                            : fmt::format("Marlin did not acknowledge the laser-off line within {} ms", timeout.count());
    return c;
  }
  bool send_unlock(std::unique_lock<std::mutex>&, std::string* error) override {
    if (halted_hard_) {
      *error = "Marlin is halted by kill() (M112 or a firmware error): only a reboot recovers it; reconnect (the board "
               "resets when the port opens)";
      return false;
    }
    clear_halt();
    return true;
  }
  void send_laser_off() {
    // Now, ahead of anything queued, even with a line in flight (Marlin buffers 4).
    const std::string off = config_.laser == LaserCommand::kM286 ? fmt::format("M286 D{} V0", config_.laser_pin)
                                                                 : fmt::format("M42 P{} S0", config_.laser_pin);
    // A laser command still queued would overtake this one: drop them all.
    std::erase_if(queue_, [](const std::string& c) { return c.rfind("M286", 0) == 0 || c.rfind("M42", 0) == 0; });
    laser_lit_ = false;
    off_acked_ = false;
    if (outstanding_ >= 3 || halted_hard_) {
      queue_.push_front(off);
      return;
    }
    const long n = ++line_number_;
    history_[n] = off;
    off_line_ = n;
    write_line(n, off);
  }
  bool drained() const override { return outstanding_ == 0 && queue_.empty(); }
  void send_emergency() override {
    // kill() leaves M42/M286 outputs as they are: the laser-off line goes first.
    if (halted_hard_) return;
    level_ = 0;
    send_laser_off();
    write_raw(marlin_line(++line_number_, "M112") + "\n");
  }
  bool send_home(std::unique_lock<std::mutex>& lock, std::string* error) override {
    long_command_ = true;
    const bool ok = send_and_wait(lock, "G28", Millis(5000), error);
    long_command_ = false;
    return ok;
  }

  std::deque<std::string> queue_;
  std::deque<long> in_flight_numbers_;
  long off_line_ = -1;
  bool off_acked_ = true, laser_lit_ = false, lit_at_kill_ = false;
  int level_ = -1;  // the laser output last commanded (M42 0..255, M286 0/1)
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
