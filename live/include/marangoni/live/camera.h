// The live loop's eyes: camera frames captured at one time and delivered to
// the estimator later (exposure, transfer, tracking). Software in the loop
// films a simulated world (SimulatedRig: the truth plant, which differs from
// the controller's model) with the seed's camera (§3.1, Tab. 3.1: 8 fps, a
// 640 x 480 view of the 90 mm dish, 1 px = 0.1875 mm); a rig films the dish
// through hw::FrameSource and the tracker.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "marangoni/hw/tracker.h"
#include "marangoni/kernels/portable_random.h"
#include "marangoni/solvers/plant.h"

namespace marangoni::live {

using solvers::Vec2;

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Frame {
  double captured = 0.0;   // s, loop time of the exposure
  double delivered = 0.0;  // s, when the estimator may use it
  Vec2 droplet{kNaN, kNaN};  // m; NaN: no droplet found (a dropped frame)
  Vec2 truth{kNaN, kNaN};    // m, the simulated droplet at `captured` (NaN on a rig)
  Vec2 truth_velocity{kNaN, kNaN};  // m/s, likewise
};

class Camera {
 public:
  virtual ~Camera() = default;
  // Appends the frames delivered by `now` (in capture order). False with
  // *error when the camera fails (a rig's source ends).
  virtual bool poll(double now, std::vector<Frame>* out, std::string* error) = 0;
};

// The simulated world of software in the loop: the truth plant, stepped by
// the loop every dt with the laser where `laser()` says it is at the step's
// end (the emulator's tool and its emitted power, not the driver's report).
class SimulatedRig {
 public:
  SimulatedRig(solvers::Plant truth, std::function<solvers::LaserCommand()> laser);
  void step();
  const solvers::Plant& truth() const { return truth_; }
  // The droplet at t in [previous step, now]: cubic Hermite in position and
  // velocity between the two states (t outside: the nearer end).
  solvers::DropletState droplet_at(double t) const;
  double previous_time() const { return previous_.time; }

 private:
  solvers::Plant truth_;
  std::function<solvers::LaserCommand()> laser_;
  solvers::PlantState previous_;
};

struct SimulatedCameraOptions {
  double frame_rate = 8.0;                 // fps (Tab. 3.1)
  double latency = 0.03;                   // s from exposure to the estimator
  double position_noise = 90e-3 / 480.0;   // m per axis, 1 px
  double drop_probability = 0.0;           // per frame
  std::uint64_t seed = 1;
};

// Frames at t_k = k / frame_rate of the rig's droplet plus Gaussian noise;
// per frame one uniform (dropped?) then two normals (x, y), as
// io::sample_camera draws them, so the noise does not depend on the drops.
class SimulatedCamera final : public Camera {
 public:
  SimulatedCamera(const SimulatedRig& rig, const SimulatedCameraOptions& options);
  bool poll(double now, std::vector<Frame>* out, std::string* error) override;

 private:
  const SimulatedRig& rig_;
  SimulatedCameraOptions options_;
  kernels::PortableRandom random_;
  long next_ = 0;  // the next frame's index
  std::deque<Frame> pending_;
};

// A rig's camera: one frame of `source` per 1 / frame_rate of loop time,
// tracked (hw::find_droplet) and mapped to metres by the calibration;
// captured = the time it was read minus `latency` (the exposure's age).
class TrackedCamera final : public Camera {
 public:
  TrackedCamera(std::unique_ptr<hw::FrameSource> source, const hw::Calibration& calibration,
                double frame_rate, double latency);
  bool poll(double now, std::vector<Frame>* out, std::string* error) override;
  double tracking_seconds() const { return tracking_seconds_; }

 private:
  std::unique_ptr<hw::FrameSource> source_;
  hw::Calibration calibration_;
  double period_, latency_, next_ = 0.0, tracking_seconds_ = 0.0;
};

}  // namespace marangoni::live
