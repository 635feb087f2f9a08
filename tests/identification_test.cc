// Parameter identification (seed §3.2), the fast part: the forward model is
// the plant that made the data, the cost is (3.3), noiseless data give back
// the truth, the distance cost's rotational symmetry is reported singular,
// validation mode (§3.2.2), the TOML snippet, bad input. The Monte Carlo
// coverage, the FE model error and the steady state against the full
// identification are in identification_coverage_test (minutes of CPU).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "identification_fixtures.h"

namespace {

namespace id = marangoni::identification;
namespace io = marangoni::io;
namespace mt = marangoni::testing;
using marangoni::solvers::Vec2;

TEST(Identification, ForwardModelIsThePlantThatMadeTheData) {
  // id_exp3: a fixed spot switched off at 12 s (on a frame). The plant ran the
  // scenario's program at the model grid's step; the identification replays
  // the frames' laser: the same pulses, the same droplet steps.
  const io::Scenario s = mt::load_identification_scenario("id_exp3");
  const io::TrackedData exact = mt::exact_frames(s);
  const id::Experiment e = mt::replicate(exact, s.max_power, 0.0, 0.0, 1);
  const id::ModelSetup setup = io::identification_setup(s, e);
  EXPECT_EQ(setup.substeps, 4);
  EXPECT_EQ(e.size(), 161u);
  const id::Prediction p = id::simulate(e, setup, mt::truth_of(s, e.laser[0], 0.0));
  ASSERT_TRUE(p.finite);
  double worst = 0.0;
  for (std::size_t i = 0; i < e.size(); ++i) worst = std::max(worst, (p.droplet[i] - exact.true_position[i]).norm());
  EXPECT_LE(worst, 1e-15);
  // The droplet moved: the comparison is not of two resting points.
  EXPECT_GT((exact.true_position.back() - exact.true_position.front()).norm(), 5e-3);

  // With a bias, the point mass starts delta closer to the laser (3.5) and
  // the tracked droplet it stands for is delta farther: frame 0 is the data.
  const id::ParameterVector truth = mt::truth_of(s, e.laser[0], 1e-3);
  const id::Prediction b = id::simulate(e, setup, truth);
  EXPECT_NEAR((b.droplet[0] - Vec2(truth[id::kPositionX], truth[id::kPositionY])).norm(), 0.0, 1e-15);
  EXPECT_NEAR((b.point_mass[0] - s.droplet_position).norm(), 0.0, 1e-15);
  EXPECT_NEAR(b.distance[0], (b.point_mass[0] - e.laser[0]).norm() + 1e-3, 1e-15);
}

TEST(Identification, CostIsTheMeanSquaredDistanceError) {
  // (3.3) by hand on three frames, one without a droplet.
  id::Experiment e;
  e.time = {0.0, 0.125, 0.25};
  e.laser = {Vec2(0, 0), Vec2(0, 0), Vec2(1e-3, 0)};
  e.power = {1e-3, 1e-3, 1e-3};
  const double nan = std::nan("");
  e.droplet = {Vec2(3e-3, 4e-3), Vec2(nan, nan), Vec2(1e-3, 2e-3)};
  id::Prediction p;
  p.point_mass = {Vec2(0, 0), Vec2(0, 0), Vec2(0, 0)};
  p.droplet = {Vec2(3e-3, 4.5e-3), Vec2(0, 0), Vec2(1e-3, 1e-3)};
  p.distance = {5.5e-3, 1.0, 1.5e-3};
  std::vector<double> r;
  const double j = id::identification_cost(e, p, id::Residual::kDistance, &r);
  // d̂ = 5 mm and 2 mm: residuals 0.5 mm and -0.5 mm over M + 1 = 2 frames.
  ASSERT_EQ(r.size(), 2u);
  EXPECT_NEAR(r[0], 0.5e-3, 1e-18);
  EXPECT_NEAR(r[1], -0.5e-3, 1e-18);
  EXPECT_NEAR(j, 0.25e-6, 1e-20);
  const double jp = id::identification_cost(e, p, id::Residual::kPosition, &r);
  ASSERT_EQ(r.size(), 4u);
  EXPECT_NEAR(jp, (0.25e-6 + 1e-6) / 2.0, 1e-20);
}

TEST(Identification, NoiselessDataGiveBackTheTruth) {
  const io::Scenario s = mt::load_identification_scenario("id_exp1");
  const io::TrackedData exact = mt::exact_frames(s);
  const id::Experiment e = mt::replicate(exact, s.max_power, 1e-3, 0.0, 1);
  const id::ParameterVector truth = mt::truth_of(s, e.laser[0], 1e-3);
  id::IdentificationOptions o = mt::perturbed_start(s, e, id::Residual::kPosition);
  o.free.fill(true);
  o.global_evaluations = 300;
  o.function_tolerance = o.parameter_tolerance = 1e-15;  // noiseless: iterate to the bottom
  const id::IdentificationSummary r = id::identify(e, io::identification_setup(s, e), o);
  ASSERT_NE(r.status, id::IdentificationSummary::Status::kFailed) << r.message;
  EXPECT_GT(r.initial_cost, 1e-8);  // the start is off by millimetres
  EXPECT_LT(r.cost, 1e-16);  // RMS residual below 10 nm
  // Within what residuals of ~4 nm (Ceres' relative tolerance) leave: the
  // gain is the least determined (its standard error at 1 px of noise is
  // ~80 % of it, identification_coverage_test).
  EXPECT_NEAR(r.estimate[id::kGain] / truth[id::kGain], 1.0, 1e-3);
  EXPECT_NEAR(r.estimate[id::kDrag] / truth[id::kDrag], 1.0, 1e-4);
  EXPECT_NEAR(r.estimate[id::kRadius] / truth[id::kRadius], 1.0, 1e-4);
  for (int k : {id::kBias, id::kPositionX, id::kPositionY}) EXPECT_NEAR(r.estimate[k], truth[k], 2e-7);
  for (int k : {id::kVelocityX, id::kVelocityY}) EXPECT_NEAR(r.estimate[k], truth[k], 2e-8);
  EXPECT_GT(r.global.simulations, 0);
  EXPECT_GT(r.local.simulations, 0);
}

TEST(Identification, DistanceCostCannotSeeARotationAboutTheFixedSpot) {
  // EXP3's laser never moves: every laser-droplet distance is unchanged when
  // the droplet's start and velocity turn about the spot, so with the
  // position free the distance cost (3.3) leaves that direction undetermined.
  const io::Scenario s = mt::load_identification_scenario("id_exp3");
  const io::TrackedData exact = mt::exact_frames(s);
  const id::Experiment e = mt::replicate(exact, s.max_power, 1e-3, mt::kCameraNoise, 3);
  id::IdentificationOptions o = mt::perturbed_start(s, e, id::Residual::kDistance);
  o.free[id::kPositionX] = o.free[id::kPositionY] = true;
  o.global_stage = false;
  o.max_iterations = 30;
  const id::IdentificationSummary r = id::identify(e, io::identification_setup(s, e), o);
  EXPECT_EQ(r.status, id::IdentificationSummary::Status::kSingular) << r.message;
  EXPECT_NE(r.message.find("position_x"), std::string::npos) << r.message;
  // The null direction is the rotation's generator at the estimate: the start
  // (x, y) -> (-y, x) and the velocity likewise, in the scaled parameters.
  const Eigen::VectorXd v = r.singular_vectors.col(r.singular_vectors.cols() - 1);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(v.size());
  const id::ParameterVector& p = r.estimate;
  const Vec2 z0(p[id::kPositionX] - e.laser[0].x(), p[id::kPositionY] - e.laser[0].y());
  for (std::size_t j = 0; j < r.free_parameters.size(); ++j) {
    const int k = r.free_parameters[j];
    const double scale = o.scale[k];
    if (k == id::kPositionX) g[long(j)] = -z0.y() / scale;
    if (k == id::kPositionY) g[long(j)] = z0.x() / scale;
    if (k == id::kVelocityX) g[long(j)] = -p[id::kVelocityY] / scale;
    if (k == id::kVelocityY) g[long(j)] = p[id::kVelocityX] / scale;
  }
  EXPECT_GT(std::abs(v.dot(g.normalized())), 0.95);
  // The position cost sees it.
  o.residual = id::Residual::kPosition;
  const id::IdentificationSummary rp = id::identify(e, io::identification_setup(s, e), o);
  EXPECT_NE(rp.status, id::IdentificationSummary::Status::kSingular) << rp.message;
}

TEST(Identification, ValidationFitsOnlyBiasAndVelocity) {
  // §3.2.2 on id_exp2 (a 2-D laser path): {gain, drag, radius} at the truth,
  // bias and z0^v fitted; with no model error the prediction stays within the
  // camera's noise over the whole 40 s.
  const io::Scenario s = mt::load_identification_scenario("id_exp2");
  const io::TrackedData exact = mt::exact_frames(s);
  const id::Experiment e = mt::replicate(exact, s.max_power, 0.8e-3, mt::kCameraNoise, 11);
  const id::ParameterVector truth = mt::truth_of(s, e.laser[0], 0.8e-3);
  id::IdentificationOptions o = mt::perturbed_start(s, e, id::Residual::kPosition);
  for (int k : {id::kGain, id::kDrag, id::kRadius}) o.initial[k] = truth[k];
  id::default_bounds(o.initial, &o.lower, &o.upper);
  const id::ValidationSummary v = id::validate(e, io::identification_setup(s, e), o);
  ASSERT_TRUE(v.fit.converged()) << v.fit.message;
  for (int k : {id::kGain, id::kDrag, id::kRadius}) EXPECT_EQ(v.fit.estimate[k], truth[k]);
  ASSERT_EQ(v.fit.free_parameters.size(), 3u);
  for (int k : {id::kBias, id::kVelocityX, id::kVelocityY})
    EXPECT_LT(std::abs(v.fit.estimate[k] - truth[k]), 4.0 * v.fit.standard_error[k]) << id::parameter_name(k);
  double sum = 0.0;
  int n = 0;
  for (double x : v.position_error)
    if (std::isfinite(x)) sum += x * x, ++n;
  // The error of a 2-D point with sigma per axis: RMS sqrt(2) sigma.
  EXPECT_LT(std::sqrt(sum / n), 1.3 * std::sqrt(2.0) * mt::kCameraNoise);
  EXPECT_DOUBLE_EQ(v.horizon, e.time.back() - e.time.front());
}

TEST(Identification, SnippetReadsBack) {
  const io::Scenario s = mt::load_identification_scenario("id_exp3");
  id::IdentificationSummary r;
  r.estimate = mt::truth_of(s, Vec2::Zero(), 1e-3);
  r.estimate[id::kGain] = -4.1234567891e-6;
  r.estimate[id::kDrag] = 5.4321e-3;
  r.estimate[id::kRadius] = 1.111e-3;
  const std::string text = io::identified_toml(s, r, "data.csv");
  const std::string path = (std::filesystem::temp_directory_path() / "marangoni_identified_test.toml").string();
  {
    std::ofstream f(path);
    f << text;
  }
  io::IdentifiedValues v;
  std::string error;
  ASSERT_TRUE(io::read_identified(path, &v, &error)) << error;
  EXPECT_NEAR(v.gain() / r.estimate[id::kGain], 1.0, 1e-9);
  EXPECT_NEAR(v.drag / r.estimate[id::kDrag], 1.0, 1e-9);
  EXPECT_NEAR(v.radius / r.estimate[id::kRadius], 1.0, 1e-9);
  // Pasted over the scenario's keys, it is a scenario that loads with them.
  std::map<std::string, std::map<std::string, std::string>> snippet;  // table -> key -> line
  {
    std::istringstream in(text);
    std::string line, table;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      if (line[0] == '[') {
        table = line.substr(0, line.find(']') + 1);
        continue;
      }
      snippet[table][line.substr(0, line.find(' '))] = line;
    }
  }
  std::string base, merged;
  {
    std::ifstream f(std::string(MARANGONI_SOURCE_DIR) + "/scenarios/id_exp3.toml");
    base.assign(std::istreambuf_iterator<char>(f), {});
  }
  std::istringstream in(base);
  std::string line, table;
  int replaced = 0;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '[') table = line.substr(0, line.find(']') + 1);
    const std::string key = line.substr(0, line.find(' '));
    const auto t = snippet.find(table);
    if (t != snippet.end() && t->second.count(key)) {
      merged += t->second[key] + "\n";
      ++replaced;
    } else {
      merged += line + "\n";
    }
  }
  EXPECT_EQ(replaced, 6);  // absorption, thermal_gain, drag, position, velocity, radius
  io::Scenario pasted;
  io::ScenarioError serror;
  ASSERT_TRUE(io::parse_scenario(merged, "pasted.toml", &pasted, &serror)) << serror.what();
  EXPECT_NEAR(pasted.droplet.drag / r.estimate[id::kDrag], 1.0, 1e-9);
  EXPECT_NEAR(pasted.droplet.thermal_gain * pasted.liquid.absorption / r.estimate[id::kGain], 1.0, 1e-9);
  EXPECT_NEAR(pasted.beam.radius / r.estimate[id::kRadius], 1.0, 1e-9);
  std::filesystem::remove(path);
}

TEST(Identification, BadInputIsRefusedWithTheReason) {
  const io::Scenario s = mt::load_identification_scenario("id_exp3");
  const io::TrackedData exact = mt::exact_frames(s);
  const id::Experiment good = mt::replicate(exact, s.max_power, 1e-3, mt::kCameraNoise, 5);
  const id::ModelSetup setup = io::identification_setup(s, good);
  auto refuse = [&](const id::Experiment& e, const id::IdentificationOptions& o, const std::string& why) {
    const id::IdentificationSummary r = id::identify(e, setup, o);
    EXPECT_EQ(r.status, id::IdentificationSummary::Status::kInvalidInput) << why;
    EXPECT_NE(r.message.find(why), std::string::npos) << r.message;
    EXPECT_EQ(r.local.simulations + r.global.simulations, 0);
  };
  const id::IdentificationOptions o = mt::perturbed_start(s, good, id::Residual::kDistance);
  id::Experiment dark = good;
  std::fill(dark.power.begin(), dark.power.end(), 0.0);
  refuse(dark, o, "never switched on");
  id::Experiment shortened = good;
  for (auto* v : {&shortened.laser, &shortened.droplet}) v->resize(6);
  shortened.time.resize(6);
  shortened.power.resize(6);
  refuse(shortened, o, "at least 10");
  id::Experiment blind = good;
  blind.droplet[0] = Vec2(std::nan(""), std::nan(""));
  refuse(blind, o, "first frame has no droplet");
  id::Experiment backwards = good;
  backwards.time[7] = backwards.time[6];
  refuse(backwards, o, "frame 7");
  id::IdentificationOptions outside = o;
  outside.initial[id::kRadius] = 7e-3;
  refuse(good, outside, "radius: the guess");
  id::IdentificationOptions none = o;
  none.free.fill(false);
  refuse(good, none, "no parameter is free");
  id::ModelSetup fine = setup;
  fine.substeps = 1000;  // 160 intervals x 1000 steps
  const id::IdentificationSummary rf = id::identify(good, fine, o);
  EXPECT_EQ(rf.status, id::IdentificationSummary::Status::kInvalidInput);
  EXPECT_NE(rf.message.find("160000 steps"), std::string::npos) << rf.message;
  id::ModelSetup point = setup;
  point.point_source = true;
  const id::IdentificationSummary r = id::identify(good, point, o);
  EXPECT_EQ(r.status, id::IdentificationSummary::Status::kInvalidInput);
  EXPECT_NE(r.message.find("point source"), std::string::npos) << r.message;
}

}  // namespace
