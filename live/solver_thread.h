// The MPC on its own thread (internal to live/): one solve at a time on a
// planning copy of the controller's model, so that the loop thread never
// waits for it.
#pragma once

#include <condition_variable>
#include <limits>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "marangoni/live/clock.h"
#include "marangoni/mpc/tracking_mpc.h"
#include "marangoni/solvers/plant.h"

namespace marangoni::live::internal {

struct SolveRequest {
  long index = 0;
  double launched = 0.0, due = 0.0, effect = 0.0;  // loop s
  solvers::Plant model;                 // the controller's model at the launch
  solvers::DropletState droplet;        // the estimate at the launch
  // The laser for each step from the launch to the effect time (the command
  // in force, the spot where the gantry's motion model puts it).
  std::vector<solvers::LaserCommand> ahead;
  solvers::GantryState spot;            // at the effect time
  // The MPC's anytime stop on its clock (NaN: none, or its own from the start).
  double anytime_deadline = std::numeric_limits<double>::quiet_NaN();
};

struct SolveResult {
  long index = 0;
  double launched = 0.0, due = 0.0, effect = 0.0, finished = 0.0;
  solvers::DropletState predicted;
  solvers::GantryState spot;
  mpc::SolveRecord record;
};

// The MPC with the model it plans on: controller_ reads planning_.
class Planner {
 public:
  Planner(const solvers::Plant& model, const mpc::ReferencePath& path, const solvers::Box& domain,
          const mpc::TrackingMpcOptions& options);
  // Steps the copy ahead to the effect time and solves there; `finished` is
  // left for the caller (the clock's).
  SolveResult solve(SolveRequest request);

 private:
  solvers::Plant planning_;
  mpc::TrackingMpcController controller_;
};

class SolverThread {
 public:
  SolverThread(Planner* planner, const LoopClock* clock);
  ~SolverThread();
  bool busy() const;
  void submit(SolveRequest request);  // only when !busy()
  std::optional<SolveResult> take();  // the finished solve, once

 private:
  void loop();
  Planner* planner_;
  const LoopClock* clock_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::optional<SolveRequest> request_;
  std::optional<SolveResult> result_;
  bool working_ = false, quit_ = false;
  std::thread thread_;
};

}  // namespace marangoni::live::internal
