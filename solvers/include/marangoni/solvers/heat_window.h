// The free evolution of a temperature field near one point, exact in time:
// the field is sampled on an n x n lattice of spacing h around `centre`,
// tapered smoothly to zero towards the lattice's edge, and propagated by the
// heat equation of the unbounded layer, dw/dt = alpha lap w (the FE model's
// (2.58) without load), as one FFT and, per time knot tau_i, one multiply
//   w^(kx, ky; tau) = w^(kx, ky; 0) exp(-alpha (kx^2 + ky^2) tau)
// and three inverse FFTs (w, dw/dx, dw/dy on the lattice). Between lattice
// nodes the three fields are interpolated by 6 x 6-point Lagrange
// polynomials (order h^6), between knots linearly in time (knots at most
// knot_interval apart; the field changes on the time scale sigma^2 / alpha
// ~ 1 s of a beam-sized feature, so 60 ms knots err by ~2e-4 of its peak).
//
// What it leaves out, and the bound used to decide where it is trusted: the
// field beyond the inner square (half-width `inner`, where the taper starts),
// beyond the mesh (outside nodes sample 0) and the periodic images of the
// lattice all lie at a distance >= D from a probe. The heat kernel of the
// plane, G = exp(-r^2 / (4 alpha tau)) / (4 pi alpha tau), carries the mass
// exp(-D^2 / (4 alpha tau)) beyond D, so the temperature they add or take
// away at the probe is at most
//   max|w| * exp(-D^2 / (4 alpha tau)).
// A probe is trusted when that is below `tolerance` * max|w|, i.e.
//   D^2 >= 4 alpha tau ln(1 / tolerance)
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
// Such a probe is trusted when that is below tolerance * max|w|.
#pragma once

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
  double tolerance = 1e-3;     // of max|w| (above)
  double knot_interval = 0.06; // s, the longest time between propagated fields
  bool dirichlet_wall = false; // outside the domain the field is 0 (the wall is Dirichlet)
  // The local forecast's windows per forecast: the first around the droplet,
  // the others built around probes that leave it (a candidate's droplet
  // forecast to run far); beyond them the CHOLMOD free response.
  int windows = 6;
};

class HeatWindow {
 public:
  HeatWindow();
  ~HeatWindow();
  HeatWindow(HeatWindow&&) noexcept;
  HeatWindow& operator=(HeatWindow&&) noexcept;

  // Samples `field` (returns the temperature rise at a point and whether the
  // point is inside the domain; outside counts as 0) around `centre` (snapped
  // to the lattice of spacing h through the origin) for probes at times
  // tau in [0, duration] (s), and propagates to the knots. The inner
  // square's half-width is trusted + D(duration) so that every probe in the
  // trusted square is trusted at every time (away from walls).
  template <class Field>
  void build(const Vec2& centre, double alpha, double duration, const HeatWindowOptions& options, Field&& field);

  // The propagated field at time tau and x: false when x is not trusted
  // (closer than D(tau) to the inner square's edge, which at the last time
  // is the trusted square's, or to a point outside the domain) or tau is
  // not in [0, duration]; then *temperature and *gradient are untouched.
  bool probe(double tau, const Vec2& x, double* temperature, Vec2* gradient) const;

  // Lattice and knots for given options (what build allocates).
  struct Layout {
    int n = 0, support = 0;
    double trusted = 0.0, inner = 0.0;
    std::size_t knots = 0;
    std::size_t bytes() const { return knots * std::size_t(n) * std::size_t(n) * 3 * sizeof(double); }
  };
  static Layout layout(double alpha, double duration, const HeatWindowOptions& options);

  int size() const { return n_; }              // lattice nodes per side
  double spacing() const { return h_; }
  const Vec2& centre() const { return centre_; }
  double inner() const { return inner_; }      // half-width where the taper begins
  std::size_t knots() const { return knots_; }
  double max_abs() const { return max_abs_; }  // max|w| sampled
  std::size_t outside_count() const { return outside_count_; }

  // The lattice node (i, j) (i along x), for tests.
  Vec2 node(int i, int j) const;

 private:
  void begin(const Vec2& centre, double alpha, double duration, const HeatWindowOptions& options);
  void finish();  // taper, wall distances, FFT, propagation
  double required_distance(double tau) const;
  void probe_knot(std::size_t knot, double gx, double gy, double* temperature, Vec2* gradient) const;

  struct Fftw;
  std::unique_ptr<Fftw> fftw_;
  HeatWindowOptions options_;
  double alpha_ = 0.0, h_ = 0.0, inner_ = 0.0, max_abs_ = 0.0, duration_ = 0.0, knot_step_ = 0.0;
  int n_ = 0, support_ = 0;  // lattice size; sampled nodes within support_ of the centre
  Vec2 centre_ = Vec2::Zero();
  std::size_t knots_ = 0;              // at i * knot_step_, i = 0..knots_-1
  std::vector<double> samples_;        // n x n (row j: y), before the taper
  std::vector<char> outside_;          // n x n
  std::vector<double> wall_distance_;  // n x n, m, to the nearest outside node (inf: none)
  std::size_t outside_count_ = 0;
  std::vector<double> fields_;         // knots x n x n x 3 (w, dw/dx, dw/dy)
  std::vector<std::size_t> wall_nodes_;  // outside nodes touching inside ones, and those inside ones
  std::vector<double> wall_max_;       // per knot: max |w| on wall_nodes_ up to that knot
};

template <class Field>
void HeatWindow::build(const Vec2& centre, double alpha, double duration, const HeatWindowOptions& options,
                       Field&& field) {
  begin(centre, alpha, duration, options);
  // Only where the taper is not zero; the rest of the lattice stays 0.
  const int lo = n_ / 2 - support_, hi = n_ / 2 + support_;
  for (int j = lo; j <= hi; ++j)
    for (int i = lo; i <= hi; ++i) {
      double w = 0.0;
      const bool inside = field(node(i, j), &w);
      const auto at = std::size_t(j) * std::size_t(n_) + std::size_t(i);
      samples_[at] = inside ? w : 0.0;
      outside_[at] = inside ? 0 : 1;
    }
  finish();
}

}  // namespace marangoni::solvers
