// The CHOLMOD forecast of the FE models (FeThermalModel on the rectangle,
// MeshFeThermalModel on any mesh), one implementation for both. Linearity
// (§3.2): a candidate's field = the free response of the current state + the
// response from rest to its own load. The free trajectory is stepped once per
// forecast; the K candidates' responses are stepped together, one multi-RHS
// solve per horizon step.
//
// Model provides: state(); step_columns(dt, states, loads, k); load_at(x);
// a ProbeScratch type and probe_pair(a, b, x, scratch, &T, &grad), the field
// a + b (free-node vectors) and its gradient at x.
#pragma once

#include <algorithm>
#include <memory>
#include <span>
#include <vector>

#include "marangoni/solvers/thermal_model.h"

namespace marangoni::solvers::internal {

template <class Model>
class MultiRhsForecast final : public Forecast {
 public:
  MultiRhsForecast(const Model& model, Horizon horizon) : model_(model), horizon_(std::move(horizon)) {
    const std::size_t n = model.state().size();
    free_.assign(std::size_t(horizon_.steps + 1) * n, 0.0);
    std::copy(model.state().begin(), model.state().end(), free_.begin());
    const std::vector<double> zero(n, 0.0);
    for (int k = 1; k <= horizon_.steps; ++k) {
      std::copy_n(free_.begin() + std::ptrdiff_t(std::size_t(k - 1) * n), n,
                  free_.begin() + std::ptrdiff_t(std::size_t(k) * n));
      model.step_columns(horizon_.step, std::span(free_).subspan(std::size_t(k) * n, n), zero, 1);
    }
  }
  std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser,
                                       std::span<const double> power_scale) const override;
  // CHOLMOD's solve reuses one workspace: the K candidates go as one multi-RHS solve.
  bool concurrent_batches() const override { return false; }

  const Model& model_;
  Horizon horizon_;
  std::vector<double> free_;  // (steps + 1) x n
};

template <class Model>
class MultiRhsForecastBatch final : public ForecastBatch {
 public:
  MultiRhsForecastBatch(const MultiRhsForecast<Model>& f, std::span<const Vec2> laser,
                        std::span<const double> power_scale)
      : f_(f), k_(int(laser.size())), n_(f.model_.state().size()), states_(n_ * laser.size(), 0.0),
        loads_(n_ * laser.size(), 0.0) {
    for (std::size_t c = 0; c < laser.size(); ++c) {
      per_watt_.push_back(f.model_.load_at(laser[c]));
      if (!power_scale.empty())
        for (auto& entry : per_watt_.back()) entry.second *= power_scale[c];
    }
  }

  void at_step(int k, std::span<const Vec2> droplet, std::span<Vec2> gradient,
               std::span<double> temperature) override {
    // The candidate responses advance from step `done_` to k (in order).
    const auto& h = f_.horizon_;
    for (; done_ < k; ++done_) {
      const double p0 = done_ < int(h.power.size()) ? h.power[std::size_t(done_)] : 0.0;
      std::fill(loads_.begin(), loads_.end(), 0.0);
      for (std::size_t c = 0; c < std::size_t(k_); ++c)
        for (const auto& [i, v] : per_watt_[c])
          loads_[c * n_ + std::size_t(i)] = h.step * p0 * v;  // dt/2 (f p0 + f p0): piecewise constant
      f_.model_.step_columns(h.step, states_, loads_, k_);
    }
    probe(droplet, gradient, temperature);
  }

  void probe(std::span<const Vec2> droplet, std::span<Vec2> gradient, std::span<double> temperature) override {
    const std::span<const double> free(f_.free_.data() + std::size_t(done_) * n_, n_);
    for (std::size_t c = 0; c < std::size_t(k_); ++c)
      f_.model_.probe_pair(free, std::span<const double>(states_.data() + c * n_, n_), droplet[c], &scratch_,
                           &temperature[c], &gradient[c]);
  }

 private:
  const MultiRhsForecast<Model>& f_;
  int k_;
  std::size_t n_;
  std::vector<double> states_, loads_;  // n x K workspace
  std::vector<SparseLoad> per_watt_;
  typename Model::ProbeScratch scratch_;
  int done_ = 0;
};

template <class Model>
std::unique_ptr<ForecastBatch> MultiRhsForecast<Model>::begin(std::span<const Vec2> laser,
                                                              std::span<const double> power_scale) const {
  return std::make_unique<MultiRhsForecastBatch<Model>>(*this, laser, power_scale);
}

}  // namespace marangoni::solvers::internal
