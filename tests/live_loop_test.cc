// The live loop (live/) in simulated time: the emulated gantry on its
// in-memory line (hw::SimulatedGantry), the simulated world and camera, the
// loop, all on one simulated clock. Nothing here depends on the wall clock.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>

#include "marangoni/hw/simulated_gantry.h"
#include "marangoni/live/loop.h"
#include "marangoni/live/loop_archive.h"
#include "marangoni/live/setup.h"

namespace marangoni {
namespace {

using solvers::Vec2;

io::Scenario load(const std::string& name) {
  io::Scenario s;
  io::ScenarioError e;
  EXPECT_TRUE(io::load_scenario(std::string(MARANGONI_SOURCE_DIR) + "/scenarios/" + name + ".toml", &s, &e))
      << e.what();
  return s;
}

// A camera that fails (or throws) from `at` on: the loop's exit paths.
class FailingCamera final : public live::Camera {
 public:
  FailingCamera(live::Camera* inner, double at, bool throws) : inner_(inner), at_(at), throws_(throws) {}
  bool poll(double now, std::vector<live::Frame>* out, std::string* error) override {
    if (now >= at_) {
      if (throws_) throw std::runtime_error("camera driver crashed");
      *error = "the camera went away";
      return false;
    }
    return inner_->poll(now, out, error);
  }

 private:
  live::Camera* inner_;
  double at_;
  bool throws_;
};

struct Spec {
  std::string scenario = "sec4_5_rig";
  hw::Dialect dialect = hw::Dialect::kGrbl;
  std::uint64_t seed = 1;
  double mismatch = 0.2;
  double duration = 0.0;  // 0: the scenario's
  double drop_probability = 0.0;
  std::function<void(live::LoopOptions*)> options;
  double fault_at = -1.0;  // loop s: inject `fault` into the emulator once (< 0: none)
  hw::FaultKind fault = hw::FaultKind::kNone;
  double camera_fails_at = -1.0;  // loop s (< 0: never)
  double stop_at = -1.0;          // loop s: a stop request (< 0: none)
  bool camera_throws = false;
};

struct Run {
  io::Scenario scenario;
  std::unique_ptr<hw::SimulatedGantry> gantry;
  std::unique_ptr<live::SimulatedClock> clock;
  live::ScenarioParts parts;
  std::unique_ptr<FailingCamera> failing;
  std::unique_ptr<live::LiveLoop> loop;
  live::LoopSummary summary;
  io::Archive archive;
  std::vector<std::pair<double, std::string>> log;  // the driver's, s from the loop's t = 0
  std::atomic<bool> stop{false};
  bool threw = false;
  bool injected = false;
};

std::unique_ptr<Run> simulate(const Spec& spec) {
  auto r = std::make_unique<Run>();
  r->scenario = load(spec.scenario);
  io::Scenario& s = r->scenario;
  if (spec.duration > 0.0) s.duration = spec.duration;
  hw::SimulatedGantryOptions go;
  go.dialect = spec.dialect;
  go.emulator = live::emulator_options(s.max_power);
  go.config = live::gantry_config(s.has_hardware ? &s.hardware : nullptr, s.domain,
                                  hw::LaserCommand::kSpindleConstant, s.max_power, spec.dialect,
                                  spec.dialect == hw::Dialect::kMarlin);
  std::string error;
  r->gantry = hw::SimulatedGantry::Create(go, &error);
  EXPECT_TRUE(r->gantry) << error;
  if (!r->gantry) return r;
  hw::SimulatedGantry* g = r->gantry.get();
  const hw::Clock::time_point t0 = g->now();
  Run* run = r.get();
  r->clock = std::make_unique<live::SimulatedClock>([g, t0, run, &spec](double t) {
    g->advance_to(t0 + std::chrono::duration_cast<hw::Clock::duration>(std::chrono::duration<double>(t)));
    if (!run->loop) return;  // the settle
    const double loop_t = t - run->loop->origin();
    if (spec.fault_at >= 0.0 && loop_t >= spec.fault_at && !run->injected) {
      run->injected = true;
      g->emulator().inject(spec.fault);
    }
    if (spec.stop_at >= 0.0 && loop_t >= spec.stop_at) run->stop = true;
  });
  live::ModelMismatch mismatch{true, spec.mismatch, spec.seed};
  live::SimulatedCameraOptions co;
  co.position_noise = live::default_camera_noise(s.domain);
  co.drop_probability = spec.drop_probability;
  co.seed = spec.seed;
  r->parts = live::scenario_parts(s, &g->driver(), &g->emulator(), r->clock.get(), mismatch, co);
  if (spec.camera_fails_at >= 0.0) {
    r->failing = std::make_unique<FailingCamera>(r->parts.camera.get(), spec.camera_fails_at, spec.camera_throws);
    r->parts.parts.camera = r->failing.get();
  }
  live::LoopOptions lo = live::scenario_loop_options(s, co.position_noise);
  if (spec.options) spec.options(&lo);
  r->loop = live::LiveLoop::Create(std::move(r->parts.parts), lo, &error);
  EXPECT_TRUE(r->loop) << error;
  if (!r->loop) return r;
  try {
    r->summary = r->loop->run(&r->stop);
  } catch (const std::runtime_error&) {
    r->threw = true;
  }
  live::append_loop_archive(*r->loop, r->summary, &r->archive);
  const double origin = r->loop->origin();
  for (const hw::LogEntry& e : g->driver().log())
    r->log.push_back({std::chrono::duration<double>(e.at - t0).count() - origin, (e.sent ? "> " : "< ") + e.text});
  return r;
}

// Bit for bit (a dropped frame's NaN equals itself here, unlike ==).
bool same_bits(const io::Archive& a, const io::Archive& b) {
  if (!(a.series == b.series) || a.summary != b.summary || a.texts != b.texts) return false;
  if (a.datasets.size() != b.datasets.size()) return false;
  for (const auto& [name, d] : a.datasets) {
    const auto it = b.datasets.find(name);
    if (it == b.datasets.end() || it->second.shape != d.shape || it->second.values.size() != d.values.size())
      return false;
    if (std::memcmp(d.values.data(), it->second.values.data(), d.values.size() * sizeof(double)) != 0) return false;
  }
  return true;
}

// The truth (the simulated world) at loop time t, from the step records.
const solvers::PlantState* truth_at(const Run& r, double t) {
  for (const live::StepRecord& s : r.loop->steps())
    if (std::abs(s.t - t) < 1e-9) return &s.truth;
  return nullptr;
}

TEST(LiveLoop, SameSeedSameArchiveBitForBit) {
  Spec spec;
  spec.seed = 3;
  spec.duration = 1.5;
  spec.drop_probability = 0.1;
  const auto a = simulate(spec), b = simulate(spec);
  ASSERT_TRUE(a->loop && b->loop);
  EXPECT_GT(a->summary.solves, 30);
  EXPECT_TRUE(same_bits(a->archive, b->archive)) << "two runs of one seed differ";
  EXPECT_EQ(a->log, b->log) << "the driver's logs differ";
  spec.seed = 4;
  const auto c = simulate(spec);
  EXPECT_FALSE(same_bits(a->archive, c->archive)) << "another seed gave the same run: the seed is not used";
}

// The paths of results/hw.md, both dialects, the pulse-sum controller against
// the spectral FE world with c_D, b_D, r_L 20 % off: the droplet reaches the
// end within the 1 mm corridor, no fault, the laser dark at the end.
class LivePaths : public ::testing::TestWithParam<std::tuple<const char*, hw::Dialect>> {};

TEST_P(LivePaths, ReachTheEndInTheCorridorWithModelMismatch) {
  Spec spec;
  spec.scenario = std::get<0>(GetParam());
  spec.dialect = std::get<1>(GetParam());
  const auto r = simulate(spec);
  ASSERT_TRUE(r->loop);
  const live::LoopSummary& s = r->summary;
  std::printf("[ live     ] %s / %s: s = %.3f mm, max |n| = %.3f mm, %ld solves (%ld missed), %ld frames, %s\n",
              spec.scenario.c_str(), hw::to_string(spec.dialect), 1e3 * s.final_s, 1e3 * s.max_abs_n, s.solves,
              s.missed, s.frames, s.why.c_str());
  EXPECT_TRUE(s.reached_end) << s.why;
  EXPECT_LE(s.max_abs_n, 1e-3);
  EXPECT_EQ(s.faults, 0);
  EXPECT_TRUE(s.laser_off_verified) << s.laser_off_evidence;
  EXPECT_EQ(r->gantry->emulator().laser_watts(), 0.0);
  // 8 fps: a frame every 0.125 s of the run.
  EXPECT_NEAR(double(s.frames), std::floor(s.final_time * 8.0 - 0.03 * 8.0) + 1.0, 1.0);
}

INSTANTIATE_TEST_SUITE_P(Paths, LivePaths,
                         ::testing::Combine(::testing::Values("sec4_5_rig", "rig_s_curve", "rig_corner"),
                                            ::testing::Values(hw::Dialect::kGrbl, hw::Dialect::kMarlin)),
                         [](const auto& p) {
                           return std::string(std::get<0>(p.param)) + "_" + hw::to_string(std::get<1>(p.param));
                         });

// Solves 10-12 finish after their due time: each is dropped, the target in
// force stays the last applied one until solve 13 takes effect, and the loop
// retargets every step regardless.
TEST(LiveLoop, LateSolveLeavesTheLastTargetInForce) {
  Spec spec;
  spec.duration = 1.0;
  spec.options = [](live::LoopOptions* o) { o->simulated_late_solves = {10, 11, 12}; };
  const auto r = simulate(spec);
  ASSERT_TRUE(r->loop);
  const auto& cycles = r->loop->cycles();
  ASSERT_GT(cycles.size(), 16u);
  const double period = r->loop->parts().mpc.period, dt = r->scenario.step;
  for (const live::CycleRecord& c : cycles) {
    if (c.finished <= 0.0) continue;  // in flight at the end
    const bool late = c.index >= 10 && c.index <= 12;
    EXPECT_EQ(c.in_time, !late) << "solve " << c.index;
    EXPECT_NEAR(c.finished - c.launched, (late ? 2.0 : 0.5) * period, 1e-9);
  }
  EXPECT_EQ(r->summary.missed, 0 + std::count_if(cycles.begin(), cycles.end(), [](const auto& c) {
              return !c.in_time && c.finished > 0.0;
            }));
  const live::CycleRecord *before = nullptr, *after = nullptr;
  for (const auto& c : cycles) {
    if (c.index == 9) before = &c;
    if (c.index == 13) after = &c;
  }
  ASSERT_TRUE(before && after);
  // One solve at a time: a late one also skips the launch after it; from
  // solve 9's effect to solve 13's, 9's target stays in force.
  int held = 0;
  for (const live::StepRecord& s : r->loop->steps()) {
    if (s.t + 1e-9 < before->effect || s.t + 1e-9 >= after->effect) continue;
    EXPECT_EQ(s.target, before->target) << "t = " << s.t;
    ++held;
  }
  EXPECT_GE(held, int(std::lround(3 * period / dt)));
  // Every step retargeted on time: the gaps are dt (the settle's 20 ms before t = 0 aside).
  const auto& steps = r->loop->steps();
  for (std::size_t k = 2; k < steps.size(); ++k)
    EXPECT_NEAR(steps[k].retargeted - steps[k - 1].retargeted, dt, 1e-9);
  EXPECT_LE(r->summary.max_retarget_gap, period + 5e-3);
}

// The filter in the loop beats the camera, and the state predicted to the
// effect time beats the estimate at the launch as a guess of the droplet then.
TEST(LiveLoop, EstimateAndPredictionAheadAgainstTheTruth) {
  Spec spec;
  spec.drop_probability = 0.1;
  const auto r = simulate(spec);
  ASSERT_TRUE(r->loop);
  // Position: the filter against the raw frames; velocity: against the
  // differences of consecutive frames (what the legacy loop used).
  double raw = 0.0, filtered = 0.0, v_diff = 0.0, v_filter = 0.0;
  int n = 0, nv = 0, dropped = 0;
  const live::Frame* previous = nullptr;
  for (const live::FrameRecord& f : r->loop->frames()) {
    if (!std::isfinite(f.frame.droplet.x())) {
      ++dropped;
      previous = nullptr;
      continue;
    }
    raw += (f.frame.droplet - f.frame.truth).squaredNorm();
    filtered += (f.estimate.state.position - f.frame.truth).squaredNorm();
    ++n;
    if (previous) {
      const Vec2 diff = (f.frame.droplet - previous->droplet) / (f.frame.captured - previous->captured);
      v_diff += (diff - f.frame.truth_velocity).squaredNorm();
      v_filter += (f.estimate.state.velocity - f.frame.truth_velocity).squaredNorm();
      ++nv;
    }
    previous = &f.frame;
  }
  ASSERT_GT(n, 15);
  ASSERT_GT(nv, 10);
  EXPECT_GT(dropped, 0);
  std::printf("[ live     ] RMS position error: camera %.4f mm, filter %.4f mm over %d frames (%d dropped)\n",
              1e3 * std::sqrt(raw / n), 1e3 * std::sqrt(filtered / n), n, dropped);
  std::printf("[ live     ] RMS velocity error: frame differences %.3f mm/s, filter %.3f mm/s over %d frames\n",
              1e3 * std::sqrt(v_diff / nv), 1e3 * std::sqrt(v_filter / nv), nv);
  // At 8 fps the droplet's acceleration between frames is unknown to the
  // filter: its position is no worse than the camera's (10 %); its velocity
  // is what it adds.
  EXPECT_LT(filtered, 1.1 * 1.1 * raw);
  EXPECT_LT(v_filter, v_diff);
  double at_launch = 0.0, ahead = 0.0;
  int m = 0;
  for (const live::CycleRecord& c : r->loop->cycles()) {
    if (!c.in_time) continue;
    const solvers::PlantState* truth = truth_at(*r, c.effect);
    if (!truth) continue;
    at_launch += (c.estimate.position - truth->droplet.position).norm();
    ahead += (c.predicted.position - truth->droplet.position).norm();
    ++m;
  }
  ASSERT_GT(m, 30);
  std::printf("[ live     ] mean error at the effect time: launch estimate %.4f mm, predicted ahead %.4f mm (%d)\n",
              1e3 * at_launch / m, 1e3 * ahead / m, m);
  EXPECT_LT(ahead, at_launch);
}

// Whatever ends the run, the laser is commanded off and is dark on the board.
TEST(LiveLoop, LaserOffOnEveryExitPath) {
  struct Case {
    const char* what;
    Spec spec;
  };
  std::vector<Case> cases(5);
  cases[0].what = "a stop request (SIGINT)";
  cases[0].spec.stop_at = 1.0;
  cases[1].what = "a hard-limit alarm";
  cases[1].spec.fault_at = 1.0;
  cases[1].spec.fault = hw::FaultKind::kAlarm;
  cases[2].what = "a camera that goes away";
  cases[2].spec.camera_fails_at = 1.0;
  cases[3].what = "a camera that throws";
  cases[3].spec.camera_fails_at = 1.0;
  cases[3].spec.camera_throws = true;
  cases[4].what = "the Marlin board rebooting";
  cases[4].spec.dialect = hw::Dialect::kMarlin;
  cases[4].spec.fault_at = 1.0;
  cases[4].spec.fault = hw::FaultKind::kReset;
  for (Case& c : cases) {
    c.spec.duration = 3.0;
    const auto r = simulate(c.spec);
    ASSERT_TRUE(r->loop) << c.what;
    const live::LoopSummary& s = r->summary;
    std::printf("[ exit     ] %s: at t = %.2f s, \"%s\"; laser %s\n", c.what, s.final_time, s.why.c_str(),
                r->gantry->emulator().laser_watts() == 0.0 ? "dark" : "ON");
    EXPECT_LT(s.final_time, 1.2) << c.what;
    EXPECT_EQ(r->gantry->emulator().laser_watts(), 0.0) << c.what;
    if (c.spec.camera_throws) {
      EXPECT_TRUE(r->threw);
    } else {
      EXPECT_TRUE(s.failed || c.spec.stop_at >= 0.0) << c.what;
    }
    // The laser was lit before the end (the check is not vacuous).
    bool lit = false;
    for (const live::StepRecord& st : r->loop->steps()) lit = lit || st.power > 0.0;
    EXPECT_TRUE(lit) << c.what;
  }
}

}  // namespace
}  // namespace marangoni
