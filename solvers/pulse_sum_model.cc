#include "marangoni/solvers/pulse_sum_model.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "marangoni/kernels/parallel_for.h"

namespace marangoni::solvers {
namespace {

// Sups over the plane of the normalised gradient kernel phi(u) = u exp(-2|u|^2)
// (the gradient of one pulse is -K E s^(-3/2) phi(y / sqrt(s))) and of its
// derivatives: C_1 = sup|phi| = exp(-1/2) / 2 exactly; C_yy = sup|(e.grad)^2 phi|,
// C_ys = sup|(e.grad) psi|, C_ss = sup|chi| with psi = -3/2 phi - 1/2 (u.grad) phi
// and chi = -5/2 psi - 1/2 (u.grad) psi (the s-derivatives at fixed y). Sampled
// on a fine grid (2.7602, 2.0000, 1.2591) and rounded up by 2%;
// compression_test recomputes them.
constexpr double kC1 = 0.30326532985631671;
constexpr double kCyy = 2.82;
constexpr double kCys = 2.04;
constexpr double kCss = 1.29;

}  // namespace

struct PulseSumModel::Group {
  double energy = 0.0, x = 0.0, y = 0.0, t = 0.0;
  double spread_x = 0.0, spread_t = 0.0, youngest = 0.0;
};

double LaserBeam::intensity(double r, double power) const {
  // (2.13): I_0 = 2 p / (pi r_L^2) exp(-2 r^2 / r_L^2). The point source has no
  // finite intensity; callers integrate it as a Dirac delta instead.
  const double rl2 = radius * radius;
  return 2.0 * power / (std::numbers::pi * rl2) * std::exp(-2.0 * r * r / rl2);
}

PulseSumModel::PulseSumModel(const LiquidProperties& liquid, const LaserBeam& beam,
                             const PulseSumOptions& options)
    : options_(options) {
  constants_.diffusivity = liquid.diffusivity();
  constants_.heat_capacity = liquid.heat_capacity();
  constants_.absorption = liquid.absorption;
  constants_.beam_radius_squared = beam.radius * beam.radius;
}

void PulseSumModel::add_pulse(const Vec2& position, double energy, double time) {
  if (energy == 0.0) return;  // a dark step leaves no trace
  x_.push_back(position.x());
  y_.push_back(position.y());
  energy_.push_back(energy);
  time_of_.push_back(time);
  spread_x_.push_back(0.0);
  spread_t_.push_back(0.0);
  youngest_.push_back(time);
  ++emitted_;
}

void PulseSumModel::step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) {
  switch (options_.quadrature) {
    case PulseQuadrature::kLeft:  // (2.46)
      add_pulse(from, p0 * dt, clock_.now());
      break;
    case PulseQuadrature::kMidpoint:
      add_pulse(0.5 * (from + to), 0.5 * (p0 + p1) * dt, clock_.now() + 0.5 * dt);
      break;
  }
  clock_.advance(dt);
  if (options_.compression_tolerance > 0.0 &&
      ++steps_since_compression_ >= std::max(1, options_.compress_every)) {
    compress();
  }
}

void PulseSumModel::field_at(std::span<const double> x, std::span<const double> y,
                             kernels::FieldOut out) const {
  kernels::pulse_sum_direct(pulses(), constants_, clock_.now(), x, y, out, options_.kernel);
}

double PulseSumModel::temperature_at(const Vec2& x) const {
  double w = 0.0, gx = 0.0, gy = 0.0;
  field_at({&x.x(), 1}, {&x.y(), 1}, {{&w, 1}, {&gx, 1}, {&gy, 1}});
  return w;
}

void PulseSumModel::probe(const Vec2& x, double* temperature, Vec2* gradient) const {
  double gx = 0.0, gy = 0.0;
  field_at({&x.x(), 1}, {&x.y(), 1}, {{temperature, 1}, {&gx, 1}, {&gy, 1}});
  *gradient = {gx, gy};
}

Vec2 PulseSumModel::gradient_at(const Vec2& x) const {
  double w = 0.0, gx = 0.0, gy = 0.0;
  field_at({&x.x(), 1}, {&x.y(), 1}, {{&w, 1}, {&gx, 1}, {&gy, 1}});
  return {gx, gy};
}

void PulseSumModel::sample(const Grid& grid, std::span<double> out) const {
  // Every grid point at one time: the prepared kernel, lanes over points.
  kernels::PreparedPulses prepared;
  kernels::prepare_pulses(pulses(), constants_, clock_.now(), &prepared, options_.kernel);
  std::vector<double> qx(grid.nx * grid.ny), qy(grid.nx * grid.ny), gx(qx.size()), gy(qx.size());
  for (std::size_t j = 0; j < grid.ny; ++j)
    for (std::size_t i = 0; i < grid.nx; ++i) {
      const Vec2 p = grid.point(i, j);
      qx[j * grid.nx + i] = p.x();
      qy[j * grid.nx + i] = p.y();
    }
  kernels::KernelOptions options = options_.kernel;
  options.threads = std::max(options.threads, kernels::max_threads());
  kernels::pulse_sum_prepared(prepared, qx, qy, {out, gx, gy}, options);
}

double PulseSumModel::emitted_energy() const {
  double sum = 0.0;
  for (double e : energy_) sum += e;
  return sum;
}

std::unique_ptr<ThermalModel> PulseSumModel::clone() const {
  return std::make_unique<PulseSumModel>(*this);
}

// ---- History compression -----------------------------------------------------

PulseSumModel::BoundConstants PulseSumModel::bound_constants() { return {kC1, kCyy, kCys, kCss}; }

PulseSumModel::Group PulseSumModel::group(std::size_t i) const {
  return {energy_[i], x_[i], y_[i], time_of_[i], spread_x_[i], spread_t_[i], youngest_[i]};
}

namespace {
// The union of two groups: energies add, centroids are energy-weighted, and
// the spreads follow the parallel-axis theorem.
template <class G>
G combine(const G& a, const G& b) {
  G c;
  c.energy = a.energy + b.energy;
  const double wa = a.energy / c.energy, wb = b.energy / c.energy;
  c.x = wa * a.x + wb * b.x;
  c.y = wa * a.y + wb * b.y;
  c.t = wa * a.t + wb * b.t;
  auto sq = [](double v) { return v * v; };
  c.spread_x = a.spread_x + b.spread_x + a.energy * (sq(a.x - c.x) + sq(a.y - c.y)) +
               b.energy * (sq(b.x - c.x) + sq(b.y - c.y));
  c.spread_t = a.spread_t + b.spread_t + a.energy * sq(a.t - c.t) + b.energy * sq(b.t - c.t);
  c.youngest = std::max(a.youngest, b.youngest);
  return c;
}
}  // namespace

double PulseSumModel::bound_of(const Group& g) const {
  if (g.spread_x == 0.0 && g.spread_t == 0.0) return 0.0;
  const double k = (8.0 / std::numbers::pi) * constants_.absorption / constants_.heat_capacity;
  const double eight_alpha = 8.0 * constants_.diffusivity;
  const double s_min = eight_alpha * (clock_.now() - g.youngest) + constants_.beam_radius_squared;
  const double spread_s = eight_alpha * eight_alpha * g.spread_t;
  return 0.5 * k *
         (kCyy * g.spread_x * std::pow(s_min, -2.5) +
          2.0 * kCys * std::sqrt(g.spread_x * spread_s) * std::pow(s_min, -3.0) +
          kCss * spread_s * std::pow(s_min, -3.5));
}

double PulseSumModel::reference_of(const Group& g) const {
  const double k = (8.0 / std::numbers::pi) * constants_.absorption / constants_.heat_capacity;
  const double s_mean = 8.0 * constants_.diffusivity * (clock_.now() - g.t) + constants_.beam_radius_squared;
  return k * g.energy * kC1 * std::pow(s_mean, -1.5);
}

double PulseSumModel::merge_ratio(const Group& g) const {
  if (!(clock_.now() - g.youngest > 0.0)) return std::numeric_limits<double>::infinity();
  return bound_of(g) / reference_of(g);
}

void PulseSumModel::compress() {
  steps_since_compression_ = 0;
  const double tolerance = options_.compression_tolerance;
  if (!(tolerance > 0.0) || x_.size() < 2) return;
  std::vector<Group> merged;
  merged.reserve(x_.size());
  std::size_t i = 0;
  while (i < x_.size()) {
    // Greedy, oldest first: grow the group while its bound stays in tolerance.
    Group g = group(i++);
    while (i < x_.size()) {
      const Group candidate = combine(g, group(i));
      if (merge_ratio(candidate) > tolerance) break;
      g = candidate;
      ++i;
    }
    merged.push_back(g);
  }
  if (merged.size() == x_.size()) return;
  const std::size_t n = merged.size();
  x_.resize(n);
  y_.resize(n);
  energy_.resize(n);
  time_of_.resize(n);
  spread_x_.resize(n);
  spread_t_.resize(n);
  youngest_.resize(n);
  for (std::size_t j = 0; j < n; ++j) {
    const Group& g = merged[j];
    x_[j] = g.x;
    y_[j] = g.y;
    energy_[j] = g.energy;
    time_of_[j] = g.t;
    spread_x_[j] = g.spread_x;
    spread_t_[j] = g.spread_t;
    youngest_[j] = g.youngest;
  }
}

double PulseSumModel::error_bound() const {
  double sum = 0.0;
  for (std::size_t i = 0; i < x_.size(); ++i) sum += bound_of(group(i));
  return sum;
}

double PulseSumModel::gradient_scale() const {
  double sum = 0.0;
  for (std::size_t i = 0; i < x_.size(); ++i)
    if (clock_.now() - youngest_[i] > 0.0) sum += reference_of(group(i));
  return sum;
}

// ---- Forecast ----------------------------------------------------------------

namespace {

// The free part of every candidate's field at horizon step k is the history
// at t0 + k h: prepared once per step (a cache shared by every batch of the
// MPC solve); the candidate part is its own few future pulses.
class PulseSumForecast final : public Forecast {
 public:
  PulseSumForecast(const PulseSumModel& model, Horizon horizon, double emission_offset)
      : constants_(model.constants()), kernel_(model.options().kernel), t0_(model.time()),
        horizon_(std::move(horizon)), emission_offset_(emission_offset) {
    free_.resize(std::size_t(std::max(0, horizon_.steps)) + 1);
    for (int k = 1; k <= horizon_.steps; ++k) {
      kernels::prepare_pulses(model.pulses(), constants_, t0_ + k * horizon_.step,
                              &free_[std::size_t(k)], kernel_);
    }
  }
  std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser,
                                       std::span<const double> power_scale) const override;

  const kernels::PulseConstants constants_;
  const kernels::KernelOptions kernel_;
  const double t0_;
  const Horizon horizon_;
  const double emission_offset_;
  std::vector<kernels::PreparedPulses> free_;  // [k], k = 1..steps
};

class PulseSumForecastBatch final : public ForecastBatch {
 public:
  PulseSumForecastBatch(const PulseSumForecast& forecast, std::span<const Vec2> laser,
                        std::span<const double> power_scale)
      : f_(forecast), laser_(laser.begin(), laser.end()), scale_(laser.size(), 1.0),
        qx_(laser.size()), qy_(laser.size()), w_(laser.size()), gx_(laser.size()), gy_(laser.size()) {
    if (!power_scale.empty()) scale_.assign(power_scale.begin(), power_scale.end());
  }

  void at_step(int k, std::span<const Vec2> droplet, std::span<Vec2> gradient,
               std::span<double> temperature) override {
    k_ = k;  // the history is prepared per step: nothing to advance
    probe(droplet, gradient, temperature);
  }

  void probe(std::span<const Vec2> droplet, std::span<Vec2> gradient,
             std::span<double> temperature) override {
    const int k = k_;
    const std::size_t n = laser_.size();
    for (std::size_t i = 0; i < n; ++i) {
      qx_[i] = droplet[i].x();
      qy_[i] = droplet[i].y();
    }
    kernels::pulse_sum_prepared(f_.free_[std::size_t(k)], qx_, qy_, {w_, gx_, gy_}, f_.kernel_);
    const double t = f_.t0_ + k * f_.horizon_.step;
    const int fired = std::min<int>(k, static_cast<int>(f_.horizon_.power.size()));
    for (std::size_t i = 0; i < n; ++i) {
      double w = w_[i], gx = gx_[i], gy = gy_[i];
      for (int j = 0; j < fired; ++j) {
        const double emitted = f_.t0_ + (j + f_.emission_offset_) * f_.horizon_.step;
        const auto g = kernels::pulse_field(f_.constants_, scale_[i] * f_.horizon_.power[std::size_t(j)] * f_.horizon_.step,
                                            t - emitted, qx_[i] - laser_[i].x(), qy_[i] - laser_[i].y());
        w += g.temperature;
        gx += g.gradient_x;
        gy += g.gradient_y;
      }
      gradient[i] = {gx, gy};
      temperature[i] = w;
    }
  }

 private:
  const PulseSumForecast& f_;
  std::vector<Vec2> laser_;
  std::vector<double> scale_;
  std::vector<double> qx_, qy_, w_, gx_, gy_;  // workspace
  int k_ = 0;
};

std::unique_ptr<ForecastBatch> PulseSumForecast::begin(std::span<const Vec2> laser,
                                        std::span<const double> power_scale) const {
  return std::make_unique<PulseSumForecastBatch>(*this, laser, power_scale);
}

}  // namespace

std::unique_ptr<Forecast> PulseSumModel::forecast(const Horizon& horizon) const {
  const double offset = options_.quadrature == PulseQuadrature::kLeft ? 0.0 : 0.5;
  return std::make_unique<PulseSumForecast>(*this, horizon, offset);
}

}  // namespace marangoni::solvers
