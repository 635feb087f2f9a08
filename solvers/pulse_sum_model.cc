#include "marangoni/solvers/pulse_sum_model.h"

#include <cmath>
#include <numbers>

namespace marangoni::solvers {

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
}

void PulseSumModel::step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) {
  switch (options_.quadrature) {
    case PulseQuadrature::kLeft:  // (2.46)
      add_pulse(from, p0 * dt, time_);
      break;
    case PulseQuadrature::kMidpoint:
      add_pulse(0.5 * (from + to), 0.5 * (p0 + p1) * dt, time_ + 0.5 * dt);
      break;
  }
  time_ += dt;
}

double PulseSumModel::temperature_at(const Vec2& x) const {
  return kernels::pulse_sum_naive(pulses(), constants_, time_, x.x(), x.y()).temperature;
}

Vec2 PulseSumModel::gradient_at(const Vec2& x) const {
  const auto f = kernels::pulse_sum_naive(pulses(), constants_, time_, x.x(), x.y());
  return {f.gradient_x, f.gradient_y};
}

void PulseSumModel::sample(const Grid& grid, std::span<double> out) const {
  kernels::pulse_sum_temperature_grid(pulses(), constants_, time_, grid.box.lower.x(), grid.dx(),
                                      grid.nx, grid.box.lower.y(), grid.dy(), grid.ny, out);
}

double PulseSumModel::emitted_energy() const {
  double sum = 0.0;
  for (double e : energy_) sum += e;
  return sum;
}

std::unique_ptr<ThermalModel> PulseSumModel::clone() const {
  return std::make_unique<PulseSumModel>(*this);
}

namespace {

// Reference forecast: the free part is the history itself; the candidate part
// is the candidate's own future pulses, placed by the model's quadrature rule.
// Scalar and exact; the fast, batched engine replaces it without changing the
// interface.
class PulseSumForecastBatch final : public ForecastBatch {
 public:
  PulseSumForecastBatch(const PulseSumModel& model, const Horizon& horizon,
                        std::span<const Vec2> laser, double emission_offset)
      : model_(model), horizon_(horizon), laser_(laser.begin(), laser.end()),
        emission_offset_(emission_offset) {}

  void at_step(int k, std::span<const Vec2> droplet, std::span<Vec2> gradient,
               std::span<double> temperature) override {
    const double t0 = model_.time();
    const double t = t0 + k * horizon_.step;
    const auto& c = model_.constants();
    for (std::size_t i = 0; i < laser_.size(); ++i) {
      auto f = kernels::pulse_sum_naive(model_.pulses(), c, t, droplet[i].x(), droplet[i].y());
      const int fired = std::min<int>(k, static_cast<int>(horizon_.power.size()));
      for (int j = 0; j < fired; ++j) {
        const double emitted = t0 + (j + emission_offset_) * horizon_.step;
        const auto g = kernels::pulse_field(c, horizon_.power[j] * horizon_.step, t - emitted,
                                            droplet[i].x() - laser_[i].x(),
                                            droplet[i].y() - laser_[i].y());
        f.temperature += g.temperature;
        f.gradient_x += g.gradient_x;
        f.gradient_y += g.gradient_y;
      }
      gradient[i] = {f.gradient_x, f.gradient_y};
      temperature[i] = f.temperature;
    }
  }

 private:
  const PulseSumModel& model_;
  Horizon horizon_;
  std::vector<Vec2> laser_;
  double emission_offset_;
};

class PulseSumForecast final : public Forecast {
 public:
  PulseSumForecast(const PulseSumModel& model, Horizon horizon, double emission_offset)
      : model_(model), horizon_(std::move(horizon)), emission_offset_(emission_offset) {}
  std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser) const override {
    return std::make_unique<PulseSumForecastBatch>(model_, horizon_, laser, emission_offset_);
  }

 private:
  PulseSumModel model_;  // a snapshot: the forecast stays valid while the plant moves on
  Horizon horizon_;
  double emission_offset_;
};

}  // namespace

std::unique_ptr<Forecast> PulseSumModel::forecast(const Horizon& horizon) const {
  const double offset = options_.quadrature == PulseQuadrature::kLeft ? 0.0 : 0.5;
  return std::make_unique<PulseSumForecast>(*this, horizon, offset);
}

}  // namespace marangoni::solvers
