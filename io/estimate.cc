#include "marangoni/io/estimate.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "marangoni/io/synthetic_experiment.h"

namespace marangoni::io {
namespace {

using solvers::Vec2;
namespace est = marangoni::estimation;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Column-major Eigen blocks appended row-major ([k][i][j]).
void push_matrix(std::vector<double>* out, const Eigen::Matrix2d& m) {
  out->insert(out->end(), {m(0, 0), m(0, 1), m(1, 0), m(1, 1)});
}
void push_vector(std::vector<double>* out, const Vec2& v) { out->insert(out->end(), {v.x(), v.y()}); }

// One row of /estimation per frame.
struct Record {
  std::vector<double> t, measured, position, velocity, position_covariance, velocity_covariance, gradient,
      gradient_covariance, input_time, innovation, innovation_covariance, nis, dof, status, parameters,
      parameter_covariance;
  std::size_t rows() const { return t.size(); }

  void add(const est::DropletEstimate& e, const Vec2& y) {
    t.push_back(e.time);
    push_vector(&measured, y);
    push_vector(&position, e.state.position);
    push_vector(&velocity, e.state.velocity);
    push_matrix(&position_covariance, e.covariance.topLeftCorner<2, 2>());
    push_matrix(&velocity_covariance, e.covariance.bottomRightCorner<2, 2>());
    push_vector(&gradient, e.gradient);
    push_matrix(&gradient_covariance, e.gradient_covariance);
    input_time.push_back(e.input_time);
    const est::Innovation& s = e.innovation;
    const bool used = s.dof > 0 && s.innovation.size() == 2 && s.covariance.rows() == 2 && s.covariance.cols() == 2;
    push_vector(&innovation, used ? Vec2(s.innovation) : Vec2(kNaN, kNaN));
    push_matrix(&innovation_covariance, used ? Eigen::Matrix2d(s.covariance) : Eigen::Matrix2d::Constant(kNaN));
    nis.push_back(used ? s.nis : kNaN);
    dof.push_back(used ? double(s.dof) : 0.0);
    status.push_back(double(int(e.status)));
  }
};

// Truth at time t from the frames (exact at a frame, linear between).
Vec2 truth_at(const TrackedData& d, const std::vector<Vec2>& series, double t) {
  return interpolate_at(d.time, series, t);
}

Vec2 drag_force(const solvers::DropletParameters& p, const Vec2& v) {
  return p.drag_law == solvers::DragLaw::kQuadratic ? Vec2(p.drag * v.norm() * v) : Vec2(p.drag * v);
}

// grad w at the droplet from a thermal model of the scenario driven by the
// frames' laser program (position linear between frames, power held), in
// steps of synthetic_step(scenario step, 1 / median frame interval) so that
// evenly spaced frames fall on model steps; between steps the last step's field.
class ModelGradient {
 public:
  ModelGradient(const Scenario& s, const TrackedData& frames, double power_scale)
      : frames_(frames), power_scale_(power_scale) {
    model_ = make_thermal_model(s);
    std::vector<double> dt;
    for (std::size_t i = 1; i < frames.size(); ++i) dt.push_back(frames.time[i] - frames.time[i - 1]);
    std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
    step_ = synthetic_step(s.step, 1.0 / dt[dt.size() / 2]);
    t_ = frames.time.front();
  }
  Vec2 operator()(double t, const Vec2& x) {
    while (t_ + step_ <= t + 1e-9 * step_) {
      const double t1 = t_ + step_;
      const double p = power_at(t_);
      model_->step(step_, laser_at(t_), laser_at(t1), p, p);
      t_ = t1;
    }
    return model_->gradient_at(x);
  }

 private:
  Vec2 laser_at(double t) const { return truth_at(frames_, frames_.laser_position, t); }
  double power_at(double t) const {
    const auto it = std::upper_bound(frames_.time.begin(), frames_.time.end(), t + 1e-12);
    const std::size_t i = it == frames_.time.begin() ? 0 : std::size_t(it - frames_.time.begin()) - 1;
    return power_scale_ * frames_.laser_power[i];
  }
  const TrackedData& frames_;
  double power_scale_;
  std::unique_ptr<solvers::ThermalModel> model_;
  double step_ = 0.0, t_ = 0.0;
};

double rms(double sum_squares, std::size_t n) { return n ? std::sqrt(sum_squares / double(n)) : kNaN; }

}  // namespace

std::vector<Vec2> double_differenced_gradient(const TrackedData& d, const solvers::DropletParameters& p) {
  std::vector<Vec2> g(d.size(), Vec2(kNaN, kNaN));
  for (std::size_t i = 1; i + 1 < d.size(); ++i) {
    if (d.dropped(i - 1) || d.dropped(i) || d.dropped(i + 1)) continue;
    const double h1 = d.time[i] - d.time[i - 1], h2 = d.time[i + 1] - d.time[i];
    const Vec2 &x0 = d.droplet_position[i - 1], &x1 = d.droplet_position[i], &x2 = d.droplet_position[i + 1];
    const Vec2 a = 2.0 * ((x2 - x1) / h2 - (x1 - x0) / h1) / (h1 + h2);
    // The three-point derivative at t_i (exact for a quadratic on uneven frames).
    const Vec2 v = (h1 * (x2 - x1) / h2 + h2 * (x1 - x0) / h1) / (h1 + h2);
    g[i] = (p.mass * a + drag_force(p, v)) / p.thermal_gain;
  }
  return g;
}

EstimateOutcome run_estimate(const TrackedData& frames, const Scenario* scenario, const EstimateOptions& options,
                             Archive* archive, std::string* report, std::string* error) {
  std::string why;
  if (!validate_tracked(frames, &why)) {
    *error = fmt::format("{}: {}", frames.file, why);
    return EstimateOutcome::kBadInput;
  }
  const bool dual = options.estimator == EstimatorKind::kDropletDual;
  if (dual && !scenario) {
    *error = "--estimator droplet-dual needs a scenario (--scenario, or an archive's /scenario/text) for its "
             "thermal model";
    return EstimateOutcome::kBadInput;
  }
  const solvers::DropletParameters droplet = scenario ? scenario->droplet : solvers::DropletParameters{};
  // A CSV says on (1) or off (0): the scenario's full power (Tab. 3.1: 0.42 W without one).
  const double power_scale = frames.laser_power_in_watts ? 1.0 : (scenario ? scenario->max_power : 0.42);

  std::size_t first = 0;
  while (first < frames.size() && frames.dropped(first)) ++first;
  if (frames.size() - first < kMinTrackedFrames) {
    *error = fmt::format("{}: fewer than {} frames from the first with a droplet", frames.file, kMinTrackedFrames);
    return EstimateOutcome::kBadInput;
  }
  est::DropletPrior prior;
  prior.state.position = frames.droplet_position[first];
  prior.state.velocity = Vec2::Zero();
  prior.position_sigma = std::max(options.filter.position_noise, 1e-9);
  const double t0 = frames.time[first];

  std::unique_ptr<est::DropletFilter> filter;
  std::unique_ptr<est::DropletDualEstimator> dual_estimator;
  std::shared_ptr<ModelGradient> model_gradient;
  const Eigen::Vector2d p_scenario(droplet.drag / droplet.mass, droplet.thermal_gain / droplet.mass);
  if (dual) {
    model_gradient = std::make_shared<ModelGradient>(*scenario, frames, power_scale);
    est::DropletDualOptions o;
    o.mode = options.dual_mode;
    o.filter = options.filter;
    const Eigen::Vector2d sigma = options.parameter_relative_sigma * p_scenario.cwiseAbs();
    dual_estimator = est::DropletDualEstimator::Create(
        o, droplet, prior, sigma, t0, [model_gradient](double t, const Vec2& x) { return (*model_gradient)(t, x); },
        &why);
    if (!dual_estimator) {
      *error = "the dual estimator refuses this setup: " + why;
      return EstimateOutcome::kBadInput;
    }
  } else {
    filter = est::DropletFilter::Create(options.filter, droplet, prior, t0, &why);
    if (!filter) {
      *error = "the filter refuses this setup: " + why;
      return EstimateOutcome::kBadInput;
    }
  }

  Record rec;
  const est::DropletEstimate initial = dual ? dual_estimator->last().droplet : filter->last();
  rec.add(initial, frames.droplet_position[first]);
  if (dual) {
    push_vector(&rec.parameters, dual_estimator->last().parameters);
    push_matrix(&rec.parameter_covariance, dual_estimator->last().parameter_covariance);
  }
  std::size_t missing = 0, gated = 0;
  for (std::size_t i = first + 1; i < frames.size(); ++i) {
    const Vec2& y = frames.droplet_position[i];
    est::DropletEstimate e;
    if (dual) {
      const est::DropletDualEstimate& de = dual_estimator->add_frame(frames.time[i], y);
      e = de.droplet;
      if (!est::advanced(de.status)) e.status = de.status;
      push_vector(&rec.parameters, de.parameters);
      push_matrix(&rec.parameter_covariance, de.parameter_covariance);
    } else {
      e = filter->add_frame(frames.time[i], y);
    }
    if (!est::advanced(e.status)) {
      *error = fmt::format("{}: the estimator failed at frame {} (t = {:.6g} s): {}", frames.file, i + 1,
                           frames.time[i], est::to_string(e.status));
      return EstimateOutcome::kFailure;
    }
    missing += e.status == est::StepStatus::kMissing ? 1 : 0;
    gated += e.status == est::StepStatus::kGated ? 1 : 0;
    rec.add(e, y);
  }

  // ---- The archive ----------------------------------------------------------
  const std::size_t n = rec.rows();
  Archive& a = *archive;
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = first + k;
    solvers::PlantState s;
    s.time = rec.t[k];
    s.gantry.position = frames.laser_position[i];
    s.laser_target = frames.laser_position[i];
    s.laser_power = power_scale * frames.laser_power[i];
    s.droplet.position = {rec.position[2 * k], rec.position[2 * k + 1]};
    s.droplet.velocity = {rec.velocity[2 * k], rec.velocity[2 * k + 1]};
    s.gradient = {rec.gradient[2 * k], rec.gradient[2 * k + 1]};
    a.series.append(s);
  }
  auto& ds = a.datasets;
  ds["estimation/t"] = {{n}, rec.t, "s"};
  ds["estimation/measured"] = {{n, 2}, rec.measured, "m"};
  ds["estimation/position"] = {{n, 2}, rec.position, "m"};
  ds["estimation/velocity"] = {{n, 2}, rec.velocity, "m/s"};
  ds["estimation/position_covariance"] = {{n, 2, 2}, rec.position_covariance, "m^2"};
  ds["estimation/velocity_covariance"] = {{n, 2, 2}, rec.velocity_covariance, "m^2/s^2"};
  ds["estimation/gradient"] = {{n, 2}, rec.gradient, "K/m"};
  ds["estimation/gradient_covariance"] = {{n, 2, 2}, rec.gradient_covariance, "K^2/m^2"};
  ds["estimation/input_time"] = {{n}, rec.input_time, "s"};
  ds["estimation/innovation"] = {{n, 2}, rec.innovation, "m"};
  ds["estimation/innovation_covariance"] = {{n, 2, 2}, rec.innovation_covariance, "m^2"};
  ds["estimation/nis"] = {{n}, rec.nis, "1"};
  ds["estimation/dof"] = {{n}, rec.dof, "1"};
  ds["estimation/status"] = {{n}, rec.status, "1"};
  if (dual) {
    ds["estimation/parameters"] = {{n, 2}, rec.parameters, "1/m, m^2/(s^2 K)"};
    ds["estimation/parameter_covariance"] = {{n, 2, 2}, rec.parameter_covariance, "(1/m, m^2/(s^2 K))^2"};
  }

  auto& sum = a.summary;
  sum["frames"] = double(frames.size());
  sum["rows"] = double(n);
  sum["dropped_frames"] = double(frames.dropped_frames());
  sum["missing"] = double(missing);
  sum["gated"] = double(gated);
  sum["position_noise"] = options.filter.position_noise;
  sum["gate_probability"] = options.filter.kalman.gate_probability;
  double nis_sum = 0.0, nis_in = 0.0;
  std::size_t nis_n = 0, nis_dof = 0;
  for (std::size_t k = 0; k < n; ++k)
    if (rec.dof[k] > 0.0) {
      nis_sum += rec.nis[k];
      ++nis_n;
      nis_dof = std::size_t(rec.dof[k]);
    }
  if (nis_n) {
    const double lo = est::chi_square_quantile(0.025, double(nis_dof));
    const double hi = est::chi_square_quantile(0.975, double(nis_dof));
    for (std::size_t k = 0; k < n; ++k)
      if (rec.dof[k] > 0.0) nis_in += rec.nis[k] >= lo && rec.nis[k] <= hi ? 1.0 : 0.0;
    sum["mean_nis"] = nis_sum / double(nis_n);
    sum["nis_samples"] = double(nis_n);
    sum["nis_dof"] = double(nis_dof);
    sum["nis_band_low"] = lo;
    sum["nis_band_high"] = hi;
    sum["nis_fraction_in_band"] = nis_in / double(nis_n);
    // The mean of nis_samples NIS values: (1/N) chi^2(N dof) if consistent.
    const double big = double(nis_n * nis_dof);
    sum["mean_nis_band_low"] = est::chi_square_quantile(0.025, big) / double(nis_n);
    sum["mean_nis_band_high"] = est::chi_square_quantile(0.975, big) / double(nis_n);
  }
  if (dual) {
    sum["final_drag_ratio"] = rec.parameters[2 * (n - 1)];
    sum["final_gain_ratio"] = rec.parameters[2 * (n - 1) + 1];
    sum["prior_drag_ratio"] = p_scenario.x();
    sum["prior_gain_ratio"] = p_scenario.y();
  }
  const std::vector<Vec2> dd = double_differenced_gradient(frames, droplet);
  if (frames.has_truth()) {
    std::vector<double> tp, tv, tg, tg_input;
    double ex = 0, ev = 0, eg = 0, em = 0, edd = 0;
    std::size_t nx = 0, nv = 0, ng = 0, nm = 0, ndd = 0;
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = first + k;
      push_vector(&tp, frames.true_position[i]);
      push_vector(&tv, frames.true_velocity[i]);
      // The gradient acting from input_time: the truth there.
      const Vec2 g_true = truth_at(frames, frames.true_gradient, rec.input_time[k]);
      push_vector(&tg, frames.true_gradient[i]);
      push_vector(&tg_input, g_true);
      if (k == 0) continue;  // the prior
      const Vec2 x(rec.position[2 * k], rec.position[2 * k + 1]);
      const Vec2 v(rec.velocity[2 * k], rec.velocity[2 * k + 1]);
      const Vec2 g(rec.gradient[2 * k], rec.gradient[2 * k + 1]);
      ex += (x - frames.true_position[i]).squaredNorm(), ++nx;
      ev += (v - frames.true_velocity[i]).squaredNorm(), ++nv;
      if (rec.status[k] == double(int(est::StepStatus::kOk)) || rec.status[k] == double(int(est::StepStatus::kRepaired)))
        eg += (g - g_true).squaredNorm(), ++ng;
      if (!frames.dropped(i)) em += (frames.droplet_position[i] - frames.true_position[i]).squaredNorm(), ++nm;
      if (!std::isnan(dd[i].x())) edd += (dd[i] - frames.true_gradient[i]).squaredNorm(), ++ndd;
    }
    ds["estimation/truth/position"] = {{n, 2}, tp, "m"};
    ds["estimation/truth/velocity"] = {{n, 2}, tv, "m/s"};
    ds["estimation/truth/gradient"] = {{n, 2}, tg, "K/m"};
    ds["estimation/truth/gradient_at_input_time"] = {{n, 2}, tg_input, "K/m"};
    sum["rms_position_error"] = rms(ex, nx);
    sum["rms_velocity_error"] = rms(ev, nv);
    sum["rms_gradient_error"] = rms(eg, ng);
    sum["gradient_error_samples"] = double(ng);
    sum["rms_measurement_error"] = rms(em, nm);
    sum["rms_gradient_error_double_differenced"] = rms(edd, ndd);
    sum["double_differenced_samples"] = double(ndd);
  }

  // ---- For the terminal -------------------------------------------------------
  auto num = [&sum](const char* key, double scale) {
    const auto it = sum.find(key);
    return it == sum.end() ? std::string("-") : fmt::format("{:.4g}", scale * it->second);
  };
  std::string r;
  r += fmt::format("frames          {} from {} ({} dropped, {} gated, {} rows from t = {:.4g} s)\n", frames.size(),
                   to_string(frames.source), frames.dropped_frames(), gated, n, t0);
  if (nis_n)
    r += fmt::format("NIS             mean {} over {} frames (95% band of the mean [{}, {}]; {}% of frames in "
                     "[{}, {}])\n", num("mean_nis", 1), nis_n, num("mean_nis_band_low", 1),
                     num("mean_nis_band_high", 1), num("nis_fraction_in_band", 100), num("nis_band_low", 1),
                     num("nis_band_high", 1));
  if (frames.has_truth()) {
    r += fmt::format("RMS errors      position {} mm (camera {} mm), velocity {} mm/s\n",
                     num("rms_position_error", 1e3), num("rms_measurement_error", 1e3), num("rms_velocity_error", 1e3));
    r += fmt::format("gradient RMS    {} K/m (double-differenced positions: {} K/m)\n", num("rms_gradient_error", 1),
                     num("rms_gradient_error_double_differenced", 1));
  }
  if (dual)
    r += fmt::format("parameters      c/m = {} (prior {}), b/m = {} (prior {})\n", num("final_drag_ratio", 1),
                     num("prior_drag_ratio", 1), num("final_gain_ratio", 1), num("prior_gain_ratio", 1));
  *report = r;
  return EstimateOutcome::kOk;
}

}  // namespace marangoni::io
