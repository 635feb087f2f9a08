#include "marangoni/solvers/modal_model.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Spectra/SymGEigsShiftSolver.h>
#include <Spectra/MatOp/SparseSymMatProd.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <unistd.h>

namespace marangoni::solvers {
namespace {

using Clock = std::chrono::steady_clock;
constexpr char kMagic[8] = {'M', 'G', 'N', 'M', 'O', 'D', 'E', '2'};

// FNV-1a over the bytes that define the eigenproblem.
struct Hash {
  std::uint64_t h = 1469598103934665603ull;
  void add(const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  template <class T>
  void add(const T& v) { add(&v, sizeof v); }
};

std::uint64_t basis_key(const MeshSpace& space, double wall_ratio, std::size_t modes) {
  Hash h;
  const std::string version = "modal basis v1";
  h.add(version.data(), version.size());
  for (const Vec2& p : space.mesh().nodes()) h.add(p.data(), 2 * sizeof(double));
  for (const Cell& c : space.mesh().cells()) h.add(c.node.data(), sizeof c.node);
  h.add(int(space.wall()));
  h.add(space.wall() == WallCondition::kRobin ? wall_ratio : 0.0);
  h.add(modes);
  return h.h;
}

// ModalOptions::coefficient_cutoff: modes below max(cutoff |a|_max, 2^-960)
// become zero before they turn subnormal (the state's steps and the forecast's
// free part alike).
void cut_decayed(double cutoff, Eigen::VectorXd& a) {
  if (cutoff <= 0.0) return;
  const double floor = std::max(cutoff * a.cwiseAbs().maxCoeff(), 0x1p-960);
  a = (a.array().abs() < floor).select(0.0, a);
}

// (Kbar_w - sigma Mbar)^-1 x through CHOLMOD: Spectra's shift-invert operator.
class CholmodShiftInvert {
 public:
  using Scalar = double;
  CholmodShiftInvert(const Eigen::SparseMatrix<double>& k, const Eigen::SparseMatrix<double>& m) : k_(k), m_(m) {}
  Eigen::Index rows() const { return k_.rows(); }
  Eigen::Index cols() const { return k_.cols(); }
  void set_shift(double sigma) {
    std::string error;
    factor_ = SparseCholesky::Create(Eigen::SparseMatrix<double>(k_ - sigma * m_), CholeskyOptions{}, &error);
    if (!factor_) throw std::runtime_error("modal basis: K - sigma M is not positive definite: " + error);
  }
  void perform_op(const double* x, double* y) const { factor_->solve(x, y, 1); }

 private:
  const Eigen::SparseMatrix<double>& k_;
  const Eigen::SparseMatrix<double>& m_;
  std::shared_ptr<SparseCholesky> factor_;
};

// max over cells of the largest eigenvalue of (K_e + ratio G_e, M_e): an upper
// bound on the assembled problem's (Rayleigh quotients add cell by cell).
double largest_eigenvalue_bound(const Mesh2D& mesh, WallCondition wall, double ratio) {
  std::vector<Eigen::Matrix4d> extra(mesh.cell_count(), Eigen::Matrix4d::Zero());
  if (wall == WallCondition::kRobin && ratio > 0.0) {
    for (std::size_t e = 0; e < mesh.boundary_edges().size(); ++e) {
      const auto& edge = mesh.boundary_edges()[e];
      const int c = mesh.boundary_edge_cells()[e];
      const Cell& cell = mesh.cells()[std::size_t(c)];
      const double l = (mesh.nodes()[std::size_t(edge[0])] - mesh.nodes()[std::size_t(edge[1])]).norm();
      int ia = 0, ib = 0;
      for (int a = 0; a < cell.size(); ++a) {
        if (cell.node[a] == edge[0]) ia = a;
        if (cell.node[a] == edge[1]) ib = a;
      }
      extra[std::size_t(c)](ia, ia) += ratio * l / 3.0;
      extra[std::size_t(c)](ib, ib) += ratio * l / 3.0;
      extra[std::size_t(c)](ia, ib) += ratio * l / 6.0;
      extra[std::size_t(c)](ib, ia) += ratio * l / 6.0;
    }
  }
  double bound = 0.0;
  for (std::size_t c = 0; c < mesh.cell_count(); ++c) {
    Eigen::Matrix4d me, ke;
    mesh.element_matrices(c, &me, &ke);
    const int n = mesh.cells()[c].size();
    const Eigen::MatrixXd a = (ke + extra[c]).topLeftCorner(n, n), b = me.topLeftCorner(n, n);
    Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> es(a, b, Eigen::EigenvaluesOnly);
    bound = std::max(bound, es.eigenvalues().maxCoeff());
  }
  return bound;
}

// FNV-1a over lambda_max, the eigenvalues and the modes: the cache's checksum.
std::uint64_t payload_sum(const ModalBasis& b) {
  Hash h;
  h.add(b.lambda_max);
  h.add(b.lambda.data(), std::size_t(b.lambda.size()) * 8);
  h.add(b.phi.data(), std::size_t(b.phi.size()) * 8);
  return h.h;
}

bool read_cache(const std::string& file, std::uint64_t key, std::size_t n, std::size_t m, ModalBasis* b) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return false;
  char magic[8];
  std::uint64_t k = 0, rn = 0, rm = 0;
  in.read(magic, 8);
  in.read(reinterpret_cast<char*>(&k), 8);
  in.read(reinterpret_cast<char*>(&rn), 8);
  in.read(reinterpret_cast<char*>(&rm), 8);
  if (!in || std::memcmp(magic, kMagic, 8) != 0 || k != key || rn != n || rm != m) return false;
  b->lambda.resize(Eigen::Index(m));
  b->phi.resize(Eigen::Index(n), Eigen::Index(m));
  std::uint64_t sum = 0;
  in.read(reinterpret_cast<char*>(&sum), 8);
  in.read(reinterpret_cast<char*>(&b->lambda_max), 8);
  in.read(reinterpret_cast<char*>(b->lambda.data()), std::streamsize(m * 8));
  in.read(reinterpret_cast<char*>(b->phi.data()), std::streamsize(n * m * 8));
  // A file corrupted on disk is recomputed, never used.
  return bool(in) && in.peek() == std::char_traits<char>::eof() && payload_sum(*b) == sum &&
         b->lambda.allFinite() && b->phi.allFinite();
}

void write_cache(const std::string& file, std::uint64_t key, const ModalBasis& b) {
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(file).parent_path(), ec);
  const std::string tmp = file + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) return;
    const std::uint64_t n = std::uint64_t(b.phi.rows()), m = std::uint64_t(b.phi.cols());
    out.write(kMagic, 8);
    out.write(reinterpret_cast<const char*>(&key), 8);
    out.write(reinterpret_cast<const char*>(&n), 8);
    out.write(reinterpret_cast<const char*>(&m), 8);
    const std::uint64_t sum = payload_sum(b);
    out.write(reinterpret_cast<const char*>(&sum), 8);
    out.write(reinterpret_cast<const char*>(&b.lambda_max), 8);
    out.write(reinterpret_cast<const char*>(b.lambda.data()), std::streamsize(m * 8));
    out.write(reinterpret_cast<const char*>(b.phi.data()), std::streamsize(n * m * 8));
    if (!out) {
      std::filesystem::remove(tmp, ec);
      return;
    }
  }
  std::filesystem::rename(tmp, file, ec);  // atomic: a reader never sees half a file
  if (ec) std::filesystem::remove(tmp, ec);
}

}  // namespace

std::shared_ptr<const ModalBasis> compute_modal_basis(const MeshSpace& space, double wall_ratio,
                                                      const ModalBasisOptions& options,
                                                      ModalBasisSummary* summary, std::string* error) {
  ModalBasisSummary local;
  ModalBasisSummary& s = summary ? *summary : local;
  s = ModalBasisSummary{};
  const auto t0 = Clock::now();
  const std::size_t n = space.free_count();
  const std::size_t m = options.modes == 0 ? n : options.modes;
  if (m > n || m == 0) {
    *error = fmt::format("{} modes were asked of a mesh with {} unknowns", m, n);
    return nullptr;
  }
  const bool dense = m == n || n <= options.dense_limit;
  if (!dense && 2 * m + 1 > n) {
    *error = fmt::format("{} of {} modes: ask for all (0) or at most {} (the Lanczos solver needs 2m + 1 <= n)",
                         m, n, (n - 1) / 2);
    return nullptr;
  }
  const std::uint64_t key = basis_key(space, wall_ratio, m);
  auto basis = std::make_shared<ModalBasis>();
  basis->full_size = n;
  if (!options.cache_dir.empty()) {
    s.cache_file = (std::filesystem::path(options.cache_dir) / fmt::format("modes-{:016x}.bin", key)).string();
    if (read_cache(s.cache_file, key, n, m, basis.get())) {
      s.from_cache = true;
      s.solver = "cache";
      s.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
      s.bytes = double(n * m * 8);
      return basis;
    }
  }
  Eigen::SparseMatrix<double> mbar, kbar;
  space.matrices(wall_ratio, &mbar, &kbar);
  basis->lambda_max = largest_eigenvalue_bound(space.mesh(), space.wall(), wall_ratio);
  if (dense) {
    s.solver = "dense";
    const Eigen::MatrixXd kd = kbar, md = mbar;
    Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> es(kd, md);
    if (es.info() != Eigen::Success) {
      *error = "the dense generalised eigensolver failed";
      return nullptr;
    }
    basis->lambda = es.eigenvalues().head(Eigen::Index(m));
    basis->phi = es.eigenvectors().leftCols(Eigen::Index(m));
  } else {
    s.solver = "spectra shift-invert";
    // sigma below the spectrum: K - sigma M is positive definite even for an
    // insulated wall (lambda_1 = 0). Scale: the lowest Dirichlet eigenvalue of
    // the bounding box is ~ 2 pi^2 / L^2.
    const Vec2 extent = space.mesh().bounding_box().upper - space.mesh().bounding_box().lower;
    const double sigma = -1.0 / extent.squaredNorm();
    CholmodShiftInvert op(kbar, mbar);
    Spectra::SparseSymMatProd<double> bop(mbar);
    const auto ncv = Eigen::Index(std::min(n, std::max<std::size_t>(2 * m + 1, m + 20)));
    try {
      Spectra::SymGEigsShiftSolver<CholmodShiftInvert, Spectra::SparseSymMatProd<double>, Spectra::GEigsMode::ShiftInvert>
          eigs(op, bop, Eigen::Index(m), ncv, sigma);
      eigs.init();
      eigs.compute(Spectra::SortRule::LargestMagn, 1000, 1e-12);
      if (eigs.info() != Spectra::CompInfo::Successful) {
        *error = fmt::format("Spectra's shift-invert Lanczos did not converge ({} restarts)", eigs.num_iterations());
        return nullptr;
      }
      s.iterations = long(eigs.num_iterations());
      Eigen::VectorXd lambda = eigs.eigenvalues();
      Eigen::MatrixXd phi = eigs.eigenvectors();
      // Ascending order.
      std::vector<Eigen::Index> order(std::size_t(lambda.size()));
      for (std::size_t i = 0; i < order.size(); ++i) order[i] = Eigen::Index(i);
      std::sort(order.begin(), order.end(), [&](auto a, auto b) { return lambda[a] < lambda[b]; });
      basis->lambda.resize(Eigen::Index(m));
      basis->phi.resize(Eigen::Index(n), Eigen::Index(m));
      for (std::size_t i = 0; i < m; ++i) {
        basis->lambda[Eigen::Index(i)] = lambda[order[i]];
        Eigen::VectorXd v = phi.col(order[i]);
        v /= std::sqrt(v.dot(mbar * v));  // Mbar-normalised
        basis->phi.col(Eigen::Index(i)) = v;
      }
    } catch (const std::exception& e) {
      *error = e.what();
      return nullptr;
    }
  }
  s.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  s.bytes = double(n * m * 8);
  if (!s.cache_file.empty()) write_cache(s.cache_file, key, *basis);
  return basis;
}

std::unique_ptr<ModalThermalModel> ModalThermalModel::Create(const LiquidProperties& liquid, const LaserBeam& beam,
                                                             std::shared_ptr<const Mesh2D> mesh,
                                                             const ModalOptions& options, std::string* error,
                                                             ModalBasisSummary* summary) {
  if (!(options.wall_heat_transfer >= 0.0) || !std::isfinite(options.wall_heat_transfer)) {
    *error = "the wall's heat transfer coefficient must be a finite number >= 0 (W/(m^2 K))";
    return nullptr;
  }
  MeshSpace space(std::move(mesh), options.wall);
  if (space.free_count() == 0) {
    *error = "the mesh has no interior node: nothing is left free inside a Dirichlet wall";
    return nullptr;
  }
  auto basis = compute_modal_basis(space, options.wall_heat_transfer / liquid.conductivity, options.basis,
                                   summary, error);
  if (!basis) return nullptr;
  return Create(liquid, beam, space, std::move(basis), options, error);
}

std::unique_ptr<ModalThermalModel> ModalThermalModel::Create(const LiquidProperties& liquid, const LaserBeam& beam,
                                                             const MeshSpace& space,
                                                             std::shared_ptr<const ModalBasis> basis,
                                                             const ModalOptions& options, std::string* error) {
  if (std::size_t(basis->phi.rows()) != space.free_count()) {
    *error = "the modal basis belongs to another mesh";
    return nullptr;
  }
  std::unique_ptr<ModalThermalModel> m(new ModalThermalModel());
  m->liquid_ = liquid;
  m->beam_ = beam;
  m->options_ = options;
  m->space_ = space;
  m->basis_ = std::move(basis);
  m->a_ = Eigen::VectorXd::Zero(m->basis_->phi.cols());
  Eigen::SparseMatrix<double> kbar;
  space.matrices(options.wall_heat_transfer / liquid.conductivity, &m->mbar_, &kbar);
  if (options.gradient == FeGradient::kRecovered) {
    // G Phi with G the space's recovery operators restricted to the free columns.
    std::vector<Eigen::Triplet<double>> restrict;
    for (std::size_t i = 0; i < space.free_count(); ++i) restrict.emplace_back(space.node_of(i), int(i), 1.0);
    Eigen::SparseMatrix<double> r(Eigen::Index(space.mesh().node_count()), Eigen::Index(space.free_count()));
    r.setFromTriplets(restrict.begin(), restrict.end());
    const Eigen::MatrixXd phi = m->basis_->phi;
    const Eigen::MatrixXd free_phi = r * phi;
    m->gx_phi_ = std::make_shared<const RowMatrix>(RowMatrix(space.recovery_x() * free_phi));
    m->gy_phi_ = std::make_shared<const RowMatrix>(RowMatrix(space.recovery_y() * free_phi));
  }
  if (m->modes() < m->basis_->full_size && options.truncation_estimate) {
    m->mass_factor_ = SparseCholesky::Create(m->mbar_, CholeskyOptions{}, error);
    if (!m->mass_factor_) return nullptr;
  }
  return m;
}

const ModalThermalModel::Factors& ModalThermalModel::factors(double dt) const {
  auto it = factors_.find(dt);
  if (it != factors_.end()) return *it->second;
  auto f = std::make_shared<Factors>();
  const Eigen::Index m = a_.size();
  f->r.resize(m);
  f->c0.resize(m);
  f->c1.resize(m);
  const double alpha = liquid_.diffusivity();
  for (Eigen::Index i = 0; i < m; ++i) {
    const double y = alpha * basis_->lambda[i] * dt;
    if (options_.time_step == ModalStep::kCrankNicolson) {
      f->r[i] = (1.0 - 0.5 * y) / (1.0 + 0.5 * y);
      f->c0[i] = f->c1[i] = 0.5 * dt / (1.0 + 0.5 * y);
    } else {
      // Exact for the mean load (g0 p0 + g1 p1)/2 held over the step.
      f->r[i] = std::exp(-y);
      const double c = y < 1e-12 ? dt : -std::expm1(-y) / (alpha * basis_->lambda[i]);
      f->c0[i] = f->c1[i] = 0.5 * c;
    }
  }
  if (std::size_t(m) < basis_->full_size) {
    // The bound's gain over lambda in [lambda_m, lambda_max] (header comment).
    const double lm = basis_->lambda[m - 1], lmax = std::max(basis_->lambda_max, lm);
    if (options_.time_step == ModalStep::kExponential) {
      f->bound_gain = 1.0 / (alpha * lm);
    } else {
      const double xm = 0.5 * alpha * lm * dt, xmax = 0.5 * alpha * lmax * dt;
      double gain = 0.0;
      if (xm <= 1.0) gain += 1.0 / (alpha * lm);  // c/(1 - r) at lambda_m: modes with x <= 1
      if (xmax > 1.0) gain += 0.5 * dt / (1.0 - (xmax - 1.0) / (xmax + 1.0));  // modes with x > 1
      f->bound_gain = gain;
    }
  }
  return *factors_.emplace(dt, std::move(f)).first->second;
}

Eigen::VectorXd ModalThermalModel::modal_load(const Vec2& x) const {
  const SparseLoad load = mesh_load(space_, liquid_, beam_, options_.load, x);
  const double scale = 1.0 / (liquid_.thickness * liquid_.heat_capacity());
  Eigen::VectorXd g = Eigen::VectorXd::Zero(a_.size());
  for (const auto& [i, v] : load) g += (v * scale) * basis_->phi.row(i).transpose();
  return g;
}

Eigen::VectorXd ModalThermalModel::interpolated_modal_load(const Vec2& x) const {
  LoadTable& t = *load_table_;
  std::call_once(t.once, [&] {
    const std::size_t n = space_.mesh().node_count();
    t.rows.resize(Eigen::Index(n), a_.size());
#pragma omp parallel for schedule(dynamic, 64)
    for (long i = 0; i < long(n); ++i) t.rows.row(i) = modal_load(space_.mesh().nodes()[std::size_t(i)]).transpose();
  });
  CellPoint p;
  if (!space_.mesh().locate(x, &p)) return modal_load(x);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(a_.size());
  for (int a = 0; a < p.count; ++a)
    g += p.shape[std::size_t(a)] * t.rows.row(p.node[std::size_t(a)]).transpose();
  return g;
}

double ModalThermalModel::discarded_load_norm(const Vec2& x) const {
  if (!mass_factor_) return 0.0;
  const SparseLoad load = mesh_load(space_, liquid_, beam_, options_.load, x);
  const double scale = 1.0 / (liquid_.thickness * liquid_.heat_capacity());
  const auto n = Eigen::Index(space_.free_count());
  Eigen::VectorXd f = Eigen::VectorXd::Zero(n), y(n);
  for (const auto& [i, v] : load) f[i] = v * scale;
  mass_factor_->solve(f.data(), y.data(), 1);
  // P_perp g = Mbar^-1 f - Phi Phi^T f, its Mbar-norm formed from the vector
  // (not as f^T Mbar^-1 f - |Phi^T f|^2, which cancels to ~1e-8 of |f|).
  const Eigen::VectorXd r = y - basis_->phi * (basis_->phi.transpose() * f);
  return std::sqrt(std::max(0.0, r.dot(mbar_ * r)));
}

void ModalThermalModel::cut(Eigen::VectorXd& a) const { cut_decayed(options_.coefficient_cutoff, a); }

void ModalThermalModel::step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) {
  const Factors& f = factors(dt);
  // A load is transformed only where its power is not zero (the laser off
  // costs one multiply per mode); the end load is kept for the next step.
  const bool estimate = f.bound_gain > 0.0;
  if (p0 != 0.0 && (!from_valid_ || !(from == from_position_))) {
    g_from_ = modal_load(from);
    perp_from_ = estimate ? discarded_load_norm(from) : 0.0;
    from_position_ = from;
    from_valid_ = true;
  }
  const bool same = from_valid_ && to == from_position_;
  Eigen::VectorXd g_to;
  double perp_to = 0.0;
  if (p1 != 0.0) {
    g_to = same ? g_from_ : modal_load(to);
    perp_to = same ? perp_from_ : (estimate ? discarded_load_norm(to) : 0.0);
  }
  a_ = f.r.cwiseProduct(a_);
  if (p0 != 0.0) a_ += p0 * f.c0.cwiseProduct(g_from_);
  if (p1 != 0.0) a_ += p1 * f.c1.cwiseProduct(g_to);
  cut(a_);
  bound_ = std::max(bound_, f.bound_gain * 0.5 * (std::abs(p0) * (p0 != 0.0 ? perp_from_ : 0.0) + std::abs(p1) * perp_to));
  if (p1 != 0.0) {
    g_from_ = std::move(g_to);
    perp_from_ = perp_to;
    from_position_ = to;
    from_valid_ = true;
  } else if (!same) {
    from_valid_ = false;  // the end load was not formed
  }
  clock_.advance(dt);
}

void ModalThermalModel::probe(const Vec2& x, double* temperature, Vec2* gradient) const {
  probe_modes(x, a_, temperature, gradient);
}

double ModalThermalModel::temperature_at(const Vec2& x) const {
  double t;
  Vec2 g;
  probe(x, &t, &g);
  return t;
}

Vec2 ModalThermalModel::gradient_at(const Vec2& x) const {
  double t;
  Vec2 g;
  probe(x, &t, &g);
  return g;
}

void ModalThermalModel::sample(const Grid& grid, std::span<double> out) const {
  const std::vector<double> w = nodal_field();
  for (std::size_t j = 0; j < grid.ny; ++j)
    for (std::size_t i = 0; i < grid.nx; ++i) out[j * grid.nx + i] = space_.value_at(w, grid.point(i, j));
}

std::vector<double> ModalThermalModel::nodal_field() const {
  const Eigen::VectorXd w = basis_->phi * a_;
  return {w.data(), w.data() + w.size()};
}

void ModalThermalModel::set_nodal_state(std::span<const double> w) {
  const Eigen::Map<const Eigen::VectorXd> v(w.data(), Eigen::Index(w.size()));
  a_ = basis_->phi.transpose() * (mbar_ * v);
  from_valid_ = false;
}

std::unique_ptr<ThermalModel> ModalThermalModel::clone() const {
  return std::unique_ptr<ModalThermalModel>(new ModalThermalModel(*this));
}

namespace {

// Linearity (§3.2) in modal coordinates: the free trajectory a_free(k) once per
// forecast (one multiply per mode and step), each candidate's response from
// rest to its own load r a + (c0 + c1) p g, and a probe that reads only the
// mode rows of the nodes around the droplet (the stencil): O(modes) per
// candidate and step, no solve.
class ModalForecast final : public Forecast {
 public:
  ModalForecast(const ModalThermalModel& model, Horizon horizon)
      : model_(model), horizon_(std::move(horizon)), factors_(model.factors(horizon_.step)) {
    const Eigen::Index m = Eigen::Index(model.modes());
    free_.resize(m, horizon_.steps + 1);
    free_.col(0) = model.coefficients();
    for (int k = 1; k <= horizon_.steps; ++k) {
      Eigen::VectorXd a = factors_.r.cwiseProduct(free_.col(k - 1));
      cut_decayed(model.options().coefficient_cutoff, a);
      free_.col(k) = a;
    }
    gain_ = factors_.c0 + factors_.c1;
  }
  std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser,
                                       std::span<const double> power_scale) const override;

  const ModalThermalModel& model_;
  Horizon horizon_;
  const ModalThermalModel::Factors& factors_;
  Eigen::MatrixXd free_;  // m x (steps + 1)
  Eigen::VectorXd gain_;
};

class ModalForecastBatch final : public ForecastBatch {
 public:
  ModalForecastBatch(const ModalForecast& f, std::span<const Vec2> laser, std::span<const double> power_scale)
      : f_(f), k_(Eigen::Index(laser.size())) {
    const Eigen::Index m = Eigen::Index(f.model_.modes());
    loads_.resize(m, k_);
    own_ = Eigen::MatrixXd::Zero(m, k_);
    for (Eigen::Index c = 0; c < k_; ++c) {
      const Vec2& x = laser[std::size_t(c)];
      loads_.col(c) = f.gain_.cwiseProduct(f.model_.options().interpolated_forecast_load
                                               ? f.model_.interpolated_modal_load(x)
                                               : f.model_.modal_load(x));
      if (!power_scale.empty()) loads_.col(c) *= power_scale[std::size_t(c)];
    }
  }
  void at_step(int k, std::span<const Vec2> droplet, std::span<Vec2> gradient,
               std::span<double> temperature) override {
    const auto& h = f_.horizon_;
    for (; done_ < k; ++done_) {
      const double p0 = done_ < int(h.power.size()) ? h.power[std::size_t(done_)] : 0.0;
      for (Eigen::Index c = 0; c < k_; ++c)
        own_.col(c) = f_.factors_.r.cwiseProduct(own_.col(c)) + p0 * loads_.col(c);
    }
    probe(droplet, gradient, temperature);
  }
  void probe(std::span<const Vec2> droplet, std::span<Vec2> gradient, std::span<double> temperature) override {
    for (Eigen::Index c = 0; c < k_; ++c) {
      const auto ci = std::size_t(c);
      a_ = f_.free_.col(done_) + own_.col(c);
      f_.model_.probe_modes(droplet[ci], a_, &temperature[ci], &gradient[ci]);
    }
  }

 private:
  const ModalForecast& f_;
  Eigen::Index k_;
  Eigen::MatrixXd loads_, own_;  // m x K
  Eigen::VectorXd a_;
  int done_ = 0;
};

std::unique_ptr<ForecastBatch> ModalForecast::begin(std::span<const Vec2> laser,
                                                    std::span<const double> power_scale) const {
  return std::make_unique<ModalForecastBatch>(*this, laser, power_scale);
}

}  // namespace

std::unique_ptr<Forecast> ModalThermalModel::forecast(const Horizon& horizon) const {
  return std::make_unique<ModalForecast>(*this, horizon);
}

}  // namespace marangoni::solvers
