// The free evolution of a temperature field near one point, exact in time:
// the field is sampled on an n x n lattice of spacing h around `centre`,
// tapered smoothly to zero towards the lattice's edge, and propagated by the
// heat equation of the unbounded layer, dw/dt = alpha lap w (the FE model's
// (2.58) without load), as one FFT and, per time knot tau_i, one multiply
//   w^(kx, ky; tau) = w^(kx, ky; 0) exp(-alpha (kx^2 + ky^2) tau)
// and one inverse FFT. Between lattice nodes the field is interpolated by the
// 8 x 8-point Lagrange polynomial (order h^8), the gradient by its derivative
// (measured at 0.25 mm: 2.4e-4 of a fresh beam's peak, 6.1e-4 of its largest
// gradient; orders 8.2 and 6.3 from 0.25 to 0.125 mm, tests/local_forecast_test.cc),
// not by two more inverse FFTs of i k w^: a third of the transforms. The
// knots are every m-th multiple of the caller's step (the horizon's), m the
// most that fits in knot_interval (default 0.12 s:
// every fourth of the seed's 30 ms steps); between knots by the quadratic
// through three consecutive knots (order dt^3). A fresh beam-sized pulse, the
// sharpest field a forecast sees, peaks as s0 / (s0 + 8 alpha t), a rate of
// 8 alpha / r_L^2 ~ 1.1 / s: the quadratic at 0.12 s is off by 2.0e-4 of
// its peak and 7.8e-4 of its largest gradient at the default lattice
// (tests/local_forecast_test.cc; order 2.9-3.0 in the knot interval).
//
// What it leaves out, and the bound used to decide where it is trusted: the
// field beyond the inner square (half-width `inner`, where the taper starts),
// beyond the mesh (outside nodes sample 0) and the periodic images of the
// lattice all lie at a distance >= D from a probe. The heat kernel of the
// plane, G = exp(-r^2 / (4 alpha tau)) / (4 pi alpha tau), carries the mass
// exp(-D^2 / (4 alpha tau)) beyond D, so the temperature they add or take
// away at the probe is at most
//   max|w| * exp(-D^2 / (4 alpha tau)).
// A probe is trusted when that is below `tolerance` * max|w| at every knot it
// reads, with a margin for the time interpolation (its weights sum to at most
// kLebesgue in absolute value), i.e.
//   D^2 >= 4 alpha tau ln(kLebesgue / tolerance)
// (the gradient's tail has the same Gaussian factor; heat_kernel_tail gives
// both). A wall of the real domain is such an omission (nodes outside the
// domain sample 0): a probe closer than D to it is not trusted, except at a
// Dirichlet wall (dirichlet_wall), where zero outside is what the wall
// imposes and a tighter bound holds. There e = w_window - w_true solves the
// heat equation inside with e(0) = 0 and e = w_window on the wall, so by
// Dynkin's formula e(x, tau) = E[e(B_s, tau - s); s < tau], s the time the
// Brownian path B from x (variance 2 alpha tau per axis) first meets the
// wall, and with M(tau) = max |w_window| on the wall up to tau and d the
// distance to it (the reflection principle per axis):
//   |e| <= M(tau) P(s < tau) <= M(tau) min(1, 4 erfc(d / sqrt(8 alpha tau))).
// Such a probe is trusted when that, times the interpolation's sum |weight|,
// is below tolerance * max|w| (M and the hit probability at the latest knot
// read), and the gradient's error by the half-plane's worst case, wall data M
// for a time t giving at distance d at most M exp(-d^2 / (4 alpha t)) /
// sqrt(pi alpha t), is below tolerance * max|w| / feature_length.
//
// max|w| is the caller's bound on the whole field (field_max; the window's
// own samples when larger). The gradient has a tail of its own: a probe is
// also trusted only where max|w| * (integral of |grad G| beyond D) <=
// tolerance * max|w| / feature_length (the steepest gradient a field of
// that size has at the scale of the beam, r_L / 2). The distances are
// conservative: the probe's offset from its lattice node, the wall's from the
// outside nodes (sqrt(2) h) and the interpolation stencil's reach (4 sqrt(2) h)
// are subtracted.
#pragma once

#include <cmath>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "marangoni/solvers/types.h"

namespace marangoni::solvers {

// The heat kernel's mass beyond distance d after tau (the bound above), and
// the integral of |grad G| beyond d (1/m):
//   (2 / sqrt(alpha tau)) [u e^(-u^2) / 2 + sqrt(pi) / 4 erfc(u)], u = d / sqrt(4 alpha tau).
struct KernelTail {
  double value = 0.0;
  double gradient = 0.0;
};
KernelTail heat_kernel_tail(double distance, double alpha, double tau);

struct HeatWindowOptions {
  double spacing = 0.25e-3;    // h, m
  // Half-width of the square probes may fall in at the last time, m; 0: 7 mm
  // per second of duration, at least 3 mm (a droplet pushed hard moves ~6 mm
  // in the seed's 1 s horizon).
  double trusted = 0.0;
  double taper = 1.5e-3;       // width of the smooth taper to zero, m
  double tolerance = 2e-3;     // of max|w| (above): over twice the interpolation error (< 8e-4 at 0.25 mm)
  double knot_interval = 0.12; // s, the longest time between propagated fields
  bool dirichlet_wall = false; // outside the domain the field is 0 (the wall is Dirichlet)
  double feature_length = 0.5e-3;  // m, the gradient criterion's scale (r_L / 2)
  // The local forecast's windows per forecast at most: the first around the
  // droplet, the others on a grid of cells of the trusted half-width, built
  // for probes that leave the first (a candidate's droplet forecast to run
  // far); beyond them the CHOLMOD free response.
  int windows = 16;
};

class HeatWindow {
 public:
  // The largest sum of |weight| of the quadratic through three equally spaced
  // knots (its Lebesgue constant, at s = 1/2 and 3/2): the bound's margin.
  static constexpr double kLebesgue = 1.25;
  // Lattice nodes per axis of the interpolation stencil (8-point Lagrange).
  static constexpr int kStencilTaps = 8;

  HeatWindow();
  ~HeatWindow();
  HeatWindow(HeatWindow&&) noexcept;
  HeatWindow& operator=(HeatWindow&&) noexcept;

  // Samples `field` around `centre` (snapped
  // to the lattice of spacing h through the origin) for probes at times
  // tau in [0, duration] (s) that are multiples of `step` (s; 0: any), and
  // propagates to the knots. field(x, &w, &wall) returns whether x is inside
  // the domain and sets w, the temperature rise there; outside, w is what the
  // wall extends the field by (0; or, at a Dirichlet wall, minus the field at
  // the mirror point across it, which keeps w = 0 on a straight wall as the
  // heat equation runs) and *wall the nearest point of the wall (where the
  // Dirichlet bound's M is measured; NaN: M from the nodes beside the wall).
  // field_max: a bound on |w| everywhere (0: the
  // samples'). The inner square's half-width is trusted + D(duration) so that
  // every probe in the trusted square is trusted at every time (away from walls).
  template <class Field>
  void build(const Vec2& centre, double alpha, double duration, double step, const HeatWindowOptions& options,
             double field_max, Field&& field);

  // Why a probe is or is not trusted.
  enum class Trust {
    kYes,
    kEdge,     // too close to the inner square's edge (the taper, the periodic images)
    kWall,     // too close to a point outside the domain (the bound does not hold)
    kOutside,  // at a lattice node outside the domain
    kTime,     // tau not in [0, duration], or x not finite
  };
  // The propagated field at time tau and x when trusted (above); otherwise
  // *temperature and *gradient are untouched. in_domain: the caller knows x
  // lies in the domain; then at a Dirichlet wall a probe whose lattice node
  // is outside (x within ~h of the wall) is not refused but held to Dynkin's
  // bound with d = 0: trusted when M(tau) <= tolerance * max|w|.
  Trust check(double tau, const Vec2& x, double* temperature, Vec2* gradient, bool in_domain = false) const;
  bool probe(double tau, const Vec2& x, double* temperature, Vec2* gradient, bool in_domain = false) const {
    return check(tau, x, temperature, gradient, in_domain) == Trust::kYes;
  }

  // Lattice and knots for given options (what build allocates).
  struct Layout {
    int n = 0, support = 0;
    double trusted = 0.0, inner = 0.0, knot_step = 0.0;
    std::size_t knots = 0;
    // A window's memory (double: no overflow for absurd layouts): per lattice
    // node the field at every knot (8 B each) and what build keeps besides
    // (samples, wall distances 8 B each, wall points 16 B, the outside flag
    // 1 B, the FFT's real array 8 B, its spectrum and scratch ~8 B each).
    double bytes() const { return double(n) * double(n) * (8.0 * double(knots) + 57.0); }
  };
  static Layout layout(double alpha, double duration, double step, const HeatWindowOptions& options);
  // Allocates (and touches) the memory of a window of this layout now, so
  // that a later build of it allocates nothing.
  void reserve(const Layout& layout);

  int size() const { return n_; }              // lattice nodes per side
  double spacing() const { return h_; }
  const Vec2& centre() const { return centre_; }
  double inner() const { return inner_; }      // half-width where the taper begins
  std::size_t knots() const { return knots_; }
  double max_abs() const { return max_abs_; }  // max|w|: field_max or the samples'
  double trusted() const { return trusted_; }  // half-width trusted at the last time
  // The bound's distance D at tau (the latest knot's that a probe at tau
  // reads; the larger of the value's and the gradient's criterion).
  double required_distance(double tau) const;
  // The same for any alpha, tau, tolerance and feature length: the least D
  // with exp(-D^2 / (4 alpha tau)) <= tolerance and feature_length * (integral
  // of |grad G| beyond D) <= tolerance.
  static double bound_distance(double alpha, double tau, double tolerance, double feature_length);
  double support_half_width() const { return double(support_) * h_; }  // of the sampled square
  std::size_t outside_count() const { return outside_count_; }

  // The lattice node (i, j) (i along x), for tests.
  Vec2 node(int i, int j) const;

 private:
  void begin(const Vec2& centre, double alpha, double duration, double step, const HeatWindowOptions& options);
  void allocate(int n, std::size_t knots);  // the FFT arrays and fields (Fftw), kept when large enough
  void finish(double field_max);  // taper, wall distances, FFT, propagation, the bound's distances
  // The 8 x 8 interpolation stencil at lattice coordinates (gx, gy): its
  // first node and the Lagrange weights and their derivatives per axis.
  struct Stencil {
    int i0 = 0, j0 = 0;
    double wx[kStencilTaps], dx[kStencilTaps], wy[kStencilTaps], dy[kStencilTaps];
  };
  static Stencil stencil_at(double gx, double gy);
  void probe_knot(std::size_t knot, const Stencil& stencil, double* temperature, Vec2* gradient) const;
  // The knots a probe at tau reads: `used` (1 to 3) from `first`, tau at
  // first + s knot steps.
  struct Knots {
    std::size_t first = 0, used = 1;
    double s = 0.0;
  };
  Knots knots_at(double tau) const;

  struct Fftw;
  std::unique_ptr<Fftw> fftw_;
  HeatWindowOptions options_;
  double alpha_ = 0.0, h_ = 0.0, inner_ = 0.0, trusted_ = 0.0, max_abs_ = 0.0, duration_ = 0.0, knot_step_ = 0.0;
  int n_ = 0, support_ = 0;  // lattice size; sampled nodes within support_ of the centre
  Vec2 centre_ = Vec2::Zero();
  std::size_t knots_ = 0;              // at i * knot_step_, i = 0..knots_-1
  std::vector<double> samples_;        // n x n (row j: y), before the taper
  std::vector<char> outside_;          // n x n
  std::vector<double> wall_distance_;  // n x n, m, to the nearest outside node (inf: none)
  std::size_t outside_count_ = 0;
  std::size_t slice_ = 0;              // of the fields (w per knot; Fftw::fields)
  std::vector<std::size_t> wall_nodes_;  // outside nodes touching inside ones, and those inside ones
  std::vector<Vec2> wall_point_;         // n x n: outside nodes' nearest wall point (NaN: not given)
  std::vector<Vec2> wall_points_;        // the front nodes' wall points, where M is measured
  std::vector<double> wall_max_;       // per knot: max |w| on wall_nodes_ up to that knot
  std::vector<double> need_;           // per knot: D, the larger of the value's and the gradient's
};

template <class Field>
void HeatWindow::build(const Vec2& centre, double alpha, double duration, double step,
                       const HeatWindowOptions& options, double field_max, Field&& field) {
  begin(centre, alpha, duration, step, options);
  // Only where the taper is not zero; the rest of the lattice stays 0.
  const int lo = n_ / 2 - support_, hi = n_ / 2 + support_;
  for (int j = lo; j <= hi; ++j)
    for (int i = lo; i <= hi; ++i) {
      double w = 0.0;
      Vec2 wall = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
      const bool inside = field(node(i, j), &w, &wall);
      const auto at = std::size_t(j) * std::size_t(n_) + std::size_t(i);
      samples_[at] = std::isfinite(w) ? w : 0.0;
      outside_[at] = inside ? 0 : 1;
      if (!inside) wall_point_[at] = wall;
    }
  finish(field_max);
}

}  // namespace marangoni::solvers
