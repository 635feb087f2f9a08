// marangoni gantry probe|home|move|laser|run: the laser gantry through the
// hw drivers, on a serial port or (--emulate) on the protocol emulators.
// `run` closes the loop camera -> MPC -> gantry every T_MPC; with --emulate
// the camera is the simulated plant (software in the loop): the droplet
// responds to the laser where the emulated gantry reports it.
#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <thread>

#include "commands.h"
#include "marangoni/hw/emulator.h"
#include "marangoni/hw/gantry_driver.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/scenario.h"
#include "marangoni/mpc/tracking_mpc.h"

namespace marangoni::app {
namespace {

using hw::Clock;
using solvers::Vec2;

std::atomic<bool> g_stop{false};
extern "C" void on_gantry_signal(int) { g_stop = true; }

struct Connection {
  std::unique_ptr<hw::Emulator> emulator;
  std::unique_ptr<hw::GantryDriver> driver;
};

bool parse_dialect(const std::string& s, hw::Dialect* d) {
  if (s == "auto") *d = hw::Dialect::kAuto;
  else if (s == "grbl") *d = hw::Dialect::kGrbl;
  else if (s == "marlin") *d = hw::Dialect::kMarlin;
  else return false;
  return true;
}

// Connects to --port, or starts the emulator --emulate names; exit code in *rc on failure.
bool open_gantry(const GantryArgs& a, const solvers::Box& work_area, hw::LaserCommand grbl_laser,
                 Connection* c, int* rc) {
  hw::Dialect dialect;
  if (!parse_dialect(a.dialect, &dialect)) {
    fmt::print(stderr, "marangoni gantry: --dialect {}: must be auto, grbl or marlin\n", a.dialect);
    *rc = kExitBadInput;
    return false;
  }
  std::string error, device = a.port;
  if (!a.emulate.empty()) {
    hw::EmulatorOptions eo;
    eo.acceleration = 10000.0;  // mm/s^2: the Tab. 4.1 gantry's b_L i_max / m_L = 10 m/s^2
    eo.max_feed = 30000.0;
    if (a.emulate == "grbl") c->emulator = hw::make_grbl_emulator(eo, &error);
    else if (a.emulate == "marlin") c->emulator = hw::make_marlin_emulator(eo, &error);
    else {
      fmt::print(stderr, "marangoni gantry: --emulate {}: must be grbl or marlin\n", a.emulate);
      *rc = kExitBadInput;
      return false;
    }
    if (!c->emulator) {
      fmt::print(stderr, "marangoni gantry: cannot start the {} emulator: {}\n", a.emulate, error);
      *rc = kExitFailure;
      return false;
    }
    device = c->emulator->device();
    if (dialect == hw::Dialect::kAuto) dialect = a.emulate == "grbl" ? hw::Dialect::kGrbl : hw::Dialect::kMarlin;
  } else if (device.empty()) {
    fmt::print(stderr, "marangoni gantry: give --port DEVICE (e.g. /dev/ttyUSB0) or --emulate grbl|marlin\n");
    *rc = kExitBadInput;
    return false;
  }
  hw::SerialOptions so;
  so.baud = a.baud > 0 ? a.baud : (dialect == hw::Dialect::kMarlin ? 250000 : 115200);
  auto port = hw::open_serial(device, so, &error);
  if (!port) {
    fmt::print(stderr, "marangoni gantry: --port {}: {}\n", device, error);
    *rc = a.emulate.empty() ? kExitBadInput : kExitFailure;
    return false;
  }
  hw::GantryConfig config;
  config.dialect = dialect;
  config.feed = 30000.0;  // mm/min: 0.5 m/s, the Tab. 4.1 speed limit
  config.work_area = work_area;
  if (dialect == hw::Dialect::kMarlin) {
    config.axes.y = 'Z';  // the EvoBot's plane
    config.laser = hw::LaserCommand::kM286;
  } else {
    config.laser = grbl_laser;
  }
  c->driver = hw::connect_gantry(std::move(port), config, &error);
  if (!c->driver) {
    // An auto-detected Marlin board is tried again with its own dialect's defaults.
    fmt::print(stderr, "marangoni gantry: {}\n", error);
    *rc = kExitFailure;
    return false;
  }
  return true;
}

void print_status(const hw::GantryDriver& d) {
  const auto s = d.status();
  fmt::print("dialect         {}\n", hw::to_string(d.dialect()));
  fmt::print("state           {}\n", s.state);
  fmt::print("position        ({:.3f}, {:.3f}) mm\n", 1e3 * s.position.x(), 1e3 * s.position.y());
  fmt::print("laser           {}\n", s.laser_on ? fmt::format("on, {:.3f} W", s.power) : "off");
  for (const auto& f : d.faults()) fmt::print("fault           {}\n", f.what);
}

// Holds a target alive (the driver's deadline) for `seconds`.
bool hold(hw::GantryDriver& d, const Vec2& target, double seconds) {
  std::string error;
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end && !g_stop) {
    if (!d.retarget(target, &error)) {
      fmt::print(stderr, "marangoni gantry: {}\n", error);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

int run_loop(const GantryArgs& a, const std::string& command_line) {
  io::Scenario scenario;
  io::ScenarioError serror;
  std::string text;
  if (!io::load_scenario(a.scenario, &scenario, &serror, &text)) {
    fmt::print(stderr, "marangoni gantry run: {}\n", serror.what());
    return kExitBadInput;
  }
  if (!scenario.has_mpc) {
    fmt::print(stderr, "marangoni gantry run: {}: has no [mpc] section: nothing closes the loop\n", a.scenario);
    return kExitBadInput;
  }
  if (a.emulate.empty()) {
    fmt::print(stderr,
               "marangoni gantry run: a real rig needs --camera (the droplet tracker), which this build "
               "does not have yet; run with --emulate grbl|marlin (software in the loop)\n");
    return kExitBadInput;
  }
  Connection c;
  int rc = kExitFailure;
  // The MPC parks the spot for T_MPC: constant power (M3), the driver's still-time limit applies.
  if (!open_gantry(a, scenario.domain, hw::LaserCommand::kSpindleConstant, &c, &rc)) return rc;
  hw::GantryDriver& d = *c.driver;

  // The simulated rig: thermal model and droplet, the laser where the gantry reports it.
  solvers::Plant plant = io::make_plant(scenario);
  const mpc::ReferencePath path = io::make_path(scenario);
  mpc::TrackingMpcController controller(plant, path, scenario.domain, io::make_mpc_options(scenario));
  const double dt = scenario.step, period = scenario.mpc.period;
  std::string error;
  // Bring the spot to its start before the clock runs.
  hold(d, plant.state().gantry.position, 0.3);

  std::signal(SIGINT, on_gantry_signal);
  std::signal(SIGTERM, on_gantry_signal);
  io::Archive archive;
  std::vector<double> cmd_t, cmd_xy, cmd_p, solve_wall, loop_late;
  double next_solve = 0.0, power = 0.0;
  Vec2 target = plant.state().gantry.position;
  const auto t0 = Clock::now();
  long steps = 0;
  bool finished = false;
  std::string why = "completed";
  archive.series.append(plant.state());
  while (plant.state().time < scenario.duration - 1e-9 && !g_stop) {
    const double t = plant.state().time;
    if (t + 1e-9 >= next_solve) {
      const auto r = controller.solve(plant.state());
      target = r.laser;
      power = r.power;
      next_solve = t + period;
      solve_wall.push_back(r.wall_time);
      if (!d.retarget(target, &error) || !d.set_laser(power, &error)) {
        why = "gantry: " + error;
        break;
      }
      cmd_t.push_back(t);
      cmd_xy.insert(cmd_xy.end(), {target.x(), target.y()});
      cmd_p.push_back(power);
    } else {
      d.retarget(target, &error);  // keeps the deadline alive
    }
    // The camera: the laser where the gantry is, the droplet from the simulation.
    const auto s = d.status();
    const bool on = s.laser_on && d.healthy();
    plant.step({s.position, on ? s.power : 0.0});
    archive.series.append(plant.state());
    ++steps;
    if (!d.healthy()) {
      why = "gantry fault: " + (d.faults().empty() ? std::string("?") : d.faults().back().what);
      break;
    }
    if (scenario.mpc.stop_at_path_end && path.project(plant.state().droplet.position).s >= path.length()) {
      finished = true;
      why = "the droplet reached the end of the path";
      break;
    }
    if (!scenario.domain.contains(plant.state().droplet.position)) {
      why = "the droplet left the domain";
      break;
    }
    // Real time: the next step starts dt after this one.
    const auto due = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(double(steps) * dt));
    loop_late.push_back(std::chrono::duration<double>(Clock::now() - due).count());
    std::this_thread::sleep_until(due);
  }
  d.laser_off();
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const bool dark = c.emulator ? c.emulator->laser_watts() == 0.0 : true;
  const auto faults = d.faults();
  const auto log = d.log();

  d.disconnect();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (g_stop) why = "interrupted (laser switched off)";

  archive.provenance = io::current_provenance(a.scenario, text, command_line);
  auto& ds = archive.datasets;
  ds["hw/commands/t"] = {{cmd_t.size()}, cmd_t, "s"};
  ds["hw/commands/target"] = {{cmd_t.size(), 2}, cmd_xy, "m"};
  ds["hw/commands/power"] = {{cmd_t.size()}, cmd_p, "W"};
  ds["hw/solve_wall_time"] = {{solve_wall.size()}, solve_wall, "s"};
  ds["hw/loop_lateness"] = {{loop_late.size()}, loop_late, "s"};
  std::vector<double> sent_t, fault_seen, fault_off;
  for (const auto& e : log)
    if (e.sent) sent_t.push_back(std::chrono::duration<double>(e.at - t0).count());
  for (const auto& f : faults) {
    fault_seen.push_back(std::chrono::duration<double>(f.seen - t0).count());
    fault_off.push_back(std::chrono::duration<double>(f.laser_off - t0).count());
  }
  ds["hw/sent_at"] = {{sent_t.size()}, sent_t, "s"};
  ds["hw/faults/seen"] = {{fault_seen.size()}, fault_seen, "s"};
  ds["hw/faults/laser_off"] = {{fault_off.size()}, fault_off, "s"};
  const double s_end = path.project(plant.state().droplet.position).s;
  archive.summary = {{"steps", double(steps)},
                     {"final_time", plant.state().time},
                     {"mpc_final_s", s_end},
                     {"reached_path_end", finished ? 1.0 : 0.0},
                     {"faults", double(faults.size())},
                     {"lines_sent", double(sent_t.size())},
                     {"laser_off_at_end", dark ? 1.0 : 0.0}};
  const std::string output = a.output.empty() ? std::filesystem::path(a.scenario).stem().string() + "_gantry.h5" : a.output;
  if (!io::write_archive(output, archive, &error)) {
    fmt::print(stderr, "marangoni gantry run: {}\n", error);
    return kExitFailure;
  }
  double late_max = 0.0;
  for (double l : loop_late) late_max = std::max(late_max, l);
  fmt::print("scenario        {} on the {} emulator (software in the loop, real time)\n", a.scenario, a.emulate);
  fmt::print("ran             {:.3f} s in {} steps of {:.0f} ms, {} MPC commands, {} lines to the gantry\n",
             plant.state().time, steps, 1e3 * dt, cmd_t.size(), sent_t.size());
  fmt::print("tracking        s = {:.3f} of {:.3f} mm along the path\n", 1e3 * s_end, 1e3 * path.length());
  fmt::print("loop            worst lateness {:.2f} ms\n", 1e3 * late_max);
  fmt::print("faults          {}\n", faults.size());
  fmt::print("laser           {} at the end\n", dark ? "off" : "ON");
  fmt::print("note            {}\n", why);
  fmt::print("archive         {}\n", output);
  return dark && faults.empty() && !g_stop ? kExitOk : kExitFailure;
}

}  // namespace

int run_gantry(const GantryArgs& a, const std::string& command_line) {
  g_stop = false;
  if (a.action == "run") return run_loop(a, command_line);
  Connection c;
  int rc = kExitFailure;
  const solvers::Box area{{a.work_area[0] * 1e-3, a.work_area[1] * 1e-3}, {a.work_area[2] * 1e-3, a.work_area[3] * 1e-3}};
  if (!open_gantry(a, area, hw::LaserCommand::kSpindleDynamic, &c, &rc)) return rc;
  hw::GantryDriver& d = *c.driver;
  std::signal(SIGINT, on_gantry_signal);
  std::signal(SIGTERM, on_gantry_signal);
  std::string error;
  bool ok = true;
  if (a.action == "probe") {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));  // a status report or two
  } else if (a.action == "home") {
    ok = d.home(&error);
  } else if (a.action == "move") {
    const Vec2 target(a.x * 1e-3, a.y * 1e-3);
    ok = d.retarget(target, &error) && hold(d, target, 1.0);
  } else if (a.action == "laser") {
    const Vec2 here = d.status().position;
    ok = d.set_laser(a.power, &error) && hold(d, here, a.seconds);
  }
  d.laser_off();
  if (!ok && !error.empty()) fmt::print(stderr, "marangoni gantry {}: {}\n", a.action, error);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  print_status(d);
  d.disconnect();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (!ok && error.find("outside the work area") != std::string::npos) return kExitBadInput;
  return ok && !g_stop ? kExitOk : kExitFailure;
}

}  // namespace marangoni::app
