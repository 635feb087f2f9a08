#include "marangoni/hw/emulator.h"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fmt/format.h>
#include <map>

#include "marangoni/hw/protocol.h"

namespace marangoni::hw {

const char* to_string(FaultKind f) {
  switch (f) {
    case FaultKind::kNone: return "none";
    case FaultKind::kDropBytes: return "dropped bytes";
    case FaultKind::kGarble: return "garbled bytes";
    case FaultKind::kSilent: return "silent device";
    case FaultKind::kDelayOk: return "delayed ok";
    case FaultKind::kAlarm: return "spontaneous alarm";
    case FaultKind::kReset: return "spontaneous reset";
    case FaultKind::kDisconnect: return "disconnect";
  }
  return "?";
}

Emulator::Emulator(const EmulatorOptions& options, std::string* error)
    : options_(options), rng_(options.seed) {
  if (!open_pseudo_terminal(&pty_, error)) pty_.master = -1;
}

Emulator::~Emulator() { stop(); }

bool Emulator::start() {
  if (pty_.master < 0) return false;
  running_ = true;
  thread_ = std::thread([this] { loop(); });
  return true;
}

void Emulator::stop() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> lock(mutex_);
  if (pty_.master >= 0 && !closed_) ::close(pty_.master);
  closed_ = true;
}

void Emulator::inject(FaultKind fault) {
  std::lock_guard<std::mutex> lock(mutex_);
  fault_ = fault;
  fault_time_ = Clock::now();
  if (fault == FaultKind::kAlarm) on_alarm();
  if (fault == FaultKind::kReset) on_reset();
  if (fault == FaultKind::kDisconnect && !closed_) {
    ::close(pty_.master);
    closed_ = true;
    set_laser(0.0);  // a board that loses USB power goes dark... the test checks the driver
  }
}

Clock::time_point Emulator::fault_time() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return fault_time_;
}
Eigen::Vector3d Emulator::position_mm() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return position_;
}
double Emulator::laser_watts() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return watts_;
}
std::vector<LaserEvent> Emulator::laser_events() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return laser_;
}
std::vector<std::pair<Clock::time_point, std::string>> Emulator::received_lines() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return lines_;
}

void Emulator::reply(const std::string& text) {
  if (closed_ || fault_ == FaultKind::kSilent) return;
  if (fault_ == FaultKind::kDelayOk) {
    delayed_.push_back({Clock::now() + options_.delay, text});
    return;
  }
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(pty_.master, text.data() + done, text.size() - done);
    if (n <= 0) break;  // the host is not reading: the bytes are lost, as on a real line
    done += std::size_t(n);
  }
}

void Emulator::set_laser(double watts) {
  if (watts == watts_) return;
  watts_ = watts;
  laser_.push_back({Clock::now(), watts});
}

void Emulator::note_line(const std::string& line) { lines_.push_back({Clock::now(), line}); }

bool Emulator::advance(std::deque<Block>* blocks, double dt) {
  // Along the current block at its feed with the acceleration limit; the
  // next block continues at speed (the planner's junction), the last one
  // decelerates to arrive at rest.
  double remaining_time = dt;
  while (!blocks->empty() && remaining_time > 0.0) {
    Block& b = blocks->front();
    const Eigen::Vector3d d = b.target - position_;
    const double dist = d.norm();
    const double v_max = std::min(b.feed, options_.max_feed) / 60.0;  // mm/s
    if (dist < 1e-9) {
      blocks->pop_front();
      continue;
    }
    const bool last = blocks->size() == 1;
    const double v_stop = std::sqrt(2.0 * options_.acceleration * dist);
    const double v_target = last ? std::min(v_max, v_stop) : v_max;
    speed_ = speed_ < v_target ? std::min(v_target, speed_ + options_.acceleration * remaining_time)
                               : std::max(v_target, speed_ - options_.acceleration * remaining_time);
    const double step = speed_ * remaining_time;
    if (step >= dist) {
      position_ = b.target;
      remaining_time -= speed_ > 0 ? dist / speed_ : remaining_time;
      blocks->pop_front();
      if (blocks->empty()) speed_ = 0.0;
    } else {
      position_ += d / dist * step;
      remaining_time = 0.0;
    }
  }
  return !blocks->empty();
}

void Emulator::loop() {
  auto last = Clock::now();
  char buffer[512];
  while (running_) {
    std::this_thread::sleep_for(std::chrono::microseconds(500));
    std::lock_guard<std::mutex> lock(mutex_);
    if (closed_) continue;
    // The device side opened (POLLHUP clears): the board resets and greets.
    pollfd p{pty_.master, POLLIN, 0};
    ::poll(&p, 1, 0);
    const bool open_now = !(p.revents & POLLHUP);
    if (open_now && !device_open_) {
      greet_pending_ = true;
      greet_at_ = Clock::now() + options_.boot_delay;
    }
    device_open_ = open_now;
    if (greet_pending_ && Clock::now() >= greet_at_ && device_open_) {
      greet_pending_ = false;
      on_reset();
    }
    if (!device_open_) continue;
    const ssize_t n = ::read(pty_.master, buffer, sizeof buffer);
    for (ssize_t i = 0; i < n; ++i) {
      char c = buffer[i];
      if (fault_ == FaultKind::kSilent) continue;
      std::uniform_real_distribution<double> u(0.0, 1.0);
      if (fault_ == FaultKind::kDropBytes && u(rng_) < options_.rate) continue;
      if (fault_ == FaultKind::kGarble && u(rng_) < options_.rate) c = char(c ^ (1 << (rng_() % 7)));
      on_byte(c);
    }
    const auto now = Clock::now();
    while (!delayed_.empty() && delayed_.front().first <= now) {
      const std::string text = delayed_.front().second;
      delayed_.pop_front();
      const FaultKind keep = fault_;
      fault_ = FaultKind::kNone;
      reply(text);
      fault_ = keep;
    }
    const double dt = std::chrono::duration<double>(now - last).count() * options_.time_scale;
    last = now;
    if (fault_ != FaultKind::kSilent) tick(dt);
  }
}

// ---- GRBL 1.1 ------------------------------------------------------------------

namespace {

constexpr std::size_t kGrblRx = 128;
constexpr std::size_t kGrblPlanner = 15;
const char* kGrblWelcome = "\r\nGrbl 1.1h ['$' for help]\r\n";

class GrblEmulator final : public Emulator {
 public:
  GrblEmulator(const EmulatorOptions& o, std::string* error) : Emulator(o, error) {
    settings_ = {{0, 10},   {1, 25},     {2, 0},      {3, 0},      {4, 0},     {5, 0},     {6, 0},
                 {10, 1},   {11, 0.010}, {12, 0.002}, {13, 0},     {20, 0},    {21, 0},    {22, 0},
                 {23, 0},   {24, 25},    {25, 500},   {26, 250},   {27, 1},    {30, 1000}, {31, 0},
                 {32, 0},   {100, 250},  {101, 250},  {102, 250},  {110, 500}, {111, 500}, {112, 500},
                 {120, 10}, {121, 10},   {122, 10},   {130, 200},  {131, 200}, {132, 200}};
    if (pty_.master >= 0) start();
  }
  ~GrblEmulator() override { stop(); }

 private:
  void on_byte(char c) override {
    switch (static_cast<unsigned char>(c)) {
      case '?': report(); return;
      case '!':
        if (state_ == "Run" || state_ == "Jog") state_ = "Hold:0";
        update_laser();
        return;
      case '~':
        if (state_.rfind("Hold", 0) == 0) state_ = blocks_.empty() ? "Idle" : (blocks_.front().jog ? "Jog" : "Run");
        update_laser();
        return;
      case 0x18: on_reset(); return;
      case 0x85:  // jog cancel: flush the jog blocks, stop
        if (state_ == "Jog" || (state_.rfind("Hold", 0) == 0 && !blocks_.empty() && blocks_.front().jog)) {
          std::deque<Block> keep;
          for (const Block& b : blocks_)
            if (!b.jog) keep.push_back(b);
          blocks_ = keep;
          speed_ = 0.0;  // decelerated within the emulator's tick
          state_ = blocks_.empty() ? "Idle" : "Run";
        }
        return;
      default: break;
    }
    if (static_cast<unsigned char>(c) >= 0x80) return;  // other real-time overrides: ignored
    if (rx_.size() >= kGrblRx) {
      ++protocol_errors_;  // the host overflowed the RX buffer: GRBL would lose this byte
      return;
    }
    rx_ += c;
  }

  void on_reset() override {
    rx_.clear();
    blocks_.clear();
    speed_ = 0.0;
    spindle_ = 5;
    state_ = state_ == "Alarm" ? "Alarm" : "Idle";
    update_laser();
    greet();
  }
  void greet() override { reply(kGrblWelcome); }
  void on_alarm() override {
    blocks_.clear();
    speed_ = 0.0;
    state_ = "Alarm";
    update_laser();
    reply("ALARM:1\r\n[MSG:Reset to continue]\r\n");
  }

  void report() {
    const double free_planner = double(kGrblPlanner - std::min(kGrblPlanner, blocks_.size()));
    std::string s = fmt::format("<{}|MPos:{:.3f},{:.3f},{:.3f}|Bf:{:.0f},{}|FS:{:.0f},{:.0f}", state_, position_.x(),
                                position_.y(), position_.z(), free_planner, kGrblRx - rx_.size(), speed_ * 60.0, s_);
    if (++reports_ % 10 == 1) s += "|WCO:0.000,0.000,0.000";
    reply(s + ">\r\n");
  }

  void update_laser() {
    const bool dark = spindle_ == 5 || state_ == "Alarm" || state_.rfind("Hold", 0) == 0;
    const double fraction = std::clamp(s_ / settings_[30], 0.0, 1.0);
    double w = dark ? 0.0 : fraction * options_.laser_watts;
    if (spindle_ == 4 && !dark) w = speed_ > 0.0 ? w : 0.0;  // M4: dark when motion stops
    set_laser(w);
  }

  void tick(double dt) override {
    // Lines leave the RX buffer while the planner has room.
    std::size_t at;
    while (blocks_.size() < kGrblPlanner && (at = rx_.find('\n')) != std::string::npos) {
      std::string line = rx_.substr(0, at);
      rx_.erase(0, at + 1);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      note_line(line);
      execute(line);
    }
    if (state_ == "Run" || state_ == "Jog") {
      const bool moving = advance(&blocks_, dt);
      if (!moving) state_ = "Idle";
      else state_ = blocks_.front().jog ? "Jog" : "Run";
    }
    update_laser();
  }

  void execute(const std::string& raw) {
    std::string line;
    for (char c : raw)
      if (c != ' ') line += char(std::toupper(static_cast<unsigned char>(c)));
    if (line.empty()) return reply("ok\r\n");
    if (line[0] == '$') return system_command(line);
    if (state_ == "Alarm") return reply("error:9\r\n");
    motion_block(line, false);
  }

  void system_command(const std::string& line) {
    if (line == "$$") {
      for (const auto& [k, v] : settings_) reply(fmt::format("${}={}\r\n", k, v));
      return reply("ok\r\n");
    }
    if (line == "$X") {
      if (state_ == "Alarm") state_ = "Idle";
      return reply("[MSG:Caution: Unlocked]\r\nok\r\n");
    }
    if (line == "$H") {
      if (state_ != "Idle" && state_ != "Alarm") return reply("error:8\r\n");
      position_.setZero();
      state_ = "Idle";
      return reply("ok\r\n");
    }
    if (line.rfind("$J=", 0) == 0) {
      if (state_ == "Alarm") return reply("error:9\r\n");
      return motion_block(line.substr(3), true);
    }
    const auto eq = line.find('=');
    if (eq != std::string::npos && eq > 1) {
      char* end = nullptr;
      const long key = std::strtol(line.c_str() + 1, &end, 10);
      if (end != line.c_str() + eq || !settings_.count(int(key))) return reply("error:3\r\n");
      settings_[int(key)] = std::atof(line.c_str() + eq + 1);
      return reply("ok\r\n");
    }
    reply("error:3\r\n");
  }

  // G-code words of one block: letters and numbers.
  void motion_block(const std::string& line, bool jog) {
    std::map<char, double> words;
    bool relative = relative_;
    bool motion = jog;
    for (std::size_t i = 0; i < line.size();) {
      const char letter = line[i];
      if (!std::isalpha(static_cast<unsigned char>(letter))) return reply("error:1\r\n");
      char* end = nullptr;
      const double value = std::strtod(line.c_str() + i + 1, &end);
      if (end == line.c_str() + i + 1) return reply("error:2\r\n");
      i = std::size_t(end - line.c_str());
      if (letter == 'G') {
        const int g = int(std::lround(value));
        if (g == 90) relative = false;
        else if (g == 91) relative = true;
        else if (g == 0 || g == 1) motion = true;
        else if (g != 21) return reply("error:20\r\n");
      } else if (letter == 'M') {
        const int m = int(std::lround(value));
        if (jog || (m != 3 && m != 4 && m != 5)) return reply(jog ? "error:16\r\n" : "error:20\r\n");
        spindle_ = m;
      } else if (std::string("XYZFS").find(letter) != std::string::npos) {
        words[letter] = value;
      } else {
        return reply("error:20\r\n");
      }
    }
    if (!jog) relative_ = relative;
    if (words.count('S')) s_ = words['S'];
    if (words.count('F')) feed_ = words['F'];
    if (motion && (words.count('X') || words.count('Y') || words.count('Z'))) {
      if (jog && !words.count('F')) return reply("error:22\r\n");
      Eigen::Vector3d base = blocks_.empty() ? position_ : blocks_.back().target;
      Eigen::Vector3d target = base;
      const char axes[3] = {'X', 'Y', 'Z'};
      for (int a = 0; a < 3; ++a)
        if (words.count(axes[a])) target[a] = relative ? base[a] + words[axes[a]] : words[axes[a]];
      if (settings_[20] == 1.0)
        for (int a = 0; a < 3; ++a)
          if (target[a] < 0.0 || target[a] > settings_[130 + a]) return reply(jog ? "error:15\r\n" : "error:20\r\n");
      blocks_.push_back({target, jog ? words['F'] : feed_, jog});
      if (state_ == "Idle") state_ = jog ? "Jog" : "Run";
    }
    update_laser();
    reply("ok\r\n");
  }

  std::string rx_;
  std::deque<Block> blocks_;
  std::map<int, double> settings_;
  std::string state_ = "Idle";
  int spindle_ = 5;
  double s_ = 0.0, feed_ = 1000.0;
  bool relative_ = false;
  long reports_ = 0;
};

// ---- Marlin 1.0 / EvoBot -------------------------------------------------------

class MarlinEmulator final : public Emulator {
 public:
  MarlinEmulator(const EmulatorOptions& o, std::string* error) : Emulator(o, error) {
    if (pty_.master >= 0) start();
  }
  ~MarlinEmulator() override { stop(); }

 private:
  static constexpr const char* kStart = "start\necho:Marlin 1.0.2 (EvoBot, emulated)\necho:SD init fail\n";

  void on_byte(char c) override {
    if (halted_) return;
    if (c == '\n' || c == '\r') {
      if (!line_.empty()) lines_in_.push_back(line_);
      line_.clear();
      return;
    }
    line_ += c;
  }
  void on_reset() override {
    blocks_.clear();
    lines_in_.clear();
    line_.clear();
    last_line_ = 0;
    speed_ = 0.0;
    set_laser(0.0);
    halted_ = false;
    greet();
  }
  void greet() override { reply(kStart); }
  void on_alarm() override {
    blocks_.clear();
    speed_ = 0.0;
    set_laser(0.0);
    reply("Error:Printer halted. kill() called!\n");
    halted_ = true;
  }

  void tick(double dt) override {
    if (halted_) return;
    if (homing_left_ > 0.0) {
      homing_left_ -= dt;
      busy_clock_ += dt;
      if (busy_clock_ > 0.3) {
        busy_clock_ = 0.0;
        reply("echo:busy: processing\n");
      }
      if (homing_left_ <= 0.0) {
        position_.setZero();
        reply("ok\n");
      }
      return;
    }
    if (waiting_m400_) {
      if (!advance(&blocks_, dt)) {
        waiting_m400_ = false;
        reply("ok\n");
      }
      return;
    }
    while (!lines_in_.empty() && blocks_.size() < 16 && homing_left_ <= 0.0 && !waiting_m400_ && !halted_) {
      const std::string line = lines_in_.front();
      lines_in_.pop_front();
      note_line(line);
      handle(line);
    }
    advance(&blocks_, dt);
  }

  void handle(const std::string& line) {
    std::string command = line;
    if (line[0] == 'N') {
      long n;
      int cs;
      if (!parse_marlin_line(line, &n, &command, &cs)) {
        ++protocol_errors_;
        return reply(fmt::format("Error:No Checksum with line number, Last Line: {}\nResend: {}\nok\n", last_line_,
                                 last_line_ + 1));
      }
      if (marlin_checksum(line.substr(0, line.rfind('*'))) != cs) {
        ++protocol_errors_;
        return reply(fmt::format("Error:checksum mismatch, Last Line: {}\nResend: {}\nok\n", last_line_,
                                 last_line_ + 1));
      }
      const bool m110 = command.rfind("M110", 0) == 0;
      if (!m110 && n != last_line_ + 1) {
        ++protocol_errors_;
        return reply(fmt::format("Error:Line Number is not Last Line Number+1, Last Line: {}\nResend: {}\nok\n",
                                 last_line_, last_line_ + 1));
      }
      last_line_ = n;
      if (m110) {
        const auto p = command.find('N');
        if (p != std::string::npos) last_line_ = std::atol(command.c_str() + p + 1);
      }
    }
    execute(command);
  }

  void execute(const std::string& command) {
    std::map<char, double> w;
    std::string code;
    std::size_t i = 0;
    while (i < command.size() && command[i] != ' ') code += command[i++];
    for (; i < command.size(); ++i) {
      if (!std::isalpha(static_cast<unsigned char>(command[i]))) continue;
      w[char(std::toupper(static_cast<unsigned char>(command[i])))] = std::atof(command.c_str() + i + 1);
    }
    if (code == "G0" || code == "G1") {
      Eigen::Vector3d target = blocks_.empty() ? position_ : blocks_.back().target;
      if (w.count('X')) target.x() = w['X'];
      if (w.count('Y')) target.y() = w['Y'];
      if (w.count('Z')) target.z() = w['Z'];
      if (w.count('F')) feed_ = w['F'];
      blocks_.push_back({target, feed_, false});
      return reply("ok\n");
    }
    if (code == "G28") {
      blocks_.clear();
      homing_left_ = 1.0;
      busy_clock_ = 0.0;
      return;
    }
    if (code == "M114") {
      const Eigen::Vector3d& p = position_;
      return reply(fmt::format("X:{:.2f} Y:{:.2f} Z:{:.2f} E:0.00 Count X: {:.2f} Y:{:.2f} Z:{:.2f}\nok\n", p.x(),
                               p.y(), p.z(), p.x(), p.y(), p.z()));
    }
    if (code == "M400") {
      waiting_m400_ = true;
      return;
    }
    if (code == "M112") {
      blocks_.clear();
      set_laser(0.0);
      halted_ = true;
      return reply("Error:Printer halted. kill() called!\n");
    }
    if (code == "M42") {
      set_laser(std::clamp(w['S'] / 255.0, 0.0, 1.0) * options_.laser_watts);
      return reply("ok\n");
    }
    if (code == "M286") {
      set_laser(w['V'] > 0.5 ? options_.laser_watts : 0.0);
      return reply("ok\n");
    }
    if (code == "G21" || code == "G90" || code == "G91" || code == "M110" || code == "M84" || code == "M105")
      return reply("ok\n");
    reply(fmt::format("echo:Unknown command: \"{}\"\nok\n", command));
  }

  std::string line_;
  std::deque<std::string> lines_in_;
  std::deque<Block> blocks_;
  long last_line_ = 0;
  double feed_ = 3000.0, homing_left_ = 0.0, busy_clock_ = 0.0;
  bool waiting_m400_ = false, halted_ = false;
};

}  // namespace

std::unique_ptr<Emulator> make_grbl_emulator(const EmulatorOptions& options, std::string* error) {
  auto e = std::unique_ptr<Emulator>(new GrblEmulator(options, error));
  return e->device().empty() ? nullptr : std::move(e);
}

std::unique_ptr<Emulator> make_marlin_emulator(const EmulatorOptions& options, std::string* error) {
  auto e = std::unique_ptr<Emulator>(new MarlinEmulator(options, error));
  return e->device().empty() ? nullptr : std::move(e);
}

}  // namespace marangoni::hw
