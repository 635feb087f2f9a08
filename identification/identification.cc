#include "marangoni/identification/identification.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <span>

#include <Eigen/SVD>
#include <ceres/ceres.h>
#include <glog/logging.h>
#include <fmt/format.h>

#include "marangoni/kernels/float_env.h"
#include "marangoni/kernels/parallel_for.h"
#include "marangoni/solvers/pulse_sum_model.h"

namespace marangoni::identification {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool has_droplet(const Vec2& z) { return std::isfinite(z.x()) && std::isfinite(z.y()); }

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The unit vector from the laser to the droplet (zero where they coincide).
Vec2 away_from(const Vec2& z, const Vec2& laser) {
  const Vec2 d = z - laser;
  const double n = d.norm();
  return n > 0.0 ? Vec2(d / n) : Vec2(Vec2::Zero());
}

// The normal quantile z_q (Acklam's rational approximation refined by one
// Halley step on erfc; |error| < 1e-15 on (0, 1)).
double normal_quantile(double q) {
  static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
                             1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                             6.680131188771972e+01,  -1.328068155288572e+01};
  static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                             -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                             3.754408661907416e+00};
  double x;
  if (q < 0.02425) {
    const double t = std::sqrt(-2.0 * std::log(q));
    x = (((((c[0] * t + c[1]) * t + c[2]) * t + c[3]) * t + c[4]) * t + c[5]) /
        ((((d[0] * t + d[1]) * t + d[2]) * t + d[3]) * t + 1.0);
  } else if (q <= 1.0 - 0.02425) {
    const double u = q - 0.5, r = u * u;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * u /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
  } else {
    const double t = std::sqrt(-2.0 * std::log(1.0 - q));
    x = -(((((c[0] * t + c[1]) * t + c[2]) * t + c[3]) * t + c[4]) * t + c[5]) /
        ((((d[0] * t + d[1]) * t + d[2]) * t + d[3]) * t + 1.0);
  }
  const double e = 0.5 * std::erfc(-x / std::sqrt(2.0)) - q;
  const double u = e * std::sqrt(2.0 * M_PI) * std::exp(x * x / 2.0);
  return x - u / (1.0 + x * u / 2.0);
}

// Simulations of one experiment in batches, over threads.
class BatchSimulator {
 public:
  BatchSimulator(const Experiment& experiment, const ModelSetup& setup, int threads)
      : experiment_(experiment), setup_(setup),
        threads_(threads > 0 ? threads : kernels::max_threads()) {}

  void run(std::span<const ParameterVector> p, std::vector<Prediction>* out) {
    out->assign(p.size(), Prediction{});
    const int t = int(std::min<std::size_t>(std::size_t(threads_), p.size()));
    kernels::ParallelFor(p.size(), 1, t, [&](std::size_t, std::size_t begin, std::size_t end) {
      for (std::size_t i = begin; i < end; ++i) (*out)[i] = simulate(experiment_, setup_, p[i]);
    });
    simulations_ += long(p.size());
  }
  long simulations() const { return simulations_; }

 private:
  const Experiment& experiment_;
  const ModelSetup& setup_;
  int threads_;
  long simulations_ = 0;
};

// Residuals in metres of one prediction: per frame with a droplet, d + delta
// - d̂ (kDistance) or the two coordinates of predicted - tracked (kPosition).
// Non-finite when the prediction is.
void residuals_of(const Experiment& e, const Prediction& prediction, Residual kind,
                  std::vector<double>* r) {
  r->clear();
  for (std::size_t i = 0; i < e.size(); ++i) {
    if (!has_droplet(e.droplet[i])) continue;
    if (!prediction.finite) {
      r->push_back(kNaN);
      if (kind == Residual::kPosition) r->push_back(kNaN);
      continue;
    }
    if (kind == Residual::kDistance) {
      r->push_back(prediction.distance[i] - (e.droplet[i] - e.laser[i]).norm());
    } else {
      r->push_back(prediction.droplet[i].x() - e.droplet[i].x());
      r->push_back(prediction.droplet[i].y() - e.droplet[i].y());
    }
  }
}

double cost_of(const std::vector<double>& r, std::size_t frames) {
  double s = 0.0;
  for (double v : r) s += v * v;
  return std::isfinite(s) ? s / double(frames) : std::numeric_limits<double>::infinity();
}

// The free parameters as scaled variables: x_j = p_k / scale_k, or for the
// multiplicative ones (gain, drag, radius: they never change sign)
// x_j = ln(p_k / (sign_k scale_k)), so that their intervals are log-symmetric.
struct Scaling {
  std::vector<int> free;
  ParameterVector base{}, scale{};
  std::array<double, kParameterCount> sign{};  // 0: linear; +-1: logarithmic with that sign
  double to_parameter(std::size_t j, double x) const {
    const int k = free[j];
    return sign[k] != 0.0 ? sign[k] * scale[k] * std::exp(x) : x * scale[k];
  }
  double to_variable(int k, double p) const {
    return sign[k] != 0.0 ? std::log(p / (sign[k] * scale[k])) : p / scale[k];
  }
  // dp / dx at x.
  double derivative(std::size_t j, double x) const {
    const int k = free[j];
    return sign[k] != 0.0 ? to_parameter(j, x) : scale[k];
  }
  ParameterVector to_parameters(const double* x) const {
    ParameterVector p = base;
    for (std::size_t j = 0; j < free.size(); ++j) p[free[j]] = to_parameter(j, x[j]);
    return p;
  }
  Eigen::VectorXd to_scaled(const ParameterVector& p) const {
    Eigen::VectorXd x(free.size());
    for (std::size_t j = 0; j < free.size(); ++j) x[long(j)] = to_variable(free[j], p[free[j]]);
    return x;
  }
};

// The Jacobian of the residuals (m) with respect to the scaled variables by
// central differences, one batch of 2n simulations (one-sided at a bound).
// The Jacobian of the residuals (m) with respect to the scaled variables:
// central differences, one batch of 2n simulations (one-sided at a bound),
// for the covariance; or, with `base` given, forward differences (backward at
// an upper bound) in one batch of n + 1 that also simulates x itself and
// puts its residuals into *base, for the iterations.
bool jacobian(BatchSimulator* simulator, const Experiment& e, Residual kind, const Scaling& s,
              const Eigen::VectorXd& x, const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
              double h, std::size_t m, Eigen::MatrixXd* J, std::vector<double>* base = nullptr) {
  const long n = x.size();
  const bool central = base == nullptr;
  std::vector<ParameterVector> points;
  std::vector<double> plus(static_cast<std::size_t>(n)), minus(static_cast<std::size_t>(n));
  bool needs_x = !central;  // x itself: forward differences, or a column at a bound
  points.push_back(s.to_parameters(x.data()));
  for (long j = 0; j < n; ++j) {
    Eigen::VectorXd xp = x, xm = x;
    xp[j] = std::min(x[j] + h, upper[j]);
    xm[j] = std::max(x[j] - h, lower[j]);
    if (!central) (xp[j] > x[j] ? xm[j] : xp[j]) = x[j];  // one new point per column
    if (xp[j] != x[j]) points.push_back(s.to_parameters(xp.data()));
    if (xm[j] != x[j]) points.push_back(s.to_parameters(xm.data()));
    needs_x = needs_x || xp[j] == x[j] || xm[j] == x[j];
    plus[std::size_t(j)] = xp[j];
    minus[std::size_t(j)] = xm[j];
  }
  const std::span<const ParameterVector> batch(points.data() + (needs_x ? 0 : 1), points.size() - (needs_x ? 0 : 1));
  std::vector<Prediction> predictions;
  simulator->run(batch, &predictions);
  std::vector<double> r0;
  std::size_t next = 0;
  if (needs_x) {
    residuals_of(e, predictions[next++], kind, &r0);
    if (r0.size() != m) return false;
    for (double v : r0)
      if (!std::isfinite(v)) return false;
    if (base != nullptr) *base = r0;
  }
  J->resize(long(m), n);
  std::vector<double> rp, rm;
  for (long j = 0; j < n; ++j) {
    if (plus[std::size_t(j)] != x[j]) residuals_of(e, predictions[next++], kind, &rp); else rp = r0;
    if (minus[std::size_t(j)] != x[j]) residuals_of(e, predictions[next++], kind, &rm); else rm = r0;
    const double step = plus[std::size_t(j)] - minus[std::size_t(j)];
    if (rp.size() != m || rm.size() != m || step <= 0.0) return false;
    for (std::size_t i = 0; i < m; ++i) {
      const double v = (rp[i] - rm[i]) / step;
      if (!std::isfinite(v)) return false;
      (*J)(long(i), j) = v;
    }
  }
  return true;
}

// Ceres: one residual block of all samples (in mm, so that Ceres' absolute
// gradient test sees O(1) values), one parameter block of the scaled
// variables; the Jacobian by jacobian() above.
class ExperimentCost final : public ceres::CostFunction {
 public:
  ExperimentCost(BatchSimulator* simulator, const Experiment& e, Residual kind, const Scaling& s,
                 Eigen::VectorXd lower, Eigen::VectorXd upper, double h, std::size_t m)
      : simulator_(simulator), e_(e), kind_(kind), s_(s), lower_(std::move(lower)),
        upper_(std::move(upper)), h_(h), m_(m) {
    set_num_residuals(int(m));
    mutable_parameter_block_sizes()->push_back(int(s.free.size()));
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const long n = long(s_.free.size());
    const Eigen::Map<const Eigen::VectorXd> x(parameters[0], n);
    std::vector<double> r;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      // x and its forward differences in one batch; the covariance's Jacobian is central.
      Eigen::MatrixXd J;
      if (!jacobian(simulator_, e_, kind_, s_, x, lower_, upper_, h_, m_, &J, &r)) return false;
      // Ceres' Jacobian is row-major: jacobians[0][i * n + j].
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          jacobians[0], long(m_), n) = 1e3 * J;
    } else {
      const ParameterVector p = s_.to_parameters(x.data());
      std::vector<Prediction> base;
      simulator_->run(std::span<const ParameterVector>(&p, 1), &base);
      residuals_of(e_, base[0], kind_, &r);
    }
    if (r.size() != m_) return false;
    for (std::size_t i = 0; i < m_; ++i) {
      if (!std::isfinite(r[i])) return false;
      residuals[i] = 1e3 * r[i];
    }
    return true;
  }

 private:
  BatchSimulator* simulator_;
  const Experiment& e_;
  Residual kind_;
  const Scaling& s_;
  Eigen::VectorXd lower_, upper_;
  double h_;
  std::size_t m_;
};

class ProgressCallback final : public ceres::IterationCallback {
 public:
  ProgressCallback(const IdentificationOptions& o, const BatchSimulator& s) : o_(o), s_(s) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    if (o_.progress) o_.progress("ceres", s_.simulations());
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const IdentificationOptions& o_;
  const BatchSimulator& s_;
};

std::string combination_text(const Eigen::VectorXd& v, const std::vector<int>& free) {
  std::vector<long> order(std::size_t(v.size()));
  for (long j = 0; j < v.size(); ++j) order[std::size_t(j)] = j;
  std::sort(order.begin(), order.end(),
            [&v](long a, long b) { return std::abs(v[a]) > std::abs(v[b]); });
  // The sign of a singular vector is arbitrary: make the largest entry positive.
  const double sign = v[order[0]] < 0.0 ? -1.0 : 1.0;
  std::string text;
  for (long j : order) {
    const double c = sign * v[j];
    if (std::abs(c) < 0.1 && !text.empty()) break;
    if (text.empty()) {
      text = fmt::format("{:.2f} {}", c, parameter_name(free[std::size_t(j)]));
    } else {
      text += fmt::format(" {} {:.2f} {}", c < 0.0 ? "-" : "+", std::abs(c),
                          parameter_name(free[std::size_t(j)]));
    }
  }
  return text;
}

// Ceres reports a failed evaluation (a candidate whose state stopped being
// finite: the step is rejected, which is how it should end) through glog on
// stderr. Unless the host has set glog up itself, only fatal messages pass.
void quiet_ceres_logging() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (!google::IsGoogleLoggingInitialized()) FLAGS_minloglevel = google::GLOG_FATAL;
  });
}

}  // namespace

std::size_t Experiment::valid_frames() const {
  return std::size_t(std::count_if(droplet.begin(), droplet.end(), has_droplet));
}

bool validate_experiment(const Experiment& e, std::string* error) {
  const std::size_t n = e.time.size();
  if (e.laser.size() != n || e.power.size() != n || e.droplet.size() != n) {
    *error = fmt::format("the experiment's series differ in length (time {}, laser {}, power {}, droplet {})",
                         n, e.laser.size(), e.power.size(), e.droplet.size());
    return false;
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(e.time[i])) return *error = fmt::format("frame {}: time is not finite", i), false;
    if (i > 0 && !(e.time[i] > e.time[i - 1])) {
      *error = fmt::format("frame {}: time {} s does not increase (previous {} s)", i, e.time[i], e.time[i - 1]);
      return false;
    }
    if (!std::isfinite(e.laser[i].x()) || !std::isfinite(e.laser[i].y())) {
      *error = fmt::format("frame {}: the laser position is not finite", i);
      return false;
    }
    if (!std::isfinite(e.power[i]) || e.power[i] < 0.0) {
      *error = fmt::format("frame {}: the laser power {} W is not a finite value >= 0", i, e.power[i]);
      return false;
    }
    if (std::isfinite(e.droplet[i].x()) != std::isfinite(e.droplet[i].y())) {
      *error = fmt::format("frame {}: one droplet coordinate is missing", i);
      return false;
    }
  }
  if (n == 0 || !has_droplet(e.droplet[0])) {
    *error = "the first frame has no droplet: the model starts from it (3.4: z(0) = ẑ(0))";
    return false;
  }
  if (e.valid_frames() < kMinFrames) {
    *error = fmt::format("only {} frames with a droplet; identification needs at least {}", e.valid_frames(),
                         kMinFrames);
    return false;
  }
  // The power of frame i acts from t_i to t_{i+1}: the last frame's never acts.
  if (std::none_of(e.power.begin(), e.power.end() - 1, [](double p) { return p > 0.0; })) {
    *error = "the laser is never switched on (before the last frame): nothing excites the droplet, so no "
             "parameter can be identified";
    return false;
  }
  return true;
}

const char* parameter_name(int k) {
  static const char* names[] = {"gain",       "drag",       "radius",     "bias",
                                "velocity_x", "velocity_y", "position_x", "position_y"};
  return k >= 0 && k < kParameterCount ? names[k] : "?";
}

const char* parameter_unit(int k) {
  static const char* units[] = {"N/K", "kg/m", "m", "m", "m/s", "m/s", "m", "m"};
  return k >= 0 && k < kParameterCount ? units[k] : "?";
}

int parameter_from_name(const std::string& name) {
  for (int k = 0; k < kParameterCount; ++k)
    if (name == parameter_name(k)) return k;
  return -1;
}

const char* to_string(IdentificationSummary::Status status) {
  switch (status) {
    case IdentificationSummary::Status::kConverged: return "converged";
    case IdentificationSummary::Status::kNoConvergence: return "no convergence";
    case IdentificationSummary::Status::kSingular: return "singular";
    case IdentificationSummary::Status::kInvalidInput: return "invalid input";
    case IdentificationSummary::Status::kFailed: return "failed";
  }
  return "?";
}

void default_bounds(const ParameterVector& p, ParameterVector* lower, ParameterVector* upper) {
  auto factor = [&](int k, double f) {
    const double a = p[k] / f, b = p[k] * f;
    (*lower)[k] = std::min(a, b);
    (*upper)[k] = std::max(a, b);
  };
  factor(kGain, 30.0);
  factor(kDrag, 30.0);
  (*lower)[kRadius] = 0.1e-3;
  (*upper)[kRadius] = 6e-3;
  (*lower)[kBias] = -2e-3;  // negative: the point mass farther from the laser than the droplet
  (*upper)[kBias] = 10e-3;
  for (int k : {kVelocityX, kVelocityY}) {
    (*lower)[k] = -20e-3;
    (*upper)[k] = 20e-3;
  }
  for (int k : {kPositionX, kPositionY}) {
    (*lower)[k] = p[k] - 3e-3;
    (*upper)[k] = p[k] + 3e-3;
  }
}

Prediction simulate(const Experiment& e, const ModelSetup& setup, const ParameterVector& p) {
  // The whole run flushes subnormals (kernels/float_env.h), as the plant does.
  const kernels::ScopedDenormalMode flush_denormals;
  Prediction out;
  const std::size_t n = e.size();
  out.point_mass.assign(n, Vec2(kNaN, kNaN));
  out.droplet.assign(n, Vec2(kNaN, kNaN));
  out.distance.assign(n, kNaN);
  if (n == 0) return out;

  solvers::LaserBeam beam;
  beam.radius = setup.point_source ? 0.0 : p[kRadius];
  std::unique_ptr<solvers::ThermalModel> thermal;
  if (setup.thermal) {
    thermal = setup.thermal(beam);
  } else {
    solvers::PulseSumOptions options;
    options.kernel.threads = 1;  // the batch is what runs in parallel
    thermal = std::make_unique<solvers::PulseSumModel>(setup.liquid, beam, options);
  }
  // (3.2) with b_D = (beta b_D) / beta: the models carry beta in the field.
  const solvers::DropletParameters droplet{setup.droplet_mass, p[kGain] / setup.liquid.absorption,
                                           p[kDrag], setup.drag_law};
  const double bias = p[kBias];
  // (3.5): the point mass starts delta closer to the laser than the droplet.
  const Vec2 tracked0(p[kPositionX], p[kPositionY]);
  solvers::DropletState state;
  state.position = tracked0 - bias * away_from(tracked0, e.laser[0]);
  state.velocity = Vec2(p[kVelocityX], p[kVelocityY]);

  auto record = [&](std::size_t i) {
    const Vec2 u = away_from(state.position, e.laser[i]);
    out.point_mass[i] = state.position;
    out.droplet[i] = state.position + bias * u;
    out.distance[i] = (state.position - e.laser[i]).norm() + bias;  // d <- d + delta
  };
  record(0);
  Vec2 gradient_start = thermal->gradient_at(state.position);
  const int substeps = std::max(1, setup.substeps);
  const solvers::ThermalModel& field = *thermal;
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const double dt = (e.time[i + 1] - e.time[i]) / double(substeps);
    const double power = e.power[i];  // held over the frame interval
    for (int s = 0; s < substeps; ++s) {
      // The laser moves linearly between the frames (3.6: controls piecewise linear).
      const double a0 = double(s) / double(substeps), a1 = double(s + 1) / double(substeps);
      const Vec2 from = s == 0 ? e.laser[i] : Vec2((1.0 - a0) * e.laser[i] + a0 * e.laser[i + 1]);
      const Vec2 to = s + 1 == substeps ? e.laser[i + 1] : Vec2((1.0 - a1) * e.laser[i] + a1 * e.laser[i + 1]);
      thermal->step(dt, from, to, power, power);
      state = solvers::droplet_step(droplet, setup.integrator, state, dt, gradient_start,
                                    [&field](const Vec2& x) { return field.gradient_at(x); });
      if (!std::isfinite(state.position.x()) || !std::isfinite(state.position.y()) ||
          !std::isfinite(state.velocity.x()) || !std::isfinite(state.velocity.y())) {
        out.finite = false;
        return out;
      }
      gradient_start = thermal->gradient_at(state.position);
    }
    record(i + 1);
  }
  return out;
}

double identification_cost(const Experiment& e, const Prediction& prediction, Residual residual,
                           std::vector<double>* residuals) {
  std::vector<double> r;
  residuals_of(e, prediction, residual, &r);
  const double c = cost_of(r, e.valid_frames());
  if (residuals != nullptr) *residuals = std::move(r);
  return c;
}

IdentificationSummary identify(const Experiment& e, const ModelSetup& setup,
                               const IdentificationOptions& o) {
  IdentificationSummary out;
  out.status = IdentificationSummary::Status::kInvalidInput;
  out.estimate = o.initial;
  std::string why;
  if (!validate_experiment(e, &why)) {
    out.message = why;
    return out;
  }
  Scaling s;
  s.base = o.initial;
  s.scale = o.scale;
  for (int k = 0; k < kParameterCount; ++k) {
    if (!o.free[std::size_t(k)]) continue;
    if (k == kRadius && setup.point_source) {
      out.message = "radius: the point source (laser.profile = \"point\") has no beam radius to identify";
      return out;
    }
    if (!(o.scale[k] > 0.0) || !std::isfinite(o.scale[k])) {
      out.message = fmt::format("{}: the scale must be a finite value > 0", parameter_name(k));
      return out;
    }
    if (!(o.lower[k] <= o.upper[k]) || !std::isfinite(o.lower[k]) || !std::isfinite(o.upper[k])) {
      out.message = fmt::format("{}: the bounds [{}, {}] are not finite and increasing", parameter_name(k),
                                o.lower[k], o.upper[k]);
      return out;
    }
    if (!(o.initial[k] >= o.lower[k] && o.initial[k] <= o.upper[k])) {
      out.message = fmt::format("{}: the guess {} {} is outside its bounds [{}, {}]", parameter_name(k),
                                o.initial[k], parameter_unit(k), o.lower[k], o.upper[k]);
      return out;
    }
    if (o.logarithmic[std::size_t(k)]) {
      if (!(o.lower[k] * o.upper[k] > 0.0)) {
        out.message = fmt::format("{}: the bounds [{}, {}] must not include 0 (it keeps its sign)", parameter_name(k),
                                  o.lower[k], o.upper[k]);
        return out;
      }
      s.sign[k] = o.lower[k] > 0.0 ? 1.0 : -1.0;
    }
    s.free.push_back(k);
  }
  for (int k = 0; k < kParameterCount; ++k) {
    if (!std::isfinite(o.initial[k])) {
      out.message = fmt::format("{}: the value {} is not finite", parameter_name(k), o.initial[k]);
      return out;
    }
  }
  if (o.initial[kDrag] <= 0.0 || (!setup.point_source && o.initial[kRadius] <= 0.0) || o.initial[kGain] == 0.0) {
    out.message = "drag and radius must be > 0 and gain non-zero";
    return out;
  }
  if (s.free.empty()) {
    out.message = "no parameter is free: nothing to identify";
    return out;
  }
  const double steps = double(std::max(1, setup.substeps)) * double(e.size() - 1);
  if (steps > double(o.max_model_steps)) {
    out.message = fmt::format(
        "the model grid would have {:.0f} steps ({} frames x {} steps per frame interval); at most {}: use a larger "
        "[time] step (the longest frame interval sets the steps per interval), a shorter experiment, or "
        "[thermal] compression_tolerance (the pulse sum is O(steps^2) exact)",
        steps, e.size(), setup.substeps, o.max_model_steps);
    return out;
  }
  const std::size_t frames = e.valid_frames();
  const std::size_t m = frames * (o.residual == Residual::kPosition ? 2 : 1);
  const long n = long(s.free.size());
  if (m <= std::size_t(n)) {
    out.message = fmt::format("{} residuals for {} parameters: the problem is underdetermined", m, n);
    return out;
  }
  out.free_parameters = s.free;
  out.residuals = m;
  Eigen::VectorXd lower(n), upper(n);
  for (long j = 0; j < n; ++j) {
    const int k = s.free[std::size_t(j)];
    const double a = s.to_variable(k, o.lower[k]), b = s.to_variable(k, o.upper[k]);
    lower[j] = std::min(a, b);
    upper[j] = std::max(a, b);
  }

  BatchSimulator simulator(e, setup, o.threads);
  std::vector<double> r;
  {
    std::vector<Prediction> first;
    simulator.run(std::span<const ParameterVector>(&o.initial, 1), &first);
    residuals_of(e, first[0], o.residual, &r);
    out.initial_cost = cost_of(r, frames);
  }

  // ---- Global stage: pattern search, every poll one batch -------------------
  Eigen::VectorXd x = s.to_scaled(o.initial);
  out.global.cost = out.initial_cost;
  std::vector<std::pair<double, Eigen::VectorXd>> visited{{out.initial_cost, x}};  // (J_ID, x)
  if (o.global_stage) {
    const auto start = std::chrono::steady_clock::now();
    const long before = simulator.simulations();
    mpc::PatternSearchOptions ps;
    ps.complete_poll = true;
    ps.initial_mesh_size = o.global_initial_mesh;
    ps.tol_mesh = o.global_tol_mesh;
    ps.tol_x = o.global_tol_mesh;
    ps.tol_fun = 0.0;
    ps.max_function_evaluations = o.global_evaluations;
    ps.max_iterations = o.global_evaluations;
    ps.cache = true;
    const mpc::BatchObjective objective = [&](std::span<const Eigen::VectorXd> points, std::span<double> f) {
      std::vector<ParameterVector> p;
      p.reserve(points.size());
      for (const Eigen::VectorXd& xi : points) p.push_back(s.to_parameters(xi.data()));
      std::vector<Prediction> predictions;
      simulator.run(p, &predictions);
      std::vector<double> ri;
      for (std::size_t i = 0; i < points.size(); ++i) {
        residuals_of(e, predictions[i], o.residual, &ri);
        f[i] = cost_of(ri, frames);
        if (std::isfinite(f[i])) visited.emplace_back(f[i], points[i]);
      }
      if (o.progress) o.progress("global", simulator.simulations());
    };
    const mpc::PatternSearchSummary g = mpc::pattern_search(objective, x, lower, upper, ps);
    if (g.f < out.initial_cost) x = g.x;
    out.global.simulations = simulator.simulations() - before;
    out.global.seconds = seconds_since(start);
    out.global.cost = std::min(g.f, out.initial_cost);
    out.global.iterations = g.iterations;
    out.global.termination = mpc::to_string(g.termination);
  }
  if (!std::isfinite(out.global.cost)) {
    out.status = IdentificationSummary::Status::kFailed;
    out.message = "the model's state is not finite at the guess nor anywhere the global stage looked";
    return out;
  }

  // ---- Local stage: Ceres, bounded Levenberg-Marquardt ----------------------
  quiet_ceres_logging();
  // From the global stage's best point and from the next best ones that lie
  // at least start_separation apart (scaled, max norm): a valley the global
  // stage only touched is not taken for the minimum. The lowest J_ID wins.
  std::vector<Eigen::VectorXd> starts;
  std::sort(visited.begin(), visited.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  starts.push_back(x);
  for (const auto& [f, xi] : visited) {
    if (int(starts.size()) >= std::max(1, o.local_starts)) break;
    bool far = true;
    for (const Eigen::VectorXd& y : starts) far = far && (xi - y).cwiseAbs().maxCoeff() >= o.start_separation;
    if (far) starts.push_back(xi);
  }
  {
    const auto start = std::chrono::steady_clock::now();
    const long before = simulator.simulations();
    double best = std::numeric_limits<double>::infinity();
    Eigen::VectorXd best_x = x;
    ceres::Solver::Summary best_summary;
    bool any = false;
    for (const Eigen::VectorXd& x0 : starts) {
      Eigen::VectorXd xs = x0;
      ceres::Problem::Options po;
      po.cost_function_ownership = ceres::TAKE_OWNERSHIP;
      ceres::Problem problem(po);
      problem.AddResidualBlock(new ExperimentCost(&simulator, e, o.residual, s, lower, upper, o.difference_step, m),
                               nullptr, xs.data());
      for (long j = 0; j < n; ++j) {
        problem.SetParameterLowerBound(xs.data(), int(j), lower[j]);
        problem.SetParameterUpperBound(xs.data(), int(j), upper[j]);
      }
      ceres::Solver::Options so;
      so.linear_solver_type = ceres::DENSE_QR;
      so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
      so.max_num_iterations = o.max_iterations;
      so.function_tolerance = o.function_tolerance;
      so.parameter_tolerance = o.parameter_tolerance;
      so.gradient_tolerance = 1e-14;
      so.num_threads = 1;  // the simulations are the parallel part
      so.logging_type = ceres::SILENT;
      ProgressCallback callback(o, simulator);
      so.callbacks.push_back(&callback);
      ceres::Solver::Summary summary;
      ceres::Solve(so, &problem, &summary);
      out.local.iterations += int(summary.iterations.size());
      if (summary.termination_type == ceres::FAILURE) {
        if (!any) best_summary = summary;
        continue;
      }
      if (!any || summary.final_cost < best) {
        best = summary.final_cost;
        best_x = xs;
        best_summary = summary;
        any = true;
      }
    }
    out.local.simulations = simulator.simulations() - before;
    out.local.seconds = seconds_since(start);
    out.local.termination = best_summary.message;
    out.local_starts = int(starts.size());
    if (!any) {
      out.status = IdentificationSummary::Status::kFailed;
      out.message = "Ceres failed: " + best_summary.message;
      return out;
    }
    x = best_x;
    out.status = best_summary.termination_type == ceres::CONVERGENCE
                     ? IdentificationSummary::Status::kConverged
                     : IdentificationSummary::Status::kNoConvergence;
  }

  // ---- At the estimate: residuals, Jacobian, covariance, identifiability ----
  out.estimate = s.to_parameters(x.data());
  {
    std::vector<Prediction> at;
    simulator.run(std::span<const ParameterVector>(&out.estimate, 1), &at);
    out.prediction = std::move(at[0]);
    residuals_of(e, out.prediction, o.residual, &out.residual);
    out.cost = cost_of(out.residual, frames);
    out.local.cost = out.cost;
  }
  double rss = 0.0;
  for (double v : out.residual) rss += v * v;
  out.noise = std::sqrt(rss / double(m - std::size_t(n)));
  Eigen::MatrixXd J;
  if (!jacobian(&simulator, e, o.residual, s, x, lower, upper, o.difference_step, m, &J)) {
    out.status = IdentificationSummary::Status::kFailed;
    out.message = "the Jacobian at the estimate is not finite";
    return out;
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinV);
  out.singular_values = svd.singularValues();
  out.singular_vectors = svd.matrixV();
  const double smax = out.singular_values[0], smin = out.singular_values[n - 1];
  out.condition = smin > 0.0 ? smax / smin : std::numeric_limits<double>::infinity();
  out.weakest_combination = combination_text(out.singular_vectors.col(n - 1), s.free);
  if (!(smin > o.singular_ratio * smax)) {
    out.status = IdentificationSummary::Status::kSingular;
    out.message = fmt::format(
        "the problem is singular (sigma_min / sigma_max = {:.2e} < {:.0e}): the data do not determine {}; "
        "fix one of these parameters or use data that excite it",
        smax > 0.0 ? smin / smax : 0.0, o.singular_ratio, out.weakest_combination);
    return out;
  }
  // Cov(x) = s^2 V S^-2 V^T in the scaled variables, then p = p(x) to first
  // order; the intervals are x +- z se_x mapped to p (log-symmetric for the
  // multiplicative parameters).
  const Eigen::VectorXd inv2 = out.singular_values.array().square().inverse();
  const Eigen::MatrixXd cov_scaled =
      out.noise * out.noise * out.singular_vectors * inv2.asDiagonal() * out.singular_vectors.transpose();
  Eigen::VectorXd dpdx(n);
  for (long j = 0; j < n; ++j) dpdx[j] = s.derivative(std::size_t(j), x[j]);
  out.covariance = dpdx.asDiagonal() * cov_scaled * dpdx.asDiagonal();
  const Eigen::VectorXd se = out.covariance.diagonal().cwiseSqrt();
  out.correlation = se.cwiseInverse().asDiagonal() * out.covariance * se.cwiseInverse().asDiagonal();
  const double z = normal_quantile(0.5 * (1.0 + o.confidence));
  out.lower_interval = out.estimate;
  out.upper_interval = out.estimate;
  for (long j = 0; j < n; ++j) {
    const int k = s.free[std::size_t(j)];
    const double se_x = std::sqrt(cov_scaled(j, j));
    const double a = s.to_parameter(std::size_t(j), x[j] - z * se_x), b = s.to_parameter(std::size_t(j), x[j] + z * se_x);
    out.standard_error[k] = se[j];
    // Within the bounds: the parameter cannot lie outside them (and a log-
    // symmetric interval of a barely determined parameter would overflow).
    out.lower_interval[k] = std::max(std::min(a, b), o.lower[k]);
    out.upper_interval[k] = std::min(std::max(a, b), o.upper[k]);
    if (!std::isfinite(out.lower_interval[k])) out.lower_interval[k] = o.lower[k];
    if (!std::isfinite(out.upper_interval[k])) out.upper_interval[k] = o.upper[k];
    if (!std::isfinite(out.standard_error[k])) {
      out.status = IdentificationSummary::Status::kSingular;
      out.message = fmt::format("the standard error of {} is not finite: the data do not determine it",
                                parameter_name(k));
      return out;
    }
  }
  std::string at_bound;
  for (long j = 0; j < n; ++j) {
    if (x[j] <= lower[j] + 1e-9 * std::max(1.0, std::abs(lower[j])) ||
        x[j] >= upper[j] - 1e-9 * std::max(1.0, std::abs(upper[j])))
      at_bound += std::string(at_bound.empty() ? "" : ", ") + parameter_name(s.free[std::size_t(j)]);
  }
  out.message = fmt::format("{} after {} global and {} local simulations", to_string(out.status),
                            out.global.simulations, out.local.simulations);
  if (!at_bound.empty()) out.message += "; at a bound (its interval is not reliable): " + at_bound;
  return out;
}

ValidationSummary validate(const Experiment& e, const ModelSetup& setup, IdentificationOptions o,
                           const ValidationOptions& v) {
  // §3.2.2: {beta b_D, c_D, r_L} stay as identified; delta and z_0^v (and the
  // position, if the caller freed it) are fitted to this experiment.
  o.free[kGain] = o.free[kDrag] = o.free[kRadius] = false;
  o.free[kBias] = o.free[kVelocityX] = o.free[kVelocityY] = true;
  ValidationSummary out;
  out.fit = identify(e, setup, o);
  const Prediction& p = out.fit.prediction;
  const std::size_t n = e.size();
  out.position_error.assign(n, kNaN);
  out.distance_error.assign(n, kNaN);
  if (p.droplet.size() != n) return out;
  for (std::size_t i = 0; i < n; ++i) {
    if (!has_droplet(e.droplet[i]) || !p.finite) continue;
    out.position_error[i] = (p.droplet[i] - e.droplet[i]).norm();
    out.distance_error[i] = std::abs(p.distance[i] - (e.droplet[i] - e.laser[i]).norm());
  }
  // The horizon: the first frame time from which the running mean of the
  // position error over the next `window` s stays above the threshold.
  out.horizon = e.time.back() - e.time.front();
  std::vector<double> mean(n, kNaN);
  for (std::size_t i = 0; i < n; ++i) {
    double sum = 0.0;
    int count = 0;
    for (std::size_t j = i; j < n && e.time[j] - e.time[i] <= v.window; ++j) {
      if (std::isfinite(out.position_error[j])) {
        sum += out.position_error[j];
        ++count;
      }
    }
    if (count > 0) mean[i] = sum / count;
  }
  for (std::size_t i = 0; i < n; ++i) {
    bool stays = true;
    for (std::size_t j = i; j < n; ++j) {
      if (std::isfinite(mean[j]) && mean[j] <= v.threshold) {
        stays = false;
        break;
      }
    }
    if (stays && std::isfinite(mean[i])) {
      out.horizon = e.time[i] - e.time.front();
      break;
    }
  }
  return out;
}

}  // namespace marangoni::identification
