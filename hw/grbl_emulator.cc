// GRBL 1.1h on a pseudo-terminal, as strict as the firmware. Every rule
// below cites the function of gnea/grbl 1.1h (grbl/*.c) it reproduces.
//
// Two halves, as on the board: on_byte() is the serial ISR (real-time bytes
// act at once, the rest goes into the 128-byte RX ring), tick() is the main
// loop (protocol_main_loop: one line at a time) and the stepper.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <optional>

#include "marangoni/hw/emulator.h"
#include "serial_link.h"

namespace marangoni::hw {
namespace {

constexpr std::size_t kRxUsable = 127;  // serial.c: a 128-byte ring holds 127 (Bf reports 128 when empty)
constexpr std::size_t kRxReported = 128;
constexpr std::size_t kPlanner = 15;    // planner.h: BLOCK_BUFFER_SIZE 16, one kept free
constexpr std::size_t kLineMax = 80;    // protocol.h: LINE_BUFFER_SIZE (79 characters and the NUL)
const char* kWelcome = "\r\nGrbl 1.1h ['$' for help]\r\n";  // report_init_message()

enum class State { kIdle, kRun, kHold, kJog, kHome, kAlarm, kCheck };

// Status codes of report_status_message() (error:N) used here.
enum Status : int {
  kOk = 0,
  kExpectedCommandLetter = 1,
  kBadNumberFormat = 2,
  kInvalidStatement = 3,
  kNegativeValue = 4,
  kSettingDisabled = 5,
  kIdleError = 8,
  kSystemGcLock = 9,
  kOverflow = 11,
  kTravelExceeded = 15,
  kInvalidJogCommand = 16,
  kUnsupportedCommand = 20,
  kModalGroupViolation = 21,
  kUndefinedFeedRate = 22,
  kWordRepeated = 25,
  kUnusedWords = 36,
};

class GrblEmulator final : public Emulator {
 public:
  GrblEmulator(const EmulatorOptions& o, const internal::SimulatedDevice* simulated, std::string* error)
      : Emulator(o, simulated, error) {
    // defaults.h (DEFAULTS_GENERIC), then the caller's EEPROM.
    settings_ = {{0, 10},   {1, 25},     {2, 0},      {3, 0},      {4, 0},     {5, 0},     {6, 0},
                 {10, 1},   {11, 0.010}, {12, 0.002}, {13, 0},     {20, 0},    {21, 0},    {22, 0},
                 {23, 0},   {24, 25},    {25, 500},   {26, 250},   {27, 1},    {30, 1000}, {31, 0},
                 {32, 0},   {100, 250},  {101, 250},  {102, 250},  {110, 500}, {111, 500}, {112, 500},
                 {120, 10}, {121, 10},   {122, 10},   {130, 200},  {131, 200}, {132, 200}};
    // The motion limits are GRBL's own settings ($110-112 mm/min, $120-122 mm/s^2).
    for (int a = 0; a < 3; ++a) {
      settings_[110 + a] = o.max_feed;
      settings_[120 + a] = o.acceleration;
    }
    for (const auto& [k, v] : o.settings) settings_[k] = v;
    if (pty_.master >= 0) start();
  }
  ~GrblEmulator() override { stop(); }

 private:
  bool laser_mode() const { return settings_.at(32) != 0.0; }
  bool homing_enabled() const { return settings_.at(22) != 0.0; }

  // ---- the serial ISR (serial.c: serial_rx ISR) -------------------------------
  void on_byte(char c) override {
    // Inside the reset's alarm delay: main()'s re-initialisation clears the
    // real-time flags and the RX buffer (main.c), so these bytes are lost.
    if (sim_time_ < busy_until_) return;
    const auto u = static_cast<unsigned char>(c);
    switch (u) {
      case '?': status_requested_ = true; return;  // EXEC_STATUS_REPORT, answered by the main loop
      case '!': feed_hold(); return;
      case '~': cycle_start(); return;
      case 0x18: soft_reset(); return;
      case 0x85:  // CMD_JOG_CANCEL: only in Jog
        // A second one during the cancel's deceleration can be processed once
        // the state is Idle (protocol_exec_rt_system: "if (sys.state ==
        // STATE_IDLE) sys.suspend = SUSPEND_HOLD_COMPLETE"): the main loop then
        // stays suspended in Idle, no line answered, until '~' (as recorded).
        if (state_ == State::kJog && jog_cancel_) stale_cancel_ = true;
        if (state_ == State::kJog) begin_hold(/*jog_cancel=*/true);
        return;
      default: break;
    }
    if (u >= 0x80) return;  // overrides, door, coolant: not modelled; other extended bytes are dropped
    if (rx_.size() >= kRxUsable) {
      ++protocol_errors_;  // the ring is full: the firmware loses the byte
      return;
    }
    rx_ += c;
  }

  // kFeedHold: the feed-hold button (a control pin; system.c reads it in
  // its pin-change ISR and sets EXEC_FEED_HOLD), pressed for 200 ms: the
  // report shows Pn:H meanwhile (REPORT_FIELD_PIN_STATE).
  void on_fault(FaultKind f) override {
    if (f == FaultKind::kSoftReset) soft_reset();
    if (f == FaultKind::kForeignHold) feed_hold();
    if (f == FaultKind::kFeedHold) {
      feed_hold();
      hold_pin_until_ = sim_time_ + 0.2;
    }
  }

  // ---- real-time commands (protocol.c: protocol_exec_rt_system) ---------------
  void feed_hold() {
    if (state_ == State::kAlarm || state_ == State::kCheck || state_ == State::kHome) return;
    if (state_ == State::kRun) {
      begin_hold(false);
      state_ = State::kHold;
    } else if (state_ == State::kJog) {
      begin_hold(true);  // a hold in Jog cancels the jog; the state stays Jog
    } else if (state_ == State::kIdle) {
      state_ = State::kHold;  // SUSPEND_HOLD_COMPLETE at once
      hold_complete_ = true;
      if (laser_mode()) pwm_ = 0.0;  // DISABLE_LASER_DURING_HOLD: spindle stop override in Hold
    }
  }
  void begin_hold(bool jog_cancel) {
    if (decelerating_) return;  // "Block, if already holding."
    decelerating_ = true;
    jog_cancel_ = jog_cancel;
    hold_complete_ = false;
  }
  void cycle_start() {
    if (state_ == State::kIdle) suspended_idle_ = false;  // EXEC_CYCLE_START in Idle: SUSPEND_DISABLE
    if (state_ == State::kHold && hold_complete_) {
      hold_complete_ = false;
      // Laser mode restores the laser with the next motion (STEP_CONTROL_UPDATE_SPINDLE_PWM).
      state_ = blocks_.empty() ? State::kIdle : State::kRun;
      block_started_ = false;
    }
  }
  // mc_reset() then the re-initialisation of main(): ALARM:3 when the reset
  // aborts motion (ALARM:6 while homing), the alarm report's 500 ms delay
  // (report_alarm_message), the welcome, and the lock message in Alarm.
  void soft_reset() {
    pwm_ = 0.0;  // spindle_stop() at once in mc_reset()
    set_laser(0.0);
    const bool moving = state_ == State::kRun || state_ == State::kJog || state_ == State::kHome ||
                        (decelerating_ && !hold_complete_);
    std::string out;
    if (state_ == State::kHome) out = "ALARM:6\r\n";
    else if (moving) out = "ALARM:3\r\n";
    if (!out.empty()) state_ = State::kAlarm;
    if (state_ == State::kCheck) state_ = State::kIdle;
    if (state_ == State::kHold) state_ = State::kIdle;
    reinitialise();
    if (!out.empty()) {
      reply(out);
      busy_until_ = sim_time_ + 0.5;  // delay_ms(500) after the alarm report
    }
    pending_output_ = kWelcome;
    if (state_ == State::kAlarm) pending_output_.append("[MSG:'$H'|'$X' to unlock]\r\n");
    if (out.empty()) flush_pending_output();
  }
  void reinitialise() {
    rx_.clear();
    blocks_.clear();
    stranded_.clear();
    speed_ = 0.0;
    decelerating_ = jog_cancel_ = hold_complete_ = false;
    stale_cancel_ = suspended_idle_ = false;
    critical_ = false;
    homing_left_ = 0.0;
    cycle_stop_pending_ = false;
    status_requested_ = false;
    // gc_init(): G0 G54 G17 G21 G90 G94 M5 M9, feed and S zero.
    motion_ = 0;
    spindle_ = 5;
    s_ = 0.0;
    feed_ = 0.0;
    relative_ = false;
    inches_ = false;
  }
  void flush_pending_output() {
    if (pending_output_.empty()) return;
    reply(pending_output_);
    pending_output_.clear();
  }

  // The board reboots (power-up): settings kept (EEPROM), position lost,
  // Alarm when homing is enabled (HOMING_INIT_LOCK in main.c).
  void on_reset() override {
    pwm_ = 0.0;
    set_laser(0.0);
    reinitialise();
    busy_until_ = 0.0;
    pending_output_.clear();
    position_.setZero();
    state_ = homing_enabled() ? State::kAlarm : State::kIdle;
    greet();
  }
  void greet() override {
    reply(kWelcome);
    if (state_ == State::kAlarm) reply("[MSG:'$H'|'$X' to unlock]\r\n");
  }
  // A hard limit: mc_reset(), ALARM:1, then everything but real-time bytes
  // blocks until a reset (protocol_exec_rt_system's critical-event loop).
  void on_alarm() override {
    pwm_ = 0.0;
    set_laser(0.0);
    blocks_.clear();
    speed_ = 0.0;
    decelerating_ = jog_cancel_ = hold_complete_ = false;
    state_ = State::kAlarm;
    critical_ = true;
    reply("ALARM:1\r\n[MSG:Reset to continue]\r\n");
  }

  // ---- status report (report.c: report_realtime_status) ------------------------
  std::string state_text() const {
    switch (state_) {
      case State::kIdle: return "Idle";
      case State::kRun: return "Run";
      case State::kHold: return hold_complete_ ? "Hold:0" : "Hold:1";
      case State::kJog: return "Jog";
      case State::kHome: return "Home";
      case State::kAlarm: return "Alarm";
      case State::kCheck: return "Check";
    }
    return "?";
  }
  void report() {
    const int mask = int(settings_.at(10));
    const bool busy = state_ != State::kIdle && state_ != State::kAlarm && state_ != State::kCheck;
    std::string s = fmt::format("<{}|{}:{:.3f},{:.3f},{:.3f}", state_text(), (mask & 1) ? "MPos" : "WPos", position_.x(),
                     position_.y(), position_.z());
    if (mask & 2) s += fmt::format("|Bf:{},{}", kPlanner - std::min(kPlanner, blocks_.size()), kRxReported - rx_.size());
    s += fmt::format("|FS:{:.0f},{:.0f}", moving() ? speed_ * 60.0 : 0.0, pwm_);
    if (sim_time_ < hold_pin_until_) s += "|Pn:H";
    if (wco_counter_ > 0) {
      --wco_counter_;
    } else {
      wco_counter_ = busy ? 29 : 9;  // REPORT_WCO_REFRESH_BUSY/IDLE_COUNT - 1
      if (ovr_counter_ == 0) ovr_counter_ = 1;
      s += "|WCO:0.000,0.000,0.000";
    }
    if (ovr_counter_ > 0) {
      --ovr_counter_;
    } else {
      ovr_counter_ = busy ? 19 : 9;  // REPORT_OVR_REFRESH_BUSY/IDLE_COUNT - 1
      s += "|Ov:100,100,100";
      if (spindle_ != 5) s += spindle_ == 3 ? "|A:S" : "|A:C";
    }
    reply(s + ">\r\n");
  }

  // ---- the laser (spindle_control.c, stepper.c) --------------------------------
  // spindle_set_state(): in laser mode M4 is dark outside motion ("rpm = 0.0"
  // for SPINDLE_ENABLE_CCW); M3 is on at rpm.
  void spindle_set_state(int spindle, double rpm) {
    if (spindle == 5) pwm_ = 0.0;
    else pwm_ = laser_mode() && spindle == 4 ? 0.0 : clamp_rpm(rpm);
  }
  double clamp_rpm(double rpm) const {
    return rpm <= 0.0 ? 0.0 : std::min(rpm, settings_.at(30));
  }
  void update_laser() {
    const double fraction = std::clamp(pwm_ / settings_.at(30), 0.0, 1.0);
    set_laser(fraction * options_.laser_watts);
  }

  bool moving() const { return !blocks_.empty() && (state_ == State::kRun || state_ == State::kJog ||
                                                    (state_ == State::kHold && !hold_complete_)); }

  // ---- the stepper -------------------------------------------------------------
  void step_motion(double dt) {
    if (!moving()) {
      speed_ = 0.0;
      if (decelerating_) end_of_hold();  // a hold or cancel that came as the motion ended
      return;
    }
    const Block& b = blocks_.front();
    if (!block_started_ || !(b.target == started_target_)) {
      // A new block: the PWM follows its spindle condition (STEP_CONTROL_UPDATE_SPINDLE_PWM).
      block_started_ = true;
      started_target_ = b.target;
      rate_adjusted_ = laser_mode() && b.spindle == 4;
      if (b.spindle == 5) pwm_ = 0.0;
      else if (!rate_adjusted_) pwm_ = clamp_rpm(b.spindle_s);
    }
    if (decelerating_) {
      // Forced deceleration to rest along the path (st_update_plan_block_parameters).
      speed_ = std::max(0.0, speed_ - options_.acceleration * dt);
      double travel = speed_ * dt;
      while (travel > 0.0 && !blocks_.empty()) {
        const Eigen::Vector3d d = blocks_.front().target - position_;
        const double dist = d.norm();
        if (dist <= travel) {
          position_ = blocks_.front().target;
          travel -= dist;
          blocks_.pop_front();
        } else {
          position_ += d / dist * travel;
          travel = 0.0;
        }
      }
      if (speed_ <= 0.0 || blocks_.empty()) end_of_hold();
    } else {
      advance(&blocks_, dt);
      if (blocks_.empty()) {
        // The segment buffer ran dry: st_go_idle(), EXEC_CYCLE_STOP for the main loop.
        if (rate_adjusted_) pwm_ = 0.0;  // stepper.c: rate-adjusted (M4) motions end dark
        cycle_stop_pending_ = true;
        block_started_ = false;
      }
    }
    if (rate_adjusted_ && !blocks_.empty()) {
      const Block& cur = blocks_.front();
      const double programmed = std::min(cur.feed, options_.max_feed) / 60.0;
      pwm_ = cur.spindle == 5 ? 0.0 : clamp_rpm(cur.spindle_s * (programmed > 0 ? speed_ / programmed : 0.0));
    }
  }
  void end_of_hold() {
    decelerating_ = false;
    speed_ = 0.0;
    block_started_ = false;
    if (rate_adjusted_) pwm_ = 0.0;
    if (jog_cancel_) {
      // EXEC_CYCLE_STOP with SUSPEND_JOG_CANCEL: plan_reset(), Idle.
      jog_cancel_ = false;
      blocks_.clear();
      stranded_.clear();  // st_reset()
      state_ = State::kIdle;
      if (stale_cancel_) suspended_idle_ = true;
      stale_cancel_ = false;
    } else {
      hold_complete_ = true;  // Hold:0
      if (laser_mode()) pwm_ = 0.0;  // DISABLE_LASER_DURING_HOLD
    }
  }

  // ---- the main loop (protocol.c: protocol_main_loop) --------------------------
  void tick(double dt) override {
    sim_time_ += dt;
    options_.max_feed = std::min(settings_.at(110), settings_.at(111));
    options_.acceleration = std::min(settings_.at(120), settings_.at(121));
    if (sim_time_ < busy_until_) {  // inside delay_ms(500)
      step_motion(dt);
      update_laser();
      return;
    }
    flush_pending_output();
    if (state_ == State::kHome) {
      homing_left_ -= dt;
      if (homing_left_ <= 0.0 && options_.homing_switches) {
        // mc_homing_cycle() done: the rig's switches set the origin; Idle; the ok of $H.
        position_.setZero();
        state_ = State::kIdle;
        reply("ok\r\n");
      } else if (homing_left_ <= 0.0) {
        // No switch found (limits_go_home): ALARM:9, the alarm report's
        // delay, the ok of $H, then mc_reset()'s re-initialisation (as recorded).
        state_ = State::kAlarm;
        pwm_ = 0.0;
        reply("ALARM:9\r\n");
        reinitialise();
        busy_until_ = sim_time_ + 0.5;
        pending_output_ = "ok\r\n";
        pending_output_.append(kWelcome);
        pending_output_.append("[MSG:'$H'|'$X' to unlock]\r\n");
        return;
      }
    }
    // Lines, one at a time, while the main loop is not suspended (Hold,
    // jog cancel: protocol_exec_rt_suspend() loops) nor blocked (critical
    // alarm, homing, a line waiting for the planner).
    while (!critical_ && state_ != State::kHome && !(state_ == State::kHold) && !jog_cancel_ && !suspended_idle_) {
      const auto at = rx_.find_first_of("\r\n");
      if (at == std::string::npos) break;
      const std::string raw = rx_.substr(0, at);
      if (!execute(raw, /*dry=*/true)) break;  // waits (planner full or a sync)
      rx_.erase(0, at + 1);
      note_line(raw);
      execute(raw, false);
    }
    // Homing runs without real-time reports (limits_go_home(): "No time to
    // run protocol_execute_realtime() in this loop"): '?' waits for its end.
    // Nor in a critical alarm's loop (protocol_exec_rt_system: empty until a reset).
    if (status_requested_ && state_ != State::kHome && !critical_) {
      status_requested_ = false;
      report();
    }
    // The cycle stop the stepper flagged on an earlier tick: lines executed
    // in between saw the state still Jog/Run.
    if (cycle_stop_pending_) {
      cycle_stop_pending_ = false;
      if (state_ == State::kRun || state_ == State::kJog) {
        state_ = State::kIdle;
        // A jog planned after the stepper ran dry but before this cycle stop
        // meets one of two fates in the firmware, both reproduced here in turn:
        //  - still in the planner: protocol_auto_cycle_start() runs it as a
        //    cycle, the state reads Run, and the next $J= gets error:8;
        //  - already prepared into step segments (st_prep_buffer() at the end
        //    of protocol_exec_rt_system, after the ISR went idle): stranded in
        //    the segment buffer, the planner empty, Idle short of the target,
        //    until the next motion wakes the stepper and runs it first (seen
        //    on the real firmware: results/hw.md).
        if (!blocks_.empty()) {
          if (edge_events_++ % 2 == 0) state_ = State::kRun;
          else stranded_.swap(blocks_);
        }
      }
    }
    step_motion(dt);
    update_laser();
  }

  // One line as protocol_main_loop() cleans it (spaces and control
  // characters dropped, lower case raised, comments removed). With dry, only
  // whether it can run now (false: it waits in the RX buffer).
  bool execute(const std::string& raw, bool dry) {
    std::string line;
    bool comment = false;
    for (char ch : raw) {
      if (comment) {
        if (ch == ')') comment = false;
        continue;
      }
      if (ch == '(') comment = true;
      else if (ch == ';') break;
      else if (static_cast<unsigned char>(ch) <= ' ' || ch == '/') continue;
      else line += char(std::toupper(static_cast<unsigned char>(ch)));
    }
    if (line.size() >= kLineMax - 1) return dry || (status(kOverflow), true);  // LINE_FLAG_OVERFLOW
    if (line.empty()) return dry || (status(kOk), true);
    if (line[0] == '$') {
      // A jog waits in mc_line() while the planner is full.
      if (dry) return !(line.rfind("$J=", 0) == 0 && blocks_.size() >= kPlanner);
      status(system_command(line));
      return true;
    }
    if (state_ == State::kAlarm || state_ == State::kJog) return dry || (status(kSystemGcLock), true);
    return gcode(line, false, dry);
  }

  void status(int code) {
    if (code == kOk) reply("ok\r\n");
    else if (code > 0) reply(fmt::format("error:{}\r\n", code));
    // code < 0: answered already (e.g. $H replies when the cycle ends)
  }

  // system.c: system_execute_line()
  int system_command(const std::string& line) {
    if (line == "$") {
      reply("[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]\r\n");
      return kOk;
    }
    const char c = line[1];
    if (c == 'J') {
      if (state_ != State::kIdle && state_ != State::kJog) return kIdleError;
      if (line.size() < 3 || line[2] != '=') return kInvalidStatement;
      gcode(line.substr(3), true, false);
      return last_status_;
    }
    if (c == '$' || c == 'G' || c == 'C' || c == 'X') {
      if (line.size() != 2) return kInvalidStatement;
      if (c == '$') {
        if (state_ == State::kRun || state_ == State::kHold) return kIdleError;
        for (const auto& [k, v] : settings_)
          reply(v == std::floor(v) ? fmt::format("${}={:.0f}\r\n", k, v) : fmt::format("${}={:.3f}\r\n", k, v));
        return kOk;
      }
      if (c == 'G') {
        reply(fmt::format("[GC:G{} G54 G17 G{} G{} G94 M{} M9 T0 F{:.0f} S{:.0f}]\r\n", motion_, inches_ ? 20 : 21,
                          relative_ ? 91 : 90, spindle_, feed_, s_));
        return kOk;
      }
      if (c == 'C') {
        if (state_ == State::kCheck) {
          soft_reset();
          reply("[MSG:Disabled]\r\n");
          return kOk;
        }
        if (state_ != State::kIdle) return kIdleError;
        state_ = State::kCheck;
        reply("[MSG:Enabled]\r\n");
        return kOk;
      }
      if (state_ == State::kAlarm) {  // $X
        state_ = State::kIdle;
        reply("[MSG:Caution: Unlocked]\r\n");
      }
      return kOk;
    }
    // Everything else needs Idle or Alarm (EEPROM, homing).
    if (state_ != State::kIdle && state_ != State::kAlarm) return kIdleError;
    if (c == 'H') {
      if (!homing_enabled()) return kSettingDisabled;
      if (line.size() != 2) return kInvalidStatement;
      state_ = State::kHome;
      homing_left_ = options_.homing_seconds;
      return -1;  // the ok comes when the cycle ends
    }
    if (c == 'I' && line.size() == 2) {
      reply("[VER:1.1h.20190825:]\r\n[OPT:V,15,128]\r\n");
      return kOk;
    }
    if (c == '#' && line.size() == 2) {
      reply("[G54:0.000,0.000,0.000]\r\n[G92:0.000,0.000,0.000]\r\n[TLO:0.000]\r\n[PRB:0.000,0.000,0.000:0]\r\n");
      return kOk;
    }
    if (c == 'N' && line.size() == 2) {
      reply("$N0=\r\n$N1=\r\n");
      return kOk;
    }
    // $<n>=<value> (settings_store_global_setting)
    char* end = nullptr;
    const double key = std::strtod(line.c_str() + 1, &end);
    if (end == line.c_str() + 1) return kBadNumberFormat;
    if (*end != '=') return kInvalidStatement;
    char* vend = nullptr;
    const double value = std::strtod(end + 1, &vend);
    if (vend == end + 1 || *vend != '\0') return kBadNumberFormat;
    if (value < 0.0) return kNegativeValue;
    if (key != std::floor(key) || !settings_.count(int(key))) return kInvalidStatement;
    settings_[int(key)] = value;
    return kOk;
  }

  // gcode.c: gc_execute_line() for the words a laser gantry uses (G0 G1 G4
  // G17 G20 G21 G54 G90 G91 G94, M0-M2 M30 M3 M4 M5 M8 M9, F S P N X Y Z); any
  // other word is refused with error:20, as GRBL refuses what it lacks.
  // Returns false when the line must wait (dry run only).
  bool gcode(const std::string& line, bool jog, bool dry) {
    last_status_ = kOk;
    auto fail = [&](int code) {
      if (dry) return true;  // an error is answered at once
      last_status_ = code;
      if (!jog) status(code);
      return true;
    };
    std::map<char, double> words;
    int motion = motion_, spindle = spindle_;
    bool relative = relative_, inches = inches_, dwell = false, motion_word = false;
    bool program_end = false;
    int motion_group = 0, distance_group = 0, units_group = 0, spindle_group = 0, nonmodal = 0;
    for (std::size_t i = 0; i < line.size();) {
      const char letter = line[i];
      if (letter < 'A' || letter > 'Z') return fail(kExpectedCommandLetter);
      char* end = nullptr;
      const double value = std::strtod(line.c_str() + i + 1, &end);
      if (end == line.c_str() + i + 1) return fail(kBadNumberFormat);
      i = std::size_t(end - line.c_str());
      const int iv = int(std::lround(value));
      const bool integer = std::abs(value - iv) < 1e-9;
      if (letter == 'G') {
        if (!integer) return fail(kUnsupportedCommand);
        if (iv == 0 || iv == 1) {
          if (jog) return fail(kInvalidJogCommand);
          if (motion_group++) return fail(kModalGroupViolation);
          motion = iv;
          motion_word = true;
        } else if (iv == 90 || iv == 91) {
          if (distance_group++) return fail(kModalGroupViolation);
          relative = iv == 91;
        } else if (iv == 20 || iv == 21) {
          if (units_group++) return fail(kModalGroupViolation);
          inches = iv == 20;
        } else if (iv == 4) {
          if (jog) return fail(kInvalidJogCommand);
          if (nonmodal++) return fail(kModalGroupViolation);
          dwell = true;
        } else if (iv == 53) {
          if (nonmodal++) return fail(kModalGroupViolation);
        } else if (iv == 17 || iv == 54 || iv == 94) {
          if (jog) return fail(kInvalidJogCommand);
        } else {
          return fail(kUnsupportedCommand);
        }
      } else if (letter == 'M') {
        if (!integer) return fail(kUnsupportedCommand);
        if (jog) return fail(kInvalidJogCommand);
        if (iv == 3 || iv == 4 || iv == 5) {
          if (spindle_group++) return fail(kModalGroupViolation);
          spindle = iv;
        } else if (iv == 2 || iv == 30) {
          // Program end: M5, G1, G90 (gc_execute_line's [21. Program flow]).
          if (spindle_group++) return fail(kModalGroupViolation);
          spindle = 5;
          motion = 1;
          relative = false;
          program_end = true;
        } else if (iv != 8 && iv != 9) {
          return fail(kUnsupportedCommand);
        }
      } else if (std::string("XYZFSPN").find(letter) != std::string::npos) {
        if (words.count(letter)) return fail(kWordRepeated);
        words[letter] = value;
      } else if (letter == 'T') {
        if (jog) return fail(kUnusedWords);
      } else {
        return fail(kUnsupportedCommand);
      }
    }
    const double scale = inches ? 25.4 : 1.0;
    const bool axis_words = words.count('X') || words.count('Y') || words.count('Z');
    if (words.count('F') && words['F'] < 0.0) return fail(kNegativeValue);
    if (words.count('S') && words['S'] < 0.0) return fail(kNegativeValue);
    if (jog) {
      if (!words.count('F')) return fail(kUndefinedFeedRate);
      if (words.count('S') || words.count('P')) return fail(kUnusedWords);
    }
    if (words.count('P') && !dwell) return fail(kUnusedWords);
    const double feed = words.count('F') ? words['F'] * scale : feed_;
    const bool motion_now = !jog && axis_words && (motion == 0 || motion == 1);
    // [20. Motion modes]: an explicit G1, or axis words in G1, needs a feed
    // rate, with or without motion ("G1 M3 S500" alone: error:22, as recorded).
    if (!jog && (axis_words || motion_word) && motion == 1 && feed <= 0.0) return fail(kUndefinedFeedRate);
    // The target (mm, machine coordinates: no work offsets here).
    // The parser's position: the end of the last planned block, stranded or not.
    Eigen::Vector3d target = !blocks_.empty() ? blocks_.back().target
                             : !stranded_.empty() ? stranded_.back().target : position_;
    const Eigen::Vector3d base = target;
    const char axes[3] = {'X', 'Y', 'Z'};
    for (int a = 0; a < 3; ++a)
      if (words.count(axes[a])) target[a] = relative ? base[a] + scale * words[axes[a]] : scale * words[axes[a]];
    const bool soft_limits = settings_.at(20) != 0.0;
    auto outside = [&](const Eigen::Vector3d& t) {
      for (int a = 0; a < 3; ++a)
        if (t[a] < 0.0 || t[a] > settings_.at(130 + a)) return true;
      return false;
    };
    const double s = words.count('S') ? words['S'] : s_;
    // Laser-mode flags (gc_execute_line, "If in laser mode, setup laser power").
    bool laser_disable = false, laser_is_motion = false, force_sync = false;
    if (laser_mode() && !jog) {
      laser_disable = motion != 1;
      if (axis_words && motion_now) {
        laser_is_motion = true;
      } else if (spindle_ == 3) {
        if (motion_ == 1 ? laser_disable : !laser_disable) force_sync = true;
      }
    }
    const bool s_sync = !jog && (s != s_ || force_sync) && spindle_ != 5 && !laser_is_motion;
    const bool m_sync = !jog && spindle != spindle_;
    const bool needs_sync = s_sync || m_sync || dwell;
    const bool adds_block = jog ? true : motion_now && (target - base).norm() > 0.0;
    if (dry) {
      if (state_ == State::kCheck) return true;
      if (needs_sync && (!blocks_.empty() || moving())) return false;  // protocol_buffer_synchronize()
      if (adds_block && blocks_.size() >= kPlanner) return false;      // mc_line(): planner full
      return true;
    }
    if (jog) {
      if (soft_limits && outside(target)) return fail(kTravelExceeded);
    } else if (motion_now && soft_limits && outside(target)) {
      // limits_soft_check(): a critical soft-limit alarm.
      if (state_ != State::kCheck) {
        status(kOk);
        on_soft_limit();
        return true;
      }
    }
    if (state_ == State::kCheck) {
      // Check mode: the parser state changes, nothing moves or lights.
      motion_ = motion, spindle_ = spindle, relative_ = relative, inches_ = inches, s_ = s, feed_ = feed;
      return status(kOk), true;
    }
    if (jog) {
      // jog_execute(): the block carries the parser's spindle state and speed.
      if ((target - base).norm() > 0.0) {
        if (state_ == State::kIdle) wake_stranded();
        blocks_.push_back({target, words['F'] * scale, true, spindle_, s_});
        if (state_ == State::kIdle) state_ = State::kJog;
      } else if (laser_mode() && spindle_ == 3 && blocks_.empty()) {
        spindle_set_state(3, s_);  // mc_line(): PLAN_EMPTY_BLOCK with M3 syncs the laser
      }
      return true;  // status by system_command()
    }
    // [4. Set spindle speed]
    if (s != s_ || force_sync) {
      if (spindle_ != 5 && !laser_is_motion) spindle_set_state(spindle_, laser_disable ? 0.0 : s);
      s_ = s;
    }
    const double block_s = laser_disable ? 0.0 : s_;
    // [7. Spindle control]
    if (spindle != spindle_) {
      spindle_set_state(spindle, block_s);
      spindle_ = spindle;
    }
    motion_ = motion;
    relative_ = relative;
    inches_ = inches;
    feed_ = feed;
    if (motion_now) {
      if ((target - base).norm() > 0.0) {
        if (state_ == State::kIdle) wake_stranded();
        blocks_.push_back({target, motion == 0 ? options_.max_feed : feed, false, spindle_, block_s});
        if (state_ == State::kIdle) state_ = State::kRun;  // protocol_auto_cycle_start()
      } else if (laser_mode() && spindle_ == 3) {
        spindle_set_state(3, block_s);  // mc_line(): a zero-length M3 move syncs the laser
      }
    }
    if (program_end) reply("[MSG:Pgm End]\r\n");
    status(kOk);
    return true;
  }

  // st_wake_up() runs the stranded segments before the new motion.
  void wake_stranded() {
    for (auto it = stranded_.rbegin(); it != stranded_.rend(); ++it) blocks_.push_front(*it);
    stranded_.clear();
  }

  void on_soft_limit() {
    pwm_ = 0.0;
    blocks_.clear();
    speed_ = 0.0;
    state_ = State::kAlarm;
    critical_ = true;
    reply("ALARM:2\r\n[MSG:Reset to continue]\r\n");
  }

  std::string rx_;
  std::deque<Block> blocks_, stranded_;
  long edge_events_ = 0;
  std::map<int, double> settings_;
  State state_ = State::kIdle;
  bool hold_complete_ = false, decelerating_ = false, jog_cancel_ = false;
  bool critical_ = false, cycle_stop_pending_ = false, status_requested_ = false;
  bool stale_cancel_ = false, suspended_idle_ = false;
  bool block_started_ = false, rate_adjusted_ = false;
  Eigen::Vector3d started_target_ = Eigen::Vector3d::Zero();
  double homing_left_ = 0.0, sim_time_ = 0.0, busy_until_ = 0.0, hold_pin_until_ = -1.0;
  std::string pending_output_;
  // The parser's modal state (gc_state).
  int motion_ = 0, spindle_ = 5;
  double s_ = 0.0, feed_ = 0.0;
  bool relative_ = false, inches_ = false;
  double pwm_ = 0.0;  // the spindle output in S units (sys.spindle_speed, FS's second field)
  int wco_counter_ = 0, ovr_counter_ = 0;
  int last_status_ = kOk;
};

}  // namespace

std::unique_ptr<Emulator> make_grbl_emulator(const EmulatorOptions& options, std::string* error) {
  auto e = std::unique_ptr<Emulator>(new GrblEmulator(options, nullptr, error));
  return e->device().empty() ? nullptr : std::move(e);
}

namespace internal {
std::unique_ptr<Emulator> make_simulated_grbl_emulator(const EmulatorOptions& options,
                                                       const SimulatedDevice& device) {
  std::string unused;
  return std::unique_ptr<Emulator>(new GrblEmulator(options, &device, &unused));
}
}  // namespace internal

}  // namespace marangoni::hw
