#include "marangoni/solvers/spectral_model.h"

#include <fftw3.h>

#include <mutex>

#include "internal/fftw_planner.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace marangoni::solvers {
namespace {

// SpectralOptions::coefficient_cutoff's absolute floor, K m (2^-960 = 2^62 DBL_MIN).
constexpr double kCoefficientFloor = 0x1p-960;

// v, or 0 where |v| < cutoff (the same blend in every loop that updates modes).
inline double cut(double v, double cutoff) { return std::abs(v) < cutoff ? 0.0 : v; }

// M-normalised DST-I vectors and eigenvalues of one axis with n elements of size h.
void axis_modes(std::size_t n, double h, std::size_t keep, std::vector<double>* phi,
                std::vector<double>* lambda) {
  phi->assign(keep * (n - 1), 0.0);
  lambda->assign(keep, 0.0);
  for (std::size_t p = 0; p < keep; ++p) {
    const double t = std::numbers::pi * double(p + 1) / double(n);
    const double mu = h * (4.0 + 2.0 * std::cos(t)) / 6.0;  // m v = mu v
    (*lambda)[p] = 6.0 * (1.0 - std::cos(t)) / (h * h * (2.0 + std::cos(t)));
    const double norm = 1.0 / std::sqrt(mu * double(n) / 2.0);  // v^T v = n / 2
    for (std::size_t i = 0; i + 1 < n; ++i)
      (*phi)[p * (n - 1) + i] = norm * std::sin(t * double(i + 1));
  }
}

}  // namespace

std::unique_ptr<SpectralThermalModel> SpectralThermalModel::Create(const LiquidProperties& liquid,
                                                                   const LaserBeam& beam,
                                                                   const Box& domain,
                                                                   const SpectralOptions& options,
                                                                   std::string* error) {
  std::unique_ptr<SpectralThermalModel> m(new SpectralThermalModel());
  if (!RectMesh::Create(domain, options.element_size, &m->mesh_, error)) return nullptr;
  m->liquid_ = liquid;
  m->beam_ = beam;
  m->options_ = options;
  const std::size_t nx = m->mesh_.nx(), ny = m->mesh_.ny();
  m->px_ = options.modes_x ? std::min(options.modes_x, nx - 1) : nx - 1;
  m->py_ = options.modes_y ? std::min(options.modes_y, ny - 1) : ny - 1;
  axis_modes(nx, m->mesh_.hx(), m->px_, &m->phi_x_, &m->lambda_x_);
  axis_modes(ny, m->mesh_.hy(), m->py_, &m->phi_y_, &m->lambda_y_);
  m->a_.assign(m->px_ * m->py_, 0.0);
  return m;
}

std::vector<double> SpectralThermalModel::axis_load(double x, double lower, double h,
                                                    std::size_t n) const {
  // The FE loads are tensor products of these 1-D loads (per watt).
  std::vector<double> f(n - 1, 0.0);
  auto add = [&](std::size_t node, double v) {
    if (node >= 1 && node + 1 <= n) f[node - 1] += v;
  };
  const double s = (x - lower) / h;
  const double rl = beam_.radius;
  if (rl == 0.0) {  // (2.64): the hat functions at x
    if (s < 0.0 || s > double(n)) return f;
    const auto e = std::min(std::size_t(s), n - 1);
    const double u = s - double(e);
    add(e, 1.0 - u);
    add(e + 1, u);
    return f;
  }
  const double reach = 4.0 * rl;
  if (options_.load == FeLoadRule::kQuadrature) {  // the FE model's own axis load
    std::size_t first;
    const auto axis = RectMesh::axis_quadrature_load(x, lower, h, n, rl, &first);
    for (std::size_t a = 0; a < axis.size(); ++a) add(first + a, axis[a]);
  } else {
    // (2.66)-(2.67) on the square of half-width 4 r_L (the FE model uses the
    // disc; the difference is below exp(-32)).
    double total = 0.0;
    for (std::size_t i = 0; i <= n; ++i) {
      const double xi = lower + double(i) * h;
      if (std::abs(xi - x) > reach) continue;
      const double w = std::exp(-2.0 * (xi - x) * (xi - x) / (rl * rl));
      total += w;
      add(i, w);
    }
    if (total > 0.0)
      for (double& v : f) v /= total;
  }
  return f;
}

void SpectralThermalModel::modal_load_factors(const Vec2& x, std::vector<double>* gx,
                                              std::vector<double>* gy) const {
  const std::size_t nx = mesh_.nx(), ny = mesh_.ny();
  const auto fx = axis_load(x.x(), mesh_.domain().lower.x(), mesh_.hx(), nx);
  const auto fy = axis_load(x.y(), mesh_.domain().lower.y(), mesh_.hy(), ny);
  // Only the load's support enters the 1-D transforms.
  auto support = [](const std::vector<double>& f, std::size_t* lo, std::size_t* hi) {
    *lo = 0;
    while (*lo < f.size() && f[*lo] == 0.0) ++*lo;
    *hi = f.size();
    while (*hi > *lo && f[*hi - 1] == 0.0) --*hi;
  };
  std::size_t ix0, ix1, iy0, iy1;
  support(fx, &ix0, &ix1);
  support(fy, &iy0, &iy1);
  // Phi^T f / (l_z rho c_p) with f = beta l_z n: the thickness cancels (erratum 2).
  const double scale = liquid_.absorption / liquid_.heat_capacity();
  gx->assign(px_, 0.0);
  gy->assign(py_, 0.0);
  for (std::size_t p = 0; p < px_; ++p) {
    const double* phi = phi_x_.data() + p * (nx - 1);
    double sum = 0.0;
    for (std::size_t i = ix0; i < ix1; ++i) sum += phi[i] * fx[i];
    (*gx)[p] = scale * sum;
  }
  for (std::size_t q = 0; q < py_; ++q) {
    const double* phi = phi_y_.data() + q * (ny - 1);
    double sum = 0.0;
    for (std::size_t j = iy0; j < iy1; ++j) sum += phi[j] * fy[j];
    (*gy)[q] = sum;
  }
}

std::vector<double> SpectralThermalModel::modal_load(const Vec2& x) const {
  std::vector<double> gx, gy;
  modal_load_factors(x, &gx, &gy);
  std::vector<double> g(px_ * py_);
  for (std::size_t q = 0; q < py_; ++q)
    for (std::size_t p = 0; p < px_; ++p) g[q * px_ + p] = gx[p] * gy[q];
  return g;
}

void SpectralThermalModel::step_factors(double dt, std::vector<double>* decay,
                                        std::vector<double>* gain) const {
  const double alpha = liquid_.diffusivity();
  decay->resize(px_ * py_);
  gain->resize(px_ * py_);
  for (std::size_t q = 0; q < py_; ++q)
    for (std::size_t p = 0; p < px_; ++p) {
      const double rate = alpha * (lambda_x_[p] + lambda_y_[q]);  // 1/s
      const std::size_t m = q * px_ + p;
      if (options_.time_step == ModalStep::kCrankNicolson) {
        // (2.71) per mode: (1 + dt/2 r) a1 = (1 - dt/2 r) a0 + dt/2 (g0 p0 + g1 p1)
        (*decay)[m] = (1.0 - 0.5 * dt * rate) / (1.0 + 0.5 * dt * rate);
        (*gain)[m] = 0.5 * dt / (1.0 + 0.5 * dt * rate);
      } else {
        // Exact for the mean load over the step: a1 = e^{-r dt} a0 + (1 - e^{-r dt}) / r * mean.
        (*decay)[m] = std::exp(-rate * dt);
        (*gain)[m] = 0.5 * -std::expm1(-rate * dt) / rate;
      }
      // A factor below the floor (e^{-r dt} for 708 < r dt < 745 is
      // subnormal) ends the mode within the step anyway.
      if (options_.coefficient_cutoff > 0.0) (*decay)[m] = cut((*decay)[m], kCoefficientFloor);
    }
}

double SpectralThermalModel::cutoff_below(double largest) const {
  if (!(options_.coefficient_cutoff > 0.0)) return 0.0;
  return std::max(options_.coefficient_cutoff * largest, kCoefficientFloor);
}

void SpectralThermalModel::step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) {
  // Cached: the factors per dt, and the last step's end load (this step's start).
  if (dt != cached_dt_) {
    step_factors(dt, &decay_, &gain_);
    cached_dt_ = dt;
  }
  if (!(from == cached_from_) || load_from_.empty()) load_from_ = modal_load(from);
  std::vector<double> load_to = to == from ? load_from_ : modal_load(to);
  // (2.71) per mode, the cut-off of SpectralOptions::coefficient_cutoff, and
  // the largest |a| (the next step's scale) in one vectorised pass.
  const double cutoff = cutoff_below(largest_);
  double* a = a_.data();
  const double *decay = decay_.data(), *gain = gain_.data();
  const double *f0 = load_from_.data(), *f1 = load_to.data();
  double largest = 0.0;
#pragma omp simd reduction(max : largest)
  for (std::size_t m = 0; m < a_.size(); ++m) {
    const double next = cut(decay[m] * a[m] + gain[m] * (f0[m] * p0 + f1[m] * p1), cutoff);
    a[m] = next;
    largest = std::max(largest, std::abs(next));
  }
  largest_ = largest;
  load_from_ = std::move(load_to);
  cached_from_ = to;
  clock_.advance(dt);
}

double SpectralThermalModel::node_value(std::span<const double> a, std::size_t i, std::size_t j) const {
  const std::size_t nx = mesh_.nx(), ny = mesh_.ny();
  if (i == 0 || j == 0 || i >= nx || j >= ny) return 0.0;
  double sum = 0.0;
  for (std::size_t q = 0; q < py_; ++q) {
    double row = 0.0;
    for (std::size_t p = 0; p < px_; ++p) row += phi_x_[p * (nx - 1) + (i - 1)] * a[q * px_ + p];
    sum += phi_y_[q * (ny - 1) + (j - 1)] * row;
  }
  return sum;
}

namespace {
// The nodal values of a 4 x 4 window of nodes around an element, computed
// once per probe: the accessor RectMesh interpolates through.
// The padded row length of the transposed beta (a multiple of the block).
constexpr std::size_t kBlock = 8;
std::size_t padded(std::size_t n) { return (n + kBlock - 1) / kBlock * kBlock; }

// rows[d * py + q] = sum_p scaled[p * 4 + d] beta_t[p * stride + q], d < 4:
// a 4 x 8 register-blocked product per block of q (the accumulators stay in
// registers; beta_t rows are padded to `stride`, a multiple of 8). Cloned per
// ISA and picked at load time (GCC ifunc).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target_clones("avx512f", "avx2", "default")))
#endif
void window_rows(const double* scaled, std::size_t px, const double* beta_t, std::size_t py,
                 std::size_t stride, double* rows) {
  for (std::size_t q0 = 0; q0 < py; q0 += kBlock) {
    double acc[4][kBlock] = {};
    for (std::size_t p = 0; p < px; ++p) {
      const double* b = beta_t + p * stride + q0;
      for (std::size_t d = 0; d < 4; ++d) {
        const double sd = scaled[4 * p + d];
        for (std::size_t j = 0; j < kBlock; ++j) acc[d][j] += sd * b[j];
      }
    }
    const std::size_t width = py - q0 < kBlock ? py - q0 : kBlock;
    for (std::size_t d = 0; d < 4; ++d)
      for (std::size_t j = 0; j < width; ++j) rows[d * py + q0 + j] = acc[d][j];
  }
}

struct Window {
  std::size_t i0, j0;
  double v[4][4];
  double operator()(std::size_t i, std::size_t j) const { return v[i - i0][j - j0]; }
};
}  // namespace

double SpectralThermalModel::value(std::span<const double> a, const Vec2& x) const {
  return mesh_.value_with([&](std::size_t i, std::size_t j) { return node_value(a, i, j); }, x);
}

Vec2 SpectralThermalModel::gradient(std::span<const double> a, const Vec2& x) const {
  std::size_t ei, ej;
  double u, v;
  if (!mesh_.locate(x, &ei, &ej, &u, &v)) return Vec2::Zero();
  Window w{ei > 0 ? ei - 1 : 0, ej > 0 ? ej - 1 : 0, {}};
  // Separably: r_q(i) = sum_p phi_p(i) a_pq for the four columns (4 x modes),
  // then w_ij = sum_q phi_q(j) r_q(i) for the sixteen nodes (16 x modes_y).
  const std::size_t nx = mesh_.nx(), ny = mesh_.ny();
  std::vector<double> r(4 * py_, 0.0);
  for (std::size_t di = 0; di < 4; ++di) {
    const std::size_t i = w.i0 + di;
    if (i == 0 || i >= nx) continue;
    for (std::size_t q = 0; q < py_; ++q) {
      double sum = 0.0;
      for (std::size_t p = 0; p < px_; ++p) sum += phi_x_[p * (nx - 1) + (i - 1)] * a[q * px_ + p];
      r[di * py_ + q] = sum;
    }
  }
  for (std::size_t di = 0; di < 4; ++di)
    for (std::size_t dj = 0; dj < 4; ++dj) {
      const std::size_t i = w.i0 + di, j = w.j0 + dj;
      double sum = 0.0;
      if (i > 0 && i < nx && j > 0 && j < ny)
        for (std::size_t q = 0; q < py_; ++q) sum += phi_y_[q * (ny - 1) + (j - 1)] * r[di * py_ + q];
      w.v[di][dj] = sum;
    }
  return options_.gradient == FeGradient::kRecovered ? mesh_.recovered_gradient_with(w, x)
                                                     : mesh_.gradient_with(w, x);
}

namespace {
// The nodal accessor of the field that is 1 at node (i, j) and 0 elsewhere.
struct NodeIndicator {
  std::size_t i, j;
  double operator()(std::size_t a, std::size_t b) const { return a == i && b == j ? 1.0 : 0.0; }
};
}  // namespace

std::vector<double> SpectralThermalModel::eigenvalues() const {
  std::vector<double> lambda(px_ * py_);
  for (std::size_t q = 0; q < py_; ++q)
    for (std::size_t p = 0; p < px_; ++p) lambda[q * px_ + p] = lambda_x_[p] + lambda_y_[q];
  return lambda;
}

void SpectralThermalModel::value_functional(const Vec2& x, std::span<double> c) const {
  std::fill(c.begin(), c.end(), 0.0);
  std::size_t ei, ej;
  double u, v;
  if (!mesh_.locate(x, &ei, &ej, &u, &v)) return;
  const std::size_t nx = mesh_.nx(), ny = mesh_.ny();
  // The field at x is the bilinear blend of its element's four nodes, each
  // node value sum_pq phi_p(i) phi_q(j) a_pq.
  for (std::size_t di = 0; di < 2; ++di)
    for (std::size_t dj = 0; dj < 2; ++dj) {
      const std::size_t i = ei + di, j = ej + dj;
      if (i == 0 || j == 0 || i >= nx || j >= ny) continue;
      const double weight = mesh_.value_with(NodeIndicator{i, j}, x);
      if (weight == 0.0) continue;
      for (std::size_t q = 0; q < py_; ++q) {
        const double wy = weight * phi_y_[q * (ny - 1) + (j - 1)];
        for (std::size_t p = 0; p < px_; ++p) c[q * px_ + p] += wy * phi_x_[p * (nx - 1) + (i - 1)];
      }
    }
}

void SpectralThermalModel::gradient_functional(const Vec2& x, std::span<double> c_x,
                                               std::span<double> c_y) const {
  std::fill(c_x.begin(), c_x.end(), 0.0);
  std::fill(c_y.begin(), c_y.end(), 0.0);
  std::size_t ei, ej;
  double u, v;
  if (!mesh_.locate(x, &ei, &ej, &u, &v)) return;
  const std::size_t nx = mesh_.nx(), ny = mesh_.ny();
  const std::size_t i0 = ei > 0 ? ei - 1 : 0, j0 = ej > 0 ? ej - 1 : 0;
  // Both gradient rules read only the 4 x 4 nodes from (ei - 1, ej - 1) on.
  for (std::size_t i = i0; i < i0 + 4; ++i)
    for (std::size_t j = j0; j < j0 + 4; ++j) {
      if (i == 0 || j == 0 || i >= nx || j >= ny) continue;
      const NodeIndicator node{i, j};
      const Vec2 g = options_.gradient == FeGradient::kRecovered ? mesh_.recovered_gradient_with(node, x)
                                                                 : mesh_.gradient_with(node, x);
      if (g.x() == 0.0 && g.y() == 0.0) continue;
      for (std::size_t q = 0; q < py_; ++q) {
        const double phy = phi_y_[q * (ny - 1) + (j - 1)];
        for (std::size_t p = 0; p < px_; ++p) {
          const double shape = phi_x_[p * (nx - 1) + (i - 1)] * phy;
          c_x[q * px_ + p] += g.x() * shape;
          c_y[q * px_ + p] += g.y() * shape;
        }
      }
    }
}

double SpectralThermalModel::temperature_at(const Vec2& x) const { return value(a_, x); }
Vec2 SpectralThermalModel::gradient_at(const Vec2& x) const { return gradient(a_, x); }

std::vector<double> SpectralThermalModel::nodal_field() const {
  // w_ij = sum_pq phi_p(i) phi_q(j) a_pq = (1/4) RODFT00_2d(a_pq / (c_p c_q)),
  // with FFTW's RODFT00 Y_k = 2 sum_j X_j sin(pi (j+1)(k+1) / n).
  const std::size_t nx = mesh_.nx(), ny = mesh_.ny();
  std::vector<double> in((nx - 1) * (ny - 1), 0.0), out(in.size());
  for (std::size_t q = 0; q < py_; ++q)
    for (std::size_t p = 0; p < px_; ++p) {
      // phi_p(i) = sin(...) * norm_p: recover norm_p from the stored vector's first entry.
      const double sx = std::sin(std::numbers::pi * double(p + 1) / double(nx));
      const double sy = std::sin(std::numbers::pi * double(q + 1) / double(ny));
      in[q * (nx - 1) + p] = 0.25 * (phi_x_[p * (nx - 1)] / sx) * (phi_y_[q * (ny - 1)] / sy) * a_[q * px_ + p];
    }
  fftw_plan plan;
  {
    const std::lock_guard lock(internal::fftw_planner_mutex());
    plan = fftw_plan_r2r_2d(int(ny - 1), int(nx - 1), in.data(), out.data(), FFTW_RODFT00, FFTW_RODFT00,
                            FFTW_ESTIMATE);
  }
  fftw_execute(plan);
  {
    const std::lock_guard lock(internal::fftw_planner_mutex());
    fftw_destroy_plan(plan);
  }
  return out;
}

void SpectralThermalModel::set_nodal_state(std::span<const double> w) {
  const std::size_t nx = mesh_.nx(), ny = mesh_.ny();
  std::vector<double> mw(w.size()), out(w.size());
  mesh_.apply(1.0, 0.0, w, mw);  // Mbar w
  // a_pq = sum_ij phi_p(i) phi_q(j) (Mbar w)_ij = norm_p norm_q (1/4) RODFT00_2d(Mbar w)_pq.
  fftw_plan plan;
  {
    const std::lock_guard lock(internal::fftw_planner_mutex());
    plan = fftw_plan_r2r_2d(int(ny - 1), int(nx - 1), mw.data(), out.data(), FFTW_RODFT00, FFTW_RODFT00,
                            FFTW_ESTIMATE);
  }
  fftw_execute(plan);
  {
    const std::lock_guard lock(internal::fftw_planner_mutex());
    fftw_destroy_plan(plan);
  }
  for (std::size_t q = 0; q < py_; ++q)
    for (std::size_t p = 0; p < px_; ++p) {
      const double sx = std::sin(std::numbers::pi * double(p + 1) / double(nx));
      const double sy = std::sin(std::numbers::pi * double(q + 1) / double(ny));
      const double norm_x = phi_x_[p * (nx - 1)] / sx, norm_y = phi_y_[q * (ny - 1)] / sy;
      a_[q * px_ + p] = 0.25 * norm_x * norm_y * out[q * (nx - 1) + p];
    }
  largest_ = 0.0;
  for (double c : a_) largest_ = std::max(largest_, std::abs(c));
  const double cutoff = cutoff_below(largest_);
  for (double& c : a_) c = cut(c, cutoff);
}

void SpectralThermalModel::sample(const Grid& grid, std::span<double> out) const {
  const auto w = nodal_field();
  for (std::size_t j = 0; j < grid.ny; ++j)
    for (std::size_t i = 0; i < grid.nx; ++i) out[j * grid.nx + i] = mesh_.value_at(w, grid.point(i, j));
}

std::unique_ptr<ThermalModel> SpectralThermalModel::clone() const {
  return std::unique_ptr<SpectralThermalModel>(new SpectralThermalModel(*this));
}

namespace {

// Free part a_k = decay^k a_0 per mode; each candidate's own part is
// beta_k (.) (g_x (x) g_y):
// beta_k (per mode, shared by every candidate) follows the horizon's power
// schedule, g_x (x) g_y is the candidate's separable modal load. A probe sums
// both parts on the 4 x 4 nodes around the droplet only (the free part once
// per window and step): about 4 modes multiply-adds per candidate and step,
// no solve and no full transform at all.
class SpectralForecast final : public Forecast {
 public:
  SpectralForecast(const SpectralThermalModel& m, std::vector<double> free,
                   std::vector<double> beta, std::size_t modes, int steps)
      : model_(m), free_(std::move(free)), beta_(std::move(beta)), modes_(modes), steps_(steps) {}
  std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser,
                                       std::span<const double> power_scale) const override;

  const SpectralThermalModel& model_;
  std::vector<double> free_;  // (steps + 1) x modes_: a_k, each [p * stride + q] (padded)
  std::vector<double> beta_;  // (steps + 1) x modes_: beta_k, the same layout
  std::size_t modes_;
  int steps_;
};

class SpectralForecastBatch final : public ForecastBatch {
 public:
  SpectralForecastBatch(const SpectralForecast& f, std::span<const Vec2> laser,
                        std::span<const double> power_scale)
      : f_(f), gx_(laser.size()), gy_(laser.size()) {
    for (std::size_t c = 0; c < laser.size(); ++c) {
      f.model_.modal_load_factors(laser[c], &gx_[c], &gy_[c]);
      if (!power_scale.empty())
        for (double& g : gx_[c]) g *= power_scale[c];
    }
  }
  void at_step(int k, std::span<const Vec2> droplet, std::span<Vec2> gradient,
               std::span<double> temperature) override {
    if (k != k_) cache_.windows.clear();
    k_ = k;
    probe(droplet, gradient, temperature);
  }
  void probe(std::span<const Vec2> droplet, std::span<Vec2> gradient,
             std::span<double> temperature) override {
    const std::span<const double> free(f_.free_.data() + std::size_t(k_) * f_.modes_, f_.modes_);
    const std::span<const double> beta(f_.beta_.data() + std::size_t(k_) * f_.modes_, f_.modes_);
    for (std::size_t c = 0; c < gx_.size(); ++c)
      f_.model_.probe_superposed(free, beta, gx_[c], gy_[c], droplet[c], &temperature[c], &gradient[c],
                                 &cache_);
  }

 private:
  const SpectralForecast& f_;
  std::vector<std::vector<double>> gx_, gy_;
  SpectralThermalModel::WindowCache cache_;
  int k_ = 0;
};

std::unique_ptr<ForecastBatch> SpectralForecast::begin(std::span<const Vec2> laser,
                                        std::span<const double> power_scale) const {
  return std::make_unique<SpectralForecastBatch>(*this, laser, power_scale);
}

}  // namespace

void SpectralThermalModel::probe_superposed(std::span<const double> a_t,
                                            std::span<const double> beta_t,
                                            std::span<const double> gx,
                                            std::span<const double> gy, const Vec2& x,
                                            double* temperature, Vec2* gradient,
                                            WindowCache* cache) const {
  std::size_t ei, ej;
  double u, v;
  if (!mesh_.locate(x, &ei, &ej, &u, &v)) {
    *temperature = 0.0;
    *gradient = Vec2::Zero();
    return;
  }
  const std::size_t nx = mesh_.nx(), ny = mesh_.ny(), stride = padded(py_);
  Window w{ei > 0 ? ei - 1 : 0, ej > 0 ? ej - 1 : 0, {}};
  // Two small products per part on the window's 4 x 4 nodes:
  //   r_i(q) = sum_p [phi_p(i) s_p] c_pq,  w_ij = sum_q [phi_q(j) t_q] r_i(q),
  // with (s, t, c) = (g_x, g_y, beta) for the candidate's own part and
  // (1, 1, a) for the free part.
  thread_local std::vector<double> scaled_x, rows, rows_t, scaled_y;
  scaled_x.resize(4 * px_);
  rows.resize(4 * py_);
  rows_t.assign(py_ * kBlock, 0.0);
  scaled_y.resize(4 * py_);
  auto window = [&](std::span<const double> c, const double* sx, const double* sy, double* out) {
    for (std::size_t di = 0; di < 4; ++di) {
      const std::size_t i = w.i0 + di;
      const bool inside = i > 0 && i < nx;
      for (std::size_t p = 0; p < px_; ++p)
        scaled_x[p * 4 + di] = inside ? phi_x_[p * (nx - 1) + (i - 1)] * (sx ? sx[p] : 1.0) : 0.0;
    }
    for (std::size_t dj = 0; dj < 4; ++dj) {
      const std::size_t j = w.j0 + dj;
      const bool inside = j > 0 && j < ny;
      for (std::size_t q = 0; q < py_; ++q)
        scaled_y[q * 4 + dj] = inside ? phi_y_[q * (ny - 1) + (j - 1)] * (sy ? sy[q] : 1.0) : 0.0;
    }
    window_rows(scaled_x.data(), px_, c.data(), py_, stride, rows.data());
    for (std::size_t di = 0; di < 4; ++di)
      for (std::size_t q = 0; q < py_; ++q) rows_t[q * kBlock + di] = rows[di * py_ + q];
    window_rows(scaled_y.data(), py_, rows_t.data(), 4, kBlock, out);  // out[dj * 4 + di]
  };
  double own[16];
  window(beta_t, gx.data(), gy.data(), own);
  const std::size_t key = w.i0 * (ny + 1) + w.j0;
  const std::array<double, 16>* free = nullptr;
  for (const auto& [k, values] : cache->windows)
    if (k == key) free = &values;
  if (!free) {
    cache->windows.push_back({key, {}});
    window(a_t, nullptr, nullptr, cache->windows.back().second.data());
    free = &cache->windows.back().second;
  }
  for (std::size_t di = 0; di < 4; ++di)
    for (std::size_t dj = 0; dj < 4; ++dj) w.v[di][dj] = own[dj * 4 + di] + (*free)[dj * 4 + di];
  *temperature = mesh_.value_with(w, x);
  *gradient = options_.gradient == FeGradient::kRecovered ? mesh_.recovered_gradient_with(w, x)
                                                          : mesh_.gradient_with(w, x);
}

std::unique_ptr<Forecast> SpectralThermalModel::forecast(const Horizon& horizon) const {
  std::vector<double> decay, gain;
  step_factors(horizon.step, &decay, &gain);
  const std::size_t modes = a_.size(), steps = std::size_t(std::max(0, horizon.steps));
  // a_k = decay a_{k-1}; beta_k = decay beta_{k-1} + gain 2 p_{k-1}, stored for
  // the probe as [p * stride + q] (q innermost, rows padded).
  const std::size_t stride = padded(py_), size = px_ * stride;
  std::vector<double> free_t((steps + 1) * size, 0.0), beta_t((steps + 1) * size, 0.0);
  // Both parts get the step's cut-off: the free part relative to the state's
  // largest mode, beta relative to its own largest so far.
  std::vector<double> free(a_.begin(), a_.end()), beta(modes, 0.0);
  const double free_cutoff = cutoff_below(largest_);
  double beta_largest = 0.0;
  for (std::size_t k = 0; k <= steps; ++k) {
    if (k > 0) {
      const double p = k - 1 < horizon.power.size() ? horizon.power[k - 1] : 0.0;
      const double beta_cutoff = cutoff_below(beta_largest);
      double* a = free.data();
      double* b = beta.data();
      const double *d = decay.data(), *g = gain.data();
      double largest = beta_largest;
#pragma omp simd reduction(max : largest)
      for (std::size_t m = 0; m < modes; ++m) {
        a[m] = cut(a[m] * d[m], free_cutoff);
        b[m] = cut(d[m] * b[m] + g[m] * 2.0 * p, beta_cutoff);
        largest = std::max(largest, std::abs(b[m]));
      }
      beta_largest = largest;
    }
    for (std::size_t q = 0; q < py_; ++q)
      for (std::size_t pp = 0; pp < px_; ++pp) {
        free_t[k * size + pp * stride + q] = free[q * px_ + pp];
        beta_t[k * size + pp * stride + q] = beta[q * px_ + pp];
      }
  }
  return std::make_unique<SpectralForecast>(*this, std::move(free_t), std::move(beta_t), size,
                                            horizon.steps);
}

}  // namespace marangoni::solvers
