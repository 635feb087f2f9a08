#include "marangoni/hw/simulated_gantry.h"

#include <fmt/format.h>

#include <algorithm>

#include "serial_link.h"

namespace marangoni::hw {
namespace internal {

void SerialWire::send(std::string_view bytes, Clock::time_point now) {
  if (now >= free_at_) {  // the wire is idle: a new burst
    burst_start_ = now;
    burst_bytes_ = 0;
  }
  for (char c : bytes) {
    ++burst_bytes_;
    // k * 10 / baud s in ns, rounded: exact to 1 ns for any k.
    const long long ns = (burst_bytes_ * 10'000'000'000LL + baud_ / 2) / baud_;
    free_at_ =
        burst_start_ + std::chrono::duration_cast<Clock::duration>(std::chrono::nanoseconds(ns));
    transit_.push_back({free_at_, c});
  }
}

void SerialWire::receive(Clock::time_point now, std::string* out) {
  while (!transit_.empty() && transit_.front().first <= now) {
    out->push_back(transit_.front().second);
    transit_.pop_front();
  }
}

namespace {

// The host end of the link as a Port. read() with a timeout runs the world
// (not the driver: connect_gantry's greeting loop reads before there is one)
// tick by tick until bytes arrive or the timeout passes in simulated time.
class LinkPort final : public Port {
 public:
  LinkPort(SerialLink* link, const TimeSource* clock, std::function<void()> step_world)
      : link_(link),
        clock_(clock),
        step_world_(std::move(step_world)),
        name_(fmt::format("simulated line ({} baud)", link->to_device.baud())) {
    link_->host_open = true;
  }
  ~LinkPort() override { link_->host_open = false; }

  bool write(std::string_view bytes, std::string* error) override {
    if (lost_) return fail("the port is lost", error);
    if (link_->device_closed) return fail("write failed: the device went away", error);
    link_->to_device.send(bytes, clock_->now());
    return true;
  }
  bool read(std::string* out, Millis timeout, std::string* error) override {
    if (lost_) return fail("the port is lost", error);
    const Clock::time_point end = clock_->now() + timeout;
    while (true) {
      // A device that went away takes its bytes in flight with it (USB unplugged).
      if (link_->device_closed) return fail("end of file: the device went away", error);
      const std::size_t before = out->size();
      link_->to_host.receive(clock_->now(), out);
      if (out->size() > before) return true;
      if (clock_->now() >= end) return true;
      step_world_();
    }
  }
  void discard_input() override {
    std::string sink;
    link_->to_host.receive(clock_->now(), &sink);
  }
  bool lost() const override { return lost_; }
  const std::string& name() const override { return name_; }

 private:
  bool fail(const std::string& what, std::string* error) {
    lost_ = true;
    if (error) *error = name_ + ": " + what;
    return false;
  }
  SerialLink* link_;
  const TimeSource* clock_;
  std::function<void()> step_world_;
  std::string name_;
  bool lost_ = false;
};

}  // namespace
}  // namespace internal

std::unique_ptr<SimulatedGantry> SimulatedGantry::Create(const SimulatedGantryOptions& options,
                                                         std::string* error) {
  if (options.dialect != Dialect::kGrbl && options.dialect != Dialect::kMarlin) {
    *error =
        "simulated gantry: dialect must be grbl or marlin (auto needs a greeting to choose from)";
    return nullptr;
  }
  if (options.tick <= Millis(0)) {
    *error = fmt::format("simulated gantry: tick {} ms: must be > 0", options.tick.count());
    return nullptr;
  }
  if (options.baud < 0) {
    *error = fmt::format("simulated gantry: baud {}: must be > 0 (0: the dialect's)", options.baud);
    return nullptr;
  }
  std::unique_ptr<SimulatedGantry> g(new SimulatedGantry);
  g->options_ = options;
  g->options_.config.dialect = options.dialect;
  const bool grbl = options.dialect == Dialect::kGrbl;
  const int baud = options.baud > 0 ? options.baud : grbl ? 115200 : 250000;
  g->link_ = std::make_unique<internal::SerialLink>(baud);
  const internal::SimulatedDevice device{g->link_.get(), &g->clock_};
  g->emulator_ = grbl ? internal::make_simulated_grbl_emulator(options.emulator, device)
                      : internal::make_simulated_marlin_emulator(options.emulator, device);
  SimulatedGantry* world = g.get();
  auto step = [world] { world->step_world(world->clock_.now() + world->options_.tick); };
  auto port = std::make_unique<internal::LinkPort>(g->link_.get(), &g->clock_, step);
  g->driver_ =
      internal::connect_gantry(std::move(port), g->options_.config, g->clock_, step, error);
  if (!g->driver_) return nullptr;
  return g;
}

SimulatedGantry::~SimulatedGantry() {
  // The driver first, while the line and the controller still answer: its
  // disconnect() waits (in simulated time) for the laser-off to be confirmed.
  if (driver_) driver_->disconnect();
  driver_.reset();
  emulator_.reset();
}

void SimulatedGantry::step_world(Clock::time_point t) {
  clock_.advance_to(t);
  emulator_->step(clock_.now());
}

void SimulatedGantry::advance_to(Clock::time_point t) {
  while (clock_.now() < t) {
    step_world(std::min(clock_.now() + options_.tick, t));
    driver_->service_step();
  }
}

}  // namespace marangoni::hw
