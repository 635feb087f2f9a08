// The FE model's local forecast (MeshFeForecastKind::kLocal). By linearity
// (§3.2) a candidate's field at horizon step k is the free response of the
// current FE state plus the response from rest to its own load:
//   free part: the FE state sampled on a lattice around the droplet (oddly
//     reflected across a Dirichlet wall) and propagated exactly by the heat
//     equation of the plane (HeatWindow), built once per forecast (at
//     Horizon::focus, or at the first probe); a probe beyond its edge goes
//     to the window of its cell on a grid (built on first use); a probe no
//     window trusts (near a Robin wall, or past the windows' cap) reads the
//     CHOLMOD free response, stepped once per forecast when first needed;
//   own part: the beam's closed form for the horizon's piecewise-constant
//     power (kernels::beam_schedule_field), exact in time, with the image of a
//     laser near the wall across the wall's tangent.
// Over the seed's 1 s horizon heat spreads sqrt(4 alpha T) = 0.76 mm; the
// windows' bounds (heat_window.h) say where that leaves the omitted field
// below the tolerance. tests/local_forecast_test.cc compares the whole
// forecast with the CHOLMOD one on the dish and both with the pulse sum.
#include "internal/local_forecast.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <span>
#include <vector>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/solvers/heat_window.h"
#include "marangoni/solvers/mesh_fe_model.h"

namespace marangoni::solvers {

// Heat windows of past forecasts, reused so that a forecast's lattice and
// fields do not fault in fresh pages every solve.
struct LocalForecastPool {
  std::mutex mutex;
  std::vector<std::unique_ptr<HeatWindow>> free;
  std::unique_ptr<HeatWindow> take() {
    const std::lock_guard lock(mutex);
    if (free.empty()) return std::make_unique<HeatWindow>();
    auto w = std::move(free.back());
    free.pop_back();
    return w;
  }
  void give(std::unique_ptr<HeatWindow> w) {
    const std::lock_guard lock(mutex);
    if (w && free.size() < 32) free.push_back(std::move(w));
  }
};

}  // namespace marangoni::solvers

namespace marangoni::solvers {

std::string LocalForecastCounters::summary() const {
  const long f = forecasts, p = probes, b = fallbacks;
  return fmt::format("{} forecasts, {:.2f} heat windows each; {:.3f} % of {} probes of the free part on the CHOLMOD "
                     "free response (no window's bound trusted them), in {} forecasts",
                     f, f > 0 ? double(windows) / double(f) : 0.0, p > 0 ? 100.0 * double(b) / double(p) : 0.0, p,
                     exact_forecasts.load());
}

}  // namespace marangoni::solvers

namespace marangoni::solvers::internal {

std::shared_ptr<LocalForecastPool> make_local_pool() { return std::make_shared<LocalForecastPool>(); }

namespace {

using Segment = std::array<Vec2, 2>;

// The nearest point to x on any of the segments (x itself when there are none).
Vec2 nearest_point(std::span<const Segment> segments, const Vec2& x) {
  double best = std::numeric_limits<double>::infinity();
  Vec2 point = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
  for (const auto& [a, b] : segments) {
    const Vec2 ab = b - a;
    const double t = std::clamp((x - a).dot(ab) / std::max(ab.squaredNorm(), 1e-300), 0.0, 1.0);
    const Vec2 q = a + t * ab;
    if ((x - q).squaredNorm() < best) {
      best = (x - q).squaredNorm();
      point = q;
    }
  }
  return point;
}

// The mesh's wall as segments, those within `half` (in each axis) of centre,
// or all (half = infinity).
std::vector<Segment> wall_segments(const Mesh2D& mesh, const Vec2& centre, double half) {
  std::vector<Segment> out;
  for (const auto& e : mesh.boundary_edges()) {
    const Vec2 a = mesh.nodes()[std::size_t(e[0])], b = mesh.nodes()[std::size_t(e[1])];
    const Vec2 lo = a.cwiseMin(b) - centre, hi = a.cwiseMax(b) - centre;
    if (hi.x() >= -half && lo.x() <= half && hi.y() >= -half && lo.y() <= half) out.push_back({a, b});
  }
  return out;
}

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
    for (double w : state_) field_max_ = std::max(field_max_, std::abs(w));
    options_ = model.options().window;
    options_.dirichlet_wall = model.options().wall == WallCondition::kDirichlet;
    if (model.beam().radius > 0.0) options_.feature_length = 0.5 * model.beam().radius;
    layout_ = HeatWindow::layout(constants_.diffusivity, duration_, horizon_.step, options_);
    cell_ = layout_.trusted;
    // Images of a laser near the wall (own part): the beam's heat reaches
    // sqrt(s_max / 2) ln-scaled; beyond image_reach_ from the wall its image
    // changes the field by less than 1e-6 of the beam's own.
    const double s_max = 8.0 * constants_.diffusivity * duration_ + constants_.beam_radius_squared;
    image_reach_ = std::sqrt(0.5 * s_max * std::log(1e6));
    const MeshFeOptions& mo = model.options();
    if (mo.wall == WallCondition::kDirichlet) {
      image_sign_ = -1.0;
    } else {
      // Robin: between insulated (+1) and Dirichlet (-1), by the Biot number
      // at the heat's reach (an approximation; exact at both ends).
      const double biot = mo.wall_heat_transfer * std::sqrt(s_max) / l.conductivity;
      image_sign_ = (1.0 - biot) / (1.0 + biot);
    }
    if (horizon_.steps > 0) model.prepare_step(horizon_.step);
    model.local_counters().forecasts++;
    first_ = model.local_pool().take();
    if (horizon_.focus.allFinite()) build_window(horizon_.focus);
  }
  ~LocalForecast() override {
    LocalForecastPool& pool = model_.local_pool();
    pool.give(std::move(first_));
    for (auto& [cell, w] : more_) pool.give(std::move(w));
  }
  std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser,
                                       std::span<const double> power_scale) const override;

  // The free part at step k and x. Returns false where no window trusted x
  // and the CHOLMOD free response answered.
  bool free_part(std::size_t k, const Vec2& x, MeshSpace::Stencil* scratch, double* temperature,
                 Vec2* gradient) const {
    build_window(x);
    const double tau = times_[k];
    const HeatWindow::Trust trust = first_->check(tau, x, temperature, gradient);  // immutable once built
    if (trust == HeatWindow::Trust::kYes) return true;
    if (!model_.space().mesh().contains(x)) {
      // Outside the domain every FE field is 0 (MeshSpace::stencil): so is the free part.
      *temperature = 0.0;
      *gradient = Vec2::Zero();
      return true;
    }
    if (trust == HeatWindow::Trust::kEdge && x.allFinite()) {
      // The window of x's cell (a grid of the trusted half-width, so that
      // which window answers does not depend on the order of the probes).
      const std::pair<long, long> cell{std::lround(std::floor(x.x() / cell_)), std::lround(std::floor(x.y() / cell_))};
      const HeatWindow* window = nullptr;
      {
        const std::shared_lock lock(mutex_);
        if (auto it = more_.find(cell); it != more_.end()) window = it->second.get();
      }
      if (!window) {
        const std::unique_lock lock(mutex_);
        if (auto it = more_.find(cell); it != more_.end()) {
          window = it->second.get();
        } else if (int(more_.size()) + 1 < options_.windows) {
          auto w = model_.local_pool().take();
          fill(*w, Vec2((double(cell.first) + 0.5) * cell_, (double(cell.second) + 0.5) * cell_));
          model_.local_counters().windows++;
          window = more_.emplace(cell, std::move(w)).first->second.get();
        }
      }
      if (window && window->probe(tau, x, temperature, gradient)) return true;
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
      fill(*first_, centre);
      model_.local_counters().windows++;
    });
  }

  // Samples the FE state (P1 on the free nodes) around centre. Outside the
  // mesh: at a Dirichlet wall minus the field at the mirror point across the
  // nearest wall point (odd reflection: the free-space evolution then keeps
  // w ~ 0 on the wall, exactly on a straight one), else 0.
  void fill(HeatWindow& window, const Vec2& centre) const {
    const Mesh2D& mesh = model_.space().mesh();
    auto value = [&](const Vec2& p, double* w) {
      CellPoint cp;
      if (!mesh.locate(p, &cp)) return false;
      double v = 0.0;
      for (int a = 0; a < cp.count; ++a) {
        const int f = model_.space().free_of(std::size_t(cp.node[std::size_t(a)]));
        if (f >= 0) v += cp.shape[std::size_t(a)] * state_[std::size_t(f)];
      }
      *w = v;
      return true;
    };
    // The wall's edges near the window (twice the lattice's sampled square).
    const std::vector<Segment> edges =
        wall_segments(mesh, centre, 2.0 * double(layout_.support + 1) * options_.spacing);
    const bool dirichlet = model_.options().wall == WallCondition::kDirichlet;
    window.build(centre, constants_.diffusivity, duration_, horizon_.step, options_, field_max_,
                 [&](const Vec2& p, double* w, Vec2* wall) {
                   if (value(p, w)) return true;
                   *w = 0.0;
                   *wall = nearest_point(edges, p);
                   double mirrored = 0.0;
                   if (dirichlet && wall->allFinite() && value(2.0 * *wall - p, &mirrored)) *w = -mirrored;
                   return false;
                 });
  }

  // A lower bound on the distance from x to the wall, cheap: the first
  // window saw no node outside the domain within its sampled square.
  double wall_distance_at_least(const Vec2& x) const {
    if (first_->size() == 0 || first_->outside_count() > 0) return 0.0;
    const Vec2 r = x - first_->centre();
    return first_->support_half_width() - std::max(std::abs(r.x()), std::abs(r.y()));
  }

  // The whole wall as segments (the images of lasers near it), once.
  std::span<const Segment> all_walls() const {
    std::call_once(walls_once_, [&] {
      walls_ = wall_segments(model_.space().mesh(), Vec2::Zero(), std::numeric_limits<double>::infinity());
    });
    return walls_;
  }

  const std::vector<double>& zeros() const {
    std::call_once(zero_once_, [&] { zero_.assign(state_.size(), 0.0); });
    return zero_;
  }

  const MeshFeThermalModel& model_;
  Horizon horizon_;
  std::vector<double> state_;  // the FE state at t0 (free nodes)
  double field_max_ = 0.0;     // max |state|
  kernels::PulseConstants constants_;
  HeatWindowOptions options_;
  std::vector<double> times_;  // k h, k = 0..steps
  HeatWindow::Layout layout_;  // every window's (the options and horizon fix it)
  double duration_ = 0.0, cell_ = 0.0, image_reach_ = 0.0, image_sign_ = -1.0;
  mutable std::once_flag window_once_, exact_once_, zero_once_, walls_once_;
  mutable std::vector<Segment> walls_;
  std::unique_ptr<HeatWindow> first_;  // from the model's pool; built once (window_once_)
  mutable std::shared_mutex mutex_;  // guards more_
  mutable std::map<std::pair<long, long>, std::unique_ptr<HeatWindow>> more_;
  mutable std::vector<double> exact_, zero_;
};

class LocalForecastBatch final : public ForecastBatch {
 public:
  LocalForecastBatch(const LocalForecast& f, std::span<const Vec2> laser, std::span<const double> power_scale)
      : f_(f), laser_(laser.begin(), laser.end()), scale_(laser.size(), 1.0), image_(laser.size()),
        image_scale_(laser.size(), 0.0) {
    if (!power_scale.empty()) scale_.assign(power_scale.begin(), power_scale.end());
    // A laser near the wall: its image across the wall's tangent at the
    // nearest point (sign -1 at a Dirichlet wall: exact for a straight one).
    // A laser outside the domain heats only through its beam's tail inside:
    // none at all from 2 r_L beyond the wall.
    const Mesh2D& mesh = f_.model_.space().mesh();
    if (laser_.empty()) return;
    f_.build_window(laser_.front());
    for (std::size_t c = 0; c < laser_.size(); ++c) {
      if (!laser_[c].allFinite() || f_.wall_distance_at_least(laser_[c]) >= f_.image_reach_) continue;
      const Vec2 p = nearest_point(f_.all_walls(), laser_[c]);
      if (!p.allFinite()) continue;  // a mesh without a wall
      const double d = (laser_[c] - p).norm();
      if (!mesh.contains(laser_[c])) {
        if (d >= 2.0 * f_.model_.beam().radius) scale_[c] = 0.0;
        continue;
      }
      if (d >= f_.image_reach_) continue;
      image_[c] = 2.0 * p - laser_[c];
      image_scale_[c] = f_.image_sign_;
    }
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
      kernels::FieldSample own;
      if (scale_[c] != 0.0) {
        const Vec2 d = droplet[c] - laser_[c];
        own = kernels::beam_schedule_field(f_.constants_, f_.horizon_.power, f_.horizon_.step, elapsed, d.x(), d.y());
        if (image_scale_[c] != 0.0) {
          const Vec2 di = droplet[c] - image_[c];
          const kernels::FieldSample im =
              kernels::beam_schedule_field(f_.constants_, f_.horizon_.power, f_.horizon_.step, elapsed, di.x(), di.y());
          own.temperature += image_scale_[c] * im.temperature;
          own.gradient_x += image_scale_[c] * im.gradient_x;
          own.gradient_y += image_scale_[c] * im.gradient_y;
        }
      }
      temperature[c] = w + scale_[c] * own.temperature;
      gradient[c] = g + scale_[c] * Vec2(own.gradient_x, own.gradient_y);
    }
  }

 private:
  const LocalForecast& f_;
  std::vector<Vec2> laser_;
  std::vector<double> scale_;
  std::vector<Vec2> image_;
  std::vector<double> image_scale_;  // 0: no image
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
