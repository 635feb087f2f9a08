#include "marangoni/solvers/mesh_fe_model.h"

#include "internal/local_forecast.h"
#include "internal/multi_rhs_forecast.h"

#include <Eigen/Core>
#include <algorithm>
#include <stdexcept>

namespace marangoni::solvers {

MeshSpace::MeshSpace(std::shared_ptr<const Mesh2D> mesh, WallCondition wall)
    : mesh_(std::move(mesh)), wall_(wall) {
  const std::size_t n = mesh_->node_count();
  free_of_.assign(n, -1);
  for (std::size_t i = 0; i < n; ++i)
    if (wall_ == WallCondition::kRobin || !mesh_->on_boundary(i)) {
      free_of_[i] = int(node_of_.size());
      node_of_.push_back(int(i));
    }
  Eigen::SparseMatrix<double> gx, gy;
  mesh_->recovery_operators(&gx, &gy);
  gx_ = gx;
  gy_ = gy;
  const std::vector<double>& all = mesh_->integral_weights();
  for (int node : node_of_) weights_.push_back(all[std::size_t(node)]);
}

bool MeshSpace::stencil(const Vec2& x, FeGradient gradient, Stencil* out) const {
  out->free.clear();
  out->value.clear();
  out->grad.clear();
  CellPoint p;
  if (!mesh_->locate(x, &p)) return false;
  auto add = [&](int node, double value, const Vec2& grad) {
    const int f = free_of_[std::size_t(node)];
    if (f < 0) return;
    for (std::size_t j = 0; j < out->free.size(); ++j)
      if (out->free[j] == f) {
        out->value[j] += value;
        out->grad[j] += grad;
        return;
      }
    out->free.push_back(f);
    out->value.push_back(value);
    out->grad.push_back(grad);
  };
  for (int a = 0; a < p.count; ++a) {
    const auto ua = std::size_t(a);
    if (gradient == FeGradient::kElement) {
      add(p.node[ua], p.shape[ua], p.grad[ua]);
      continue;
    }
    add(p.node[ua], p.shape[ua], Vec2::Zero());
    // Recovered: sum_a N_a(x) (G w)_a with G the nodal recovery operators.
    const int row = p.node[ua];
    Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator ix(gx_, row), iy(gy_, row);
    for (; ix; ++ix, ++iy) add(int(ix.col()), 0.0, p.shape[ua] * Vec2(ix.value(), iy.value()));
  }
  return true;
}

double MeshSpace::value_at(std::span<const double> w, const Vec2& x) const {
  CellPoint p;
  if (!mesh_->locate(x, &p)) return 0.0;
  double v = 0.0;
  for (int a = 0; a < p.count; ++a) {
    const int f = free_of_[std::size_t(p.node[std::size_t(a)])];
    if (f >= 0) v += p.shape[std::size_t(a)] * w[std::size_t(f)];
  }
  return v;
}

Vec2 MeshSpace::gradient_at(std::span<const double> w, const Vec2& x, FeGradient gradient) const {
  Stencil s;
  if (!stencil(x, gradient, &s)) return Vec2::Zero();
  Vec2 g = Vec2::Zero();
  for (std::size_t j = 0; j < s.free.size(); ++j) g += s.grad[j] * w[std::size_t(s.free[j])];
  return g;
}

SparseLoad MeshSpace::restrict(const SparseLoad& on_nodes) const {
  SparseLoad out;
  for (const auto& [node, v] : on_nodes)
    if (const int f = free_of_[std::size_t(node)]; f >= 0) out.emplace_back(f, v);
  return out;
}

void MeshSpace::matrices(double wall_ratio, Eigen::SparseMatrix<double>* mass,
                         Eigen::SparseMatrix<double>* stiffness) const {
  Eigen::SparseMatrix<double> m, k, g;
  mesh_->assemble(&m, &k, &g);
  if (wall_ == WallCondition::kRobin) k += wall_ratio * g;
  // Restrict to the free nodes.
  const int n = int(node_of_.size());
  auto restricted = [&](const Eigen::SparseMatrix<double>& a) {
    std::vector<Eigen::Triplet<double>> t;
    for (int c = 0; c < a.outerSize(); ++c)
      for (Eigen::SparseMatrix<double>::InnerIterator it(a, c); it; ++it) {
        const int i = free_of_[std::size_t(it.row())], j = free_of_[std::size_t(it.col())];
        if (i >= 0 && j >= 0) t.emplace_back(i, j, it.value());
      }
    Eigen::SparseMatrix<double> r(n, n);
    r.setFromTriplets(t.begin(), t.end());
    return r;
  };
  *mass = restricted(m);
  *stiffness = restricted(k);
}

SparseLoad mesh_load(const MeshSpace& space, const LiquidProperties& liquid, const LaserBeam& beam,
                     FeLoadRule rule, const Vec2& x) {
  SparseLoad on_nodes;
  if (beam.radius == 0.0) on_nodes = space.mesh().point_load(x);
  else if (rule == FeLoadRule::kQuadrature) on_nodes = space.mesh().gaussian_load_quadrature(x, beam.radius);
  else on_nodes = space.mesh().gaussian_load_partition(x, beam.radius);
  SparseLoad load = space.restrict(on_nodes);
  const double scale = liquid.absorption * liquid.thickness;  // erratum 2: beta l_z p
  for (auto& [i, v] : load) v *= scale;
  return load;
}

std::unique_ptr<MeshFeThermalModel> MeshFeThermalModel::Create(const LiquidProperties& liquid,
                                                               const LaserBeam& beam,
                                                               std::shared_ptr<const Mesh2D> mesh,
                                                               const MeshFeOptions& options,
                                                               std::string* error) {
  if (!(options.wall_heat_transfer >= 0.0) || !std::isfinite(options.wall_heat_transfer)) {
    *error = "the wall's heat transfer coefficient must be a finite number >= 0 (W/(m^2 K))";
    return nullptr;
  }
  std::unique_ptr<MeshFeThermalModel> m(new MeshFeThermalModel());
  m->liquid_ = liquid;
  m->beam_ = beam;
  m->options_ = options;
  m->space_ = MeshSpace(std::move(mesh), options.wall);
  if (m->space_.free_count() == 0) {
    *error = "the mesh has no interior node: nothing is left free inside a Dirichlet wall";
    return nullptr;
  }
  Eigen::SparseMatrix<double> mbar, kbar;
  m->space_.matrices(options.wall_heat_transfer / liquid.conductivity, &mbar, &kbar);
  m->m_ = liquid.thickness * liquid.heat_capacity() * mbar;
  m->k_ = liquid.thickness * liquid.conductivity * kbar;
  m->w_.assign(m->space_.free_count(), 0.0);
  if (beam.radius > 0.0 && m->space_.mesh().max_edge() > beam.radius)
    m->warning_ = "the mesh has edges longer than the beam radius r_L: where the laser crosses them "
                  "the Gaussian load is under-resolved";
  m->local_pool_ = internal::make_local_pool();
  return m;
}

const MeshFeThermalModel::Stepper& MeshFeThermalModel::stepper(double dt) const {
  auto it = steppers_.find(dt);
  if (it != steppers_.end()) return *it->second;
  auto s = std::make_shared<Stepper>();
  std::string error;
  const Eigen::SparseMatrix<double> a = m_ + 0.5 * dt * k_;
  s->factor = SparseCholesky::Create(a, options_.cholesky, &error);
  if (!s->factor) throw std::runtime_error("FE Crank-Nicolson matrix: " + error);
  s->b = m_ - 0.5 * dt * k_;
  factor_summary_ = s->factor->summary();
  return *steppers_.emplace(dt, std::move(s)).first->second;
}

void MeshFeThermalModel::step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) {
  const Stepper& s = stepper(dt);
  if (!(from == load_from_position_) || !load_from_valid_) load_from_ = load_at(from);
  const Eigen::Map<const Eigen::VectorXd> w(w_.data(), Eigen::Index(w_.size()));
  Eigen::VectorXd rhs = s.b * w;  // (M - dt/2 K) w
  if (to == from) {  // the laser still (within a T_MPC): the one load, not a copy of it
    for (const auto& [i, v] : load_from_) {
      rhs[i] += 0.5 * dt * p0 * v;
      rhs[i] += 0.5 * dt * p1 * v;
    }
  } else {
    SparseLoad load_to = load_at(to);
    for (const auto& [i, v] : load_from_) rhs[i] += 0.5 * dt * p0 * v;
    for (const auto& [i, v] : load_to) rhs[i] += 0.5 * dt * p1 * v;
    load_from_ = std::move(load_to);
  }
  {
    const std::lock_guard lock(s.mutex);
    s.factor->solve(rhs.data(), w_.data(), 1);
  }
  load_from_position_ = to;
  load_from_valid_ = true;
  clock_.advance(dt);
}

void MeshFeThermalModel::step_columns(double dt, std::span<double> states, std::span<const double> loads,
                                      int k) const {
  const Stepper& s = stepper(dt);
  const auto n = Eigen::Index(w_.size());
  Eigen::Map<Eigen::MatrixXd> x(states.data(), n, k);
  const Eigen::Map<const Eigen::MatrixXd> f(loads.data(), n, k);
  const Eigen::MatrixXd rhs = s.b * x + f;
  const std::lock_guard lock(s.mutex);
  s.factor->solve(rhs.data(), states.data(), k);
}

void MeshFeThermalModel::sample(const Grid& grid, std::span<double> out) const {
  for (std::size_t j = 0; j < grid.ny; ++j)
    for (std::size_t i = 0; i < grid.nx; ++i) out[j * grid.nx + i] = temperature_at(grid.point(i, j));
}

double MeshFeThermalModel::heat_content() const {
  double s = 0.0;
  for (std::size_t i = 0; i < w_.size(); ++i) s += space_.integral_weights()[i] * w_[i];
  return liquid_.thickness * liquid_.heat_capacity() * s;
}

std::unique_ptr<ThermalModel> MeshFeThermalModel::clone() const {
  return std::unique_ptr<MeshFeThermalModel>(new MeshFeThermalModel(*this));
}

void MeshFeThermalModel::probe_pair(std::span<const double> a, std::span<const double> b, const Vec2& x,
                                    ProbeScratch* s, double* temperature, Vec2* gradient) const {
  *temperature = 0.0;
  *gradient = Vec2::Zero();
  if (!space_.stencil(x, options_.gradient, s)) return;
  for (std::size_t j = 0; j < s->free.size(); ++j) {
    const auto f = std::size_t(s->free[j]);
    const double w = a[f] + b[f];
    *temperature += s->value[j] * w;
    *gradient += s->grad[j] * w;
  }
}

std::unique_ptr<Forecast> MeshFeThermalModel::forecast(const Horizon& horizon) const {
  if (options_.forecast == MeshFeForecastKind::kLocal) return internal::make_local_forecast(*this, horizon);
  return std::make_unique<internal::MultiRhsForecast<MeshFeThermalModel>>(*this, horizon);
}

}  // namespace marangoni::solvers
