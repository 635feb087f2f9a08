#include "marangoni/hw/emulator.h"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fmt/format.h>
#include <map>

#include "marangoni/hw/protocol.h"
#include "serial_link.h"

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
    case FaultKind::kSoftReset: return "soft reset";
    case FaultKind::kFeedHold: return "feed hold";
    case FaultKind::kForeignHold: return "foreign hold byte";
  }
  return "?";
}

Emulator::Emulator(const EmulatorOptions& options, const internal::SimulatedDevice* simulated,
                   std::string* error)
    : options_(options), rng_(options.seed) {
  if (simulated) {
    link_ = simulated->link;
    clock_ = simulated->clock;
    last_pump_ = now();
    return;
  }
  if (!open_pseudo_terminal(&pty_, error)) pty_.master = -1;
}

Emulator::~Emulator() { stop(); }

bool Emulator::start() {
  if (pty_.master < 0) return false;
  last_pump_ = Clock::now();
  running_ = true;
  thread_ = std::thread([this] { loop(); });
  return true;
}

void Emulator::stop() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> lock(mutex_);
  if (!closed_) close_device();
  closed_ = true;
}

void Emulator::close_device() {
  if (link_) link_->device_closed = true;
  else if (pty_.master >= 0) ::close(pty_.master);
}

bool Emulator::host_side_open() {
  if (link_) return link_->host_open;
  // The device side opened: POLLHUP clears.
  pollfd p{pty_.master, POLLIN, 0};
  ::poll(&p, 1, 0);
  return !(p.revents & POLLHUP);
}

void Emulator::read_device(Clock::time_point now, std::string* bytes) {
  if (link_) return link_->to_device.receive(now, bytes);
  char buffer[512];
  const ssize_t n = ::read(pty_.master, buffer, sizeof buffer);
  if (n > 0) bytes->append(buffer, std::size_t(n));
}

void Emulator::write_device(const std::string& text) {
  if (link_) return link_->to_host.send(text, now());
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(pty_.master, text.data() + done, text.size() - done);
    if (n <= 0) break;  // the host is not reading: the bytes are lost, as on a real line
    done += std::size_t(n);
  }
}

void Emulator::inject(FaultKind fault) {
  std::lock_guard<std::mutex> lock(mutex_);
  fault_ = fault;
  fault_time_ = now();
  if (fault == FaultKind::kAlarm) on_alarm();
  if (fault == FaultKind::kReset) on_reset();
  if (fault == FaultKind::kSoftReset || fault == FaultKind::kFeedHold || fault == FaultKind::kForeignHold)
    on_fault(fault);
  if (fault == FaultKind::kDisconnect && !closed_) {
    close_device();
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
    delayed_.push_back({now() + options_.delay, text});
    return;
  }
  write_device(text);
}

void Emulator::set_laser(double watts) {
  if (watts == watts_) return;
  watts_ = watts;
  laser_.push_back({now(), watts});
}

void Emulator::note_line(const std::string& line) { lines_.push_back({now(), line}); }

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
  while (running_) {
    std::this_thread::sleep_for(std::chrono::microseconds(500));
    std::lock_guard<std::mutex> lock(mutex_);
    pump(Clock::now());
  }
}

void Emulator::step(Clock::time_point now) {
  std::lock_guard<std::mutex> lock(mutex_);
  pump(now);
}

void Emulator::pump(Clock::time_point now) {
  if (closed_) return;
  // The host side opened: the board resets and greets after its boot time.
  const bool open_now = host_side_open();
  if (open_now && !device_open_) {
    greet_pending_ = true;
    greet_at_ = now + options_.boot_delay;
  }
  device_open_ = open_now;
  if (greet_pending_ && now >= greet_at_ && device_open_) {
    greet_pending_ = false;
    on_reset();
  }
  if (!device_open_) return;
  std::string bytes;
  read_device(now, &bytes);
  for (char c : bytes) {
    if (fault_ == FaultKind::kSilent) continue;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    if (fault_ == FaultKind::kDropBytes && u(rng_) < options_.rate) continue;
    if (fault_ == FaultKind::kGarble && u(rng_) < options_.rate) c = char(c ^ (1 << (rng_() % 7)));
    on_byte(c);
  }
  while (!delayed_.empty() && delayed_.front().first <= now) {
    const std::string text = delayed_.front().second;
    delayed_.pop_front();
    const FaultKind keep = fault_;
    fault_ = FaultKind::kNone;
    reply(text);
    fault_ = keep;
  }
  const double dt = std::chrono::duration<double>(now - last_pump_).count() * options_.time_scale;
  last_pump_ = now;
  if (fault_ != FaultKind::kSilent) tick(dt);
}

namespace {

// ---- Marlin 1.0 / EvoBot -------------------------------------------------------

class MarlinEmulator final : public Emulator {
 public:
  MarlinEmulator(const EmulatorOptions& o, const internal::SimulatedDevice* simulated, std::string* error)
      : Emulator(o, simulated, error) {
    if (pty_.master >= 0) start();
  }
  ~MarlinEmulator() override { stop(); }

 private:
  static constexpr const char* kStart = "start\necho:Marlin 1.0.2 (EvoBot, emulated)\necho:SD init fail\n";

  // get_command(): lines move from the 128-byte serial ring into the
  // 4-line command buffer (BUFSIZE) while it has room; a full ring loses bytes.
  void on_byte(char c) override {
    if (halted_) return;  // kill(): interrupts off, nothing is read
    if (rx_.size() >= 127) {
      ++protocol_errors_;
      return;
    }
    rx_ += c;
    move_lines();
  }
  void move_lines() {
    std::size_t at;
    while (lines_in_.size() < 4 && (at = rx_.find_first_of("\r\n")) != std::string::npos) {
      const std::string line = rx_.substr(0, at);
      rx_.erase(0, at + 1);
      if (!line.empty()) lines_in_.push_back(line);
    }
  }
  void on_reset() override {
    blocks_.clear();
    lines_in_.clear();
    rx_.clear();
    last_line_ = 0;
    speed_ = 0.0;
    set_laser(0.0);
    halted_ = false;
    greet();
  }
  void greet() override { reply(kStart); }
  // kill() (e.g. a thermal runaway): heaters and steppers off, M42/M286
  // outputs untouched, then an endless loop until reset.
  void on_alarm() override {
    blocks_.clear();
    speed_ = 0.0;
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
      move_lines();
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
      homing_left_ = options_.homing_seconds;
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
      blocks_.clear();  // kill(): the laser output keeps its state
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

  std::string rx_;
  std::deque<std::string> lines_in_;
  std::deque<Block> blocks_;
  long last_line_ = 0;
  double feed_ = 3000.0, homing_left_ = 0.0, busy_clock_ = 0.0;
  bool waiting_m400_ = false, halted_ = false;
};

}  // namespace

std::unique_ptr<Emulator> make_marlin_emulator(const EmulatorOptions& options, std::string* error) {
  auto e = std::unique_ptr<Emulator>(new MarlinEmulator(options, nullptr, error));
  return e->device().empty() ? nullptr : std::move(e);
}

namespace internal {
std::unique_ptr<Emulator> make_simulated_marlin_emulator(const EmulatorOptions& options,
                                                         const SimulatedDevice& device) {
  std::string unused;
  return std::unique_ptr<Emulator>(new MarlinEmulator(options, &device, &unused));
}
}  // namespace internal

}  // namespace marangoni::hw
