// GRBL 1.1 (gnea/grbl wiki: "Grbl v1.1 Interface", "Jogging", "Laser Mode";
// the firmware's own source for what the wiki leaves out): character-counting
// streaming into the 128-byte RX buffer, real-time bytes outside it ('?'
// status, 0x18 reset, 0x85 jog cancel), `$J=` jogging, laser mode `$32=1`.
//
// What the firmware accepts, and so what this driver sends:
//   - Every G-code line is refused with error:9 in Jog and in Alarm
//     (protocol_main_loop). The driver sends G-code only when no jog is in
//     flight: every $J= it sent was acknowledged and a status report that GRBL
//     wrote after that ok reads Idle with an empty planner.
//   - The laser: jogs carry the parser's spindle state and speed into their
//     planner blocks (gc_execute_line, jog_execute), so the laser power is set
//     by a G-code line between jogs and then rides along with them. The line
//     is "G1 F<feed> M3 S<s>" (constant, the default for `gantry run` and `laser`):
//     G1 without axis words moves nothing (but needs a feed rate: error:22
//     without one, as the real firmware answered), and puts the parser in a motion
//     mode where laser mode lets M3 light the laser while still (GRBL powers
//     up in G0, where it stays dark). "G1 F<feed> M4 S<s>" for dynamic power (dark
//     while still). "M5" for off. A power change waits until the jog in
//     flight has ended; the next jog follows at once.
//   - The normal laser-off in a jog: 0x85 (jog cancel; the laser stays lit
//     while it decelerates, ~v^2/2a), then M5 once Idle.
//   - A fault's laser-off: 0x18 (soft reset). mc_reset() stops the spindle
//     at once in every state; GRBL answers ALARM:3 if it was moving (then
//     Alarm until $X), waits 500 ms and prints its welcome. These answers are
//     expected and are no new faults. Nothing else is sent but status polls
//     until unlock() ($X) or home().
//   - $J= is refused with error:8 outside Idle and Jog. A jog planned just
//     after the stepper ran dry but before GRBL noticed is run as a cycle
//     (Run), and the next $J= then gets error:8 (gnea/grbl#536); or it is
//     stranded in the segment buffer (Idle at the previous target, planner
//     empty: seen on the real firmware). Both are counted and absorbed: the
//     target is jogged again once GRBL reads Idle (a held target by a one-step
//     wake jog). Only 20 in a row are a fault. Idle *between* two targets is a
//     feed hold or jog cancel from outside: a fault.
//   - Jogs are in machine coordinates (G53), as MPos is.
//   - A feed hold from outside (Hold:0/1): a fault (the firmware processes no
//     line in Hold).
//   - EEPROM: $32=1 (laser mode) and $10=3 (MPos and buffer state in the
//     status report) are written when they differ, and not restored.
#include <fmt/format.h>

#include <cmath>
#include <functional>
#include <cstdlib>
#include <algorithm>
#include <map>
#include <optional>

#include "marangoni/hw/gantry_driver.h"
#include "marangoni/hw/protocol.h"

namespace marangoni::hw {
namespace {

constexpr std::size_t kRxBuffer = 128;  // GRBL's serial RX buffer (bytes; 127 usable)
constexpr int kPlannerBlocks = 15;      // its planner (Bf reports the free blocks)
constexpr int kMaxEdgeErrors = 20;      // error:8 on $J= in a row before it is a fault

class GrblDriver final : public GantryDriver {
 public:
  GrblDriver(std::unique_ptr<Port> port, const GantryConfig& c)
      : GantryDriver(std::move(port), c, Dialect::kGrbl) {}
  ~GrblDriver() override { disconnect(); }

 private:
  struct Line {
    std::string text;  // with the newline
    long id = 0;
    bool jog = false;
    bool waited = false;  // by send_and_wait: its error goes to the caller, not to a fault
  };

  // ---- streaming -------------------------------------------------------------
  // Character counting: a line goes out only while the bytes of all
  // unacknowledged lines, its own included, fit the RX buffer.
  long queue_line(const std::string& text, bool waited = false) {
    Line l{text + "\n", ++next_id_, text.rfind("$J=", 0) == 0, waited};
    queue_.push_back(l);
    flush_queue();
    return l.id;
  }
  void flush_queue() {
    while (!queue_.empty() && in_flight_bytes_ + queue_.front().text.size() <= kRxBuffer - 1) {
      const Line l = queue_.front();
      queue_.pop_front();
      if (!write_raw(l.text)) return;
      in_flight_.push_back(l);
      in_flight_bytes_ += l.text.size();
      if (in_flight_.size() == 1) oldest_sent_ = now();
    }
  }
  // The answer (ok or error:N) of the oldest line in flight.
  Line acknowledge(const std::string& answer) {
    if (in_flight_.empty()) return {};
    Line l = in_flight_.front();
    in_flight_.pop_front();
    in_flight_bytes_ -= l.text.size();
    oldest_sent_ = now();
    answers_[l.id] = answer;
    if (answers_.size() > 64) answers_.erase(answers_.begin());
    if (l.jog) {
      if (answer == "ok") edge_errors_ = 0;
      --jogs_unacked_;
      report_since_jog_ = false;
    }
    return l;
  }
  void clear_stream() {
    queue_.clear();
    in_flight_.clear();
    in_flight_bytes_ = 0;
    jogs_unacked_ = 0;
    jog_sent_once_ = false;  // GRBL flushed its planner: no jog target to arrive at
    jog_pending_ = false;
    strand_ = false;
  }
  void forget_jogs() {
    jog_sent_once_ = jog_pending_ = strand_ = have_target_ = false;
    recent_targets_.clear();
  }
  // Sends a line and waits for its own answer (settings, homing, unlock).
  bool send_and_wait(std::unique_lock<std::mutex>& lock, const std::string& line, Millis timeout,
                     std::string* error) {
    const long id = queue_line(line, true);
    const long events_before = fault_events_;
    // A fault (an ALARM during $H: ALARM:9 without switches, then the $H's
    // ok) clears the stream: no answer, or not the one that counts.
    const bool fault = !wait_for(lock, timeout, [&] {
      return answers_.count(id) || port_->lost() || fault_events_ > events_before || !pending(id);
    }) ? false : fault_events_ > events_before && !port_->lost();
    if (!fault && !answers_.count(id) && !port_->lost() && !pending(id)) {
      *error = fmt::format("'{}': GRBL was reset before it answered", line);  // e.g. an emergency stop in $H
      return false;
    }
    if (fault) {
      *error = fmt::format("'{}': {}", line, faults_.back().what);
      return false;
    }
    if (!answers_.count(id) && !port_->lost()) {
      *error = fmt::format("'{}': no answer from GRBL within {} ms", line, timeout.count());
      return false;
    }
    if (port_->lost()) {
      *error = fmt::format("'{}': the port was lost", line);
      return false;
    }
    const std::string answer = answers_[id];
    if (answer != "ok") {
      *error = fmt::format("'{}': GRBL answered {}", line, describe(answer));
      return false;
    }
    return true;
  }
  // Whether line `id` still waits for its answer (a reset clears the stream).
  bool pending(long id) const {
    for (const auto& q : {std::cref(queue_), std::cref(in_flight_)})
      for (const Line& l : q.get())
        if (l.id == id) return true;
    return false;
  }
  static std::string describe(const std::string& answer) {
    if (answer.rfind("error:", 0) == 0) return answer + " (" + grbl_error_text(std::atoi(answer.c_str() + 6)) + ")";
    return answer;
  }
  // A status report that GRBL wrote after `since` (replies arrive in order).
  bool fresh_report(std::unique_lock<std::mutex>& lock, Millis timeout) {
    const long before = reports_;
    poll_status();
    return wait_for(lock, timeout, [&] { return reports_ > before || port_->lost(); }) && !port_->lost();
  }

  // ---- handshake -------------------------------------------------------------
  bool handshake(std::unique_lock<std::mutex>& lock, std::string* error) override {
    if (config_.laser != LaserCommand::kSpindleDynamic && config_.laser != LaserCommand::kSpindleConstant) {
      *error = "GRBL drives the laser on its spindle output: laser must be M4 (dynamic) or M3 (constant)";
      return false;
    }
    // The state first: the welcome may be followed by "[MSG:'$H'|'$X' to unlock]".
    if (!fresh_report(lock, Millis(1000))) {
      *error = "GRBL sent its welcome but no status report within 1000 ms";
      return false;
    }
    const std::string state = status_.state;
    if (state == "Check") {
      *error = "GRBL is in check mode ($C): nothing would move or light; leave it ($C) first";
      return false;
    }
    if (state != "Idle" && state != "Alarm") {
      // A controller that did not reset on open and is still busy: a soft
      // reset gives a known state with the laser off.
      expect_reset_ = true;
    expect_reset_at_ = now();
      write_raw("\x18");
      wait_for(lock, Millis(1500), [&] { return !expect_reset_ || port_->lost(); });
      if (!fresh_report(lock, Millis(1000))) {
        *error = fmt::format("GRBL was in {} at connect and did not report after a soft reset", state);
        return false;
      }
    }
    settings_.clear();
    if (!send_and_wait(lock, "$$", Millis(1000), error)) return false;
    for (int key : {30, 32, 10})
      if (!settings_.count(key)) {
        *error = fmt::format("GRBL's $$ did not list ${} (is this GRBL 1.1?)", key);
        return false;
      }
    config_.spindle_max = settings_[30];
    if (!(config_.spindle_max > 0.0)) {
      *error = fmt::format("GRBL's $30 (maximum spindle speed) is {}: must be > 0", config_.spindle_max);
      return false;
    }
    // EEPROM writes, allowed in Idle and Alarm (system_execute_line).
    if (settings_[32] != 1.0 && !send_and_wait(lock, "$32=1", Millis(1000), error)) return false;
    if (settings_[10] != 3.0 && !send_and_wait(lock, "$10=3", Millis(1000), error)) return false;
    in_handshake_ = false;
    started_ = true;  // a later welcome is a reset, also on a board greeted with '?'
    if (status_.state == "Alarm") {
      // Every G-code line would get error:9: connected, but halted until unlock or home.
      record_fault("alarm at connect", fmt::format("GRBL is in Alarm at connect{}: unlock ($X, `marangoni gantry "
                                                   "unlock`) or home first", alarm_ ? " (" + *alarm_ + ")" : ""),
                   /*command_off=*/false);  // every alarm passed through mc_reset(): the laser is off
      return true;
    }
    return modal_setup(lock, error);
  }
  // Units, absolute coordinates, laser off: G-code, so only outside Alarm and Jog.
  bool modal_setup(std::unique_lock<std::mutex>& lock, std::string* error) {
    if (!send_and_wait(lock, "G21 G90", Millis(1000), error)) return false;
    if (!send_and_wait(lock, "M5", Millis(1000), error)) return false;
    applied_s_ = desired_s_ = 0.0;
    return true;
  }

  // ---- replies ---------------------------------------------------------------
  void on_line(const std::string& line) override {
    mark_reply();
    if (line == "ok") {
      acknowledge(line);
      return;
    }
    if (line.rfind("error:", 0) == 0) {
      count_error(line);
      const Line l = acknowledge(line);
      status_.alarm = describe(line);
      if (l.waited || in_handshake_) return;  // the waiting caller reports it
      if (l.jog && line == "error:8") {
        // The Jog->Idle edge: jog again once GRBL reads Idle or Jog.
        ++edge_errors_;
        jog_pending_ = true;
        if (edge_errors_ >= kMaxEdgeErrors)
          record_fault("error:8", fmt::format("GRBL refused {} jogs in a row with error:8 (not idle)", edge_errors_));
        return;
      }
      record_fault(line, fmt::format("GRBL {} to '{}'", describe(line), trim(l.text)));
      return;
    }
    if (line.rfind("ALARM:", 0) == 0) {
      alarm_ = line + " (" + grbl_alarm_text(std::atoi(line.c_str() + 6)) + ")";
      status_.alarm = *alarm_;
      status_.state = "Alarm";
      if (expecting_reset() && (line == "ALARM:3" || line == "ALARM:6")) return;  // our own soft reset while moving
      // Every alarm passed through mc_reset(), which stopped the spindle: the
      // laser is off already and Alarm accepts no M5; nothing is sent. The
      // homing alarms (6-9) re-initialise GRBL: its welcome follows.
      const int code = std::atoi(line.c_str() + 6);
      if (code == 3 || (code >= 6 && code <= 9)) expect_reset_ = true;
    expect_reset_at_ = now();  // one fault for the reset and its welcome
      desired_s_ = applied_s_ = 0.0;
      clear_stream();  // nothing queued may reach GRBL in Alarm
      record_fault(line, "GRBL " + *alarm_ + " (the alarm stopped the laser)", /*command_off=*/false);
      return;
    }
    if (line.rfind("Grbl ", 0) == 0) {  // the welcome: the controller was reset
      clear_stream();
      applied_s_ = 0.0;  // gc_init(): M5, S0, G0
      if (expecting_reset()) expect_reset_ = false;
      else if (started_) record_fault("reset", "GRBL reset (welcome message mid-session)");
      started_ = true;
      return;
    }
    if (line.rfind("[MSG:", 0) == 0) {
      if (line.find("to unlock") != std::string::npos || line.find("Reset to continue") != std::string::npos)
        status_.state = "Alarm";
      critical_ = line.find("Reset to continue") != std::string::npos ? true : critical_;
      return;
    }
    if (line.front() == '$' && line.find('=') != std::string::npos) {
      settings_[std::atoi(line.c_str() + 1)] = std::atof(line.c_str() + line.find('=') + 1);
      return;
    }
    if (line.front() == '<') {
      GrblStatus s;
      if (!parse_grbl_status(line, &s, work_offset_)) return;
      if (s.has_work_offset) work_offset_ = s.work_offset;
      awaiting_reply_ = false;
      ++reports_;
      report_since_jog_ = true;
      if (s.state == "Jog" || s.state == "Run") strand_ = false;  // woken
      // One 0x85 per jog: a second one during the cancel's deceleration left
      // the real firmware suspended in Idle, answering no line (results/hw.md).
      if (s.state == "Idle") cancel_sent_ = false;
      status_.state = s.state;
      status_.position = from_controller(
          {s.machine[axis_index(config_.axes.x)], s.machine[axis_index(config_.axes.y)]});
      status_.at = now();
      status_.planner_free = s.planner_free;
      status_.rx_free = s.rx_free;
      status_.reported_spindle = s.spindle;
      planner_used_ = s.planner_free >= 0 ? kPlannerBlocks - s.planner_free : planner_used_;
      const Vec2 mm(s.machine[axis_index(config_.axes.x)], s.machine[axis_index(config_.axes.y)]);
      if (!in_handshake_ && !long_operation_ && !halted_) {
        if (s.state.rfind("Hold", 0) == 0) record_fault("hold", "GRBL in " + s.state + " (a feed hold from outside)");
        else if (s.pins.find('H') != std::string::npos)
          record_fault("hold", "GRBL's feed-hold input is active (Pn:" + s.pins + "): in Jog it cancels the jog");
        else if (s.pins.find('R') != std::string::npos)
          record_fault("reset pin", "GRBL's reset input is active (Pn:" + s.pins + ")");
        else if (s.state == "Idle" && jog_sent_once_ && !jog_pending_ && !own_cancel_ && jogs_unacked_ == 0 &&
                 (mm - sent_target_).norm() > step_tolerance()) {
          bool at_a_target = false;
          for (const Vec2& t : recent_targets_) at_a_target |= (mm - t).norm() <= step_tolerance();
          if (at_a_target) {
            // Idle at the previous jog's end, short of the last acknowledged
            // one, the planner empty: the Jog->Idle race (the jog prepared into
            // step segments after the stepper went idle; seen on the real
            // firmware). Those segments run first when the next jog wakes the
            // stepper: jog to the target again.
            count_error("jog stranded at the Jog->Idle edge");
            jog_pending_ = true;
            strand_ = true;
            if (++edge_errors_ >= kMaxEdgeErrors)
              record_fault("stranded", fmt::format("GRBL stopped short of {} jogs in a row", edge_errors_));
          } else {
            // Stopped between two targets: a feed hold in Jog cancels the jog
            // (protocol_exec_rt_system) and GRBL reads Idle again, saying
            // nothing else (seen on the real firmware with a '!' from a second
            // program on the port).
            record_fault("jog cancelled", fmt::format("GRBL stopped at ({:.3f}, {:.3f}) mm between the jog targets "
                                                      "({:.3f}, {:.3f}) and ({:.3f}, {:.3f}) mm: a feed hold or jog "
                                                      "cancel from outside", mm.x(), mm.y(), previous_target_.x(),
                                                      previous_target_.y(), sent_target_.x(), sent_target_.y()));
          }
        }
        else if (s.state == "Alarm" && !expect_reset_) record_fault("alarm state", "GRBL reports Alarm");
        else if (s.state.rfind("Door", 0) == 0) record_fault("door", "GRBL reports " + s.state + " (safety door)");
      }
      return;
    }
    // [GC:...], [HLP:...] and the like: logged only.
  }

  // ---- commands --------------------------------------------------------------
  void poll_status() override {
    if (!awaiting_reply_) {
      awaiting_reply_ = true;
      awaiting_since_ = now();
    }
    write_raw("?");
  }
  // No jog in flight: every $J= answered, and a report written after the
  // last answer reads Idle with an empty planner.
  bool jog_in_flight() const {
    if (jogs_unacked_ > 0) return true;
    if (!report_since_jog_) return true;
    return !(status_.state == "Idle" && (status_.planner_free < 0 || status_.planner_free == kPlannerBlocks));
  }
  void send_target(const Vec2& mm) override {
    target_ = mm;
    have_target_ = true;
    service_queue();
  }
  void request_laser(double fraction) override {
    desired_s_ = std::round(std::clamp(fraction, 0.0, 1.0) * config_.spindle_max);
    if (desired_s_ == 0.0) {
      // Jogs not yet written would carry the laser: drop them.
      const auto n = std::erase_if(queue_, [](const Line& l) { return l.jog; });
      jogs_unacked_ -= int(n);
    }
    service_queue();
  }
  void service_queue() override {
    flush_queue();
    if (in_handshake_ || halted_ || port_->lost()) return;
    if (!in_flight_.empty() && !long_operation_ && now() - oldest_sent_ > config_.response_timeout * 4) {
      record_fault("no ack", fmt::format("GRBL did not acknowledge '{}' within {} ms", trim(in_flight_.front().text),
                                         (config_.response_timeout * 4).count()));
      return;
    }
    if (long_operation_) return;
    // A line unanswered while GRBL reads Idle with bytes in its RX buffer: the
    // main loop is suspended (a jog cancel processed in Idle). '~' releases
    // it and does nothing else in Idle with an empty planner.
    if (!in_flight_.empty() && status_.state == "Idle" && status_.rx_free >= 0 &&
        status_.rx_free < int(kRxBuffer) && now() - oldest_sent_ > Millis(100) &&
        now() - last_release_ > Millis(200)) {
      write_raw("~");
      last_release_ = now();
      count_error("suspended in Idle: released with ~");
    }
    // The laser: set between jogs (no G-code while one is in flight).
    if (desired_s_ != applied_s_) {
      if (!jog_in_flight()) {
        const char* m = config_.laser == LaserCommand::kSpindleConstant ? "M3" : "M4";
        // An explicit G1 needs a feed rate even without axis words (error:22).
        queue_line(desired_s_ > 0.0 ? fmt::format("G1 F{:.0f} {} S{:.0f}", config_.feed, m, desired_s_)
                                    : std::string("M5"));
        applied_s_ = desired_s_;
        cancel_sent_ = false;
      } else if (desired_s_ == 0.0 && strand_) {
        // Stranded segments carry the lit PWM and would relight the laser
        // after an M5 (stepper.c): a soft reset in Idle clears them (st_reset)
        // and only greets.
        send_fault_stop();
        return;
      } else {
        if (desired_s_ == 0.0 && !cancel_sent_ && status_.state == "Jog") {
          write_raw("\x85");  // jog cancel: stop, then M5 once Idle
          cancel_sent_ = own_cancel_ = true;
        }
        return;  // no new jog until the power is set
      }
    }
    if (!have_target_) return;
    const bool changed = (target_ - sent_target_).norm() >= 1e-4 || !jog_sent_once_;  // 0.1 um
    if (!changed && !jog_pending_) return;
    if (jog_pending_ && !report_since_jog_) return;  // retry on a report written after the refusal
    if (status_.state != "Idle" && status_.state != "Jog" && report_since_jog_) return;  // Run (the edge): wait
    const int queued = planner_used_ + jogs_unacked_;
    if (config_.retarget == Retarget::kStream) {
      // At most two jog blocks ahead: GRBL blends consecutive jogs without stopping.
      if (queued >= 2) return;
    } else {
      // Cancel the running jog, then jog anew once GRBL is idle.
      if (jog_in_flight()) {
        if (!cancel_sent_ && status_.state == "Jog") {
          write_raw("\x85");
          cancel_sent_ = own_cancel_ = true;
        }
        return;
      }
      cancel_sent_ = false;
    }
    // G53: machine coordinates, as MPos reports them, whatever G54/G92 offsets the board holds.
    Vec2 jog = target_;
    if (jog_pending_ && strand_ && (jog - sent_target_).norm() < 1e-4) {
      // The stranded jog's end is already the planner's position: the same
      // target would be an empty block that wakes nothing (planner.c,
      // jog.c). Wake it with a jog one step inwards; the next service jogs back.
      const Vec2 centre = 0.5 * (to_controller(config_.work_area.lower) + to_controller(config_.work_area.upper));
      const Vec2 in = centre - jog;
      jog += in.norm() > 0.0 ? step_tolerance() * in / in.norm() : Vec2(step_tolerance(), 0.0);
    }
    queue_line(fmt::format("$J=G53 G90 G21 {}{:.3f} {}{:.3f} F{:.0f}", config_.axes.x, jog.x(), config_.axes.y,
                           jog.y(), feed_));
    ++jogs_unacked_;
    report_since_jog_ = false;
    own_cancel_ = false;
    previous_target_ = jog_sent_once_ ? sent_target_ : to_controller(status_.position);
    recent_targets_.push_back(previous_target_);
    if (recent_targets_.size() > 4) recent_targets_.pop_front();
    sent_target_ = jog;
    jog_sent_once_ = true;
    jog_pending_ = false;
  }
  bool drained() const override { return queue_.empty() && in_flight_.empty(); }
  bool send_fault_stop() override {
    // 0x18: mc_reset() -> spindle_stop() at once, in every state.
    expect_reset_ = true;
    expect_reset_at_ = now();
    const bool ok = write_raw("\x18");
    clear_stream();
    desired_s_ = applied_s_ = 0.0;  // gc_init() after the reset: M5
    have_target_ = false;
    jog_pending_ = false;
    return ok;
  }
  void send_emergency() override { send_fault_stop(); }
  bool send_home(std::unique_lock<std::mutex>& lock, std::string* error) override {
    if (critical_ && !reset_for_recovery(lock, error)) return false;
    if (status_.state != "Alarm" && (applied_s_ != 0.0 || desired_s_ != 0.0)) {
      // The laser off first: M5 is G-code, accepted outside Alarm and Jog.
      desired_s_ = 0.0;
      if (jog_in_flight()) {
        own_cancel_ = true;
        write_raw("\x85");
        wait_for(lock, Millis(2000), [&] { return !jog_in_flight() || port_->lost(); });
      }
      if (!send_and_wait(lock, "M5", Millis(1000), error)) return false;
      applied_s_ = 0.0;
    }
    // $H answers when the cycle has ended (mc_homing_cycle runs inside
    // system_execute_line); error:5 when $22=0.
    if (!send_and_wait(lock, "$H", Millis(120000), error)) return false;
    forget_jogs();  // the machine is at its home now
    critical_ = false;
    if (!modal_setup(lock, error)) return false;
    alarm_.reset();
    clear_halt();
    return true;
  }
  bool send_unlock(std::unique_lock<std::mutex>& lock, std::string* error) override {
    if (critical_ && !reset_for_recovery(lock, error)) return false;
    if (expect_reset_) wait_for(lock, Millis(1500), [&] { return !expect_reset_ || port_->lost(); });
    if (!fresh_report(lock, Millis(1000))) {
      *error = "GRBL sent no status report within 1000 ms";
      return false;
    }
    if (status_.state.rfind("Hold", 0) == 0) {
      // A hold from outside: a soft reset ends it (lines wait unanswered in Hold).
      if (!reset_for_recovery(lock, error)) return false;
    }
    if (!send_and_wait(lock, "$X", Millis(1000), error)) return false;
    if (!fresh_report(lock, Millis(1000)) || status_.state != "Idle") {
      *error = fmt::format("GRBL is in {} after $X", status_.state);
      return false;
    }
    forget_jogs();
    if (!modal_setup(lock, error)) return false;
    alarm_.reset();
    clear_halt();
    return true;
  }
  // A critical alarm blocks every line until a reset.
  bool reset_for_recovery(std::unique_lock<std::mutex>& lock, std::string* error) {
    expect_reset_ = true;
    expect_reset_at_ = now();
    write_raw("\x18");
    clear_stream();
    if (!wait_for(lock, Millis(2000), [&] { return !expect_reset_ || port_->lost(); })) {
      *error = "GRBL did not print its welcome within 2000 ms of a soft reset";
      return false;
    }
    critical_ = false;
    return true;
  }
  LaserOffCheck check_laser_off(std::unique_lock<std::mutex>& lock, Millis timeout) override {
    LaserOffCheck c;
    if (port_->lost()) {
      c.evidence = "the port is lost: the controller cannot be asked";
      return c;
    }
    const auto end = now() + timeout;
    // The off command executed (nothing pending or in flight), then a report written after it.
    wait_for(lock, timeout, [&] {
      return port_->lost() ||
             (desired_s_ == applied_s_ && drained() && (!expect_reset_ || status_.state == "Alarm"));
    });
    while (now() < end && !port_->lost()) {
      const auto left = std::chrono::duration_cast<Millis>(end - now());
      if (!fresh_report(lock, std::min(left, Millis(500)))) continue;
      if (desired_s_ == applied_s_ && drained() && status_.reported_spindle == 0.0) {
        c.verified = true;
        c.evidence = fmt::format("GRBL reports {} with FS:...,0 (spindle/laser output 0)", status_.state);
        return c;
      }
      wait_for(lock, Millis(20), [&] { return port_->lost(); });
    }
    c.evidence = fmt::format("GRBL did not confirm within {} ms (last report: {}, spindle {})", timeout.count(),
                             status_.state, status_.reported_spindle);
    return c;
  }

  // Half a step more than the coarser axis resolution ($100/$101 steps per mm), at least 0.03 mm.
  double step_tolerance() const {
    double tol = 0.03;
    for (int key : {100, 101, 102}) {
      const auto it = settings_.find(key);
      if (it != settings_.end() && it->second > 0.0) tol = std::max(tol, 1.5 / it->second);
    }
    return tol;
  }

  static std::string trim(std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.pop_back();
    return s;
  }

  std::deque<Line> queue_, in_flight_;
  std::map<long, std::string> answers_;
  long next_id_ = 0, reports_ = 0;
  std::size_t in_flight_bytes_ = 0;
  Clock::time_point oldest_sent_{};
  std::map<int, double> settings_;
  std::optional<std::string> alarm_;
  Eigen::Vector3d work_offset_ = Eigen::Vector3d::Zero();
  bool started_ = false, in_handshake_ = true, expect_reset_ = false, critical_ = false;
  Vec2 target_ = Vec2::Zero(), sent_target_ = Vec2::Zero(), previous_target_ = Vec2::Zero();
  std::deque<Vec2> recent_targets_;  // the ends of the last jogs before sent_target_
  bool have_target_ = false, jog_sent_once_ = false, cancel_sent_ = false, jog_pending_ = false;
  bool report_since_jog_ = true;
  bool strand_ = false;  // a stranded jog's segments wait in GRBL's segment buffer
  Clock::time_point expect_reset_at_{}, last_release_{};
  // A reset's answers (ALARM:3, the welcome) come within ~0.6 s; a lost
  // welcome must not hide a later, real one.
  bool expecting_reset() const { return expect_reset_ && now() - expect_reset_at_ < Millis(3000); }
  bool own_cancel_ = false;  // the driver sent 0x85 since its last jog
  int jogs_unacked_ = 0, planner_used_ = 0, edge_errors_ = 0;
  double desired_s_ = 0.0, applied_s_ = 0.0;  // S of the laser wanted and last commanded
};

}  // namespace

std::unique_ptr<GantryDriver> make_grbl_driver(std::unique_ptr<Port> port, const GantryConfig& c) {
  return std::unique_ptr<GantryDriver>(new GrblDriver(std::move(port), c));
}

}  // namespace marangoni::hw
