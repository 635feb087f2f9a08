// The live loop camera -> estimator -> MPC -> gantry as a library (what
// `marangoni gantry run` runs; a C++ controller embeds it the same way).
//
// Every dt of loop time (LoopClock: the wall clock on a rig, a simulated
// clock in the tests) the loop
//   1. steps the simulated world, if any (software in the loop: the truth
//      plant with the laser where the emulator's tool is);
//   2. steps the controller's model plant with the laser where the gantry
//      reports it, at the power commanded;
//   3. feeds the frames the camera delivered to the droplet filter (the UI-EKF
//      of estimation/, seed §3.4: position, velocity, gradient, covariance;
//      a dropped frame is a prediction only);
//   4. takes a finished MPC solve: in time (by its due time) it becomes the
//      command at its effect time; late, it is dropped and the last target
//      stays in force (recorded as a miss);
//   5. retargets the gantry every step (its deadline watchdog) with the
//      command in force, never waiting for the solver;
//   6. every T_MPC launches a solve on the solver thread (if it is idle;
//      else the launch is skipped and recorded): the droplet estimate
//      predicted to the launch, the controller's model copied and stepped
//      ahead with the command in force to the time the new command takes
//      effect (launch + solve budget rounded up to the step grid +
//      transport), the spot where the gantry's motion model puts it then.
// On the simulated clock a solve runs at its launch in the loop's thread
// and its result counts as finished `simulated_solve_time` later (or late,
// for the solves listed in `simulated_late_solves`): runs are deterministic.
//
// LoopMode::kLegacy is the loop before this library, kept for comparison:
// the solve inline at the solve time (the loop waits for it), the droplet
// from the latest frame and its velocity by differences of frames, the plan
// from that moment, the command applied at once.
//
// Whatever ends the run (its end, a fault, the camera, the droplet leaving
// the dish, a stop request, an exception), the laser is commanded off and the
// off state verified from the controller's word before run() returns.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "marangoni/estimation/unknown_input.h"
#include "marangoni/hw/gantry_driver.h"
#include "marangoni/live/camera.h"
#include "marangoni/live/clock.h"
#include "marangoni/mpc/tracking_mpc.h"
#include "marangoni/solvers/plant.h"

namespace marangoni::live {

enum class LoopMode { kEstimated, kLegacy };

// How the loop carries the estimate from the last frame to a solve's launch.
enum class Prediction {
  // The controller's model: at each frame the model's droplet is corrected
  // by the estimate's difference from it at the capture time, then it moves
  // in the model's own field (the laser where the gantry reported it).
  kModel,
  // The filter's own prediction (its gradient held: random walk or free input).
  kFilter,
};

struct LoopOptions {
  LoopMode mode = LoopMode::kEstimated;
  double duration = 0.0;  // s of loop time
  // s before t = 0 in which the dark spot is brought to the model's gantry
  // position (retargeted every 20 ms).
  double settle = 0.3;
  // Fraction of T_MPC after the launch by which a solve's result must be in;
  // the MPC's own anytime search stops `anytime_fraction` of it after the
  // launch on the wall clock (however late its thread got to run).
  // 1: due at the next launch; the command is sent at the first step at or
  // after the due time either way (with dt = T_MPC / 3 a budget of 0.8 gives
  // the same send time and 6 ms less to search).
  double solve_budget = 1.0;
  double anytime_fraction = 0.8;
  double transport = 0.0;  // s from a retarget to the gantry acting on it (the link)
  // Simulated clock: the time a solve takes, as a fraction of T_MPC, and the
  // solves (by index) that take 2 T_MPC instead (missed deadlines, in tests).
  double simulated_solve_time = 0.5;
  std::vector<long> simulated_late_solves;
  Prediction prediction = Prediction::kModel;
  // The droplet filter; its gradient's random walk is fast by default: the
  // laser moves every T_MPC, and the gradient at the droplet with it.
  estimation::DropletFilterOptions filter = [] {
    estimation::DropletFilterOptions f;
    f.input_noise = 100.0;  // (K/m)^2/s
    return f;
  }();
  double velocity_sigma = 5e-3;  // m/s, the filter's prior
  double gradient_sigma = 10.0;  // K/m
  // Consecutive frames without a droplet before the run fails (2 s at 8 fps).
  int max_missing_frames = 16;
  bool stop_at_path_end = true;
  double corridor = 1e-3;  // n_max, m: the summary's pass check
};

struct FrameRecord {
  Frame frame;
  estimation::DropletEstimate estimate;  // after this frame
};

struct CycleRecord {
  long index = 0;
  double launched = 0.0, due = 0.0, finished = 0.0, effect = 0.0;  // loop s
  bool in_time = false;  // finished <= due: the command was applied at `effect`
  solvers::DropletState estimate;    // the filter's estimate at the launch
  Eigen::Matrix4d covariance = Eigen::Matrix4d::Zero();  // of (x, v)
  solvers::DropletState predicted;   // the model's droplet at `effect`
  solvers::GantryState spot;         // the spot predicted at `effect`
  Vec2 target = Vec2::Zero();        // x_L*, m
  double power = 0.0;                // W
  int evaluations = 0;
  bool anytime_cut = false;          // the MPC's own deadline cut the search
  double solve_seconds = 0.0;        // wall time of the solve (simulated clock: its simulated duration)
};

struct StepRecord {
  double t = 0.0;          // loop s (the step's nominal time)
  double lateness = 0.0;   // s the step started after its nominal time (wall clock; 0 simulated)
  double retargeted = 0.0; // loop s of this step's retarget call
  Vec2 target = Vec2::Zero();  // the command in force, m
  double power = 0.0;          // W, commanded
  Vec2 spot = Vec2::Zero();    // the gantry's report, m
  solvers::PlantState truth;   // the simulated world (software in the loop) or the model
};

struct LoopSummary {
  long steps = 0, solves = 0, applied = 0, missed = 0, skipped = 0, frames = 0, dropped_frames = 0;
  double final_time = 0.0;
  double final_s = 0.0;        // m along the path (truth in the loop; the estimate on a rig)
  double max_abs_n = 0.0;      // m, after the approach
  bool reached_end = false;
  double max_lateness = 0.0;       // s
  double max_retarget_gap = 0.0;   // s between consecutive retargets
  long faults = 0;
  bool laser_off_verified = false;
  std::string laser_off_evidence;
  std::string why;                 // what ended the run
  bool failed = false;             // a runtime failure (fault, camera, droplet out of the dish)
};

class LiveLoop {
 public:
  struct Parts {
    hw::GantryDriver* gantry = nullptr;  // connected
    LoopClock* clock = nullptr;
    Camera* camera = nullptr;
    SimulatedRig* rig = nullptr;         // software in the loop (optional)
    std::unique_ptr<solvers::Plant> model;  // the controller's model of the rig (required)
    mpc::ReferencePath path;
    solvers::Box domain;
    mpc::TrackingMpcOptions mpc;
  };
  // Null with *error on inconsistent parts or options.
  static std::unique_ptr<LiveLoop> Create(Parts parts, const LoopOptions& options, std::string* error);
  ~LiveLoop();

  // Runs until the duration, the path's end, a failure or *stop; progress(f)
  // (f in [0, 1]) now and then. Always ends with the laser off.
  LoopSummary run(const std::atomic<bool>* stop = nullptr, const std::function<void(double)>& progress = {});

  const std::vector<FrameRecord>& frames() const { return frames_; }
  const std::vector<CycleRecord>& cycles() const { return cycles_; }
  const std::vector<StepRecord>& steps() const { return steps_; }
  const LoopOptions& options() const { return options_; }
  const Parts& parts() const { return parts_; }
  // The clock's time (s) of the loop's t = 0: the records' times are from it.
  double origin() const;

 private:
  LiveLoop() = default;
  struct Impl;
  LoopSummary run_steps(const std::atomic<bool>* stop, const std::function<void(double)>& progress);
  Parts parts_;
  LoopOptions options_;
  std::unique_ptr<Impl> impl_;
  std::vector<FrameRecord> frames_;
  std::vector<CycleRecord> cycles_;
  std::vector<StepRecord> steps_;
};

}  // namespace marangoni::live
