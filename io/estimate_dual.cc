// `marangoni estimate --estimator gantry-dual | liquid-dual`: the robot's dual
// estimator (seed §3.3, Algorithm 2) over an archive's plant steps, and the
// liquid's (§3.5, Algorithm 5) on the droplet filter's gradient (the chain
// Algorithm 4 -> 5). README "marangoni estimate", "Archive schema".
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "marangoni/estimation/liquid_dual.h"
#include "marangoni/io/estimate.h"
#include "marangoni/io/synthetic_experiment.h"

namespace marangoni::io {
namespace {

using solvers::Vec2;
namespace est = marangoni::estimation;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

template <int R, int C>
void push_matrix(std::vector<double>* out, const Eigen::Matrix<double, R, C>& m) {
  for (int i = 0; i < R; ++i)
    for (int j = 0; j < C; ++j) out->push_back(m(i, j));  // row-major [k][i][j]
}
void push_vector(std::vector<double>* out, const Eigen::Vector2d& v) {
  out->insert(out->end(), {v.x(), v.y()});
}

// The innovation of a used 2-D measurement, else NaN (the prior, a missing frame).
void push_innovation(const est::Innovation& s, std::vector<double>* innovation,
                     std::vector<double>* covariance, std::vector<double>* nis) {
  const bool used = s.dof == 2 && s.innovation.size() == 2 && s.covariance.rows() == 2 &&
                    s.covariance.cols() == 2;
  push_vector(innovation, used ? Eigen::Vector2d(s.innovation) : Eigen::Vector2d(kNaN, kNaN));
  push_matrix(covariance, used ? Eigen::Matrix2d(s.covariance) : Eigen::Matrix2d::Constant(kNaN));
  nis->push_back(used ? s.nis : kNaN);
}

double rms(double sum_squares, std::size_t n) {
  return n ? std::sqrt(sum_squares / double(n)) : kNaN;
}

// Mean NIS over the finite entries and its 95 % band (chi^2(N dof)/N), into
// /summary under `prefix`; returns the count.
std::size_t summarise_nis(const std::vector<double>& nis, int dof, const std::string& prefix,
                          std::map<std::string, double>* sum) {
  double total = 0.0;
  std::size_t n = 0;
  for (double v : nis)
    if (std::isfinite(v)) total += v, ++n;
  if (!n) return 0;
  (*sum)[prefix + "mean_nis"] = total / double(n);
  (*sum)[prefix + "nis_samples"] = double(n);
  (*sum)[prefix + "nis_dof"] = double(dof);
  const double big = double(n) * dof;
  (*sum)[prefix + "mean_nis_band_low"] = est::chi_square_quantile(0.025, big) / double(n);
  (*sum)[prefix + "mean_nis_band_high"] = est::chi_square_quantile(0.975, big) / double(n);
  return n;
}

bool all_zero(const std::vector<Vec2>& v) {
  return std::all_of(v.begin(), v.end(),
                     [](const Vec2& x) { return x.x() == 0.0 && x.y() == 0.0; });
}


// The dual estimators step with the plant: an archive recorded every step only.
bool records_every_step(const TrackedData& dense, const Scenario& scenario, const char* why,
                        std::string* error) {
  if (scenario.record_every == 1) return true;
  *error = fmt::format("{}: the scenario records every {} plant steps; {} (record_every = 1)",
                       dense.file, scenario.record_every, why);
  return false;
}

std::vector<Vec2> rows_of(const Dataset& d) {
  std::vector<Vec2> out(d.values.size() / 2);
  for (std::size_t k = 0; k < out.size(); ++k) out[k] = Vec2(d.values[2 * k], d.values[2 * k + 1]);
  return out;
}

}  // namespace

// ---- gantry-dual ------------------------------------------------------------

EstimateOutcome run_gantry_estimate(const TrackedData& dense, const Scenario& scenario,
                                    const EstimateOptions& options, Archive* archive,
                                    std::string* report, std::string* error) {
  std::string why;
  if (!validate_tracked(dense, &why)) {
    *error = fmt::format("{}: {}", dense.file, why);
    return EstimateOutcome::kBadInput;
  }
  const std::size_t steps = dense.size();
  if (dense.gantry_current.size() != steps || all_zero(dense.gantry_current)) {
    *error = fmt::format(
        "{}: /timeseries/gantry_current is zero at every step: the laser was placed instantly "
        "(no [gantry] dynamics = true), so Algorithm 2 has no input; gantry-dual needs a "
        "simulate/mpc archive with gantry dynamics",
        dense.file);
    return EstimateOutcome::kBadInput;
  }
  if (!records_every_step(dense, scenario, "gantry-dual needs the current of every step", error)) {
    return EstimateOutcome::kBadInput;
  }
  if (!(options.report_rate > 0.0) || !(options.prior_scale > 0.0)) {
    *error = "--report-rate and --prior-scale must be > 0";
    return EstimateOutcome::kBadInput;
  }
  const double dt = dense.time[1] - dense.time[0];
  const std::size_t every =
      std::max<std::size_t>(1, std::size_t(std::lround(1.0 / (options.report_rate * dt))));
  if (steps <= 2 * every) {
    *error = fmt::format("{}: {} plant steps give fewer than 3 reports at {} Hz", dense.file, steps,
                         options.report_rate);
    return EstimateOutcome::kBadInput;
  }

  // The truth (Tab. 4.1: c/m = 2 1/s, b/m = 10 N/(A kg)) and the prior.
  const solvers::GantryParameters& g = scenario.gantry;
  const Eigen::Vector2d truth(g.friction / g.mass, g.gain / g.mass);
  GantryReportOptions reports;
  reports.report_every = int(every);
  reports.quantum = options.report_quantum;
  reports.position_noise = options.report_noise;
  reports.seed = options.seed;
  PortableRandom rng(options.seed);
  est::GantryDualOptions o;
  o.mode = options.dual_mode;
  // The reports' noise: Gaussian plus the rounding's uniform error, q^2/12.
  o.position_noise =
      std::max(1e-9, std::sqrt(options.report_noise * options.report_noise +
                               options.report_quantum * options.report_quantum / 12.0));
  o.acceleration_noise = options.gantry_acceleration_noise >= 0.0
                             ? options.gantry_acceleration_noise
                         : options.dual_mode == est::DualMode::kSeparate ? 1e-6
                                                                         : 1e-8;
  est::GantryPrior prior;
  prior.state.position = gantry_report(dense.laser_position[0], reports, &rng);
  prior.state.velocity = Vec2::Zero();
  prior.state.current = dense.gantry_current[0];
  prior.position_sigma = o.position_noise;
  prior.velocity_sigma = 1e-3;
  prior.parameters = options.prior_scale * truth;
  prior.parameter_sigma = options.parameter_relative_sigma * prior.parameters.cwiseAbs();
  for (int i = 0; i < 2; ++i)
    if (!(prior.parameter_sigma(i) > 0.0)) prior.parameter_sigma(i) = 1.0;
  auto estimator = est::GantryDualEstimator::Create(o, prior, dense.time[0], &why);
  if (!estimator) {
    *error = "the gantry dual estimator refuses this setup: " + why;
    return EstimateOutcome::kBadInput;
  }

  std::vector<double> t, measured, position, velocity, state_cov, parameters, parameter_cov,
      innovation, innovation_cov, nis, status, true_position, true_velocity;
  std::vector<std::size_t> row_step;
  auto add = [&](const est::GantryDualEstimate& e, const Vec2& y, std::size_t k) {
    t.push_back(e.time);
    push_vector(&measured, y);
    push_vector(&position, e.state.head<2>());
    push_vector(&velocity, e.state.tail<2>());
    push_matrix(&state_cov, e.state_covariance);
    push_vector(&parameters, e.parameters);
    push_matrix(&parameter_cov, e.parameter_covariance);
    push_innovation(e.innovation, &innovation, &innovation_cov, &nis);
    status.push_back(double(int(e.status)));
    push_vector(&true_position, dense.laser_position[k]);
    push_vector(&true_velocity, dense.gantry_velocity[k]);
    row_step.push_back(k);
  };
  est::GantryDualEstimate first = estimator->last();
  first.status = est::StepStatus::kMissing;  // the prior: no measurement used
  add(first, prior.state.position, 0);
  std::size_t gated = 0;
  for (std::size_t k = 1; k < steps; ++k) {
    const est::StepStatus s =
        estimator->advance(dense.time[k] - dense.time[k - 1], dense.gantry_current[k]);
    if (!est::advanced(s)) {
      *error =
          fmt::format("{}: the gantry estimator's prediction failed at step {} (t = {:.6g} s): {}",
                      dense.file, k, dense.time[k], est::to_string(s));
      return EstimateOutcome::kFailure;
    }
    if (k % every != 0) continue;
    const Vec2 y = gantry_report(dense.laser_position[k], reports, &rng);
    const est::GantryDualEstimate& e = estimator->measure(y);
    if (!est::advanced(e.status)) {
      *error = fmt::format("{}: the gantry estimator failed at step {} (t = {:.6g} s): {}",
                           dense.file, k, dense.time[k], est::to_string(e.status));
      return EstimateOutcome::kFailure;
    }
    gated += e.status == est::StepStatus::kGated ? 1 : 0;
    add(e, y, k);
  }

  // ---- The archive ----------------------------------------------------------
  const std::size_t n = t.size();
  Archive& a = *archive;
  for (std::size_t r = 0; r < n; ++r) {
    const std::size_t k = row_step[r];
    solvers::PlantState s;
    s.time = t[r];
    s.gantry.position = {position[2 * r], position[2 * r + 1]};
    s.gantry.velocity = {velocity[2 * r], velocity[2 * r + 1]};
    s.gantry.current = dense.gantry_current[k];
    s.laser_target = dense.laser_position[k];
    s.laser_power = dense.laser_power[k];
    s.droplet.position = dense.true_position[k];
    s.droplet.velocity = dense.true_velocity[k];
    s.gradient = dense.true_gradient[k];
    a.series.append(s);
  }
  auto& ds = a.datasets;
  const std::string G = "estimation/gantry/";
  ds[G + "t"] = {{n}, t, "s"};
  ds[G + "measured"] = {{n, 2}, measured, "m"};
  ds[G + "position"] = {{n, 2}, position, "m"};
  ds[G + "velocity"] = {{n, 2}, velocity, "m/s"};
  ds[G + "state_covariance"] = {{n, 4, 4}, state_cov, "m^2, m^2/s, m^2/s^2 (x_x, x_y, v_x, v_y)"};
  ds[G + "parameters"] = {{n, 2}, parameters, "1/s, N/(A kg)"};
  ds[G + "parameter_covariance"] = {{n, 2, 2}, parameter_cov, "(1/s, N/(A kg))^2"};
  ds[G + "innovation"] = {{n, 2}, innovation, "m"};
  ds[G + "innovation_covariance"] = {{n, 2, 2}, innovation_cov, "m^2"};
  ds[G + "nis"] = {{n}, nis, "1"};
  ds[G + "status"] = {{n}, status, "1"};
  ds[G + "truth/position"] = {{n, 2}, true_position, "m"};
  ds[G + "truth/velocity"] = {{n, 2}, true_velocity, "m/s"};
  ds[G + "truth/parameters"] = {{2}, {truth.x(), truth.y()}, "1/s, N/(A kg)"};

  auto& sum = a.summary;
  sum["gantry_steps"] = double(steps);
  sum["gantry_reports"] = double(n - 1);
  sum["gantry_report_rate"] = 1.0 / (double(every) * dt);
  sum["gantry_report_noise"] = options.report_noise;
  sum["gantry_report_quantum"] = options.report_quantum;
  sum["gantry_position_noise"] = o.position_noise;
  sum["gantry_acceleration_noise"] = o.acceleration_noise;
  sum["gantry_dual_joint"] = options.dual_mode == est::DualMode::kJoint ? 1.0 : 0.0;
  sum["gantry_gated"] = double(gated);
  sum["seed"] = double(options.seed);
  const est::GantryDualEstimate& last = estimator->last();
  const char* names[] = {"drag_ratio", "gain_ratio"};
  for (int i = 0; i < 2; ++i) {
    const std::string name = names[i];
    const double sigma = std::sqrt(last.parameter_covariance(i, i));
    sum["gantry_final_" + name] = last.parameters(i);
    sum["gantry_" + name + "_sigma"] = sigma;
    sum["gantry_prior_" + name] = prior.parameters(i);
    sum["gantry_prior_" + name + "_sigma"] = prior.parameter_sigma(i);
    sum["gantry_true_" + name] = truth(i);
    sum["gantry_" + name + "_within_2sigma"] =
        std::abs(last.parameters(i) - truth(i)) <= 2.0 * sigma ? 1.0 : 0.0;
  }
  double ex = 0.0, ev = 0.0, em = 0.0;
  for (std::size_t r = 1; r < n; ++r) {
    for (int c = 0; c < 2; ++c) {
      ex += std::pow(position[2 * r + c] - true_position[2 * r + c], 2);
      ev += std::pow(velocity[2 * r + c] - true_velocity[2 * r + c], 2);
      em += std::pow(measured[2 * r + c] - true_position[2 * r + c], 2);
    }
  }
  sum["gantry_rms_position_error"] = rms(ex, n - 1);
  sum["gantry_rms_velocity_error"] = rms(ev, n - 1);
  sum["gantry_rms_report_error"] = rms(em, n - 1);
  const std::size_t nis_n = summarise_nis(nis, 2, "gantry_", &sum);

  auto num = [&sum](const std::string& key, double scale) {
    const auto it = sum.find(key);
    return it == sum.end() ? std::string("-") : fmt::format("{:.4g}", scale * it->second);
  };
  std::string r;
  r += fmt::format(
      "gantry          {} plant steps, {} reports at {} Hz ({} gated), noise {} um, quantum {} "
      "um\n",
      steps, n - 1, num("gantry_report_rate", 1), gated, num("gantry_report_noise", 1e6),
      num("gantry_report_quantum", 1e6));
  for (int i = 0; i < 2; ++i) {
    const std::string name = names[i];
    r += fmt::format("{:<16}{} +- {} (2 sigma {}; truth {}, within 2 sigma: {}; prior {} +- {})\n",
                     i == 0 ? "c_L/m_L (1/s)" : "b_L/m_L (N/A/kg)", num("gantry_final_" + name, 1),
                     num("gantry_" + name + "_sigma", 1), num("gantry_" + name + "_sigma", 2),
                     num("gantry_true_" + name, 1),
                     sum["gantry_" + name + "_within_2sigma"] > 0 ? "yes" : "no",
                     num("gantry_prior_" + name, 1), num("gantry_prior_" + name + "_sigma", 1));
  }
  if (nis_n)
    r += fmt::format("NIS             mean {} over {} reports (95% band of the mean [{}, {}])\n",
                     num("gantry_mean_nis", 1), nis_n, num("gantry_mean_nis_band_low", 1),
                     num("gantry_mean_nis_band_high", 1));
  r += fmt::format("RMS errors      position {} um (reports {} um), velocity {} mm/s\n",
                   num("gantry_rms_position_error", 1e6), num("gantry_rms_report_error", 1e6),
                   num("gantry_rms_velocity_error", 1e3));
  *report = r;
  return EstimateOutcome::kOk;
}

// ---- liquid-dual --------------------------------------------------------------

EstimateOutcome run_liquid_estimate(const TrackedData& frames, const TrackedData& dense,
                                    const Scenario& scenario, const EstimateOptions& options,
                                    Archive* archive, std::string* report, std::string* error) {
  std::string why;
  if (!validate_tracked(dense, &why)) {
    *error = fmt::format("{}: {}", dense.file, why);
    return EstimateOutcome::kBadInput;
  }
  if (!records_every_step(dense, scenario, "liquid-dual drives its model with the laser of every step",
                          error)) {
    return EstimateOutcome::kBadInput;
  }
  if (options.modes < 1 || !(options.prior_scale > 0.0)) {
    *error = "--modes must be >= 1 and --prior-scale > 0";
    return EstimateOutcome::kBadInput;
  }
  // The modal basis: the scenario's liquid mesh (its [thermal] element size,
  // load and gradient rules, time step rule), the lowest modes x modes kept.
  solvers::SpectralOptions so;
  so.element_size = scenario.fe.element_size;
  so.load = scenario.fe.load;
  so.gradient = scenario.fe.gradient;
  so.time_step = scenario.modal_step;
  so.modes_x = so.modes_y = options.modes;
  auto basis = solvers::SpectralThermalModel::Create(scenario.liquid, scenario.beam,
                                                     scenario.domain, so, &why);
  if (!basis) {
    *error = fmt::format("the scenario's domain and element size give no spectral basis: {}", why);
    return EstimateOutcome::kBadInput;
  }
  const std::size_t m = basis->modes().size();
  if (m > kMaxLiquidModes) {
    *error = fmt::format(
        "--modes {}: {} x {} = {} modes of the scenario's mesh exceed the liquid filter's limit of "
        "{} (an m x m covariance, O(m^2) per frame); pass --modes {} or fewer",
        options.modes, basis->modes_x(), basis->modes_y(), m, kMaxLiquidModes,
        std::size_t(std::sqrt(double(kMaxLiquidModes))));
    return EstimateOutcome::kBadInput;
  }

  // Algorithm 4's half of the chain: the droplet filter on the frames.
  EstimateOptions droplet = options;
  droplet.estimator = EstimatorKind::kDroplet;
  std::string droplet_report;
  const EstimateOutcome outcome =
      run_estimate(frames, &scenario, droplet, archive, &droplet_report, error);
  if (outcome != EstimateOutcome::kOk) return outcome;
  auto& ds = archive->datasets;
  const std::vector<double>& row_t = ds["estimation/t"].values;
  const std::vector<double>& input_time = ds["estimation/input_time"].values;
  const std::vector<double>& row_status = ds["estimation/status"].values;
  const std::vector<Vec2> row_position = rows_of(ds["estimation/position"]);
  const std::vector<Vec2> row_gradient = rows_of(ds["estimation/gradient"]);
  const std::vector<double>& row_gcov = ds["estimation/gradient_covariance"].values;
  const bool truth_known = ds.count("estimation/truth/gradient_at_input_time") > 0;
  const std::vector<Vec2> true_gradient =
      truth_known ? rows_of(ds["estimation/truth/gradient_at_input_time"]) : std::vector<Vec2>{};
  const std::size_t n = row_t.size();

  // The prior: (alpha, beta/(rho c_p)) of the scenario times prior_scale.
  const solvers::LiquidProperties& liquid = scenario.liquid;
  const Eigen::Vector2d truth(liquid.diffusivity(), liquid.absorption / liquid.heat_capacity());
  est::LiquidDualOptions lo;
  // The truncated basis and (pulse-sum data) an unbounded liquid are model
  // errors: a little white heating noise keeps P from collapsing.
  lo.process_noise = options.liquid_process_noise;
  est::LiquidPrior prior;
  prior.parameters = options.prior_scale * truth;
  prior.parameter_sigma = options.parameter_relative_sigma * prior.parameters;
  prior.state_sigma = 1e-6;  // K m: the liquid starts at rest
  auto filter = est::LiquidDualEstimator::CreateModal(*basis, lo, prior, &why);
  if (!filter) {
    *error = "the liquid dual estimator refuses this setup: " + why;
    return EstimateOutcome::kBadInput;
  }

  // The laser program of every recorded step, split at the measurement times.
  std::size_t step = 1;
  double now = dense.time.front();
  auto laser = [&](double t, Vec2* x, double* p) {  // linear within a step (Plant::step)
    const std::size_t hi = std::min(step, dense.size() - 1);
    const double t0 = dense.time[hi - 1], t1 = dense.time[hi];
    const double w = std::clamp((t - t0) / (t1 - t0), 0.0, 1.0);
    *x = (1.0 - w) * dense.laser_position[hi - 1] + w * dense.laser_position[hi];
    *p = (1.0 - w) * dense.laser_power[hi - 1] + w * dense.laser_power[hi];
  };
  auto predict_to = [&](double t) {
    while (now < t && step < dense.size()) {
      const double end = std::min(t, dense.time[step]);
      Vec2 from, to;
      double p0, p1;
      laser(now, &from, &p0);
      laser(end, &to, &p1);
      if (end > now) {
        const est::StepStatus s = filter->predict(end - now, from, to, p0, p1);
        if (!est::advanced(s)) return s;
      }
      now = end;
      if (now >= dense.time[step]) ++step;
    }
    return est::StepStatus::kOk;
  };

  std::vector<double> t, parameters, parameter_cov, gradient, gradient_cov, measured, innovation,
      innovation_cov, nis, status, parameter_status, true_grad;
  double eg = 0.0;
  std::size_t ng = 0, used = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double tk = input_time[k];
    const est::StepStatus ps = predict_to(tk);
    if (!est::advanced(ps)) {
      *error = fmt::format("{}: the liquid filter's prediction failed before t = {:.6g} s: {}",
                           frames.file, tk, est::to_string(ps));
      return EstimateOutcome::kFailure;
    }
    // Rows whose gradient came from a measurement (not the prior, a dropped or gated frame).
    const int s = int(row_status[k]);
    const bool measurement =
        k > 0 && (s == int(est::StepStatus::kOk) || s == int(est::StepStatus::kRepaired));
    est::LiquidMeasurement z;
    z.droplet = interpolate_at(row_t, row_position, tk);
    if (measurement) {
      z.gradient = row_gradient[k];
      z.gradient_covariance << row_gcov[4 * k], row_gcov[4 * k + 1], row_gcov[4 * k + 2],
          row_gcov[4 * k + 3];
    }
    const est::LiquidDualSummary& e = filter->update(z);
    if (!est::advanced(e.status)) {
      *error = fmt::format("{}: the liquid filter failed at row {} (t = {:.6g} s): {} {}",
                           frames.file, k + 1, tk, est::to_string(e.status), e.message);
      return EstimateOutcome::kFailure;
    }
    used += e.status == est::StepStatus::kOk || e.status == est::StepStatus::kRepaired ? 1 : 0;
    t.push_back(tk);
    push_vector(&parameters, filter->parameters());
    push_matrix(&parameter_cov, Eigen::Matrix2d(filter->parameter_covariance()));
    const Vec2 g = filter->gradient_at(z.droplet);
    push_vector(&gradient, g);
    push_matrix(&gradient_cov, Eigen::Matrix2d(filter->gradient_covariance(z.droplet)));
    push_vector(&measured, measurement ? Eigen::Vector2d(z.gradient) : Eigen::Vector2d(kNaN, kNaN));
    push_innovation(e.innovation, &innovation, &innovation_cov, &nis);
    status.push_back(double(int(e.status)));
    parameter_status.push_back(double(int(e.parameter_status)));
    if (truth_known) {
      push_vector(&true_grad, true_gradient[k]);
      if (k > 0) eg += (g - true_gradient[k]).squaredNorm(), ++ng;
    }
  }

  const std::string L = "estimation/liquid/";
  ds[L + "t"] = {{n}, t, "s"};
  ds[L + "parameters"] = {{n, 2}, parameters, "m^2/s, m^2 K/J"};
  ds[L + "parameter_covariance"] = {{n, 2, 2}, parameter_cov, "(m^2/s, m^2 K/J)^2"};
  ds[L + "gradient_at_droplet"] = {{n, 2}, gradient, "K/m"};
  ds[L + "gradient_covariance"] = {{n, 2, 2}, gradient_cov, "K^2/m^2"};
  ds[L + "measured"] = {{n, 2}, measured, "K/m"};
  ds[L + "innovation"] = {{n, 2}, innovation, "K/m"};
  ds[L + "innovation_covariance"] = {{n, 2, 2}, innovation_cov, "K^2/m^2"};
  ds[L + "nis"] = {{n}, nis, "1"};
  ds[L + "status"] = {{n}, status, "1"};
  ds[L + "parameter_status"] = {{n}, parameter_status, "1"};
  ds[L + "truth/parameters"] = {{2}, {truth.x(), truth.y()}, "m^2/s, m^2 K/J"};
  if (truth_known) ds[L + "truth/gradient_at_droplet"] = {{n, 2}, true_grad, "K/m"};

  auto& sum = archive->summary;
  sum["liquid_modes"] = double(m);
  sum["liquid_modes_x"] = double(basis->modes_x());
  sum["liquid_modes_y"] = double(basis->modes_y());
  sum["liquid_element_size"] = so.element_size;
  sum["liquid_process_noise"] = lo.process_noise;
  sum["liquid_updates"] = double(used);
  const char* names[] = {"diffusivity", "heating_gain"};
  for (int i = 0; i < 2; ++i) {
    const std::string name = names[i];
    const double value = filter->parameters()(i),
                 sigma = std::sqrt(filter->parameter_covariance()(i, i));
    sum["liquid_final_" + name] = value;
    sum["liquid_" + name + "_sigma"] = sigma;
    sum["liquid_prior_" + name] = prior.parameters(i);
    sum["liquid_prior_" + name + "_sigma"] = prior.parameter_sigma(i);
    sum["liquid_true_" + name] = truth(i);
    sum["liquid_" + name + "_within_2sigma"] =
        std::abs(value - truth(i)) <= 2.0 * sigma ? 1.0 : 0.0;
  }
  if (truth_known) sum["liquid_rms_gradient_error"] = rms(eg, ng);
  const std::size_t nis_n = summarise_nis(nis, 2, "liquid_", &sum);

  auto num = [&sum](const std::string& key, double scale) {
    const auto it = sum.find(key);
    return it == sum.end() ? std::string("-") : fmt::format("{:.4g}", scale * it->second);
  };
  std::string r = droplet_report;
  if (scenario.thermal_model == ThermalModelType::kPulseSum)
    r += "note            the data's thermal model is the pulse sum (an unbounded liquid); the modal basis is 0 on "
         "the domain's edge: expect a bias near it\n";
  r += fmt::format("liquid          {} x {} = {} modes of the {:.3g} mm mesh, {} updates\n",
                   basis->modes_x(), basis->modes_y(), m, 1e3 * so.element_size, used);
  for (int i = 0; i < 2; ++i) {
    const std::string name = names[i];
    r += fmt::format("{:<16}{} +- {} (truth {}, within 2 sigma: {}; prior {} +- {})\n",
                     i == 0 ? "alpha (m^2/s)" : "beta/rho c_p", num("liquid_final_" + name, 1),
                     num("liquid_" + name + "_sigma", 1), num("liquid_true_" + name, 1),
                     sum["liquid_" + name + "_within_2sigma"] > 0 ? "yes" : "no",
                     num("liquid_prior_" + name, 1), num("liquid_prior_" + name + "_sigma", 1));
  }
  if (nis_n)
    r += fmt::format("liquid NIS      mean {} over {} frames (95% band of the mean [{}, {}])\n",
                     num("liquid_mean_nis", 1), nis_n, num("liquid_mean_nis_band_low", 1),
                     num("liquid_mean_nis_band_high", 1));
  if (truth_known)
    r += fmt::format("liquid gradient RMS {} K/m at the droplet (droplet filter: {} K/m)\n",
                     num("liquid_rms_gradient_error", 1), num("rms_gradient_error", 1));
  *report = r;
  return EstimateOutcome::kOk;
}

}  // namespace marangoni::io
