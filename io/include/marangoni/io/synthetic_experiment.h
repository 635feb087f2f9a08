// Synthetic experiments with known truth, for the state estimators: a
// scenario simulated like `marangoni simulate` (io::make_plant, so the
// scenario's [thermal] model: "fe" for the finite elements) and filmed by a
// synthetic camera like the seed's (§3.1, Tab. 3.1: 8 fps; a 640 x 480 view of
// the 90 mm dish, 1 px = 90 mm / 480 = 0.1875 mm), with Gaussian position
// noise and dropped frames; and the gantry variant for the robot's dual
// estimator (§3.3): commanded currents per plant step and GRBL-like position
// reports (quantised to 0.001 mm, optional noise).
//
// Random numbers are portable (the same on every standard library):
// kernels::PortableRandom, shared with mpc/observed_controller.cc.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "marangoni/io/scenario.h"
#include "marangoni/kernels/portable_random.h"
#include "marangoni/io/tracked_data.h"

namespace marangoni::io {

using kernels::PortableRandom;  // kernels/portable_random.h

struct CameraOptions {
  // Frames at t_k = k / frame_rate (k = 0, 1, ...) within the data's time span.
  double frame_rate = 8.0;  // fps (Tab. 3.1)
  // Standard deviation of the reported position per axis, m: 1 px.
  double position_noise = 90e-3 / 480.0;
  // Each frame is dropped (no droplet found) independently with this probability.
  double drop_probability = 0.0;
  std::uint64_t seed = 1;
};

// Samples `dense` (every plant step or archive record, truth known) at the
// camera's frame times: truth there (a record whose time is within 1e-9 of
// the record spacing of t_k is taken as it is; between records the position
// is the cubic Hermite interpolant of position and velocity, velocity and
// gradient are linear), the laser (position linear, power held), and the
// measurement truth + noise or (NaN, NaN) when dropped. The draws per frame
// are: one uniform (dropped?) then two normals (x, y), whether dropped or not,
// so the noise of a frame does not depend on the drop probability. False with
// *error on bad options or fewer than kMinTrackedFrames frames.
bool sample_camera(const TrackedData& dense, const CameraOptions& options, TrackedData* frames,
                   std::string* error);

// Films `data` in place when it is every plant step of a simulation
// (TrackedSource::kSimulation): sample_camera, the file name kept. Other
// sources are left as they are. False with *error from sample_camera.
bool film_simulation(const CameraOptions& options, TrackedData* data, std::string* error);

struct SyntheticOptions {
  CameraOptions camera;
  double duration = 0.0;  // s; 0: the scenario's [time] duration
};

// The plant step the synthetic experiment runs at: the largest dt' <= dt that
// divides the frame period 1 / frame_rate into a whole number of steps,
// dt' = (1 / frame_rate) / ceil(1 / (frame_rate dt) - 1e-9), so that every
// frame falls on a plant step (10 ms at 8 fps: 0.125 s / 13 = 9.615 ms).
double synthetic_step(double step, double frame_rate);

// Runs the scenario (its [program], or its [mpc] closed loop) at
// synthetic_step(), recording every step, and films it. `dense` (optional)
// gets the record of every step. False with *error when the run fails (a
// non-finite state) or the options are bad; a droplet leaving the domain ends
// the run there (fewer frames).
bool synthesize_experiment(const Scenario& scenario, const SyntheticOptions& options, TrackedData* frames,
                           std::string* error, TrackedData* dense = nullptr);

// ---- The gantry (Algorithm 2's data) ----------------------------------------

struct GantryReportOptions {
  // Position reports every report_every plant steps (GRBL status reports).
  int report_every = 1;
  double quantum = 1e-6;        // m: GRBL reports 0.001 mm; 0: not quantised
  double position_noise = 0.0;  // m per axis, added before quantising
  std::uint64_t seed = 1;
  double duration = 0.0;        // s; 0: the scenario's
};

struct GantryExperiment {
  double step = 0.0;                      // dt, s
  solvers::GantryParameters parameters;   // the truth (Tab. 4.1)
  // Every plant step k = 0..K: t_k, the truth, and the current commanded for
  // the step ending at t_k (ramping from current[k-1]; current[0] the initial).
  std::vector<double> time;
  std::vector<solvers::Vec2> position, velocity, current;
  // The reports: step indices, times, reported positions (truth + noise, quantised).
  std::vector<std::size_t> report_step;
  std::vector<double> report_time;
  std::vector<solvers::Vec2> report_position;
};

// One GRBL-like report of the true position: truth + position_noise N(0, 1)
// per axis (two normals from rng, x then y), rounded to the nearest multiple
// of quantum (none if 0).
solvers::Vec2 gantry_report(const solvers::Vec2& truth, const GantryReportOptions& options, PortableRandom* rng);

// Needs [gantry] dynamics = true. False with *error otherwise.
bool synthesize_gantry(const Scenario& scenario, const GantryReportOptions& options, GantryExperiment* out,
                       std::string* error);

}  // namespace marangoni::io
