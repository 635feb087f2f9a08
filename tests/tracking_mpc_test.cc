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
