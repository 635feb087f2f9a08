// marangoni gantry probe|home|move|laser|run: the laser gantry through the
// hw drivers, on a serial port or (--emulate) on the protocol emulators.
// `run` closes the loop camera -> MPC -> gantry every T_MPC; with --emulate
// the camera is the simulated plant (software in the loop): the droplet
// responds to the laser where the emulated gantry reports it.
#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <unistd.h>
#include <filesystem>
#include <thread>

#include "commands.h"
#include "progress.h"
#include "marangoni/hw/emulator.h"
#include "marangoni/hw/gantry_driver.h"
#include "marangoni/hw/simulated_gantry.h"
#include "marangoni/hw/tracker.h"
#include "marangoni/io/csv.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/resources.h"
#include "marangoni/io/scenario.h"
#include "marangoni/live/camera.h"
#include "marangoni/live/clock.h"
#include "marangoni/live/loop.h"
#include "marangoni/live/loop_archive.h"
#include "marangoni/live/setup.h"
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
  std::unique_ptr<hw::SimulatedGantry> simulated;  // --simulated-time: both on one simulated clock
  hw::GantryDriver& gantry() { return simulated ? simulated->driver() : *driver; }
  hw::Emulator* device() { return simulated ? &simulated->emulator() : emulator.get(); }
};

bool parse_dialect(const std::string& s, hw::Dialect* d) {
  if (s == "auto") *d = hw::Dialect::kAuto;
  else if (s == "grbl") *d = hw::Dialect::kGrbl;
  else if (s == "marlin") *d = hw::Dialect::kMarlin;
  else return false;
  return true;
}

// Connects to --port, or starts the emulator --emulate names; exit code in *rc on failure.
// `full_power` (W, 0: the defaults) is the laser's full output: the driver's
// power scale and the emulated laser's.
bool open_gantry(const GantryArgs& a, const solvers::Box& work_area, hw::LaserCommand grbl_laser,
                 const io::HardwareSpec* hardware, Connection* c, int* rc, double full_power = 0.0) {
  // --dialect, else the scenario's [hardware] dialect (validated), else auto.
  const std::string wanted = a.dialect == "auto" && hardware ? hardware->dialect : a.dialect;
  hw::Dialect dialect;
  if (!parse_dialect(wanted, &dialect)) {
    fmt::print(stderr, "marangoni gantry: --dialect {}: must be auto, grbl or marlin\n", a.dialect);
    *rc = kExitBadInput;
    return false;
  }
  std::string error, device = a.port;
  if (!a.emulate.empty()) {
    hw::EmulatorOptions eo = live::emulator_options(full_power);
    for (const std::string& kv : a.emulate_settings) {
      const auto eq = kv.find('=');
      char* end = nullptr;
      const long key = eq == std::string::npos ? -1 : std::strtol(kv.c_str(), &end, 10);
      char* vend = nullptr;
      const double value = eq == std::string::npos ? 0.0 : std::strtod(kv.c_str() + eq + 1, &vend);
      if (eq == std::string::npos || end != kv.c_str() + eq || key < 0 || vend == kv.c_str() + eq + 1 ||
          *vend != '\0' || !(value >= 0.0) || a.emulate != "grbl") {
        fmt::print(stderr, "marangoni gantry: --emulate-setting {}: must be N=V with a GRBL setting number N and a "
                   "value V >= 0, with --emulate grbl\n", kv);
        *rc = kExitBadInput;
        return false;
      }
      eo.settings.emplace_back(int(key), value);
    }
    if (a.simulated_time && (a.emulate == "grbl" || a.emulate == "marlin")) {
      // The emulator and the driver on an in-memory line, in simulated time.
      hw::SimulatedGantryOptions so;
      so.dialect = a.emulate == "grbl" ? hw::Dialect::kGrbl : hw::Dialect::kMarlin;
      if (dialect != hw::Dialect::kAuto && dialect != so.dialect) {
        fmt::print(stderr, "marangoni gantry: --dialect {} against --emulate {}\n", wanted, a.emulate);
        *rc = kExitBadInput;
        return false;
      }
      so.emulator = eo;
      so.config = live::gantry_config(hardware, work_area, grbl_laser, full_power, so.dialect,
                                      so.dialect == hw::Dialect::kMarlin && a.action == "run");
      so.baud = a.baud;
      c->simulated = hw::SimulatedGantry::Create(so, &error);
      if (!c->simulated) {
        fmt::print(stderr, "marangoni gantry: the simulated {} gantry: {}\n", a.emulate, error);
        *rc = kExitFailure;
        return false;
      }
      return true;
    }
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
  const hw::GantryConfig config = live::gantry_config(hardware, work_area, grbl_laser, full_power, dialect,
                                                     a.emulate == "marlin" && a.action == "run");
  c->driver = hw::connect_gantry(std::move(port), config, &error);
  if (!c->driver) {
    // An auto-detected Marlin board is tried again with its own dialect's defaults.
    fmt::print(stderr, "marangoni gantry: {}\n", error);
    *rc = kExitFailure;
    return false;
  }
  return true;
}

void print_status(const hw::GantryDriver& d, const hw::LaserOffCheck& off) {
  const auto s = d.status();
  fmt::print("dialect         {}\n", hw::to_string(d.dialect()));
  fmt::print("state           {}\n", s.state);
  fmt::print("position        ({:.3f}, {:.3f}) mm\n", 1e3 * s.position.x(), 1e3 * s.position.y());
  fmt::print("laser           {}\n", off.verified ? "off (verified: " + off.evidence + ")"
                                                    : "NOT VERIFIED OFF: " + off.evidence);
  for (const auto& f : d.faults()) fmt::print("fault           {}\n", f.what);
  for (const auto& [reply, n] : d.error_counts()) fmt::print("replies         {} x {}\n", n, reply);
}

// Printable log text: real-time bytes as <0x18>.
std::string printable(const std::string& bytes) {
  std::string out;
  for (char c : bytes) {
    const auto u = static_cast<unsigned char>(c);
    if (u >= 0x20 && u < 0x7f) out += c;
    else if (c != '\n' && c != '\r') out += fmt::format("<0x{:02x}>", u);
  }
  return out;
}

// The driver's log as /hw/log (time, sent or received, text; received bytes
// split into lines) and the faults as /hw/faults, so that protocol errors can
// be counted from the archive.
void archive_log(const std::vector<hw::LogEntry>& log, const std::vector<hw::Fault>& faults, Clock::time_point t0,
                 io::Archive* archive) {
  std::vector<double> t, sent;
  std::vector<std::string> text;
  std::string partial;
  for (const auto& e : log) {
    const double at = std::chrono::duration<double>(e.at - t0).count();
    if (e.sent) {
      t.push_back(at);
      sent.push_back(1.0);
      text.push_back(printable(e.text));
      continue;
    }
    if (e.text.rfind("fault: ", 0) == 0 || e.text.rfind("refused: ", 0) == 0) continue;
    partial += e.text;
    std::size_t p;
    while ((p = partial.find_first_of("\r\n")) != std::string::npos) {
      const std::string line = partial.substr(0, p);
      partial.erase(0, p + 1);
      if (line.empty()) continue;
      t.push_back(at);
      sent.push_back(0.0);
      text.push_back(printable(line));
    }
  }
  auto& ds = archive->datasets;
  ds["hw/log/t"] = {{t.size()}, t, "s"};
  ds["hw/log/sent"] = {{sent.size()}, sent, "1"};
  archive->texts["hw/log/text"] = text;
  std::vector<double> seen, off, written;
  std::vector<std::string> what, cause;
  for (const auto& f : faults) {
    seen.push_back(std::chrono::duration<double>(f.seen - t0).count());
    off.push_back(std::chrono::duration<double>(f.laser_off - t0).count());
    written.push_back(f.off_written ? 1.0 : 0.0);
    what.push_back(f.what);
    cause.push_back(f.cause);
  }
  ds["hw/faults/seen"] = {{seen.size()}, seen, "s"};
  ds["hw/faults/laser_off"] = {{off.size()}, off, "s"};
  ds["hw/faults/off_written"] = {{written.size()}, written, "1"};
  archive->texts["hw/faults/what"] = what;
  archive->texts["hw/faults/cause"] = cause;
}

// Holds a target alive (the driver's deadline) for `seconds`.
bool hold(hw::GantryDriver& d, const Vec2& target, double seconds, double feed = 0.0) {
  std::string error;
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end && !g_stop) {
    if (!d.retarget(target, &error, feed)) {
      fmt::print(stderr, "marangoni gantry: {}\n", error);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

// The calibration from a CSV "px,py,x,y" (pixels; m).
bool load_calibration(const std::string& path, hw::Calibration* cal, std::string* error) {
  std::vector<std::vector<double>> rows;
  io::CsvError e;
  if (!io::read_numeric_csv(path, {"px", "py", "x", "y"}, {"px", "px", "m", "m"}, &rows, &e)) {
    *error = e.what();
    return false;
  }
  std::vector<Vec2> px, world;
  for (const auto& r : rows) {
    px.emplace_back(r[0], r[1]);
    world.emplace_back(r[2], r[3]);
  }
  if (!hw::Calibration::Fit(px, world, cal, error)) {
    *error = path + ": " + *error;
    return false;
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
  std::string error;
  std::unique_ptr<hw::FrameSource> frames;
  hw::Calibration calibration;
  const bool simulated = !a.emulate.empty() || a.simulated_camera;
  if (a.simulated_camera && (!a.camera.empty() || !a.calibration.empty())) {
    fmt::print(stderr, "marangoni gantry run: --simulated-camera films the simulated droplet: give no --camera or "
               "--calibration with it\n");
    return kExitBadInput;
  }
  if (a.duration > 0.0) {
    // The scenario was validated with its own duration: check what depends on it.
    if (a.duration < scenario.mpc.period || a.duration / scenario.step > 1e9) {
      fmt::print(stderr, "marangoni gantry run: --duration {} s: must be at least mpc.period = {} s and at "
                 "most 1e9 steps of time.step = {} s\n", a.duration, scenario.mpc.period, scenario.step);
      return kExitBadInput;
    }
    scenario.duration = a.duration;
  }
  const std::string output =
      a.output.empty() ? std::filesystem::path(a.scenario).stem().string() + "_gantry.h5" : a.output;
  {
    std::vector<std::string> inputs = io::scenario_inputs(scenario, a.scenario);
    inputs.push_back(a.calibration);
    if (!io::check_output_path(output, inputs, &error)) {
      fmt::print(stderr, "marangoni gantry run: --output {}\n", error);
      return kExitBadInput;
    }
    // Real time: the run takes its duration whatever the estimate; memory still counts.
    io::ResourceLimits limits = io::default_resource_limits();
    limits.seconds = INFINITY;
    if (!io::check_resources(scenario, a.scenario, limits, nullptr, &serror)) {
      fmt::print(stderr, "marangoni gantry run: {}\n", serror.what());
      return kExitBadInput;
    }
  }
  if (a.simulated_time && a.emulate.empty()) {
    fmt::print(stderr, "marangoni gantry run: --simulated-time runs the emulator on a simulated clock: give --emulate "
               "grbl|marlin\n");
    return kExitBadInput;
  }
  if (!simulated) {
    if (a.camera.empty() || a.calibration.empty()) {
      fmt::print(stderr,
                 "marangoni gantry run: a real rig needs --camera SOURCE (device, video or image folder) and "
                 "--calibration FILE (CSV px,py,x,y); or --emulate grbl|marlin (software in the loop)\n");
      return kExitBadInput;
    }
    if (!load_calibration(a.calibration, &calibration, &error)) {
      fmt::print(stderr, "marangoni gantry run: --calibration {}\n", error);
      return kExitBadInput;
    }
    frames = hw::open_frames(a.camera, a.frame_rate, &error);
    if (!frames) {
      fmt::print(stderr, "marangoni gantry run: --camera {}\n", error);
      return kExitBadInput;
    }
  }
  Connection c;
  int rc = kExitFailure;
  // The MPC parks the spot for T_MPC: constant power (M3), the driver's still-time limit applies.
  if (!open_gantry(a, scenario.domain, hw::LaserCommand::kSpindleConstant,
                   scenario.has_hardware ? &scenario.hardware : nullptr, &c, &rc, scenario.max_power))
    return rc;
  hw::GantryDriver& d = c.gantry();
  // The controller's model: in the loop, by default the pulse-sum model with
  // c_D, b_D, r_L off by --mismatch against the scenario's world (honest
  // software in the loop); on a rig the scenario's own.
  live::ModelMismatch mismatch;
  mismatch.pulse_sum = a.controller_model == "pulse-sum" || (simulated && a.controller_model == "auto");
  mismatch.fraction = simulated ? a.mismatch : 0.0;
  mismatch.seed = a.seed;
  const double camera_noise = a.camera_noise > 0.0 ? a.camera_noise : live::default_camera_noise(scenario.domain);
  live::SimulatedCameraOptions co;
  co.frame_rate = a.frame_rate;
  co.latency = a.camera_latency;
  co.position_noise = camera_noise;
  co.drop_probability = a.drop_probability;
  co.seed = a.seed;
  // The loop's clock: the wall clock, or the simulated gantry's.
  live::WallClock wall;
  hw::SimulatedGantry* simulated_gantry = c.simulated.get();
  const hw::Clock::time_point origin = simulated_gantry ? simulated_gantry->now() : wall.start();
  live::SimulatedClock simulated_clock([simulated_gantry, origin](double t) {
    simulated_gantry->advance_to(origin +
                                 std::chrono::duration_cast<hw::Clock::duration>(std::chrono::duration<double>(t)));
  });
  live::LoopClock& clock = simulated_gantry ? static_cast<live::LoopClock&>(simulated_clock) : wall;
  std::unique_ptr<live::Camera> rig_camera;
  if (!simulated)
    rig_camera = std::make_unique<live::TrackedCamera>(std::move(frames), calibration, a.frame_rate, a.camera_latency);
  live::ScenarioParts sp =
      live::scenario_parts(scenario, &d, c.device(), &clock, mismatch, co, std::move(rig_camera));
  live::LiveLoop::Parts& parts = sp.parts;
  const live::MismatchScales scales = sp.scales;
  const live::SimulatedRig* rig = sp.rig.get();
  live::LoopOptions lo = live::scenario_loop_options(scenario, camera_noise);
  lo.mode = a.legacy_loop ? live::LoopMode::kLegacy : live::LoopMode::kEstimated;
  lo.solve_budget = a.solve_budget;
  lo.transport = a.transport;
  lo.simulated_solve_time = a.solve_time;
  auto loop = live::LiveLoop::Create(std::move(parts), lo, &error);
  if (!loop) {
    fmt::print(stderr, "marangoni gantry run: {}\n", error);
    return kExitBadInput;
  }

  std::signal(SIGINT, on_gantry_signal);
  std::signal(SIGTERM, on_gantry_signal);
  ProgressBar bar("gantry run", isatty(fileno(stderr)) != 0);
  const live::LoopSummary summary = loop->run(&g_stop, [&bar](double f) { bar.update(f); });
  bar.finish();
  const bool emulator_dark = c.device() ? c.device()->laser_watts() == 0.0 : summary.laser_off_verified;
  const bool dark = summary.laser_off_verified && emulator_dark;
  const auto faults = d.faults();
  const auto log = d.log();
  const auto errors = d.error_counts();
  d.disconnect();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);

  io::Archive archive;
  archive.provenance = io::current_provenance(a.scenario, text, command_line);
  live::append_loop_archive(*loop, summary, &archive);
  auto& ds = archive.datasets;
  // The commands the gantry got (each applied solve at its effect time).
  std::vector<double> cmd_t, cmd_xy, cmd_p, cam_t, cam_xy, cam_err;
  for (const live::CycleRecord& r : loop->cycles()) {
    if (!r.in_time) continue;
    cmd_t.push_back(r.effect);
    cmd_xy.insert(cmd_xy.end(), {r.target.x(), r.target.y()});
    cmd_p.push_back(r.power);
  }
  for (const live::FrameRecord& f : loop->frames()) {
    if (!std::isfinite(f.frame.droplet.x())) continue;
    cam_t.push_back(f.frame.captured);
    cam_xy.insert(cam_xy.end(), {f.frame.droplet.x(), f.frame.droplet.y()});
    if (rig) cam_err.push_back((f.frame.droplet - f.frame.truth).norm());
  }
  ds["hw/commands/t"] = {{cmd_t.size()}, cmd_t, "s"};
  ds["hw/commands/target"] = {{cmd_t.size(), 2}, cmd_xy, "m"};
  ds["hw/commands/power"] = {{cmd_t.size()}, cmd_p, "W"};
  ds["hw/camera/t"] = {{cam_t.size()}, cam_t, "s"};
  ds["hw/camera/droplet"] = {{cam_t.size(), 2}, cam_xy, "m"};
  if (rig) ds["hw/camera/error"] = {{cam_err.size()}, cam_err, "m"};
  // Driver times from the loop's t = 0.
  const hw::Clock::time_point t0 =
      origin + std::chrono::duration_cast<hw::Clock::duration>(std::chrono::duration<double>(loop->origin()));
  std::vector<double> sent_t;
  for (const auto& e : log)
    if (e.sent) sent_t.push_back(std::chrono::duration<double>(e.at - t0).count());
  ds["hw/sent_at"] = {{sent_t.size()}, sent_t, "s"};
  archive_log(log, faults, t0, &archive);
  std::vector<double> error_n;
  std::vector<std::string> error_reply;
  double error9 = 0.0, error8 = 0.0;
  for (const auto& [reply, n] : errors) {
    error_reply.push_back(reply);
    error_n.push_back(double(n));
    if (reply == "error:9") error9 = n;
    if (reply == "error:8") error8 = n;
  }
  ds["hw/errors/count"] = {{error_n.size()}, error_n, "1"};
  archive.texts["hw/errors/reply"] = error_reply;
  archive.texts["hw/laser_off_evidence"] = {summary.laser_off_evidence};
  double cam_rms = 0.0;
  for (double e : cam_err) cam_rms += e * e;
  cam_rms = cam_err.empty() ? 0.0 : std::sqrt(cam_rms / double(cam_err.size()));
  archive.summary["lines_sent"] = double(sent_t.size());
  archive.summary["camera_rms_error"] = cam_rms;
  archive.summary["laser_off_at_end"] = emulator_dark ? 1.0 : 0.0;
  archive.summary["error9_replies"] = error9;
  archive.summary["error8_replies"] = error8;
  archive.summary["model_drag_scale"] = scales.drag;
  archive.summary["model_gain_scale"] = scales.gain;
  archive.summary["model_radius_scale"] = scales.radius;
  archive.summary["model_pulse_sum"] = mismatch.pulse_sum ? 1.0 : 0.0;
  if (!io::write_archive(output, archive, &error)) {
    fmt::print(stderr, "marangoni gantry run: {}\n", error);
    return kExitFailure;
  }
  const mpc::ReferencePath& path = loop->parts().path;
  fmt::print("scenario        {} {}\n", a.scenario,
             rig ? (c.device() ? fmt::format("on the {} emulator with a simulated camera (software in the loop, {})",
                                             a.emulate, simulated_gantry ? "simulated time" : "real time")
                               : fmt::format("on {} with a simulated camera (software in the loop, real time)", a.port))
                 : "on the rig");
  std::string loop_kind = "estimated (UI-EKF, solver thread, planned ahead)";
  if (simulated_gantry) loop_kind = "estimated (UI-EKF, solves timed on the simulated clock, planned ahead)";
  if (a.legacy_loop) loop_kind = "legacy (inline solve, finite differences)";
  fmt::print("loop            {}\n", loop_kind);
  if (rig)
    fmt::print("model           {} thermal model, c_D x {:.2f}, b_D x {:.2f}, r_L x {:.2f} of the world's\n",
               mismatch.pulse_sum ? "pulse-sum" : "the scenario's", scales.drag, scales.gain, scales.radius);
  fmt::print("ran             {:.3f} s in {} steps of {:.0f} ms, {} lines to the gantry\n", summary.final_time,
             summary.steps, 1e3 * scenario.step, sent_t.size());
  fmt::print("solves          {} finished, {} applied, {} missed their deadline, {} skipped (solver busy)\n",
             summary.solves, summary.applied, summary.missed, summary.skipped);
  fmt::print("tracking        s = {:.3f} of {:.3f} mm along the path, max |n| = {:.3f} mm\n", 1e3 * summary.final_s,
             1e3 * path.length(), 1e3 * summary.max_abs_n);
  fmt::print("camera          {} frames at {:g} fps, {} without a droplet{}\n", summary.frames, a.frame_rate,
             summary.dropped_frames, rig ? fmt::format(", error {:.4f} mm RMS", 1e3 * cam_rms) : "");
  fmt::print("loop            worst lateness {:.2f} ms, worst gap between retargets {:.2f} ms\n",
             1e3 * summary.max_lateness, 1e3 * summary.max_retarget_gap);
  fmt::print("faults          {}\n", faults.size());
  for (const auto& f : faults) fmt::print("fault           {}\n", f.what);
  for (const auto& [reply, n] : errors) fmt::print("replies         {} x {}\n", n, reply);
  fmt::print("laser           {} at the end ({})\n",
             dark ? "off" : summary.laser_off_verified ? "ON (emulator)" : "NOT VERIFIED OFF",
             summary.laser_off_evidence);
  fmt::print("note            {}\n", summary.why);
  fmt::print("archive         {}\n", output);
  return dark && faults.empty() && !g_stop && !summary.failed ? kExitOk : kExitFailure;
}

}  // namespace

int run_gantry(const GantryArgs& a, const std::string& command_line) {
  g_stop = false;
  if (a.action == "run") return run_loop(a, command_line);
  const solvers::Box area{{a.work_area[0] * 1e-3, a.work_area[1] * 1e-3}, {a.work_area[2] * 1e-3, a.work_area[3] * 1e-3}};
  if (!(area.lower.x() < area.upper.x() && area.lower.y() < area.upper.y())) {
    fmt::print(stderr, "marangoni gantry {}: --work-area {} {} {} {}: needs x0 < x1 and y0 < y1 (mm)\n", a.action,
               a.work_area[0], a.work_area[1], a.work_area[2], a.work_area[3]);
    return kExitBadInput;
  }
  // Refusals that need no controller come before connecting.
  const Vec2 target(a.x * 1e-3, a.y * 1e-3);
  if (a.action == "move" && !area.contains(target)) {
    fmt::print(stderr, "marangoni gantry move: target ({}, {}) mm is outside the work area x in [{}, {}], y in [{}, {}] "
               "mm (--work-area): refused, nothing sent\n", a.x, a.y, a.work_area[0], a.work_area[2],
               a.work_area[1], a.work_area[3]);
    return kExitBadInput;
  }
  const hw::GantryConfig defaults;
  if ((a.action == "laser" || a.action == "stream") && a.power > defaults.max_power) {
    fmt::print(stderr, "marangoni gantry {}: power {} W: must be in [0, {}] W (the laser's full output)\n", a.action, a.power,
               defaults.max_power);
    return kExitBadInput;
  }
  Connection c;
  int rc = kExitFailure;
  // The spot stands still for `laser`: constant power (M3), lit while still.
  if (!open_gantry(a, area, hw::LaserCommand::kSpindleConstant, nullptr, &c, &rc)) return rc;
  hw::GantryDriver& d = c.gantry();
  std::signal(SIGINT, on_gantry_signal);
  std::signal(SIGTERM, on_gantry_signal);
  std::string error;
  bool ok = true;
  // unlock and home recover from what was latched before them (an alarm at connect).
  const std::size_t faults_before = a.action == "unlock" || a.action == "home" ? d.faults().size() : 0;
  if (a.action == "probe") {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));  // a status report or two
  } else if (a.action == "home") {
    ok = d.home(&error);
    if (ok) fmt::print("homed           the controller answered ok at the end of its cycle\n");
  } else if (a.action == "unlock") {
    ok = d.unlock(&error);
    if (ok) fmt::print("unlocked        the controller is {}\n", d.status().state);
  } else if (a.action == "move") {
    // Until it arrives: the travel at the feed plus two seconds at most.
    const double feed = a.feed > 0.0 ? a.feed : d.config().feed;  // mm/min
    const double travel = 60.0 * 1e3 * (target - d.status().position).norm() / feed + 2.0;
    ok = d.retarget(target, &error, a.feed);
    const auto end = Clock::now() + std::chrono::duration<double>(travel);
    while (ok && Clock::now() < end && !g_stop && (d.status().position - target).norm() > 1e-5)
      ok = hold(d, target, 0.02, a.feed);
    if (ok && (d.status().position - target).norm() > 1e-5) {
      ok = false;
      error = fmt::format("the spot did not arrive within {:.1f} s", travel);
    }
  } else if (a.action == "laser") {
    // Hold the spot, and watch the firmware's own report of its output (GRBL FS).
    const Vec2 here = d.status().position;
    ok = d.set_laser(a.power, &error);
    const auto end = Clock::now() + std::chrono::duration<double>(a.seconds);
    double lit_s = -1.0;
    Clock::time_point first{}, last{};
    while (ok && Clock::now() < end && !g_stop) {
      ok = hold(d, here, 0.01);
      const auto st = d.status();
      if (st.reported_spindle > 0.0) {
        if (first == Clock::time_point{}) first = st.at;
        last = st.at;
        lit_s = st.reported_spindle;
      }
    }
    if (lit_s > 0.0)
      fmt::print("fired           S{:.0f} (GRBL FS) for {:.2f} s\n", lit_s,
                 std::chrono::duration<double>(last - first).count());
  } else if (a.action == "stream") {
    // A target every --period along a circle at the work area's centre (one
    // turn per 200 targets), the laser on: the MPC's load on the link.
    const Vec2 centre = 0.5 * (area.lower + area.upper);
    const double r = std::min({a.radius * 1e-3, 0.5 * (area.upper - area.lower).minCoeff()});
    const long n = long(a.seconds / a.period);
    ok = d.retarget(centre + Vec2(r, 0.0), &error) && d.set_laser(a.power, &error);
    auto next = Clock::now();
    ProgressBar bar("stream", isatty(fileno(stderr)) != 0);
    for (long i = 0; ok && i < n && !g_stop; ++i) {
      const double phase = 2.0 * M_PI * double(i) / 200.0;
      ok = d.retarget(centre + r * Vec2(std::cos(phase), std::sin(phase)), &error);
      if (i % 100 == 0) bar.update(double(i) / double(n));
      next += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(a.period));
      std::this_thread::sleep_until(next);
    }
    bar.finish();
    long jogs = 0;
    for (const auto& e : d.log()) jogs += e.sent && e.text.rfind("$J=", 0) == 0;
    fmt::print("streamed        {} targets every {:.0f} ms, {} jog lines\n", n, 1e3 * a.period, jogs);
  }
  d.laser_off();
  const hw::LaserOffCheck off = d.verify_laser_off(std::chrono::milliseconds(3000));
  if (!ok && !error.empty()) fmt::print(stderr, "marangoni gantry {}: {}\n", a.action, error);
  print_status(d, off);
  const bool faulted = d.faults().size() > faults_before;
  d.disconnect();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (faulted) fmt::print(stderr, "marangoni gantry {}: the driver recorded faults (above)\n", a.action);
  if (!off.verified) fmt::print(stderr, "marangoni gantry {}: the laser is not verified off: {}\n", a.action, off.evidence);
  return ok && !faulted && off.verified && !g_stop ? kExitOk : kExitFailure;
}

}  // namespace marangoni::app
