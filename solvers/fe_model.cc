#include "marangoni/solvers/fe_model.h"

#include "internal/multi_rhs_forecast.h"

#include <Eigen/Core>
#include <stdexcept>

namespace marangoni::solvers {

std::unique_ptr<FeThermalModel> FeThermalModel::Create(const LiquidProperties& liquid,
                                                       const LaserBeam& beam, const Box& domain,
                                                       const FeOptions& options,
                                                       std::string* error) {
  std::unique_ptr<FeThermalModel> m(new FeThermalModel());
  if (!RectMesh::Create(domain, options.element_size, &m->mesh_, error)) return nullptr;
  m->liquid_ = liquid;
  m->beam_ = beam;
  m->options_ = options;
  // (2.62): M = l_z rho c_p Mbar, K = l_z k Kbar.
  m->m_ = liquid.thickness * liquid.heat_capacity() * m->mesh_.mass();
  m->k_ = liquid.thickness * liquid.conductivity * m->mesh_.stiffness();
  m->w_.assign(m->mesh_.free_count(), 0.0);
  m->summary_.unknowns = m->mesh_.free_count();
  const double h = std::max(m->mesh_.hx(), m->mesh_.hy());
  if (beam.radius > 0.0 && h > beam.radius) {
    m->summary_.warning = "the element size exceeds the beam radius r_L: the Gaussian load is "
                          "under-resolved and the field near the spot is inaccurate";
  }
  return m;
}

const FeThermalModel::Stepper& FeThermalModel::stepper(double dt) const {
  auto it = steppers_.find(dt);
  if (it != steppers_.end()) return it->second;
  Stepper s;
  std::string error;
  const Eigen::SparseMatrix<double> a = m_ + 0.5 * dt * k_;
  s.factor = SparseCholesky::Create(a, options_.cholesky, &error);
  if (!s.factor) throw std::runtime_error("FE Crank-Nicolson matrix: " + error);
  summary_.factor = s.factor->summary();
  return steppers_.emplace(dt, std::move(s)).first->second;
}

SparseLoad FeThermalModel::load_at(const Vec2& x) const {
  SparseLoad load;
  if (beam_.radius == 0.0) load = mesh_.point_load(x);
  else if (options_.load == FeLoadRule::kQuadrature) load = mesh_.gaussian_load_quadrature(x, beam_.radius);
  else load = mesh_.gaussian_load_partition(x, beam_.radius);
  // Erratum 2: the absorbed power in the layer is beta l_z p.
  const double scale = liquid_.absorption * liquid_.thickness;
  for (auto& [i, v] : load) v *= scale;
  return load;
}

void FeThermalModel::step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) {
  const Stepper& s = stepper(dt);
  // (2.71): rhs = (M - dt/2 K) w + dt/2 (f(from) p0 + f(to) p1). The end load
  // of one step is the start load of the next: computed once.
  if (!(from == load_from_position_) || !load_from_valid_) load_from_ = load_at(from);
  SparseLoad load_to = to == from ? load_from_ : load_at(to);
  rhs_.resize(Eigen::Index(w_.size()));
  // (M - dt/2 K) w by the mesh's stencil (M = l_z rho c_p Mbar, K = l_z k Kbar).
  mesh_.apply(liquid_.thickness * liquid_.heat_capacity(), -0.5 * dt * liquid_.thickness * liquid_.conductivity,
              w_, {rhs_.data(), w_.size()});
  for (const auto& [i, v] : load_from_) rhs_[i] += 0.5 * dt * p0 * v;
  for (const auto& [i, v] : load_to) rhs_[i] += 0.5 * dt * p1 * v;
  s.factor->solve(rhs_.data(), w_.data(), 1);
  load_from_ = std::move(load_to);
  load_from_position_ = to;
  load_from_valid_ = true;
  clock_.advance(dt);
}

void FeThermalModel::step_columns(double dt, std::span<double> states, std::span<const double> loads,
                                  int k) const {
  const Stepper& s = stepper(dt);
  const auto n = Eigen::Index(w_.size());
  std::vector<double> rhs(states.size());
  for (int c = 0; c < k; ++c) {
    const std::size_t off = std::size_t(c) * std::size_t(n);
    mesh_.apply(liquid_.thickness * liquid_.heat_capacity(), -0.5 * dt * liquid_.thickness * liquid_.conductivity,
                states.subspan(off, std::size_t(n)), std::span(rhs).subspan(off, std::size_t(n)));
    for (std::size_t i = 0; i < std::size_t(n); ++i) rhs[off + i] += loads[off + i];
  }
  s.factor->solve(rhs.data(), states.data(), k);
}

void FeThermalModel::sample(const Grid& grid, std::span<double> out) const {
  for (std::size_t j = 0; j < grid.ny; ++j)
    for (std::size_t i = 0; i < grid.nx; ++i) out[j * grid.nx + i] = temperature_at(grid.point(i, j));
}

double FeThermalModel::heat_content() const {
  return liquid_.thickness * liquid_.heat_capacity() * mesh_.integral(w_);
}

std::unique_ptr<ThermalModel> FeThermalModel::clone() const {
  return std::unique_ptr<FeThermalModel>(new FeThermalModel(*this));
}

void FeThermalModel::probe_pair(std::span<const double> a, std::span<const double> b, const Vec2& x,
                                ProbeScratch*, double* temperature, Vec2* gradient) const {
  *gradient = gradient_of(a, x) + gradient_of(b, x);
  *temperature = mesh_.value_at(a, x) + mesh_.value_at(b, x);
}

std::unique_ptr<Forecast> FeThermalModel::forecast(const Horizon& horizon) const {
  return std::make_unique<internal::MultiRhsForecast<FeThermalModel>>(*this, horizon);
}

}  // namespace marangoni::solvers
