// GRBL 1.1 (github.com/gnea/grbl/wiki: "Grbl v1.1 Interface", "Jogging",
// "Laser Mode"): character-counting streaming into the 128-byte RX buffer,
// real-time bytes outside it ('?' status, '!' hold, '~' resume, 0x18 reset,
// 0x85 jog cancel), `$J=` jogging, laser mode `$32=1`.
#include <fmt/format.h>

#include <cmath>
#include <cstdlib>
#include <map>

#include "marangoni/hw/gantry_driver.h"
#include "marangoni/hw/protocol.h"

namespace marangoni::hw {
namespace {

constexpr std::size_t kRxBuffer = 128;  // GRBL's serial RX buffer (bytes)
constexpr int kPlannerBlocks = 15;      // its planner (Bf reports the free blocks)

class GrblDriver final : public GantryDriver {
 public:
  GrblDriver(std::unique_ptr<Port> port, const GantryConfig& c)
      : GantryDriver(std::move(port), c, Dialect::kGrbl) {}

 private:
  // ---- streaming -------------------------------------------------------------
  // Character counting: a line goes out only while the bytes of all
  // unacknowledged lines, its own included, fit the RX buffer.
  void queue_line(const std::string& line) {
    queue_.push_back(line + "\n");
    flush_queue();
  }
  void flush_queue() {
    while (!queue_.empty() && in_flight_bytes_ + queue_.front().size() <= kRxBuffer - 1) {
      const std::string line = queue_.front();
      queue_.pop_front();
      if (!write_raw(line)) return;
      in_flight_.push_back(line);
      in_flight_bytes_ += line.size();
      if (in_flight_.size() == 1) oldest_sent_ = Clock::now();
    }
  }
  void acknowledge() {
    if (in_flight_.empty()) return;
    const std::string& line = in_flight_.front();
    in_flight_bytes_ -= line.size();
    if (line.rfind("$J=", 0) == 0) ++jogs_acked_;
    in_flight_.pop_front();
    oldest_sent_ = Clock::now();
  }
  void clear_stream() {
    queue_.clear();
    in_flight_.clear();
    in_flight_bytes_ = 0;
  }
  // Sends a line and waits for its ok (settings, homing): "send and wait".
  bool send_and_wait(std::unique_lock<std::mutex>& lock, const std::string& line, Millis timeout,
                     std::string* error) {
    const int before = acks_;
    const int errors_before = error_replies_;
    queue_line(line);
    if (!wait_for(lock, timeout, [&] { return acks_ > before || error_replies_ > errors_before || port_->lost(); })) {
      *error = fmt::format("'{}': no answer from GRBL within {} ms", line, timeout.count());
      return false;
    }
    if (error_replies_ > errors_before) {
      *error = fmt::format("'{}': GRBL answered {}", line, last_error_);
      return false;
    }
    return !port_->lost();
  }

  // ---- handshake -------------------------------------------------------------
  bool handshake(std::unique_lock<std::mutex>& lock, std::string* error) override {
    settings_.clear();
    if (!send_and_wait(lock, "$$", Millis(1000), error)) return false;
    for (int key : {30, 32, 10})
      if (!settings_.count(key)) {
        *error = fmt::format("GRBL's $$ did not list ${} (is this GRBL 1.1?)", key);
        return false;
      }
    config_.spindle_max = settings_[30];
    const bool spindle_laser = config_.laser == LaserCommand::kSpindleDynamic ||
                               config_.laser == LaserCommand::kSpindleConstant;
    if (!spindle_laser) {
      *error = "GRBL drives the laser on its spindle output: laser must be M4 (dynamic) or M3 (constant)";
      return false;
    }
    if (settings_[32] != 1.0 && !send_and_wait(lock, "$32=1", Millis(1000), error)) return false;
    // Status reports with the machine position and the buffer state (MPos, Bf).
    if (settings_[10] != 3.0 && !send_and_wait(lock, "$10=3", Millis(1000), error)) return false;
    if (!send_and_wait(lock, "G21 G90", Millis(1000), error)) return false;
    if (!send_and_wait(lock, "M5", Millis(1000), error)) return false;
    in_handshake_ = false;
    return true;
  }

  // ---- replies ---------------------------------------------------------------
  void on_line(const std::string& line) override {
    mark_reply();
    if (line == "ok") {
      ++acks_;
      acknowledge();
      return;
    }
    if (line.rfind("error:", 0) == 0) {
      ++error_replies_;
      last_error_ = line + " (" + grbl_error_text(std::atoi(line.c_str() + 6)) + ")";
      acknowledge();
      status_.alarm = last_error_;
      if (!in_handshake_) record_fault("GRBL " + last_error_);
      return;
    }
    if (line.rfind("ALARM:", 0) == 0) {
      status_.alarm = line + " (" + grbl_alarm_text(std::atoi(line.c_str() + 6)) + ")";
      status_.state = "Alarm";
      record_fault("GRBL " + status_.alarm);
      return;
    }
    if (line.rfind("Grbl ", 0) == 0) {  // the welcome: the controller was reset
      clear_stream();
      jogs_sent_ = jogs_acked_ = 0;
      if (started_) record_fault("GRBL reset (welcome message mid-session)");
      started_ = true;
      return;
    }
    if (line.front() == '$' && line.find('=') != std::string::npos) {
      settings_[std::atoi(line.c_str() + 1)] = std::atof(line.c_str() + line.find('=') + 1);
      return;
    }
    if (line.front() == '<') {
      GrblStatus s;
      if (!parse_grbl_status(line, &s)) return;
      awaiting_reply_ = false;
      status_.state = s.state;
      status_.position = from_controller(
          {s.machine[axis_index(config_.axes.x)], s.machine[axis_index(config_.axes.y)]});
      status_.at = Clock::now();
      status_.planner_free = s.planner_free;
      status_.rx_free = s.rx_free;
      planner_used_ = s.planner_free >= 0 ? kPlannerBlocks - s.planner_free : planner_used_;
      return;
    }
    // [MSG:...], [GC:...] and the like: logged only.
  }

  // ---- commands --------------------------------------------------------------
  void poll_status() override {
    if (!awaiting_reply_) {
      awaiting_reply_ = true;
      awaiting_since_ = Clock::now();
    }
    write_raw("?");
  }
  void send_target(const Vec2& mm) override {
    target_ = mm;
    have_target_ = true;
    if (halted_after_hold_) {
      // After a fault's hold: drop what was queued in the planner, then resume.
      write_raw("\x85");
      write_raw("~");
      halted_after_hold_ = false;
    }
    service_queue();
  }
  void service_queue() override {
    flush_queue();
    if (!in_flight_.empty() && Clock::now() - oldest_sent_ > config_.response_timeout * 4 &&
        !halted_) {
      record_fault(fmt::format("GRBL did not acknowledge '{}' within {} ms", trim(in_flight_.front()),
                               (config_.response_timeout * 4).count()));
      return;
    }
    if (halted_) {
      // Until a new target: repeat the feed hold (one real-time byte, harmless
      // in Hold) in case a corrupted link lost the first one.
      if (Clock::now() - last_hold_ > Millis(50)) {
        write_raw("!");
        last_hold_ = Clock::now();
      }
      return;
    }
    if (!have_target_) return;
    if ((target_ - sent_target_).norm() < 1e-4 && jog_sent_once_) return;  // 0.1 um: nothing new
    const int queued = planner_used_ + int(jogs_sent_ - jogs_acked_);
    if (config_.retarget == Retarget::kStream) {
      // At most two jog blocks ahead: GRBL blends consecutive jogs without stopping.
      if (queued >= 2) return;
    } else {
      // Cancel the running jog, then jog anew once GRBL is idle.
      if (queued > 0 || status_.state == "Jog") {
        if (!cancel_sent_) {
          write_raw("\x85");
          cancel_sent_ = true;
        }
        return;
      }
      cancel_sent_ = false;
    }
    queue_line(fmt::format("$J=G90 G21 {}{:.3f} {}{:.3f} F{:.0f}", config_.axes.x, target_.x(),
                           config_.axes.y, target_.y(), feed_));
    ++jogs_sent_;
    sent_target_ = target_;
    jog_sent_once_ = true;
  }
  void send_laser(double fraction) override {
    const char* m = config_.laser == LaserCommand::kSpindleConstant ? "M3" : "M4";
    queue_line(fmt::format("{} S{:.0f}", m, fraction * config_.spindle_max));
  }
  void send_laser_off() override { queue_line("M5"); }
  bool drained() const override { return queue_.empty() && in_flight_.empty(); }
  void send_hold() override {
    write_raw("!");  // feed hold: in laser mode the laser goes dark at once
    last_hold_ = Clock::now();
    halted_after_hold_ = true;
  }
  void send_emergency() override {
    write_raw("\x18");  // soft reset: motion and laser stop, GRBL prints its welcome
    clear_stream();
  }
  bool send_home(std::unique_lock<std::mutex>& lock, std::string* error) override {
    return send_and_wait(lock, "$H", Millis(60000), error);
  }

  static std::string trim(std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.pop_back();
    return s;
  }

  std::deque<std::string> queue_, in_flight_;
  std::size_t in_flight_bytes_ = 0;
  Clock::time_point oldest_sent_{}, last_hold_{};
  int acks_ = 0, error_replies_ = 0;
  std::string last_error_;
  std::map<int, double> settings_;
  bool started_ = false, in_handshake_ = true;
  Vec2 target_ = Vec2::Zero(), sent_target_ = Vec2::Zero();
  bool have_target_ = false, jog_sent_once_ = false, cancel_sent_ = false, halted_after_hold_ = false;
  long jogs_sent_ = 0, jogs_acked_ = 0;
  int planner_used_ = 0;
};

}  // namespace

std::unique_ptr<GantryDriver> make_grbl_driver(std::unique_ptr<Port> port, const GantryConfig& c) {
  return std::unique_ptr<GantryDriver>(new GrblDriver(std::move(port), c));
}

}  // namespace marangoni::hw
