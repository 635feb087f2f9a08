#include "marangoni/hw/gantry_driver.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace marangoni::hw {

std::unique_ptr<GantryDriver> make_grbl_driver(std::unique_ptr<Port> port, const GantryConfig& c);
std::unique_ptr<GantryDriver> make_marlin_driver(std::unique_ptr<Port> port, const GantryConfig& c);

const char* to_string(Dialect d) {
  switch (d) {
    case Dialect::kAuto: return "auto";
    case Dialect::kGrbl: return "grbl";
    case Dialect::kMarlin: return "marlin";
  }
  return "?";
}

GantryDriver::GantryDriver(std::unique_ptr<Port> port, const GantryConfig& config, Dialect dialect)
    : port_(std::move(port)), config_(config), dialect_(dialect) {
  last_target_ = last_reply_ = last_poll_ = last_moved_ = now();
}

GantryDriver::~GantryDriver() { stop_service(); }

void GantryDriver::simulate(const TimeSource* clock, std::function<void()> step_world) {
  clock_ = clock;
  step_world_ = std::move(step_world);
  last_target_ = last_reply_ = last_poll_ = last_moved_ = now();
}

void GantryDriver::stop_service() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
}

bool GantryDriver::start(const std::string& greeting, std::string* error) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    log_.push_back({now(), false, greeting});
    handle_bytes(greeting);
  }
  running_ = true;
  if (!step_world_) thread_ = std::thread([this] { service_loop(); });
  std::unique_lock<std::mutex> lock(mutex_);
  if (!handshake(lock, error)) return false;
  last_reply_ = now();
  return true;
}

void GantryDriver::disconnect() {
  if (!running_) return;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    request_laser(0.0);
    status_.laser_on = false;
    status_.power = 0.0;
    // The off command must be executed before the service thread ends; if the
    // controller does not confirm it, the fault stop (GRBL: soft reset).
    const LaserOffCheck check = check_laser_off(lock, Millis(1500));
    if (!check.verified && !port_->lost() && !halted_) send_fault_stop();
    if (!port_->lost()) wait_for(lock, Millis(100), [this] { return port_->lost() || drained(); });
  }
  stop_service();
}

LaserOffCheck GantryDriver::verify_laser_off(Millis timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  return check_laser_off(lock, timeout);
}

std::vector<std::pair<std::string, int>> GantryDriver::error_counts() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return {error_counts_.begin(), error_counts_.end()};
}

Vec2 GantryDriver::to_controller(const Vec2& x) const {
  return {config_.axes.offset.x() + config_.axes.x_scale * x.x(),
          config_.axes.offset.y() + config_.axes.y_scale * x.y()};
}

Vec2 GantryDriver::from_controller(const Vec2& mm) const {
  return {(mm.x() - config_.axes.offset.x()) / config_.axes.x_scale,
          (mm.y() - config_.axes.offset.y()) / config_.axes.y_scale};
}

bool GantryDriver::in_work_area(const Vec2& target, Vec2* clamped) const {
  *clamped = config_.work_area.clamp(target);
  return config_.work_area.contains(target);
}

bool GantryDriver::write_raw(const std::string& bytes) {
  if (port_->lost()) return false;
  log_.push_back({now(), true, bytes});
  std::string error;
  if (!port_->write(bytes, &error)) {
    record_fault("port lost", "port lost: " + error);
    return false;
  }
  return true;
}

void GantryDriver::record_fault(const std::string& cause, const std::string& what, bool command_off) {
  ++fault_events_;  // every event, also those of a cause already recorded
  if (std::find(fault_causes_.begin(), fault_causes_.end(), cause) != fault_causes_.end()) return;
  fault_causes_.push_back(cause);
  Fault f;
  f.seen = now();
  f.cause = cause;
  f.what = what;
  const bool first = !halted_;
  halted_ = true;  // before the stop: a write that fails inside it records its own cause
  status_.laser_on = false;
  status_.power = 0.0;
  if (first && command_off && !port_->lost()) f.off_written = send_fault_stop();
  f.laser_off = now();
  faults_.push_back(f);
  log_.push_back({f.seen, false, "fault: " + what});
  changed_.notify_all();
}

bool GantryDriver::home(std::string* error) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (port_->lost()) {
    *error = "the gantry's port is lost";
    return false;
  }
  status_.laser_on = false;
  status_.power = 0.0;
  long_operation_ = true;
  const bool ok = send_home(lock, error);
  long_operation_ = false;
  last_target_ = last_reply_ = now();
  awaiting_reply_ = false;
  return ok;
}

bool GantryDriver::unlock(std::string* error) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (port_->lost()) {
    *error = "the gantry's port is lost: reconnect";
    return false;
  }
  const bool ok = send_unlock(lock, error);
  last_target_ = last_reply_ = now();
  awaiting_reply_ = false;
  return ok;
}

bool GantryDriver::retarget(const Vec2& target, std::string* error, double feed) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (!(feed >= 0.0) || !std::isfinite(feed)) {
    *error = fmt::format("feed {} mm/min: must be >= 0 (0: the configured {} mm/min)", feed, config_.feed);
    return false;
  }
  feed_ = feed > 0.0 ? feed : config_.feed;
  if (port_->lost()) {
    *error = "the gantry's port is lost";
    return false;
  }
  Vec2 clamped;
  if (!std::isfinite(target.x()) || !std::isfinite(target.y())) {
    *error = "target is not finite";
    return false;
  }
  if (!in_work_area(target, &clamped) && !config_.clamp_targets) {
    const auto& a = config_.work_area;
    *error = fmt::format("target ({:.3f}, {:.3f}) mm is outside the work area x in [{:.3f}, {:.3f}], "
                         "y in [{:.3f}, {:.3f}] mm: refused", 1e3 * target.x(), 1e3 * target.y(),
                         1e3 * a.lower.x(), 1e3 * a.upper.x(), 1e3 * a.lower.y(), 1e3 * a.upper.y());
    log_.push_back({now(), false, "refused: " + *error});
    return false;
  }
  if (halted_) {
    *error = halt_message();
    return false;
  }
  last_target_ = now();
  send_target(to_controller(clamped));
  return true;
}

bool GantryDriver::set_laser(double watts, std::string* error) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (port_->lost()) {
    *error = "the gantry's port is lost";
    return false;
  }
  if (!(watts >= 0.0) || watts > config_.max_power * (1 + 1e-12)) {
    *error = fmt::format("laser power {} W outside [0, {}] W", watts, config_.max_power);
    return false;
  }
  if (halted_ && watts > 0.0) {
    *error = halt_message();
    return false;
  }
  if (watts > 0.0 && !status_.laser_on) last_moved_ = now();  // the still-time starts with the laser
  request_laser(watts / config_.max_power);
  status_.laser_on = watts > 0.0;
  status_.power = watts;
  return true;
}

void GantryDriver::laser_off() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!port_->lost()) request_laser(0.0);
  status_.laser_on = false;
  status_.power = 0.0;
}

void GantryDriver::emergency_stop() {
  std::lock_guard<std::mutex> lock(mutex_);
  status_.laser_on = false;
  status_.power = 0.0;
  halted_ = true;
  if (!port_->lost()) send_emergency();
}

std::string GantryDriver::halt_message() const {
  std::string why = faults_.empty() ? std::string("a fault") : faults_.back().what;
  return "the driver is halted after " + why +
         ": recover explicitly (unlock(), `marangoni gantry unlock`, home, or reconnect)";
}

GantryStatus GantryDriver::status() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return status_;
}
std::vector<Fault> GantryDriver::faults() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return faults_;
}
std::vector<LogEntry> GantryDriver::log() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return log_;
}
bool GantryDriver::healthy() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return !port_->lost() && !halted_;
}
bool GantryDriver::halted() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return halted_;
}

void GantryDriver::handle_bytes(const std::string& bytes) {
  partial_ += bytes;
  std::size_t at;
  while ((at = partial_.find_first_of("\r\n")) != std::string::npos) {
    std::string line = partial_.substr(0, at);
    partial_.erase(0, at + 1);
    if (line.empty()) continue;
    on_line(line);
    changed_.notify_all();
  }
}

void GantryDriver::watchdog(Clock::time_point now) {
  if (halted_ || long_operation_) return;
  if (status_.laser_on && now - last_target_ > config_.target_deadline) {
    record_fault("deadline", fmt::format("no new target for {} ms (deadline {} ms)",
                             std::chrono::duration_cast<Millis>(now - last_target_).count(),
                             config_.target_deadline.count()));
    return;
  }
  if (awaiting_reply_ && now - awaiting_since_ > config_.response_timeout) {
    record_fault("timeout", fmt::format("the controller did not answer within {} ms", config_.response_timeout.count()));
    awaiting_reply_ = false;
    return;
  }
  if (status_.laser_on && now - last_moved_ > config_.max_still_on) {
    record_fault("still", fmt::format("the laser was on for {} ms without motion (limit {} ms)",
                             std::chrono::duration_cast<Millis>(now - last_moved_).count(),
                             config_.max_still_on.count()));
  }
}

void GantryDriver::service_loop() {
  std::string bytes, error;
  while (running_) {
    bytes.clear();
    const bool ok = port_->read(&bytes, Millis(2), &error);
    std::lock_guard<std::mutex> lock(mutex_);
    if (!service_once(bytes, ok, error, now())) break;
  }
}

void GantryDriver::service_step() {
  if (!running_ || service_ended_) return;
  std::string bytes, error;
  const bool ok = port_->read(&bytes, Millis(0), &error);
  std::lock_guard<std::mutex> lock(mutex_);
  service_ended_ = !service_once(bytes, ok, error, now());
}

bool GantryDriver::service_once(const std::string& bytes, bool ok, const std::string& error,
                                Clock::time_point now) {
  if (!bytes.empty()) {
    log_.push_back({now, false, bytes});
    handle_bytes(bytes);
  }
  if (!ok) {
    record_fault("port lost", "port lost: " + error);
    changed_.notify_all();
    return false;
  }
  if (status_.position != last_position_ &&
      (status_.position - last_position_).norm() > config_.still_tolerance) {
    last_position_ = status_.position;
    last_moved_ = now;
  }
  if (now - last_poll_ >= config_.status_interval) {
    last_poll_ = now;
    poll_status();
  }
  service_queue();
  watchdog(now);
  return true;
}

std::unique_ptr<GantryDriver> connect_gantry(std::unique_ptr<Port> port, const GantryConfig& config,
                                             std::string* error) {
  return internal::connect_gantry(std::move(port), config, wall_clock(), nullptr, error);
}

std::unique_ptr<GantryDriver> internal::connect_gantry(std::unique_ptr<Port> port, const GantryConfig& config,
                                                       const TimeSource& clock, std::function<void()> step_world,
                                                       std::string* error) {
  // The greeting: GRBL "Grbl 1.1h ['$' for help]", Marlin "start" then "echo:...".
  std::string greeting;
  Dialect found = Dialect::kAuto;
  const auto begin = clock.now(), deadline = begin + config.greeting_timeout;
  bool asked = false;
  while (clock.now() < deadline && found == Dialect::kAuto) {
    if (!port->read(&greeting, Millis(20), error)) return nullptr;
    if (greeting.find("Grbl ") != std::string::npos || (asked && greeting.find("<") != std::string::npos &&
                                                         greeting.find("|MPos:") != std::string::npos))
      found = Dialect::kGrbl;
    else if (greeting.find("start") != std::string::npos || greeting.find("Marlin") != std::string::npos)
      found = Dialect::kMarlin;
    if (found == Dialect::kAuto && !asked && greeting.empty() &&
        clock.now() > begin + config.greeting_timeout / 2) {
      // A board that did not reset on open, or one still booting: ask GRBL for a
      // status report, once. (Not a soft reset: one that reached a board
      // still in its boot loader would reset GRBL after its welcome, in the
      // middle of the handshake, as the firmware did in the conformance run.)
      asked = true;
      port->write("?", error);
    }
  }
  if (found == Dialect::kAuto) {
    *error = fmt::format("{}: no GRBL or Marlin greeting within {} ms (got {} bytes)", port->name(),
                         config.greeting_timeout.count(), greeting.size());
    return nullptr;
  }
  if (config.dialect != Dialect::kAuto && config.dialect != found) {
    *error = fmt::format("{}: the controller speaks {}, the configuration says {}", port->name(),
                         to_string(found), to_string(config.dialect));
    return nullptr;
  }
  // Marlin prints more after "start"; let it finish before the handshake.
  if (found == Dialect::kMarlin) {
    const auto quiet = clock.now() + Millis(100);
    while (clock.now() < quiet)
      if (!port->read(&greeting, Millis(20), error)) return nullptr;
  }
  // Settings that only the other dialect understands become this one's defaults:
  // the EvoBot's X/Z plane and M286 laser for Marlin, M4 for GRBL.
  GantryConfig c = config;
  const bool spindle = c.laser == LaserCommand::kSpindleDynamic || c.laser == LaserCommand::kSpindleConstant;
  if (found == Dialect::kMarlin && spindle) {
    c.laser = LaserCommand::kM286;
    if (c.axes.x == 'X' && c.axes.y == 'Y') c.axes.y = 'Z';
  }
  if (found == Dialect::kGrbl && !spindle) c.laser = LaserCommand::kSpindleDynamic;
  auto driver = found == Dialect::kGrbl ? make_grbl_driver(std::move(port), c)
                                        : make_marlin_driver(std::move(port), c);
  if (step_world) driver->simulate(&clock, std::move(step_world));
  if (!driver->start(greeting, error)) return nullptr;
  return driver;
}

}  // namespace marangoni::hw
