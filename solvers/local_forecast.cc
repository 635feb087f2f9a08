// The FE model's local forecast (MeshFeForecastKind::kLocal). By linearity
// (§3.2) a candidate's field at horizon step k is the free response of the
// current FE state plus the response from rest to its own load:
//   free part: the FE state sampled on a lattice around the droplet and
//     propagated exactly by the heat equation of the plane (HeatWindow), built
//     once per forecast at the first probe (centred there); a probe the
//     window does not trust (its bound: near the wall or the window's edge)
//     reads the CHOLMOD free response instead (the multi-RHS forecast's free
//     trajectory, stepped once per forecast when first needed);
//   own part: the beam's closed form for the horizon's piecewise-constant
//     power (kernels::beam_schedule_field), exact in time, with no wall.
// Over the seed's 1 s horizon heat spreads sqrt(4 alpha T) = 0.76 mm, so
// the wall 3 mm away changes neither part by more than the window's bound
// exp(-D^2 / (4 alpha T)) ~ 1e-7; tests/dish_test.cc compares the whole
// forecast with the CHOLMOD one on the dish.
#include "internal/local_forecast.h"

#include <algorithm>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <vector>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/solvers/heat_window.h"
#include "marangoni/solvers/mesh_fe_model.h"

namespace marangoni::solvers::internal {

namespace {

class LocalForecast final : public Forecast {
 public:
  LocalForecast(const MeshFeThermalModel& model, Horizon horizon)
      : model_(model), horizon_(std::move(horizon)), state_(model.state().begin(), model.state().end()) {
    const LiquidProperties& l = model.liquid();
    constants_.diffusivity = l.diffusivity();
    constants_.heat_capacity = l.heat_capacity();
    constants_.absorption = l.absorption;
    constants_.beam_radius_squared = model.beam().radius * model.beam().radius;
    for (int k = 0; k <= std::max(0, horizon_.steps); ++k) times_.push_back(double(k) * horizon_.step);
    duration_ = times_.back();
    if (horizon_.steps > 0) model.prepare_step(horizon_.step);
    model.local_counters().forecasts++;
    if (horizon_.focus.allFinite()) build_window(horizon_.focus);
  }
  std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser,
                                       std::span<const double> power_scale) const override;

  // The free part at step k and x. Returns false where no window trusted x
  // and the CHOLMOD free response answered.
  bool free_part(std::size_t k, const Vec2& x, MeshSpace::Stencil* scratch, double* temperature,
                 Vec2* gradient) const {
    build_window(x);
    const double tau = times_[k];
    if (first_.probe(tau, x, temperature, gradient)) return true;  // immutable once built: no lock
    if (!model_.space().mesh().contains(x)) {
      // Outside the domain every FE field is 0 (MeshSpace::stencil): so is the free part.
      *temperature = 0.0;
      *gradient = Vec2::Zero();
      return true;
    }
    {
      const std::shared_lock lock(mutex_);
      for (const auto& w : more_)
        if (w->probe(tau, x, temperature, gradient)) return true;
    }
    {
      // A window of its own around x (a candidate's droplet forecast to
      // leave the first one), while the forecast has fewer than `windows`.
      const std::unique_lock lock(mutex_);
      for (const auto& w : more_)
        if (w->probe(tau, x, temperature, gradient)) return true;
      if (int(more_.size()) + 1 < model_.options().window.windows) {
        more_.push_back(std::make_unique<HeatWindow>());
        fill(*more_.back(), x);
        model_.local_counters().windows++;
        if (more_.back()->probe(tau, x, temperature, gradient)) return true;
      }
    }
    std::call_once(exact_once_, [&] {
      model_.local_counters().exact_forecasts++;
      const std::size_t n = state_.size();
      exact_.assign(times_.size() * n, 0.0);
      std::copy(state_.begin(), state_.end(), exact_.begin());
      const std::vector<double> zero(n, 0.0);
      for (std::size_t j = 1; j < times_.size(); ++j) {
        std::copy_n(exact_.begin() + std::ptrdiff_t((j - 1) * n), n, exact_.begin() + std::ptrdiff_t(j * n));
        model_.step_columns(horizon_.step, std::span(exact_).subspan(j * n, n), zero, 1);
      }
    });
    const std::size_t n = state_.size();
    const std::span<const double> free(exact_.data() + k * n, n);
    const std::vector<double>& zero = zeros();
    model_.probe_pair(free, std::span<const double>(zero.data(), n), x, scratch, temperature, gradient);
    return false;
  }

  // The first window, around `centre`, once (the first caller's centre wins).
  void build_window(const Vec2& centre) const {
    std::call_once(window_once_, [&] {
      fill(first_, centre);
      model_.local_counters().windows++;
    });
  }

  // Samples the FE state (P1 on the free nodes; 0 outside the mesh) around centre.
  void fill(HeatWindow& window, const Vec2& centre) const {
    HeatWindowOptions o = model_.options().window;
    o.dirichlet_wall = model_.options().wall == WallCondition::kDirichlet;
    window.build(centre, constants_.diffusivity, duration_, o, [&](const Vec2& p, double* w) {
      CellPoint cp;
      if (!model_.space().mesh().locate(p, &cp)) return false;
      double v = 0.0;
      for (int a = 0; a < cp.count; ++a) {
        const int f = model_.space().free_of(std::size_t(cp.node[std::size_t(a)]));
        if (f >= 0) v += cp.shape[std::size_t(a)] * state_[std::size_t(f)];
      }
      *w = v;
      return true;
    });
  }

  const std::vector<double>& zeros() const {
    std::call_once(zero_once_, [&] { zero_.assign(state_.size(), 0.0); });
    return zero_;
  }

  const MeshFeThermalModel& model_;
  Horizon horizon_;
  std::vector<double> state_;  // the FE state at t0 (free nodes)
  kernels::PulseConstants constants_;
  std::vector<double> times_;  // k h, k = 0..steps
  double duration_ = 0.0;
  mutable std::once_flag window_once_, exact_once_, zero_once_;
  mutable HeatWindow first_;
  mutable std::shared_mutex mutex_;                       // guards more_
  mutable std::vector<std::unique_ptr<HeatWindow>> more_;
  mutable std::vector<double> exact_, zero_;
};

class LocalForecastBatch final : public ForecastBatch {
 public:
  LocalForecastBatch(const LocalForecast& f, std::span<const Vec2> laser, std::span<const double> power_scale)
      : f_(f), laser_(laser.begin(), laser.end()), scale_(laser.size(), 1.0) {
    if (!power_scale.empty()) scale_.assign(power_scale.begin(), power_scale.end());
  }
  ~LocalForecastBatch() override {
    f_.model_.local_counters().probes += probes_;
    f_.model_.local_counters().fallbacks += fallbacks_;
  }

  void at_step(int k, std::span<const Vec2> droplet, std::span<Vec2> gradient,
               std::span<double> temperature) override {
    k_ = std::clamp(k, 0, std::max(0, f_.horizon_.steps));
    probe(droplet, gradient, temperature);
  }

  void probe(std::span<const Vec2> droplet, std::span<Vec2> gradient, std::span<double> temperature) override {
    const auto k = std::size_t(k_);
    const double elapsed = f_.times_[k];
    for (std::size_t c = 0; c < laser_.size(); ++c) {
      double w = 0.0;
      Vec2 g = Vec2::Zero();
      ++probes_;
      if (!f_.free_part(k, droplet[c], &scratch_, &w, &g)) ++fallbacks_;
      const Vec2 d = droplet[c] - laser_[c];
      const kernels::FieldSample own =
          kernels::beam_schedule_field(f_.constants_, f_.horizon_.power, f_.horizon_.step, elapsed, d.x(), d.y());
      temperature[c] = w + scale_[c] * own.temperature;
      gradient[c] = g + scale_[c] * Vec2(own.gradient_x, own.gradient_y);
    }
  }

 private:
  const LocalForecast& f_;
  std::vector<Vec2> laser_;
  std::vector<double> scale_;
  MeshSpace::Stencil scratch_;
  int k_ = 0;
  long probes_ = 0, fallbacks_ = 0;
};

std::unique_ptr<ForecastBatch> LocalForecast::begin(std::span<const Vec2> laser,
                                                    std::span<const double> power_scale) const {
  return std::make_unique<LocalForecastBatch>(*this, laser, power_scale);
}

}  // namespace

std::unique_ptr<Forecast> make_local_forecast(const MeshFeThermalModel& model, const Horizon& horizon) {
  return std::make_unique<LocalForecast>(model, horizon);
}

}  // namespace marangoni::solvers::internal
