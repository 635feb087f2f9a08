#include "marangoni/live/camera.h"

#include <chrono>
#include <cmath>

namespace marangoni::live {

SimulatedRig::SimulatedRig(solvers::Plant truth, std::function<solvers::LaserCommand()> laser)
    : truth_(std::move(truth)), laser_(std::move(laser)), previous_(truth_.state()) {}

void SimulatedRig::step() {
  previous_ = truth_.state();
  truth_.step(laser_());
}

solvers::DropletState SimulatedRig::droplet_at(double t) const {
  const solvers::PlantState& now = truth_.state();
  const double t0 = previous_.time, t1 = now.time;
  if (!(t1 > t0) || t >= t1) return now.droplet;
  if (t <= t0) return previous_.droplet;
  // Hermite basis on u in [0, 1], h = t1 - t0.
  const double h = t1 - t0, u = (t - t0) / h, u2 = u * u, u3 = u2 * u;
  const Vec2 &x0 = previous_.droplet.position, &v0 = previous_.droplet.velocity;
  const Vec2 &x1 = now.droplet.position, &v1 = now.droplet.velocity;
  solvers::DropletState d;
  d.position = (2 * u3 - 3 * u2 + 1) * x0 + (u3 - 2 * u2 + u) * h * v0 + (-2 * u3 + 3 * u2) * x1 +
               (u3 - u2) * h * v1;
  d.velocity = (1.0 - u) * v0 + u * v1;
  return d;
}

SimulatedCamera::SimulatedCamera(const SimulatedRig& rig, const SimulatedCameraOptions& options)
    : rig_(rig), options_(options), random_(options.seed) {}

bool SimulatedCamera::poll(double now, std::vector<Frame>* out, std::string*) {
  // Expose every frame the world has passed (t_k <= the truth's time).
  const double world = rig_.truth().state().time;
  while (true) {
    const double t = double(next_) / options_.frame_rate;
    if (t > world + 1e-12) break;
    ++next_;
    Frame f;
    f.captured = t;
    f.delivered = t + options_.latency;
    const solvers::DropletState truth = rig_.droplet_at(t);
    f.truth = truth.position;
    f.truth_velocity = truth.velocity;
    const bool dropped = random_.uniform() < options_.drop_probability;
    const double nx = random_.normal();
    const double ny = random_.normal();
    if (!dropped) f.droplet = f.truth + options_.position_noise * Vec2(nx, ny);
    pending_.push_back(f);
  }
  while (!pending_.empty() && pending_.front().delivered <= now + 1e-12) {
    out->push_back(pending_.front());
    pending_.pop_front();
  }
  return true;
}

TrackedCamera::TrackedCamera(std::unique_ptr<hw::FrameSource> source, const hw::Calibration& calibration,
                             double frame_rate, double latency)
    : source_(std::move(source)), calibration_(calibration), period_(1.0 / frame_rate), latency_(latency) {}

bool TrackedCamera::poll(double now, std::vector<Frame>* out, std::string* error) {
  if (now + 1e-12 < next_) return true;
  next_ += period_;
  hw::Image image;
  double source_time = 0.0;
  if (!source_->read(&image, &source_time)) {
    *error = "the camera delivered no frame";
    return false;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const hw::Detection d = hw::find_droplet(image);
  tracking_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  Frame f;
  f.captured = now - latency_;
  f.delivered = now;
  if (d.found) f.droplet = calibration_.to_world(d.pixel);
  out->push_back(f);
  return true;
}

}  // namespace marangoni::live
