// Parameter identification (seed §3.2) over many noisy replicates: the 95 %
// intervals cover the truth, the reported standard errors are the scatter of
// the estimates, data from the finite elements in a bounded dish bias the
// pulse-sum identification the way its walls predict, and the steady-state
// shortcut (3.16) agrees with the full identification. Minutes of CPU: not
// run under the sanitizers (the same code is, in identification_test).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <algorithm>
#include <numeric>
#include <string>
#include <vector>

#include <Eigen/SVD>

#include "identification_fixtures.h"
#include "marangoni/identification/steady_state.h"

namespace {

namespace id = marangoni::identification;
namespace io = marangoni::io;
namespace mt = marangoni::testing;
using marangoni::solvers::Vec2;

constexpr int kReplicates = 50;

TEST(IdentificationCoverage, IntervalsCoverTheTruthOverNoisyReplicates) {
  // id_exp1 (pulse sum: no model error), delta = 1 mm, all eight parameters
  // free, the position cost, camera noise a quarter pixel (the tracker's
  // centroids, tests/tracker_test: within half a pixel RMS). The intervals
  // are linearised (Wald): they hold while the least determined combination
  // (gain - bias + radius) is known to ~15 %. At a whole pixel it is known to
  // ~60 % and the linearisation fails: coverage 80-86 % (results/
  // identification.md; MARANGONI_COVERAGE_NOISE_PX=1 reproduces it, without
  // the assertions).
  const char* env = std::getenv("MARANGONI_COVERAGE_NOISE_PX");
  const double pixels = env != nullptr ? std::atof(env) : 0.25;
  const bool asserting = env == nullptr;
  const double sigma = pixels * mt::kCameraNoise;
  std::printf("camera noise %.3g px = %.4g mm\n", pixels, 1e3 * sigma);
  const io::Scenario s = mt::load_identification_scenario("id_exp1");
  const io::TrackedData exact = mt::exact_frames(s);
  const double bias = 1e-3;
  const id::ParameterVector truth = mt::truth_of(s, exact.laser_position[0], bias);
  std::vector<int> covered(id::kParameterCount, 0);
  std::vector<std::vector<double>> estimates(id::kParameterCount), errors(id::kParameterCount);
  int converged = 0;
  double global_s = 0.0, local_s = 0.0;
  long sims = 0;
  for (int r = 0; r < kReplicates; ++r) {
    const id::Experiment e = mt::replicate(exact, s.max_power, bias, sigma, 1000 + std::uint64_t(r));
    id::IdentificationOptions o = mt::perturbed_start(s, e, id::Residual::kPosition);
    o.free.fill(true);
    o.global_evaluations = 300;
    const id::IdentificationSummary f = id::identify(e, io::identification_setup(s, e), o);
    ASSERT_NE(f.status, id::IdentificationSummary::Status::kInvalidInput) << f.message;
    converged += f.converged() ? 1 : 0;
    global_s += f.global.seconds;
    local_s += f.local.seconds;
    sims += f.global.simulations + f.local.simulations;
    for (int k = 0; k < id::kParameterCount; ++k) {
      covered[std::size_t(k)] += f.lower_interval[k] <= truth[k] && truth[k] <= f.upper_interval[k] ? 1 : 0;
      estimates[std::size_t(k)].push_back(f.estimate[k]);
      errors[std::size_t(k)].push_back(f.standard_error[k]);
    }
  }
  std::printf("%d replicates: %d converged; %.1f s global, %.1f s Ceres, %ld simulations\n", kReplicates,
              converged, global_s, local_s, sims);
  std::printf("%-10s %12s %12s %12s %12s %9s\n", "parameter", "truth", "median", "robust sd", "median se",
              "coverage");
  for (int k = 0; k < id::kParameterCount; ++k) {
    // The scatter of the estimates, robustly (1.4826 x the median absolute
    // deviation: one replicate in a far local minimum must not decide it).
    std::vector<double> x = estimates[std::size_t(k)];
    std::sort(x.begin(), x.end());
    const double median = x[x.size() / 2];
    std::vector<double> dev;
    for (double v : x) dev.push_back(std::abs(v - median));
    std::sort(dev.begin(), dev.end());
    const double sd = 1.4826 * dev[dev.size() / 2];
    std::vector<double> se = errors[std::size_t(k)];
    std::sort(se.begin(), se.end());
    const double mean_se = se[se.size() / 2];  // the median reported standard error
    const double mean = median;
    const double coverage = double(covered[std::size_t(k)]) / kReplicates;
    std::printf("%-10s %12.4e %12.4e %12.4e %12.4e %8.0f%%\n", id::parameter_name(k), truth[k], mean, sd, mean_se,
                100.0 * coverage);
    if (!asserting) continue;
    EXPECT_GE(coverage, 0.9) << id::parameter_name(k);
    // The reported standard error is the replicates' scatter (within what 50
    // replicates can tell: the robust sd's own relative error is ~15 %).
    EXPECT_GT(mean_se / sd, 0.7) << id::parameter_name(k);
    EXPECT_LT(mean_se / sd, 1.4) << id::parameter_name(k);
  }
  if (asserting) {
    EXPECT_GE(converged, kReplicates * 9 / 10);
  }
}

// The Jacobian of the position residuals (m) with respect to the parameters
// scaled as the identification scales them (log of gain, drag, radius;
// others / 1 mm or 1 mm/s), by central differences of id::simulate.
Eigen::MatrixXd scaled_jacobian(const id::Experiment& e, const id::ModelSetup& setup, const id::ParameterVector& p,
                                const id::IdentificationOptions& o) {
  std::vector<double> r0;
  id::identification_cost(e, id::simulate(e, setup, p), id::Residual::kPosition, &r0);
  Eigen::MatrixXd J(long(r0.size()), id::kParameterCount);
  for (int k = 0; k < id::kParameterCount; ++k) {
    const double h = 1e-5;
    id::ParameterVector plus = p, minus = p;
    if (o.logarithmic[std::size_t(k)]) {
      plus[k] = p[k] * std::exp(h);
      minus[k] = p[k] * std::exp(-h);
    } else {
      plus[k] = p[k] + h * o.scale[k];
      minus[k] = p[k] - h * o.scale[k];
    }
    std::vector<double> rp, rm;
    id::identification_cost(e, id::simulate(e, setup, plus), id::Residual::kPosition, &rp);
    id::identification_cost(e, id::simulate(e, setup, minus), id::Residual::kPosition, &rm);
    for (std::size_t i = 0; i < r0.size(); ++i) J(long(i), k) = (rp[i] - rm[i]) / (2.0 * h);
  }
  return J;
}

TEST(IdentificationCoverage, FiniteElementDataBiasTheWeakestCombination) {
  // id_exp1 from the finite elements (P1, 0.25 mm) in a narrow 10 x 30 mm
  // dish with walls at 0 K, identified with the pulse sum of an unbounded
  // layer. Noiseless data: what moves the estimates is the model error
  // alone. Its explanation, checked: to first order the estimate moves by
  // -J^+ r_truth (J the Jacobian at the truth, r_truth the truth's residuals
  // against the FE data), which J^+ amplifies along the least determined
  // combination (the smallest singular value); the walls add nothing over
  // 30 s (the heat spreads ~2 sqrt(alpha t) = 4 mm), the mesh is the error,
  // and halving the elements shrinks it.
  const io::Scenario coarse = mt::load_identification_scenario("id_exp1_fe");
  io::Scenario fine = coarse, roomy = coarse;
  fine.fe.element_size = 0.125e-3;
  roomy.domain = {{-15e-3, -15e-3}, {15e-3, 40e-3}};
  const io::Scenario model = mt::load_identification_scenario("id_exp1");  // the pulse sum
  const double bias = 1e-3;
  const id::ParameterVector truth = mt::truth_of(model, Vec2::Zero(), bias);
  struct Fit {
    id::IdentificationSummary summary;
    Eigen::VectorXd shift, predicted;  // scaled estimate - truth; -J^+ r_truth
    Eigen::VectorXd weakest;           // the right singular vector of J's smallest singular value
  };
  auto fit = [&](const io::TrackedData& exact) {
    const id::Experiment e = mt::replicate(exact, coarse.max_power, bias, 0.0, 1);
    id::IdentificationOptions o = mt::perturbed_start(model, e, id::Residual::kPosition);
    o.free.fill(true);
    o.global_evaluations = 300;
    const id::ModelSetup setup = io::identification_setup(model, e);
    Fit f;
    f.summary = id::identify(e, setup, o);
    const Eigen::MatrixXd J = scaled_jacobian(e, setup, truth, o);
    std::vector<double> r;
    id::identification_cost(e, id::simulate(e, setup, truth), id::Residual::kPosition, &r);
    const Eigen::Map<const Eigen::VectorXd> rt(r.data(), long(r.size()));
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
    f.predicted = -svd.solve(rt);
    f.weakest = svd.matrixV().col(id::kParameterCount - 1);
    f.shift.resize(id::kParameterCount);
    for (int k = 0; k < id::kParameterCount; ++k)
      f.shift[k] = o.logarithmic[std::size_t(k)] ? std::log(f.summary.estimate[k] / truth[k])
                                                 : (f.summary.estimate[k] - truth[k]) / o.scale[k];
    return f;
  };
  const io::TrackedData coarse_data = mt::exact_frames(coarse), fine_data = mt::exact_frames(fine),
                        roomy_data = mt::exact_frames(roomy);
  double walls = 0.0;
  for (std::size_t i = 0; i < coarse_data.size(); ++i)
    walls = std::max(walls, (coarse_data.true_position[i] - roomy_data.true_position[i]).norm());
  std::printf("the walls move the droplet by %.3g um at most (the 10 x 30 mm dish against 30 x 55 mm)\n", 1e6 * walls);
  EXPECT_LT(walls, 1e-6);
  const Fit fc = fit(coarse_data), ff = fit(fine_data);
  ASSERT_TRUE(fc.summary.converged()) << fc.summary.message;
  ASSERT_TRUE(ff.summary.converged()) << ff.summary.message;
  std::printf("%-10s %12s %12s %12s %10s %10s %10s\n", "parameter", "truth", "FE 0.25 mm", "FE 0.125 mm", "shift",
              "-J+ r", "shift fine");
  for (int k = 0; k < id::kParameterCount; ++k)
    std::printf("%-10s %12.4e %12.4e %12.4e %+10.4f %+10.4f %+10.4f\n", id::parameter_name(k), truth[k],
                fc.summary.estimate[k], ff.summary.estimate[k], fc.shift[k], fc.predicted[k], ff.shift[k]);
  std::printf("(shift: ln(estimate / truth) for gain, drag, radius; (estimate - truth) in mm or mm/s otherwise)\n");
  std::printf("RMS residual: 0.25 mm %.3g um, 0.125 mm %.3g um\n", 1e6 * fc.summary.noise, 1e6 * ff.summary.noise);
  for (const Fit* f : {&fc, &ff}) {
    // The linear prediction explains the shift ...
    EXPECT_LT((f->shift - f->predicted).norm(), 0.3 * f->shift.norm());
    // ... which lies mostly along the least determined combination.
    const double along = f->shift.normalized().dot(f->weakest);
    std::printf("shift along the weakest combination: |cos| = %.3f\n", std::abs(along));
    EXPECT_GT(std::abs(along), 0.8);
  }
  // A finer mesh: a smaller model error and a smaller bias.
  EXPECT_LT(ff.summary.noise, 0.6 * fc.summary.noise);
  EXPECT_LT(ff.shift.norm(), 0.6 * fc.shift.norm());
  // A model error this size hides in the camera's noise: only the parameters show it.
  EXPECT_LT(fc.summary.noise, 0.25 * mt::kCameraNoise);
}

TEST(IdentificationCoverage, SteadyStateAgreesWithTheFullIdentification) {
  // id_steady: the laser at 0.5 mm/s, the droplet settled ahead of it from
  // ~35 s. The full identification (position cost) on the whole run, the
  // steady-state shortcut on 35-60 s; the ratio c_D / (beta b_D) of both.
  const io::Scenario s = mt::load_identification_scenario("id_steady");
  const io::TrackedData exact = mt::exact_frames(s);
  const id::Experiment e = mt::replicate(exact, s.max_power, 0.0, mt::kCameraNoise, 77);
  const id::ParameterVector truth = mt::truth_of(s, e.laser[0], 0.0);
  // Steady pushing determines the ratio, not gain and drag apart, nor the
  // beam and the bias (the steady shortcut takes r_L and delta as given too):
  // the full identification fits gain, drag and the start, r_L and delta
  // known.
  id::IdentificationOptions o = mt::perturbed_start(s, e, id::Residual::kPosition);
  o.free = {true, true, false, false, true, true, true, true};
  o.initial[id::kBias] = 0.0;
  o.initial[id::kRadius] = truth[id::kRadius];
  o.global_evaluations = 300;
  const id::IdentificationSummary full = id::identify(e, io::identification_setup(s, e), o);
  // Gain and drag apart are determined only by the first seconds' transient:
  // Levenberg-Marquardt may crawl along the valley of equal ratio to its
  // iteration limit; the ratio is what is compared.
  ASSERT_TRUE(full.status == id::IdentificationSummary::Status::kConverged ||
              full.status == id::IdentificationSummary::Status::kNoConvergence)
      << full.message;
  // The ratio's standard error by the delta method from the covariance.
  double var = 0.0;
  {
    const double r = id::ratio_of(full.estimate);
    Eigen::VectorXd grad = Eigen::VectorXd::Zero(long(full.free_parameters.size()));
    for (std::size_t j = 0; j < full.free_parameters.size(); ++j) {
      if (full.free_parameters[j] == id::kDrag) grad[long(j)] = r / full.estimate[id::kDrag];
      if (full.free_parameters[j] == id::kGain) grad[long(j)] = -r / full.estimate[id::kGain];
    }
    var = grad.dot(full.covariance * grad);
  }
  id::SteadyStateOptions so;
  so.start = 35.0;
  so.end = 60.0;
  so.bias = full.estimate[id::kBias];
  so.radius = full.estimate[id::kRadius];
  so.noise = mt::kCameraNoise;
  const id::SteadyStateSummary ss = id::steady_state_identify(e, s.liquid, so);
  ASSERT_TRUE(ss.ok) << ss.message;
  const double sigma_ss = 0.5 * (ss.upper - ss.lower) / 1.96;
  std::printf("full identification: %s\n", full.message.c_str());
  std::printf("truth %.5g; full %.5g +- %.3g; steady %.5g (MC 95 %%: [%.5g, %.5g], linear sd %.3g, skew %.2f); "
              "v_ss %.4g mm/s, xi_ss %.4g mm\n",
              id::ratio_of(truth), id::ratio_of(full.estimate), std::sqrt(var), ss.ratio, ss.lower, ss.upper,
              ss.linear_sigma, ss.skewness, 1e3 * ss.speed, 1e3 * ss.distance);
  EXPECT_LT(std::abs(ss.ratio - id::ratio_of(full.estimate)), 2.0 * std::sqrt(var + sigma_ss * sigma_ss));
  EXPECT_LE(ss.lower, id::ratio_of(truth));
  EXPECT_GE(ss.upper, id::ratio_of(truth));
  EXPECT_NEAR(ss.speed, 0.5e-3, 1e-9);
  EXPECT_NEAR(ss.droplet_speed, 0.5e-3, 0.02e-3);
}

}  // namespace
