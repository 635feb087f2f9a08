// The MPC's predictions against stepping a copied plant, and the closed loop.
#include "marangoni/mpc/tracking_mpc.h"

#include <gtest/gtest.h>

#include <cmath>

#include "marangoni/mpc/simulation.h"
#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "marangoni/solvers/spectral_model.h"

namespace marangoni::mpc {
namespace {

using solvers::Vec2;
constexpr double mm = 1e-3;

const solvers::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};  // Tab. 3.2, 3.3
const solvers::Box kDomain{{0, 0}, {16 * mm, 12 * mm}};                      // Tab. 4.5
solvers::DropletParameters droplet() {
  solvers::DropletParameters d;  // Tab. 3.4 (quadratic drag)
  return d;
}

enum class Model { kPulseSum, kFe, kSpectral };

std::unique_ptr<solvers::ThermalModel> make_model(Model m) {
  solvers::LaserBeam beam;
  beam.radius = 1.02e-3;
  std::string error;
  if (m == Model::kPulseSum) return std::make_unique<solvers::PulseSumModel>(kWater, beam, solvers::PulseSumOptions{});
  solvers::FeOptions fe;
  fe.element_size = 0.4e-3;
  if (m == Model::kFe) return solvers::FeThermalModel::Create(kWater, beam, kDomain, fe, &error);
  solvers::SpectralOptions sp;
  sp.element_size = fe.element_size;
  return solvers::SpectralThermalModel::Create(kWater, beam, kDomain, sp, &error);
}

ReferencePath corner_path() {
  ReferencePath p;
  std::string error;
  EXPECT_TRUE(ReferencePath::Create(std::vector<Vec2>{{2 * mm, 3 * mm}, {9 * mm, 3 * mm}, {13 * mm, 10 * mm}},
                                    1 * mm, &p, &error));
  return p;
}

class Prediction : public ::testing::TestWithParam<std::tuple<Model, solvers::DropletIntegrator>> {};

// The batched prediction (free response + each candidate's own response)
// equals stepping a copy of the thermal state with the candidate's loads and
// the same droplet integrator, to rounding.
TEST_P(Prediction, EqualsSteppingACopiedPlant) {
  const auto [which, integrator] = GetParam();
  auto model = make_model(which);
  ASSERT_TRUE(model);
  // A history: 40 steps of a laser moving along x.
  for (int k = 0; k < 40; ++k)
    model->step(0.01, {(2 + 0.05 * k) * mm, 2.5 * mm}, {(2 + 0.05 * (k + 1)) * mm, 2.5 * mm}, 0.3, 0.3);
  const ReferencePath path = corner_path();
  TrackingMpcOptions o;
  o.horizon = 0.6;
  o.step = 0.03;
  o.laser_on = 0.09;  // three steps on, then off
  o.power = 0.3;
  o.integrator = integrator;
  o.curvilinear = CurvilinearUpdate::kHeun;
  TrackingPredictor predictor(path, droplet(), kDomain, o);
  TrackingPredictor::Start start;
  start.droplet = {{5 * mm, 3.4 * mm}, {0.5 * mm, 0.1 * mm}};
  model->probe(start.droplet.position, &start.temperature, &start.gradient);
  start.xi = path.project(start.droplet.position);
  predictor.prepare(*model, start);

  // Three candidates, the third at half power, the fourth dark (linearity).
  const std::vector<Vec2> lasers{{4.2 * mm, 3.1 * mm}, {4.6 * mm, 3.6 * mm}, {3.0 * mm, 2.0 * mm}, {4.0 * mm, 3.3 * mm}};
  const std::vector<double> fraction{1.0, 1.0, 0.5, 0.0};
  std::vector<double> batch(lasers.size());
  predictor.costs(lasers, fraction, batch);
  for (std::size_t c = 0; c < lasers.size(); ++c) {
    const auto predicted = predictor.trajectory(lasers[c], fraction[c]);
    // The reference: a copy of the state, stepped with this candidate's loads.
    auto copy = model->clone();
    solvers::DropletState z = start.droplet;
    Vec2 g = start.gradient;
    double scale = 0.0;
    for (int k = 1; k <= o.steps(); ++k) {
      const double p = k - 1 < o.on_steps() ? fraction[c] * o.power : 0.0;
      copy->step(o.step, lasers[c], lasers[c], p, p);
      const auto& field = *copy;
      z = solvers::droplet_step(droplet(), integrator, z, o.step, g,
                                [&field](const Vec2& x) { return field.gradient_at(x); });
      g = copy->gradient_at(z.position);
      scale = std::max(scale, (z.position - start.droplet.position).norm());
      const auto& zp = predicted.droplet[std::size_t(k)];
      ASSERT_NEAR((zp.position - z.position).norm(), 0.0, 1e-9 * scale + 1e-15) << "step " << k;
      ASSERT_NEAR((zp.velocity - z.velocity).norm(), 0.0, 1e-9 * z.velocity.norm() + 1e-15);
      ASSERT_NEAR(predicted.temperature[std::size_t(k)], copy->temperature_at(z.position),
                  1e-9 * std::abs(copy->temperature_at(z.position)) + 1e-15);
    }
    EXPECT_GT(scale, 0.01 * mm);  // the droplet does move
    // The batch's cost is the single candidate's: bit for bit, except that
    // CHOLMOD's multi-RHS solve takes columns four at a time and rounds
    // differently from a single column.
    if (which == Model::kFe)
      EXPECT_NEAR(batch[c], predicted.cost, 1e-12 * std::abs(predicted.cost));
    else
      EXPECT_EQ(batch[c], predicted.cost);
  }
  // And the same with two prediction threads.
  o.threads = 2;
  TrackingPredictor two(path, droplet(), kDomain, o);
  two.prepare(*model, start);
  std::vector<double> batch2(lasers.size());
  two.costs(lasers, fraction, batch2);
  EXPECT_EQ(batch, batch2);
}

INSTANTIATE_TEST_SUITE_P(
    AllModels, Prediction,
    ::testing::Combine(::testing::Values(Model::kPulseSum, Model::kFe, Model::kSpectral),
                       ::testing::Values(solvers::DropletIntegrator::kHeun,
                                         solvers::DropletIntegrator::kEuler,
                                         solvers::DropletIntegrator::kTrapezoid)));

TEST(TrackingCost, MatchesTheSeedsFormsOnAKnownTrajectory) {
  // With no laser and no history the droplet coasts: z(t) solves m v' = -c |v| v,
  // v(t) = v0 / (1 + c v0 t / m). On a straight path through its start, s_N and
  // n = 0 are known, so J = -s_N (4.39); (4.8) and (4.9) follow.
  auto model = make_model(Model::kPulseSum);
  ReferencePath path;
  std::string error;
  ASSERT_TRUE(ReferencePath::Create(std::vector<Vec2>{{1 * mm, 6 * mm}, {15 * mm, 6 * mm}}, 0.0, &path, &error));
  TrackingMpcOptions o;
  o.horizon = 1.0;
  o.step = 0.001;
  o.laser_on = 0.0;
  TrackingPredictor::Start start;
  const double v0 = 2 * mm;
  start.droplet = {{3 * mm, 6 * mm}, {v0, 0.0}};
  start.xi = path.project(start.droplet.position);
  const auto d = droplet();
  const double s_exact = 2 * mm + d.mass / d.drag * std::log1p(d.drag * v0 * 1.0 / d.mass);
  for (auto objective : {TrackingObjective::kProgress, TrackingObjective::kTargetQuadratic,
                         TrackingObjective::kTargetLogCosh}) {
    o.cost.objective = objective;
    o.cost.target = 5 * mm;
    TrackingPredictor predictor(path, d, kDomain, o);
    predictor.prepare(*model, start);
    const double j = predictor.trajectory({8 * mm, 8 * mm}).cost;
    const double e = s_exact - 5 * mm, l = o.cost.target_scale;
    const double expected = objective == TrackingObjective::kProgress          ? -s_exact
                            : objective == TrackingObjective::kTargetQuadratic ? e * e / l
                                                                               : l * std::log(std::cosh(e / l));
    EXPECT_NEAR(j, expected, 1e-8 * mm) << int(objective);
  }
}

TEST(TrackingMpc, ClosedLoopOnAStraightPathPushesTheDropletForward) {
  solvers::PlantOptions po;
  po.step = 0.01;
  solvers::PlantState initial;
  initial.droplet = {{3 * mm, 6.3 * mm}, {0, 0}};
  initial.gantry.position = {2 * mm, 6 * mm};
  initial.laser_target = initial.gantry.position;
  solvers::Plant plant(po, solvers::GantryParameters{}, droplet(), make_model(Model::kPulseSum), initial);
  ReferencePath path;
  std::string error;
  ASSERT_TRUE(ReferencePath::Create(std::vector<Vec2>{{2 * mm, 6 * mm}, {15 * mm, 6 * mm}}, 0.0, &path, &error));
  TrackingMpcOptions o;
  o.horizon = 1.0;
  o.step = 0.03;
  o.period = 0.03;
  o.laser_on = 0.03;
  o.power = 0.06;
  o.search.initial_mesh_size = 0.5 * mm;
  o.search.tol_x = 0.05 * mm;
  o.search.tol_mesh = 1e-9;
  o.search.max_function_evaluations = 200;
  o.search.max_iterations = 200;
  o.search.complete_poll = true;
  TrackingMpcController mpc(plant, path, kDomain, o);
  SimulationOptions so;
  so.duration = 1.5;
  double max_n_late = 0.0;
  so.observe = [&](const solvers::Plant& p) {
    if (p.state().time > 0.75) max_n_late = std::max(max_n_late, std::abs(path.project(p.state().droplet.position).n));
  };
  const auto summary = simulate(plant, mpc, so);
  const Curvilinear end = path.project(plant.state().droplet.position);
  EXPECT_GT(end.s - 1 * mm, 2 * mm) << "the droplet moved " << (end.s - 1 * mm) / mm << " mm";
  EXPECT_LT(max_n_late, 0.2 * mm);
  EXPECT_EQ(summary.termination, SimulationSummary::Termination::kCompleted);
  ASSERT_FALSE(mpc.solves().empty());
  for (const auto& s : mpc.solves()) {
    EXPECT_LE(s.evaluations, 200);
    EXPECT_TRUE(s.bounds.contains(s.laser));
  }
}

}  // namespace
}  // namespace marangoni::mpc

namespace marangoni::mpc {
namespace {

// Move blocking: the superposition of one forecast per block minus the free
// responses equals stepping a copy of the state with the laser at block j's
// position during block j (the models are linear in the laser).
TEST(Blocks, PredictionEqualsSteppingACopiedPlant) {
  for (Model which : {Model::kPulseSum, Model::kSpectral}) {
    auto model = make_model(which);
    ASSERT_TRUE(model);
    for (int k = 0; k < 30; ++k)
      model->step(0.01, {(2 + 0.05 * k) * mm, 2.5 * mm}, {(2 + 0.05 * (k + 1)) * mm, 2.5 * mm}, 0.3, 0.3);
    const ReferencePath path = corner_path();
    TrackingMpcOptions o;
    o.horizon = 0.6;
    o.step = 0.03;
    o.power = 0.3;
    o.parametrisation = ControlParametrisation::kBlocks;
    o.blocks = 3;
    o.curvilinear = CurvilinearUpdate::kProjection;
    TrackingPredictor predictor(path, droplet(), kDomain, o);
    ASSERT_EQ(predictor.blocks(), 3);
    ASSERT_EQ(o.block_steps(), 7);  // ceil(20 / 3)
    TrackingPredictor::Start start;
    start.droplet = {{5 * mm, 3.4 * mm}, {0.5 * mm, 0.1 * mm}};
    model->probe(start.droplet.position, &start.temperature, &start.gradient);
    start.xi = path.project(start.droplet.position);
    predictor.prepare(*model, start);
    const std::vector<Vec2> plan{{4.2 * mm, 3.1 * mm}, {4.9 * mm, 2.6 * mm}, {6.5 * mm, 3.9 * mm}};
    const std::vector<double> fraction{1.0, 0.5, 0.8};
    const auto predicted = predictor.trajectory(plan, fraction);
    auto copy = model->clone();
    solvers::DropletState z = start.droplet;
    Vec2 g = start.gradient;
    for (int k = 1; k <= o.steps(); ++k) {
      const std::size_t j = std::size_t((k - 1) / o.block_steps());
      const double p = fraction[j] * o.power;
      copy->step(o.step, plan[j], plan[j], p, p);
      const auto& field = *copy;
      z = solvers::droplet_step(droplet(), o.integrator, z, o.step, g,
                                [&field](const Vec2& x) { return field.gradient_at(x); });
      g = copy->gradient_at(z.position);
      const auto& zp = predicted.droplet[std::size_t(k)];
      ASSERT_NEAR((zp.position - z.position).norm(), 0.0, 1e-9 * (z.position - start.droplet.position).norm() + 1e-15)
          << "model " << int(which) << " step " << k;
    }
  }
}

solvers::Plant straight_plant(bool gantry_dynamics, Vec2 droplet_at = {3 * mm, 6 * mm}) {
  solvers::PlantOptions po;
  po.step = 0.01;
  po.gantry_dynamics = gantry_dynamics;
  solvers::PlantState initial;
  initial.droplet = {droplet_at, {0, 0}};
  initial.gantry.position = droplet_at;  // the laser starts on the droplet
  initial.laser_target = initial.gantry.position;
  return solvers::Plant(po, solvers::GantryParameters{}, droplet(), make_model(Model::kPulseSum), initial);
}

ReferencePath straight_path() {
  ReferencePath path;
  std::string error;
  EXPECT_TRUE(ReferencePath::Create(std::vector<Vec2>{{2 * mm, 6 * mm}, {15 * mm, 6 * mm}}, 0.0, &path, &error));
  return path;
}

TrackingMpcOptions suite_like_options() {
  TrackingMpcOptions o;
  o.horizon = 1.0;
  o.step = 0.04;
  o.period = 0.04;
  o.laser_on = 0.04;
  o.power = 0.003;
  o.search.initial_mesh_size = 0.5 * mm;
  o.search.tol_x = 0.05 * mm;
  o.search.tol_mesh = 1e-9;
  o.search.max_function_evaluations = 200;
  o.search.complete_poll = true;
  return o;
}

// The failure mode of the seed's start at the droplet: with the laser on a
// droplet at rest, grad w = 0 there and the pattern search stays. The global
// stage must find what a brute-force grid over the bounds finds (to the
// pattern search's tolerance), and never do worse than the local search.
TEST(GlobalStage, FindsTheGridMinimumFromTheDroplet) {
  solvers::Plant plant = straight_plant(false);
  const ReferencePath path = straight_path();
  TrackingMpcOptions o = suite_like_options();
  o.bounds = LaserBoundsRule::kDomain;
  TrackingMpcController local(plant, path, kDomain, o);
  const SolveRecord l = local.solve(plant.state());
  o.global.enabled = true;
  TrackingMpcController global(plant, path, kDomain, o);
  const SolveRecord g = global.solve(plant.state());
  EXPECT_GT(g.global_evaluations, 48);
  EXPECT_LE(g.cost, l.cost);

  // Brute force: every 0.1 mm over a 6 mm square around the droplet.
  TrackingPredictor predictor(path, droplet(), kDomain, o);
  const solvers::PlantState& st = plant.state();
  predictor.prepare(plant.thermal(), {st.droplet, st.gradient, st.temperature, path.project(st.droplet.position)});
  std::vector<Vec2> grid;
  for (int i = -30; i <= 30; ++i)
    for (int j = -30; j <= 30; ++j) grid.push_back(st.droplet.position + Vec2(i, j) * 0.1 * mm);
  std::vector<double> cost(grid.size());
  predictor.costs(grid, {}, cost);
  const double grid_min = *std::min_element(cost.begin(), cost.end());
  const double at_droplet = cost[grid.size() / 2];
  ASSERT_LT(grid_min, at_droplet);  // the laser on the droplet is not the optimum
  // The global solve reaches the grid's minimum (within 2 % of the gain over
  // leaving the laser on the droplet); the local one, started there, does not.
  EXPECT_LE(g.cost, grid_min + 0.02 * (at_droplet - grid_min));
  EXPECT_GT(l.cost, g.cost);
}

// With gantry dynamics and the reach rule each block lies within the reach
// (4.48) over one block of the block before, and block 0 in the solve's box.
TEST(Blocks, PlanRespectsTheReachChain) {
  solvers::Plant plant = straight_plant(true);
  const ReferencePath path = straight_path();
  TrackingMpcOptions o = suite_like_options();
  o.parametrisation = ControlParametrisation::kBlocks;
  o.blocks = 4;
  o.bounds = LaserBoundsRule::kReach;
  o.global.enabled = true;
  TrackingMpcController mpc(plant, path, kDomain, o);
  const SolveRecord r = mpc.solve(plant.state());
  ASSERT_EQ(r.plan.size(), 4u);
  const solvers::Box reach = solvers::reachable_box(plant.gantry_parameters(), solvers::GantryState{},
                                                    o.block_steps() * o.step);
  EXPECT_TRUE(r.bounds.contains(r.plan[0]));
  for (std::size_t j = 1; j < r.plan.size(); ++j) {
    const Vec2 d = r.plan[j] - r.plan[j - 1];
    EXPECT_TRUE(reach.contains(d) || (d.cwiseAbs().array() <= reach.upper.array() + 1e-15).all())
        << "block " << j << " moves " << d.transpose() / mm << " mm";
  }
  EXPECT_EQ(r.laser, r.plan[0]);
}

// The anytime stop on the controller's clock: a simulated clock that charges
// every candidate; the solve stops by deadline * T_MPC to 1 ms.
TEST(GlobalStage, SolveStopsAtTheDeadline) {
  solvers::Plant plant = straight_plant(false);
  const ReferencePath path = straight_path();
  TrackingMpcOptions o = suite_like_options();
  o.global.enabled = true;
  o.search.max_function_evaluations = 100000;
  o.search.max_iterations = 100000;
  o.search.tol_x = 0.0;
  o.search.tol_mesh = 0.0;
  o.search.tol_fun = 0.0;
  o.deadline = 0.5;  // 20 ms of the 40 ms period
  double now = 0.0;
  o.clock = [&now] {
    now += 0.2e-3;  // every reading stands for 0.2 ms of work
    return now;
  };
  TrackingMpcController mpc(plant, path, kDomain, o);
  now = 0.0;
  const SolveRecord r = mpc.solve(plant.state());
  EXPECT_TRUE(r.deadline_hit);
  EXPECT_EQ(r.termination, PatternSearchSummary::Termination::kDeadline);
  EXPECT_LE(now, 0.5 * o.period + 1e-3);
  EXPECT_GT(r.evaluations, r.global_evaluations);
}

// Holding a point: the droplet pushed 2 mm to the point, braked and kept
// there; the RMS error over the last 2 s (the seed's scales: 1 mm spot).
TEST(Hold, BringsTheDropletToThePointAndKeepsIt) {
  solvers::Plant plant = straight_plant(false, {6 * mm, 6 * mm});
  const ReferencePath path = straight_path();
  TrackingMpcOptions o = suite_like_options();
  o.horizon = 2.0;
  o.parametrisation = ControlParametrisation::kBlocks;
  o.blocks = 3;
  o.global.enabled = true;
  o.cost.objective = TrackingObjective::kHold;
  o.cost.hold_point = {8 * mm, 6.5 * mm};
  o.cost.lateral_weight = 3.33e4;
  o.cost.speed_weight = 1000.0;
  o.cost.terminal_speed_weight = 100.0;
  TrackingMpcController mpc(plant, path, kDomain, o);
  SimulationOptions so;
  so.duration = 6.0;
  double sum = 0.0, worst = 0.0;
  int count = 0;
  so.observe = [&](const solvers::Plant& p) {
    if (p.state().time < 4.0) return;
    const double e = (p.state().droplet.position - o.cost.hold_point).norm();
    sum += e * e;
    worst = std::max(worst, e);
    ++count;
  };
  so.droplet_bounds = kDomain;
  const auto summary = simulate(plant, mpc, so);
  EXPECT_EQ(summary.termination, SimulationSummary::Termination::kCompleted);
  ASSERT_GT(count, 0);
  EXPECT_LT(std::sqrt(sum / count), 0.3 * mm);
  EXPECT_LT(worst, 0.5 * mm);
}

}  // namespace
}  // namespace marangoni::mpc
