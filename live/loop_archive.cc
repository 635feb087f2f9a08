#include "marangoni/live/loop_archive.h"

namespace marangoni::live {

namespace {

void put(io::Archive* a, const std::string& name, std::vector<std::size_t> shape, std::vector<double> values,
         const std::string& unit) {
  a->datasets[name] = {std::move(shape), std::move(values), unit};
}

void push(std::vector<double>* v, const Vec2& x) { v->insert(v->end(), {x.x(), x.y()}); }
void push(std::vector<double>* v, const solvers::DropletState& d) {
  v->insert(v->end(), {d.position.x(), d.position.y(), d.velocity.x(), d.velocity.y()});
}
void push(std::vector<double>* v, const Eigen::Matrix4d& m) {
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) v->push_back(m(i, j));
}

}  // namespace

void append_loop_archive(const LiveLoop& loop, const LoopSummary& s, io::Archive* a) {
  const auto& steps = loop.steps();
  for (const StepRecord& r : steps) a->series.append(r.truth);
  const std::size_t n = steps.size();
  std::vector<double> t, late, re, target, power, spot;
  for (const StepRecord& r : steps) {
    t.push_back(r.t);
    late.push_back(r.lateness);
    re.push_back(r.retargeted);
    push(&target, r.target);
    power.push_back(r.power);
    push(&spot, r.spot);
  }
  put(a, "hw/loop/t", {n}, t, "s");
  put(a, "hw/loop/lateness", {n}, late, "s");
  put(a, "hw/loop/retargeted", {n}, re, "s");
  put(a, "hw/loop/target", {n, 2}, target, "m");
  put(a, "hw/loop/power", {n}, power, "W");
  put(a, "hw/loop/spot", {n, 2}, spot, "m");

  const auto& frames = loop.frames();
  const std::size_t nf = frames.size();
  std::vector<double> cap, del, meas, truth, est, cov, grad, nis;
  for (const FrameRecord& f : frames) {
    cap.push_back(f.frame.captured);
    del.push_back(f.frame.delivered);
    push(&meas, f.frame.droplet);
    push(&truth, f.frame.truth);
    push(&est, f.estimate.state);
    push(&cov, f.estimate.covariance);
    push(&grad, Vec2(f.estimate.gradient));
    nis.push_back(f.estimate.innovation.nis);
  }
  put(a, "hw/frames/captured", {nf}, cap, "s");
  put(a, "hw/frames/delivered", {nf}, del, "s");
  put(a, "hw/frames/measured", {nf, 2}, meas, "m");
  put(a, "hw/frames/truth", {nf, 2}, truth, "m");
  if (loop.options().mode == LoopMode::kEstimated) {
    put(a, "hw/frames/estimate", {nf, 4}, est, "m, m/s");
    put(a, "hw/frames/covariance", {nf, 4, 4}, cov, "m^2, m^2/s, m^2/s^2");
    put(a, "hw/frames/gradient", {nf, 2}, grad, "K/m");
    put(a, "hw/frames/nis", {nf}, nis, "1");
  }

  const auto& cycles = loop.cycles();
  const std::size_t nc = cycles.size();
  std::vector<double> launched, due, finished, effect, in_time, cest, ccov, pred, cspot, ctarget, cpower, evals,
      cut, secs;
  for (const CycleRecord& c : cycles) {
    launched.push_back(c.launched);
    due.push_back(c.due);
    finished.push_back(c.finished);
    effect.push_back(c.effect);
    in_time.push_back(c.in_time ? 1.0 : 0.0);
    push(&cest, c.estimate);
    push(&ccov, c.covariance);
    push(&pred, c.predicted);
    push(&cspot, c.spot.position);
    push(&ctarget, c.target);
    cpower.push_back(c.power);
    evals.push_back(double(c.evaluations));
    cut.push_back(c.anytime_cut ? 1.0 : 0.0);
    secs.push_back(c.solve_seconds);
  }
  put(a, "hw/cycles/launched", {nc}, launched, "s");
  put(a, "hw/cycles/due", {nc}, due, "s");
  put(a, "hw/cycles/finished", {nc}, finished, "s");
  put(a, "hw/cycles/effect", {nc}, effect, "s");
  put(a, "hw/cycles/in_time", {nc}, in_time, "1");
  put(a, "hw/cycles/estimate", {nc, 4}, cest, "m, m/s");
  put(a, "hw/cycles/covariance", {nc, 4, 4}, ccov, "m^2, m^2/s, m^2/s^2");
  put(a, "hw/cycles/predicted", {nc, 4}, pred, "m, m/s");
  put(a, "hw/cycles/spot", {nc, 2}, cspot, "m");
  put(a, "hw/cycles/target", {nc, 2}, ctarget, "m");
  put(a, "hw/cycles/power", {nc}, cpower, "W");
  put(a, "hw/cycles/evaluations", {nc}, evals, "1");
  put(a, "hw/cycles/anytime_cut", {nc}, cut, "1");
  put(a, "hw/cycles/solve_seconds", {nc}, secs, "s");

  auto& m = a->summary;
  m["steps"] = double(s.steps);
  m["final_time"] = s.final_time;
  m["mpc_final_s"] = s.final_s;
  m["mpc_max_abs_n"] = s.max_abs_n;
  m["reached_path_end"] = s.reached_end ? 1.0 : 0.0;
  m["solves"] = double(s.solves);
  m["solves_applied"] = double(s.applied);
  m["solves_missed"] = double(s.missed);
  m["solves_skipped"] = double(s.skipped);
  m["frames"] = double(s.frames);
  m["frames_dropped"] = double(s.dropped_frames);
  m["max_lateness"] = s.max_lateness;
  m["max_retarget_gap"] = s.max_retarget_gap;
  m["faults"] = double(s.faults);
  m["laser_off_verified"] = s.laser_off_verified ? 1.0 : 0.0;
  m["loop_legacy"] = loop.options().mode == LoopMode::kLegacy ? 1.0 : 0.0;
}

}  // namespace marangoni::live
