#include "marangoni/solvers/heat_window.h"

#include "internal/fftw_planner.h"
#include "marangoni/kernels/distance_transform.h"

#include <fftw3.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <limits>
#include <map>
#include <mutex>
#include <new>
#include <numbers>
#include <stdexcept>
#include <tuple>

namespace marangoni::solvers {

KernelTail heat_kernel_tail(double distance, double alpha, double tau) {
  if (!(tau > 0.0)) return {0.0, 0.0};
  const double u = std::max(0.0, distance) / std::sqrt(4.0 * alpha * tau);
  const double e = std::exp(-u * u);
  const double g = (2.0 / std::sqrt(alpha * tau)) * (0.5 * u * e + 0.25 * std::sqrt(std::numbers::pi) * std::erfc(u));
  return {e, g};
}

namespace internal {
std::mutex& fftw_planner_mutex() {
  static std::mutex mutex;
  return mutex;
}
}  // namespace internal

namespace {

// FFTW's planner is not thread-safe; plans are made once per size under a
// lock and executed with the new-array interface (thread-safe) on arrays from
// fftw_alloc (the alignment the plans were made for).
struct Plans {
  fftw_plan forward = nullptr, inverse = nullptr;
};
// The plans of every size used, destroyed at exit (LeakSanitizer counts
// live plans as leaks).
struct PlanCache {
  std::map<int, Plans> plans;
  ~PlanCache() {
    const std::lock_guard lock(internal::fftw_planner_mutex());
    for (auto& [n, p] : plans) {
      fftw_destroy_plan(p.forward);
      fftw_destroy_plan(p.inverse);
    }
  }
};

Plans plans_for(int n) {
  // The mutex outlives the cache: both are function statics, the mutex made first.
  std::mutex& mutex = internal::fftw_planner_mutex();
  static PlanCache cache;
  const std::lock_guard lock(mutex);
  auto& plans = cache.plans;
  auto it = plans.find(n);
  if (it != plans.end()) return it->second;
  const std::size_t real = std::size_t(n) * std::size_t(n), complex = std::size_t(n) * std::size_t(n / 2 + 1);
  double* r = fftw_alloc_real(real);
  fftw_complex* c = fftw_alloc_complex(complex);
  Plans p;
  p.forward = fftw_plan_dft_r2c_2d(n, n, r, c, FFTW_ESTIMATE);
  p.inverse = fftw_plan_dft_c2r_2d(n, n, c, r, FFTW_ESTIMATE);
  fftw_free(r);
  fftw_free(c);
  if (!p.forward || !p.inverse) throw std::runtime_error("FFTW: no plan for the heat window");
  return plans.emplace(n, p).first->second;
}

// 2^a 3^b 5^c >= n, even.
int fft_size(int n) {
  for (int m = std::max(8, n);; ++m) {
    if (m % 2) continue;
    int r = m;
    for (int f : {2, 3, 5})
      while (r % f == 0) r /= f;
    if (r == 1) return m;
  }
}

double sq(double x) { return x * x; }

// A C-infinity step: 0 at t <= 0, 1 at t >= 1 (psi(t) / (psi(t) + psi(1 - t)), psi = e^(-1/t)).
double smooth_step(double t) {
  if (t <= 0.0) return 0.0;
  if (t >= 1.0) return 1.0;
  const double a = std::exp(-1.0 / t), b = std::exp(-1.0 / (1.0 - t));
  return a / (a + b);
}

// The 8-point Lagrange weights at nodes -3..4 for 0 <= f < 1, and their
// derivatives d/df: the window's field is band-limited, so the interpolant is
// of order h^8 and its derivative of order h^7 (the gradient from the one
// propagated field, not from two more inverse transforms of i k w^).
constexpr int kTaps = HeatWindow::kStencilTaps;
constexpr int kBack = 3;  // nodes before floor(g)
// The farthest stencil node from a probe per axis, in h (nodes floor(g) - 3
// .. floor(g) + 4, g - floor(g) in [0, 1)): the stencil's reach is this sqrt 2 h.
constexpr int kReach = kTaps - kBack - 1;
// 1 / prod_{b != a} (a - b), the weights' constant denominators.
constexpr std::array<double, kTaps> kInverseDenominator = [] {
  std::array<double, kTaps> d{};
  for (int a = 0; a < kTaps; ++a) {
    double den = 1.0;
    for (int b = 0; b < kTaps; ++b)
      if (b != a) den *= double(a - b);
    d[std::size_t(a)] = 1.0 / den;
  }
  return d;
}();
// The numerators prod_{b != a} (f - x_b) and their derivatives from prefix
// and suffix products (value and derivative carried together): O(kTaps).
void lagrange_weights(double f, double w[kTaps], double dw[kTaps]) {
  double x[kTaps], pre[kTaps], dpre[kTaps];
  for (int b = 0; b < kTaps; ++b) x[b] = f - double(b - kBack);
  pre[0] = 1.0;
  dpre[0] = 0.0;
  for (int b = 1; b < kTaps; ++b) {
    pre[b] = pre[b - 1] * x[b - 1];
    dpre[b] = dpre[b - 1] * x[b - 1] + pre[b - 1];
  }
  double suf = 1.0, dsuf = 0.0;
  for (int a = kTaps - 1; a >= 0; --a) {
    w[a] = pre[a] * suf * kInverseDenominator[std::size_t(a)];
    dw[a] = (dpre[a] * suf + pre[a] * dsuf) * kInverseDenominator[std::size_t(a)];
    dsuf = dsuf * x[a] + suf;
    suf *= x[a];
  }
}

}  // namespace

struct HeatWindow::Fftw {
  double* real = nullptr;
  fftw_complex* spectrum = nullptr;  // of the tapered samples
  fftw_complex* scratch = nullptr;  // w^ at a knot (c2r destroys its input)
  std::size_t complex_size = 0;
  // The propagated field at knot k at fields + k * slice, written by the
  // inverse transforms in place (slices 64-byte aligned as fftw_alloc's
  // arrays, which the plans were made for).
  double* fields = nullptr;
  std::size_t fields_size = 0;
  ~Fftw() {
    fftw_free(real);
    fftw_free(spectrum);
    fftw_free(scratch);
    fftw_free(fields);
  }
};

HeatWindow::HeatWindow() = default;
HeatWindow::~HeatWindow() = default;
HeatWindow::HeatWindow(HeatWindow&&) noexcept = default;
HeatWindow& HeatWindow::operator=(HeatWindow&&) noexcept = default;

Vec2 HeatWindow::node(int i, int j) const {
  return centre_ + h_ * Vec2(double(i - n_ / 2), double(j - n_ / 2));
}

namespace {

// D^2 = 4 alpha tau ln(1 / tolerance): the value's criterion.
double value_distance(double alpha, double tau, double tolerance) {
  return tau > 0.0 ? std::sqrt(4.0 * alpha * tau * std::log(1.0 / tolerance)) : 0.0;
}

// The smallest D with feature_length * (integral of |grad G| beyond D) <=
// tolerance (the gradient's criterion), by bisection: the tail falls with D.
double gradient_distance(double alpha, double tau, double tolerance, double feature_length) {
  if (!(tau > 0.0)) return 0.0;
  auto excess = [&](double d) { return feature_length * heat_kernel_tail(d, alpha, tau).gradient > tolerance; };
  double lo = 0.0, hi = std::sqrt(4.0 * alpha * tau);
  while (excess(hi)) hi *= 2.0;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (excess(mid) ? lo : hi) = mid;
  }
  return hi;
}

}  // namespace

HeatWindow::Layout HeatWindow::layout(double alpha, double duration, double step, const HeatWindowOptions& options) {
  Layout l;
  l.trusted = options.trusted > 0.0 ? options.trusted : std::max(3e-3, 7e-3 * duration);
  // Knots every m-th multiple of step, m the most within knot_interval.
  const double m = step > 0.0 ? std::max(1.0, std::floor(options.knot_interval / step + 1e-9)) : 0.0;
  l.knot_step = step > 0.0 ? m * step : options.knot_interval;
  l.knots = duration > 0.0 ? std::size_t(std::min(std::ceil(duration / l.knot_step - 1e-9), 1e9)) + 1 : 1;
  if (duration > 0.0 && step <= 0.0) l.knot_step = duration / double(l.knots - 1);
  // D at the last knot (at or past the duration: a probe near the end reads it).
  const double last = std::max(0.0, double(l.knots - 1) * l.knot_step);
  const double d = bound_distance(alpha, last, options.tolerance / kLebesgue, options.feature_length);
  // + the stencil's reach and the node offset (check()).
  l.inner = l.trusted + d + (kReach + 1) * std::sqrt(2.0) * options.spacing;
  // (Capped at 2^20 nodes a side: beyond it the caller refuses on bytes_estimate.)
  l.support = int(std::min(std::ceil((l.inner + options.taper) / options.spacing), double(1 << 19)));
  l.n = fft_size(2 * l.support + 8);  // the taper is 0 four nodes before the periodic seam
  return l;
}

void HeatWindow::begin(const Vec2& centre, double alpha, double duration, double step,
                       const HeatWindowOptions& options) {
  if (!(options.spacing > 0.0) || !(options.trusted >= 0.0) || !(options.taper > 0.0) ||
      !(options.tolerance > 0.0 && options.tolerance < 1.0) || !(alpha > 0.0) || !(duration >= 0.0) ||
      !(options.knot_interval > 0.0) || !(step >= 0.0) || !(options.feature_length > 0.0) ||
      !centre.allFinite())
    throw std::invalid_argument(
        "HeatWindow: spacing, taper, knot_interval, feature_length, alpha > 0, 0 < tolerance < 1, duration and "
        "step >= 0, a finite centre");
  options_ = options;
  alpha_ = alpha;
  h_ = options.spacing;
  duration_ = duration;
  const Layout l = layout(alpha, duration, step, options);
  knots_ = l.knots;
  knot_step_ = l.knot_step;
  centre_ = Vec2(std::round(centre.x() / h_) * h_, std::round(centre.y() / h_) * h_);
  inner_ = l.inner;
  trusted_ = l.trusted;
  support_ = l.support;
  n_ = l.n;
  const std::size_t nn = std::size_t(n_) * std::size_t(n_);
  samples_.assign(nn, 0.0);
  outside_.assign(nn, 0);
  wall_point_.assign(nn, Vec2::Constant(std::numeric_limits<double>::quiet_NaN()));
}

void HeatWindow::allocate(int n, std::size_t knots) {
  const std::size_t nn = std::size_t(n) * std::size_t(n), nc = std::size_t(n) * std::size_t(n / 2 + 1);
  if (!fftw_ || fftw_->complex_size != nc) {
    fftw_ = std::make_unique<Fftw>();
    fftw_->real = fftw_alloc_real(nn);
    fftw_->spectrum = fftw_alloc_complex(nc);
    fftw_->scratch = fftw_alloc_complex(nc);
    fftw_->complex_size = nc;
  }
  slice_ = (nn + 7) / 8 * 8;
  if (fftw_->fields_size < knots * slice_) {  // (a reused window keeps its memory)
    fftw_free(fftw_->fields);
    fftw_->fields = nullptr;
    fftw_->fields_size = 0;
    fftw_->fields = fftw_alloc_real(knots * slice_);
    if (fftw_->fields) fftw_->fields_size = knots * slice_;
  }
  if (!fftw_->real || !fftw_->spectrum || !fftw_->scratch || !fftw_->fields)
    throw std::bad_alloc();
}

void HeatWindow::reserve(const Layout& layout) {
  allocate(layout.n, layout.knots);
  // Touch every page now: a fresh page faults in on first write, ~10 ms for
  // a window's 5 MB on a virtual machine (measured), inside a solve otherwise.
  std::fill_n(fftw_->fields, fftw_->fields_size, 0.0);
  const std::size_t nn = std::size_t(layout.n) * std::size_t(layout.n);
  std::fill_n(fftw_->real, nn, 0.0);
  for (fftw_complex* c : {fftw_->spectrum, fftw_->scratch})
    std::fill_n(&c[0][0], 2 * fftw_->complex_size, 0.0);
}

void HeatWindow::finish(double field_max) {
  const int n = n_;
  const std::size_t nn = std::size_t(n) * std::size_t(n);
  max_abs_ = std::isfinite(field_max) ? std::max(0.0, field_max) : 0.0;
  outside_count_ = 0;
  for (std::size_t i = 0; i < nn; ++i) {
    max_abs_ = std::max(max_abs_, std::abs(samples_[i]));
    outside_count_ += outside_[i] ? 1 : 0;
  }
  // Distance of every node to the nearest outside node that touches an
  // inside one (the wall's front), by the exact distance transform.
  wall_distance_.assign(nn, std::numeric_limits<double>::infinity());
  wall_nodes_.clear();
  wall_points_.clear();
  if (outside_count_ > 0) {
    std::vector<char> front(nn, 0);
    const int lo = n / 2 - support_, hi = n / 2 + support_;
    const auto index = [n](int i, int j) { return std::size_t(j) * std::size_t(n) + std::size_t(i); };
    // The sampled inside nodes beside (i, j), by their index.
    std::vector<std::size_t> beside;
    const auto inside_neighbours = [&](int i, int j) {
      beside.clear();
      for (auto [di, dj] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const int a = i + di, b = j + dj;
        if (a >= lo && a <= hi && b >= lo && b <= hi && !outside_[index(a, b)]) beside.push_back(index(a, b));
      }
    };
    for (int j = lo; j <= hi; ++j)
      for (int i = lo; i <= hi; ++i) {
        if (!outside_[index(i, j)]) continue;
        inside_neighbours(i, j);
        if (beside.empty()) continue;
        front[index(i, j)] = 1;
        // The wall's points within the untapered square (farther ones lie
        // beyond the edge criterion's D of every trusted probe).
        const Vec2& wp = wall_point_[index(i, j)];
        if (wp.allFinite()) {
          const Vec2 r = wp - centre_;
          if (std::max(std::abs(r.x()), std::abs(r.y())) <= inner_ - kReach * std::sqrt(2.0) * h_)
            wall_points_.push_back(wp);
          continue;
        }
        wall_nodes_.push_back(index(i, j));
        wall_nodes_.insert(wall_nodes_.end(), beside.begin(), beside.end());
      }
    kernels::squared_distance_transform(front, n, n, wall_distance_);
    for (double& d : wall_distance_) d = std::sqrt(d) * h_;  // (inf stays inf: no front)
  }

  allocate(n, knots_);
  const Plans plans = plans_for(n);
  // The taper: 1 within the inner square, to 0 at inner + taper (a product of
  // C-infinity steps in x and y), so that the periodic lattice sees a smooth field.
  std::vector<double> taper(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i)
    taper[std::size_t(i)] = smooth_step((inner_ + options_.taper - std::abs(double(i - n / 2)) * h_) / options_.taper);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const std::size_t at = std::size_t(j) * std::size_t(n) + std::size_t(i);
      fftw_->real[at] = samples_[at] * taper[std::size_t(i)] * taper[std::size_t(j)];
    }
  fftw_execute_dft_r2c(plans.forward, fftw_->real, fftw_->spectrum);

  // Per time: multiply by the heat kernel's transform, one inverse
  // transform. FFTW's c2r is unnormalised: 1/n^2.
  const double dk = 2.0 * std::numbers::pi / (double(n) * h_);
  const double norm = 1.0 / double(nn);
  wall_max_.assign(knots_, 0.0);
  auto* spec = reinterpret_cast<std::complex<double>*>(fftw_->spectrum);
  auto* scratch = reinterpret_cast<std::complex<double>*>(fftw_->scratch);
  const int half = n / 2 + 1;
  std::vector<double> ex(static_cast<std::size_t>(half)), ey(static_cast<std::size_t>(n));
  for (std::size_t k = 0; k < knots_; ++k) {
    const double tau = double(k) * knot_step_;
    // exp(-alpha (kx^2 + ky^2) tau) = exp(-alpha kx^2 tau) exp(-alpha ky^2 tau).
    for (int i = 0; i < half; ++i) ex[std::size_t(i)] = std::exp(-alpha_ * sq(dk * i) * tau) * norm;
    for (int j = 0; j < n; ++j) ey[std::size_t(j)] = std::exp(-alpha_ * sq(dk * (j <= n / 2 ? j : j - n)) * tau);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < half; ++i) {
        const std::size_t at = std::size_t(j) * std::size_t(half) + std::size_t(i);
        scratch[at] = spec[at] * (ex[std::size_t(i)] * ey[std::size_t(j)]);
      }
    double* out = fftw_->fields + k * slice_;
    fftw_execute_dft_c2r(plans.inverse, fftw_->scratch, out);
    double m = k > 0 ? wall_max_[k - 1] : 0.0;
    for (std::size_t at : wall_nodes_) m = std::max(m, std::abs(out[at]));
    for (const Vec2& wp : wall_points_) {
      // The field on the wall itself, interpolated (the stencil stays on the lattice).
      const Vec2 r = wp - centre_;
      const double gx = r.x() / h_ + double(n / 2), gy = r.y() / h_ + double(n / 2);
      if (!(gx >= double(kBack) && gy >= double(kBack) && gx <= double(n - kTaps + kBack) &&
            gy <= double(n - kTaps + kBack)))
        continue;
      double w = 0.0;
      Vec2 g;
      probe_knot(k, stencil_at(gx, gy), &w, &g);
      m = std::max(m, std::abs(w));
    }
    wall_max_[k] = m;
  }
  need_.resize(knots_);
  for (std::size_t k = 0; k < knots_; ++k) {
    const double tau = double(k) * knot_step_;
    need_[k] = bound_distance(alpha_, tau, options_.tolerance / kLebesgue, options_.feature_length);
  }
}

double HeatWindow::bound_distance(double alpha, double tau, double tolerance, double feature_length) {
  // Every window of a model and every far-field bound asks for the same
  // (alpha, tau, tolerance, feature) at the same knots and steps, every solve:
  // the bisection runs once per key (at most 4096 kept).
  using Key = std::tuple<double, double, double, double>;
  static std::mutex mutex;
  static std::map<Key, double> known;
  const Key key{alpha, tau, tolerance, feature_length};
  {
    const std::lock_guard lock(mutex);
    if (auto it = known.find(key); it != known.end()) return it->second;
  }
  const double d =
      std::max(value_distance(alpha, tau, tolerance), gradient_distance(alpha, tau, tolerance, feature_length));
  const std::lock_guard lock(mutex);
  if (known.size() >= 4096) known.clear();
  known.emplace(key, d);
  return d;
}

HeatWindow::Knots HeatWindow::knots_at(double tau) const {
  // tau's own knot, or the three consecutive ones from the knot at or before
  // tau (the last three at the end; two when there are only two).
  Knots k;
  k.s = knot_step_ > 0.0 ? std::max(0.0, tau) / knot_step_ : 0.0;
  const std::size_t i = std::min(knots_ - 1, std::size_t(std::floor(k.s + 1e-9)));
  const bool on_knot = k.s - double(i) < 1e-9 || i + 1 >= knots_;
  k.first = on_knot ? i : knots_ >= 3 ? std::min(i, knots_ - 3) : i;
  k.used = on_knot ? 1 : knots_ >= 3 ? 3 : 2;
  k.s -= double(k.first);
  return k;
}

double HeatWindow::required_distance(double tau) const {
  if (knots_ == 0) return 0.0;
  const Knots k = knots_at(tau);
  return need_[k.first + k.used - 1];
}

HeatWindow::Trust HeatWindow::check(double tau, const Vec2& x, double* temperature, Vec2* gradient,
                                    bool in_domain) const {
  if (!(tau >= 0.0 && tau <= duration_ * (1.0 + 1e-12)) || !x.allFinite()) return Trust::kTime;
  // The knots used (knots_at), interpolated by the Lagrange polynomial in
  // time, weights at s (knots at s = 0, 1, 2); the bound's distance and M of
  // the latest (D and M grow with tau). Each knot's omitted heat is within
  // the bound, so the interpolated one within sum |weight| <= kLebesgue times
  // it: the distances are for tolerance / kLebesgue, the wall's bound is
  // multiplied by sum |weight|.
  const Knots knots = knots_at(tau);
  const std::size_t first = knots.first, used = knots.used, up = first + used - 1;
  const double s = knots.s;
  double weight[3] = {1.0, 0.0, 0.0};
  if (used == 2) {
    weight[0] = 1.0 - s;
    weight[1] = s;
  } else if (used == 3) {
    weight[0] = 0.5 * (s - 1.0) * (s - 2.0);
    weight[1] = -s * (s - 2.0);
    weight[2] = 0.5 * s * (s - 1.0);
  }
  const double lebesgue = std::abs(weight[0]) + std::abs(weight[1]) + std::abs(weight[2]);
  const double need = need_[up];
  // The stencil reads nodes up to 4 sqrt(2) h from x: all of them must be as far.
  const double reach = kReach * std::sqrt(2.0) * h_;
  const Vec2 r = x - centre_;
  const double margin = inner_ - std::max(std::abs(r.x()), std::abs(r.y())) - reach;
  if (!(margin >= need)) return Trust::kEdge;
  const double gx = r.x() / h_ + double(n_ / 2), gy = r.y() / h_ + double(n_ / 2);
  if (outside_count_ > 0) {
    const int ni = int(std::lround(gx)), nj = int(std::lround(gy));
    const std::size_t at = std::size_t(nj) * std::size_t(n_) + std::size_t(ni);
    // To the wall: the nearest outside node's distance from the probe's node,
    // less the probe's offset from it, the wall's from the outside nodes (at
    // most sqrt(2) h) and the stencil's reach. At an outside node (x within
    // ~h of the wall) no distance is known: refused, unless the caller knows
    // x lies in the domain and the wall is Dirichlet (Dynkin's bound with
    // every path meeting the wall).
    double d = -std::numeric_limits<double>::infinity();
    if (outside_[at]) {
      if (!(in_domain && options_.dirichlet_wall)) return Trust::kOutside;
    } else {
      d = wall_distance_[at] - (x - node(ni, nj)).norm() - std::sqrt(2.0) * h_ - reach;
    }
    if (!(d >= need)) {
      if (!options_.dirichlet_wall) return Trust::kWall;
      // Dynkin's bound (above) with M at the latest knot read and the hit
      // probability at its time (both grow with tau). The gradient's error by
      // the half-plane's: wall data M for a time t give at distance d a
      // gradient of at most M exp(-d^2 / (4 alpha t)) / sqrt(pi alpha t) (M
      // erfc(d / sqrt(4 alpha t)) differentiated), the largest over the knots
      // read, held to the gradient's criterion (tolerance max|w| / feature_length).
      const double t_up = double(up) * knot_step_, dd = std::max(0.0, d);
      const double hit =
          d > 0.0 && t_up > 0.0 ? std::min(1.0, 4.0 * std::erfc(d / std::sqrt(8.0 * alpha_ * t_up))) : 1.0;
      const Trust refused = outside_[at] ? Trust::kOutside : Trust::kWall;
      if (!(lebesgue * wall_max_[up] * hit <= options_.tolerance * max_abs_)) return refused;
      double slope = 0.0;
      for (std::size_t a = 0; a < used; ++a) {
        const double t = double(first + a) * knot_step_;
        if (t > 0.0)
          slope = std::max(slope, wall_max_[first + a] * std::exp(-dd * dd / (4.0 * alpha_ * t)) /
                                      std::sqrt(std::numbers::pi * alpha_ * t));
      }
      if (!(lebesgue * slope * options_.feature_length <= options_.tolerance * max_abs_)) return refused;
    }
  }
  double w = 0.0;
  Vec2 g = Vec2::Zero();
  const Stencil stencil = stencil_at(gx, gy);
  for (std::size_t a = 0; a < used; ++a) {
    double wa = 0.0;
    Vec2 ga;
    probe_knot(first + a, stencil, &wa, &ga);
    w += weight[a] * wa;
    g += weight[a] * ga;
  }
  *temperature = w;
  *gradient = g;
  return Trust::kYes;
}

HeatWindow::Stencil HeatWindow::stencil_at(double gx, double gy) {
  Stencil st;
  st.i0 = int(std::floor(gx)) - kBack;
  st.j0 = int(std::floor(gy)) - kBack;
  lagrange_weights(gx - double(st.i0 + kBack), st.wx, st.dx);
  lagrange_weights(gy - double(st.j0 + kBack), st.wy, st.dy);
  return st;
}

void HeatWindow::probe_knot(std::size_t k, const Stencil& st, double* temperature, Vec2* gradient) const {
  const double* f = fftw_->fields + k * slice_;
  double w = 0.0, ddx = 0.0, ddy = 0.0;
  for (int b = 0; b < kTaps; ++b) {
    const double* row = f + std::size_t(st.j0 + b) * std::size_t(n_) + std::size_t(st.i0);
    double rw = 0.0, rx = 0.0;
    for (int a = 0; a < kTaps; ++a) {
      rw += st.wx[a] * row[a];
      rx += st.dx[a] * row[a];
    }
    w += st.wy[b] * rw;
    ddx += st.wy[b] * rx;
    ddy += st.dy[b] * rw;
  }
  *temperature = w;
  *gradient = Vec2(ddx, ddy) / h_;
}

}  // namespace marangoni::solvers
