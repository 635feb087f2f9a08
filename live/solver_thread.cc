#include "solver_thread.h"

namespace marangoni::live::internal {

Planner::Planner(const solvers::Plant& model, const mpc::ReferencePath& path, const solvers::Box& domain,
                 const mpc::TrackingMpcOptions& options)
    : planning_(model), controller_(planning_, path, domain, options) {}

SolveResult Planner::solve(SolveRequest request) {
  planning_ = std::move(request.model);  // the same object: controller_ reads it
  planning_.set_droplet(request.droplet);
  for (const solvers::LaserCommand& c : request.ahead) planning_.step(c);
  solvers::PlantState state = planning_.state();
  state.gantry = request.spot;
  SolveResult r;
  r.index = request.index;
  r.launched = request.launched;
  r.due = request.due;
  r.effect = request.effect;
  r.predicted = state.droplet;
  r.spot = request.spot;
  r.record = controller_.solve(state, request.anytime_deadline);
  return r;
}

SolverThread::SolverThread(Planner* planner, const LoopClock* clock)
    : planner_(planner), clock_(clock), thread_([this] { loop(); }) {}

SolverThread::~SolverThread() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    quit_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

bool SolverThread::busy() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return working_ || request_.has_value() || result_.has_value();
}

void SolverThread::submit(SolveRequest request) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    request_ = std::move(request);
  }
  wake_.notify_all();
}

std::optional<SolveResult> SolverThread::take() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::optional<SolveResult> out;
  out.swap(result_);
  return out;
}

void SolverThread::loop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    wake_.wait(lock, [this] { return quit_ || request_.has_value(); });
    if (quit_) return;
    std::optional<SolveRequest> request;
    request.swap(request_);
    working_ = true;
    lock.unlock();
    SolveResult result = planner_->solve(std::move(*request));
    result.finished = clock_->now();
    lock.lock();
    working_ = false;
    result_ = std::move(result);
  }
}

}  // namespace marangoni::live::internal
