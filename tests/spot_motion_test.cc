// The spot's transit to a candidate (mpc/spot_motion.h) and the MPC's
// prediction with it: closed forms of the trapezoid, the plant's P-controlled
// gantry, and the predicted droplet against stepping the thermal model (and a
// Plant) with the laser where the spot is.
#include "marangoni/mpc/spot_motion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "marangoni/io/scenario.h"
#include "marangoni/mpc/tracking_mpc.h"
#include "marangoni/solvers/plant.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "test_util.h"

namespace marangoni::mpc {
namespace {

using solvers::GantryState;
constexpr double mm = 1e-3;

const solvers::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};  // Tab. 3.2, 3.3
const solvers::Box kDomain{{0, 0}, {16 * mm, 12 * mm}};                    // Tab. 4.5

std::unique_ptr<solvers::PulseSumModel> pulse_sum(
    solvers::PulseQuadrature quadrature = solvers::PulseQuadrature::kLeft) {
  solvers::LaserBeam beam;
  beam.radius = 1.02e-3;
  solvers::PulseSumOptions o;
  o.quadrature = quadrature;
  return std::make_unique<solvers::PulseSumModel>(kWater, beam, o);
}

ReferencePath straight_path() {
  ReferencePath path;
  std::string error;
  EXPECT_TRUE(ReferencePath::Create(std::vector<Vec2>{{2 * mm, 6 * mm}, {15 * mm, 6 * mm}}, 0.0,
                                    &path, &error));
  return path;
}

SpotMotionOptions trapezoid(double feed, double acceleration) {
  SpotMotionOptions m;
  m.model = SpotMotion::kTrapezoid;
  m.feed = feed;
  m.acceleration = acceleration;
  return m;
}

GantryState at(const Vec2& position, const Vec2& velocity = Vec2::Zero()) {
  GantryState s;
  s.position = position;
  s.velocity = velocity;
  return s;
}

// ---- spot_after --------------------------------------------------------------

// d = 3 mm < v^2 / a = 25 mm: a triangle, s = a t^2 / 2 up to T / 2, arrival
// at T = 2 sqrt(d / a) = 34.64 ms (the brief's "3 mm at 10 m/s^2 takes ~35 ms").
TEST(SpotAfter, TriangleFromRestArrivesAtTwiceRootOfDistanceOverAcceleration) {
  const SpotMotionOptions m = trapezoid(0.5, 10.0);
  const Vec2 x0(2 * mm, 3 * mm), dir = Vec2(3, 4).normalized();
  const double d = 3 * mm, a = 10.0, T = 2.0 * std::sqrt(d / a);
  const Vec2 target = x0 + d * dir;
  std::printf("triangle: d = %g mm, T = %.6f ms\n", d / mm, T * 1e3);
  for (double t : {0.1 * T, 0.3 * T, 0.5 * T, 0.7 * T, 0.95 * T}) {
    const double s = t <= 0.5 * T ? 0.5 * a * t * t : d - 0.5 * a * (T - t) * (T - t);
    const double v = t <= 0.5 * T ? a * t : a * (T - t);
    const GantryState g = spot_after(m, {}, at(x0), target, t);
    EXPECT_NEAR((g.position - (x0 + s * dir)).norm(), 0.0, 1e-15) << t;
    EXPECT_NEAR((g.velocity - v * dir).norm(), 0.0, 1e-14) << t;
  }
  EXPECT_GT((spot_after(m, {}, at(x0), target, T * (1 - 1e-6)).position - target).norm(), 0.0);
  for (double t : {T * (1 + 1e-9), 2 * T, 1.0}) {
    const GantryState g = spot_after(m, {}, at(x0), target, t);
    EXPECT_EQ(g.position, target);
    EXPECT_EQ(g.velocity, Vec2::Zero());
  }
}

// d = 30 mm > v^2 / a = 1 mm: accelerate for v/a = 10 ms (0.5 mm), cruise,
// brake for 10 ms; T = d / v + v / a = 310 ms.
TEST(SpotAfter, TrapezoidArrivesAtDistanceOverFeedPlusFeedOverAcceleration) {
  const double v = 0.1, a = 10.0, d = 30 * mm, T = d / v + v / a;
  const SpotMotionOptions m = trapezoid(v, a);
  const Vec2 x0(1 * mm, 1 * mm), dir(1.0, 0.0), target = x0 + d * dir;
  std::printf("trapezoid: d = %g mm, feed %g m/s, T = %.6f ms\n", d / mm, v, T * 1e3);
  struct Point {
    double t, s, speed;
  };
  for (const Point& p : {Point{0.005, 0.5 * a * 0.005 * 0.005, a * 0.005},
                         Point{0.1, 0.5 * mm + v * (0.1 - 0.01), v},
                         Point{T - 0.004, d - 0.5 * a * 0.004 * 0.004, a * 0.004}}) {
    const GantryState g = spot_after(m, {}, at(x0), target, p.t);
    EXPECT_NEAR(g.position.x() - x0.x(), p.s, 1e-15) << p.t;
    EXPECT_EQ(g.position.y(), x0.y());
    EXPECT_NEAR(g.velocity.x(), p.speed, 1e-14) << p.t;
  }
  EXPECT_LT(spot_after(m, {}, at(x0), target, T - 1e-6).position.x(), target.x());
  EXPECT_EQ(spot_after(m, {}, at(x0), target, T + 1e-9).position, target);
  EXPECT_EQ(spot_after(m, {}, at(x0), target, T + 1e-9).velocity, Vec2::Zero());
}

// From 0.05 m/s along the line: t_a = (v - v0)/a = 5 ms over 0.375 mm, so
// T = 5 ms + (30 - 0.375 - 0.5) mm / v + 10 ms = 306.25 ms. Moving away from
// the target (or sideways) the block starts at rest (GRBL's reversal junction).
TEST(SpotAfter, StartVelocityAlongTheLineShortensTheMoveAndAReversalStartsAtRest) {
  const double v = 0.1, a = 10.0, d = 30 * mm;
  const SpotMotionOptions m = trapezoid(v, a);
  const Vec2 x0(1 * mm, 1 * mm), target = x0 + Vec2(d, 0.0);
  const double T = 0.005 + (d - 0.375 * mm - 0.5 * mm) / v + 0.01;
  const GantryState along = at(x0, {0.05, 0.02});  // the sideways part is dropped
  EXPECT_NEAR(spot_after(m, {}, along, target, 0.004).position.x() - x0.x(),
              0.05 * 0.004 + 0.5 * a * 0.004 * 0.004, 1e-15);
  EXPECT_LT(spot_after(m, {}, along, target, T - 1e-6).position.x(), target.x());
  EXPECT_EQ(spot_after(m, {}, along, target, T + 1e-9).position, target);
  const GantryState away = at(x0, {-0.05, 0.0});
  EXPECT_NEAR(spot_after(m, {}, away, target, 0.004).position.x() - x0.x(), 0.5 * a * 0.004 * 0.004,
              1e-15);
  EXPECT_LT(spot_after(m, {}, away, target, 0.31 - 1e-6).position.x(), target.x());
  EXPECT_EQ(spot_after(m, {}, away, target, 0.31 + 1e-9).position, target);
}

// kPControl is the plant's gantry: a Plant with gantry dynamics stepped with
// the target commanded gives the same states at its steps (bit for bit: the
// same recursion), and the spot is linear between them (the plant's sweep).
TEST(SpotAfter, PControlFollowsThePlantsGantry) {
  solvers::PlantOptions po;
  po.step = 0.01;
  po.gantry_dynamics = true;
  solvers::PlantState initial;
  initial.gantry.position = {2 * mm, 3 * mm};
  initial.gantry.velocity = {0.02, -0.01};
  initial.gantry.current = {0.1, 0.0};
  initial.droplet.position = {8 * mm, 6 * mm};
  const solvers::GantryParameters gantry;  // Tab. 4.1
  solvers::Plant plant(po, gantry, {}, pulse_sum(), initial);
  SpotMotionOptions m;
  m.model = SpotMotion::kPControl;
  m.control_step = po.step;
  const Vec2 target(5 * mm, 7 * mm);
  GantryState before = initial.gantry;
  for (int k = 1; k <= 200; ++k) {
    plant.step({target, 0.0});
    const GantryState& g = plant.state().gantry;
    const GantryState predicted = spot_after(m, gantry, initial.gantry, target, k * po.step);
    EXPECT_EQ(predicted.position, g.position) << k;
    EXPECT_EQ(predicted.velocity, g.velocity) << k;
    const Vec2 mid = spot_after(m, gantry, initial.gantry, target, (k - 0.5) * po.step).position;
    EXPECT_NEAR((mid - 0.5 * (before.position + g.position)).norm(), 0.0, 1e-17) << k;
    before = g;
  }
  EXPECT_NEAR((plant.state().gantry.position - target).norm(), 0.0, 1e-12);  // it arrives (2 s)
}

TEST(SpotAfter, InstantIsAtTheTargetAtOnce) {
  const GantryState g = spot_after({}, {}, at({1 * mm, 2 * mm}, {0.1, 0.1}), {3 * mm, 4 * mm}, 0.0);
  EXPECT_EQ(g.position, Vec2(3 * mm, 4 * mm));
  EXPECT_EQ(g.velocity, Vec2::Zero());
}

// ---- The prediction with the spot in transit -----------------------------------

// A history of the laser along x, so that the free response is not zero.
void heat_history(solvers::ThermalModel& model, int steps, double dt) {
  for (int k = 0; k < steps; ++k)
    model.step(dt, {(3 + 0.05 * k) * mm, 5.5 * mm}, {(3 + 0.05 * (k + 1)) * mm, 5.5 * mm}, 0.3,
               0.3);
}

struct TransitCase {
  ControlParametrisation parametrisation;
  const char* name;
};

class TransitPrediction : public ::testing::TestWithParam<TransitCase> {};

// GRBL-like transit from rest, d = 3 mm, a = 10 m/s^2 (T = 34.64 ms), h = 10 ms:
// the midpoints 5, 15 ms (accelerating), 25 ms (braking), 35 ms (arrived) from
// the triangle's closed form. The reference steps a copy of the thermal model
// with the laser there (then at the blocks' positions) and the prediction's
// integrator; they agree to rounding (1e-9 of the displacement: the
// superposition of up to 7 forecasts, the free response taken away 6 times).
TEST_P(TransitPrediction, EqualsSteppingTheModelWithTheSpotAtItsMidpoints) {
  const bool blocks = GetParam().parametrisation == ControlParametrisation::kBlocks;
  auto model = pulse_sum();
  heat_history(*model, 30, 0.01);
  const ReferencePath path = straight_path();
  TrackingMpcOptions o;
  o.horizon = 0.3;
  o.step = 0.01;
  o.power = 0.3;
  o.laser_on = 0.08;  // kSingle: 4 transit steps, then 4 at x_L, then dark
  o.parametrisation = GetParam().parametrisation;
  o.blocks = 3;  // kBlocks: 10 steps each, transit in the first 4
  o.block_power = true;
  o.motion = trapezoid(0.5, 10.0);
  TrackingPredictor predictor(path, {}, kDomain, o);
  ASSERT_EQ(predictor.transit_steps(), 4);
  TrackingPredictor::Start start;
  start.droplet = {{6 * mm, 6.2 * mm}, {0.4 * mm, 0.0}};
  model->probe(start.droplet.position, &start.temperature, &start.gradient);
  start.xi = path.project(start.droplet.position);
  start.spot = at({3 * mm, 5 * mm});
  predictor.prepare(*model, start);

  const int nb = blocks ? 3 : 1;
  const double a = 10.0;
  struct Candidate {
    std::vector<Vec2> laser;
    std::vector<double> fraction;
  };
  std::vector<Candidate> candidates;
  const Vec2 dir = Vec2(0.6, 0.8);
  for (double fraction : {1.0, 0.5}) {
    Candidate c;
    for (int j = 0; j < nb; ++j) {
      c.laser.push_back(start.spot.position + 3 * mm * dir + Vec2(0.3 * j * mm, 0.0));
      c.fraction.push_back(blocks ? fraction * (1.0 - 0.2 * j) : fraction);
    }
    candidates.push_back(c);
  }
  std::vector<Vec2> all;
  std::vector<double> all_fraction;
  for (const Candidate& c : candidates) {
    all.insert(all.end(), c.laser.begin(), c.laser.end());
    all_fraction.insert(all_fraction.end(), c.fraction.begin(), c.fraction.end());
  }
  std::vector<double> batch(candidates.size());
  predictor.costs(all, all_fraction, batch);
  // The seed's instant spot, to show that the transit is what the reference sees.
  TrackingMpcOptions seed_options = o;
  seed_options.motion = {};
  TrackingPredictor seed(path, {}, kDomain, seed_options);
  seed.prepare(*model, start);
  double worst = 0.0, instant = 0.0;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    const Candidate& c = candidates[i];
    const auto predicted = predictor.trajectory(c.laser, c.fraction);
    const auto at_once = seed.trajectory(c.laser, c.fraction);
    EXPECT_EQ(batch[i], predicted.cost);
    const double d = (c.laser[0] - start.spot.position).norm(), T = 2.0 * std::sqrt(d / a);
    auto copy = model->clone();
    solvers::DropletState z = start.droplet;
    Vec2 g = start.gradient;
    for (int k = 0; k < o.steps(); ++k) {
      const double t = (k + 0.5) * o.step;
      const double s = t >= T         ? d
                       : t <= 0.5 * T ? 0.5 * a * t * t
                                      : d - 0.5 * a * (T - t) * (T - t);
      const std::size_t j = blocks ? std::size_t(k / o.block_steps()) : 0;
      const Vec2 spot = k < 4
                            ? Vec2(start.spot.position + s * (c.laser[0] - start.spot.position) / d)
                            : c.laser[j];
      const bool on = blocks || k < o.on_steps();
      const double p = on ? c.fraction[j] * o.power : 0.0;
      copy->step(o.step, spot, spot, p, p);
      const auto& field = *copy;
      z = solvers::droplet_step({}, o.integrator, z, o.step, g,
                                [&field](const Vec2& x) { return field.gradient_at(x); });
      g = copy->gradient_at(z.position);
      const double moved = (z.position - start.droplet.position).norm();
      const double error = (predicted.droplet[std::size_t(k + 1)].position - z.position).norm();
      ASSERT_LE(error, 1e-9 * moved + 1e-15) << "candidate " << i << " step " << k + 1;
      worst = std::max(worst, error / moved);
      instant = std::max(
          instant, (at_once.droplet[std::size_t(k + 1)].position - z.position).norm() / moved);
    }
  }
  std::printf("%s: worst |z_pred - z_ref| / |z - z0| = %.3g (instant spot: %.3g)\n",
              GetParam().name, worst, instant);
  EXPECT_GT(instant, 1e-3);
}

INSTANTIATE_TEST_SUITE_P(Parametrisations, TransitPrediction,
                         ::testing::Values(TransitCase{ControlParametrisation::kSingle, "single"},
                                           TransitCase{ControlParametrisation::kBlocks, "blocks"}),
                         [](const auto& param_info) { return std::string(param_info.param.name); });

// The simulated gantry end to end: a pulse-sum Plant with gantry dynamics and
// the midpoint quadrature (each step's pulse at the middle of the spot's
// sweep, which is where spot_after puts the transit step), stepped with
// x_L commanded at h = dt_MPC. With the whole horizon in transit the
// prediction is the plant to rounding (1e-9 of the displacement). With K_t = 4
// the prediction puts the spot at x_L from step 4 on while the P-control is
// still settling (its trapezoidal position row overshoots and rings): that
// approximation stays within 2 % of the displacement here (printed).
TEST(TransitPrediction, PControlEqualsAPlantWithGantryDynamics) {
  const double h = 0.03, power = 0.3;
  const ReferencePath path = straight_path();
  auto make_plant = [&] {
    solvers::PlantOptions po;
    po.step = h;
    po.gantry_dynamics = true;
    solvers::PlantState initial;
    initial.droplet = {{6 * mm, 6.3 * mm}, {0.3 * mm, 0.0}};
    initial.gantry.position = {4 * mm, 5 * mm};
    initial.laser_target = initial.gantry.position;
    initial.laser_power = power;
    solvers::Plant plant(po, {}, {}, pulse_sum(solvers::PulseQuadrature::kMidpoint), initial);
    for (int k = 0; k < 5; ++k) plant.step({initial.gantry.position, power});
    plant.step({{5 * mm, 5 * mm}, power});  // the gantry is moving at the solve
    return plant;
  };
  TrackingMpcOptions o;
  o.horizon = 0.3;
  o.step = h;
  o.power = power;
  o.laser_on = o.horizon;  // on throughout: no power ramp in the plant
  o.motion.model = SpotMotion::kPControl;
  o.motion.control_step = h;
  const solvers::Plant reference = make_plant();
  const solvers::PlantState& s0 = reference.state();
  ASSERT_GT(s0.gantry.velocity.norm(), 0.0);
  TrackingPredictor::Start start{s0.droplet, s0.gradient, s0.temperature,
                                 path.project(s0.droplet.position)};
  start.spot = s0.gantry;
  for (int transit : {10, 4}) {
    o.motion.max_transit_steps = transit;
    TrackingPredictor predictor(path, {}, kDomain, o);
    predictor.prepare(reference.thermal(), start);
    ASSERT_EQ(predictor.transit_steps(), transit);
    for (const Vec2& x : {Vec2(8 * mm, 4 * mm), Vec2(5.5 * mm, 6.5 * mm), Vec2(5 * mm, 5 * mm)}) {
      const auto predicted = predictor.trajectory(x);
      solvers::Plant plant = make_plant();
      double worst = 0.0, moved = 0.0;
      for (int k = 1; k <= o.steps(); ++k) {
        plant.step({x, power});
        moved = (plant.state().droplet.position - s0.droplet.position).norm();
        worst = std::max(
            worst,
            (predicted.droplet[std::size_t(k)].position - plant.state().droplet.position).norm());
      }
      std::printf(
          "p-control, K_t = %d, x_L = (%g, %g) mm: droplet moved %.4g mm, worst error %.3g mm\n",
          transit, x.x() / mm, x.y() / mm, moved / mm, worst / mm);
      if (transit == 10)
        EXPECT_LE(worst, 1e-9 * moved);
      else
        EXPECT_LE(worst, 0.02 * moved);
    }
  }
}

// kInstant is the seed's prediction whatever the other motion fields and the
// spot say: bit for bit the costs of a predictor built with default options.
TEST(TransitPrediction, InstantIgnoresTheMotionFieldsBitForBit) {
  auto model = pulse_sum();
  heat_history(*model, 30, 0.01);
  const ReferencePath path = straight_path();
  for (ControlParametrisation p :
       {ControlParametrisation::kSingle, ControlParametrisation::kBlocks}) {
    TrackingMpcOptions plain;
    plain.horizon = 0.3;
    plain.step = 0.01;
    plain.laser_on = 0.05;
    plain.parametrisation = p;
    TrackingMpcOptions touched = plain;
    touched.motion.feed = 0.01;
    touched.motion.acceleration = 0.1;
    touched.motion.max_transit_steps = 30;
    TrackingPredictor a(path, {}, kDomain, plain),
        b(path, {}, kDomain, touched, {2.0, 1.0, 1.0, 0.5, 0.1});
    TrackingPredictor::Start start;
    start.droplet = {{6 * mm, 6.2 * mm}, {0.4 * mm, 0.0}};
    model->probe(start.droplet.position, &start.temperature, &start.gradient);
    start.xi = path.project(start.droplet.position);
    a.prepare(*model, start);
    start.spot = at({1 * mm, 1 * mm}, {0.1, 0.0});
    b.prepare(*model, start);
    EXPECT_EQ(b.transit_steps(), 0);
    std::vector<Vec2> lasers;
    for (int i = 0; i < 5 * a.blocks(); ++i) lasers.push_back(Vec2(4 + 0.5 * i, 5 + 0.2 * i) * mm);
    std::vector<double> ca(5), cb(5);
    a.costs(lasers, {}, ca);
    b.costs(lasers, {}, cb);
    EXPECT_EQ(ca, cb);
  }
}

// A candidate behind the droplet with the spot far away: in transit the
// candidate heats later and farther from the droplet, so the predicted
// progress s_N is smaller and J = -s_N larger than with the spot there at once;
// with the spot already at the candidate the transit changes nothing (to the
// superposition's rounding).
TEST(TransitPrediction, AFarSpotHeatsLaterAndPredictsLessProgress) {
  auto model = pulse_sum();
  const ReferencePath path = straight_path();
  TrackingMpcOptions o;
  o.horizon = 0.5;
  o.step = 0.03;
  o.laser_on = 0.12;
  o.power = 0.3;
  TrackingPredictor::Start start;
  start.droplet = {{6 * mm, 6 * mm}, {0, 0}};
  start.xi = path.project(start.droplet.position);
  const Vec2 behind(5.2 * mm, 6 * mm);
  TrackingPredictor instant(path, {}, kDomain, o);
  instant.prepare(*model, start);
  const auto seed = instant.trajectory(behind);
  o.motion = trapezoid(0.5, 10.0);
  for (const Vec2& from : {Vec2(14 * mm, 11 * mm), Vec2(5.2 * mm, 6 * mm)}) {
    TrackingPredictor moving(path, {}, kDomain, o);
    start.spot = at(from);
    moving.prepare(*model, start);
    const auto t = moving.trajectory(behind);
    std::printf(
        "spot from (%g, %g) mm: s_N - s_0 = %.5g mm in transit, %.5g mm at once; J %.6g vs %.6g\n",
        from.x() / mm, from.y() / mm, (t.xi.back().s - start.xi.s) / mm,
        (seed.xi.back().s - start.xi.s) / mm, t.cost, seed.cost);
    if (from == behind) {
      EXPECT_NEAR(t.cost, seed.cost, 1e-12 * std::abs(seed.cost));
    } else {
      EXPECT_LT(t.xi.back().s, seed.xi.back().s);
      EXPECT_GT(t.cost, seed.cost);
      EXPECT_GT(seed.xi.back().s - start.xi.s, 0.0);
    }
  }
}

// The controller's solve starts the transit where the plant's gantry is
// (state.gantry), with the plant's step and gain for the P-control: its
// archived s_N is the trajectory of a predictor given that start.
TEST(TransitPrediction, ControllerStartsTheSpotAtThePlantsGantry) {
  solvers::PlantOptions po;
  po.step = 0.01;
  po.gantry_dynamics = true;
  solvers::PlantState initial;
  initial.droplet = {{4 * mm, 6 * mm}, {0, 0}};
  initial.gantry.position = {10 * mm, 9 * mm};
  initial.laser_target = initial.gantry.position;
  solvers::Plant plant(po, {}, {}, pulse_sum(), initial);
  for (int k = 0; k < 3; ++k) plant.step({{8 * mm, 8 * mm}, 0.2});
  const ReferencePath path = straight_path();
  TrackingMpcOptions o;
  o.horizon = 0.5;
  o.step = 0.03;
  o.period = 0.03;
  o.laser_on = 0.09;
  o.power = 0.3;
  o.bounds = LaserBoundsRule::kDomain;
  o.search.max_function_evaluations = 60;
  o.motion.model = SpotMotion::kPControl;
  o.motion.control_step = 0.5;  // replaced by the plant's
  TrackingMpcController controller(plant, path, kDomain, o);
  EXPECT_EQ(controller.options().motion.control_step, po.step);
  const solvers::PlantState& s = plant.state();
  const SolveRecord r = controller.solve(s);
  TrackingMpcOptions mine = o;
  mine.motion.control_step = po.step;
  TrackingPredictor predictor(path, {}, kDomain, mine);
  TrackingPredictor::Start start{s.droplet, s.gradient, s.temperature, r.xi};
  start.spot = s.gantry;
  predictor.prepare(plant.thermal(), start);
  EXPECT_EQ(predictor.trajectory(r.laser).xi.back().s, r.predicted_s);
  start.spot = GantryState{};  // the spot elsewhere predicts something else
  predictor.prepare(plant.thermal(), start);
  EXPECT_NE(predictor.trajectory(r.laser).xi.back().s, r.predicted_s);
}

// ---- Scenario keys -------------------------------------------------------------

std::string mpc_scenario(const std::string& extra) {
  std::string s = marangoni::testing::kFixedSpotScenario;
  const std::string from = "[program]\ntype = \"fixed\"\nposition = [0.0, 0.0]\n";
  return s.replace(
      s.find(from), from.size(),
      "[path]\npoints = [[-5e-3, 0.0], [5e-3, 0.0]]\n\n[mpc]\nhorizon = 1.0\nstep = 0.03\n" +
          extra);
}

TEST(SpotScenario, KeysReachTheOptionsAndRoundTrip) {
  io::Scenario s, back;
  io::ScenarioError e;
  ASSERT_TRUE(io::parse_scenario(mpc_scenario("spot_motion = \"trapezoid\"\nspot_feed = 0.25\n"
                                              "spot_acceleration = 3.0\nspot_transit_steps = 6\n"),
                                 "s.toml", &s, &e))
      << e.what();
  const TrackingMpcOptions o = io::make_mpc_options(s);
  EXPECT_EQ(o.motion.model, SpotMotion::kTrapezoid);
  EXPECT_EQ(o.motion.feed, 0.25);
  EXPECT_EQ(o.motion.acceleration, 3.0);
  EXPECT_EQ(o.motion.max_transit_steps, 6);
  ASSERT_TRUE(io::parse_scenario(io::to_toml(s), "s.toml", &back, &e)) << e.what();
  EXPECT_TRUE(back == s);
  ASSERT_TRUE(io::parse_scenario(mpc_scenario("spot_motion = \"p-control\"\n"), "s.toml", &s, &e))
      << e.what();
  EXPECT_EQ(io::make_mpc_options(s).motion.model, SpotMotion::kPControl);
  EXPECT_EQ(io::make_mpc_options(s).motion.max_transit_steps, 4);
  ASSERT_TRUE(io::parse_scenario(mpc_scenario(""), "s.toml", &s, &e)) << e.what();
  EXPECT_EQ(io::make_mpc_options(s).motion.model, SpotMotion::kInstant);
}

TEST(SpotScenario, BadValuesNameTheKeyAndWhatIsAllowed) {
  struct Bad {
    std::string extra, key, says;
  };
  for (const Bad& b :
       {Bad{"spot_motion = \"jerk\"\n", "mpc.spot_motion", "must be one of"},
        Bad{"spot_motion = \"trapezoid\"\nspot_feed = 0.0\n", "mpc.spot_feed", "in (0, 100]"},
        Bad{"spot_motion = \"trapezoid\"\nspot_acceleration = -1.0\n", "mpc.spot_acceleration",
            "in (0, 100000]"},
        Bad{"spot_motion = \"p-control\"\nspot_transit_steps = -1\n", "mpc.spot_transit_steps",
            "in [0, 100000]"},
        Bad{"spot_motion = \"p-control\"\nspot_feed = 0.1\n", "mpc.spot_feed",
            "applies only with mpc.spot_motion = \"trapezoid\""},
        Bad{"spot_transit_steps = 2\n", "mpc.spot_transit_steps", "applies only with"}}) {
    io::Scenario s;
    io::ScenarioError e;
    ASSERT_FALSE(io::parse_scenario(mpc_scenario(b.extra), "bad.toml", &s, &e)) << b.extra;
    EXPECT_EQ(e.key, b.key) << e.what();
    EXPECT_NE(e.message.find(b.says), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace marangoni::mpc
